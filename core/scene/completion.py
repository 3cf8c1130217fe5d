"""Completed geometry: the unscanned back sides of scanned patches.

A ray from a scanned patch that first meets the *back* of patch j has met a
surface nobody scanned: the other side of a thin sheet whose side towards
the ray the scanner never saw (a fold with its crease behind the axis), or,
through a gap of the mesh, the inside of a closed part.  The form factors
count such rays apart (``patch_form_factors_job(back=...)``); the estimation
completes the mesh with these back sides, coincident with their patches and
facing the other way, gives them the albedo of their nearest scanned
neighbour facing the same way, and their radiosity from the light and the
rest of the object (:mod:`core.estimation.completion`).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from core.parallel import thread_count
from core.scene import formfactors as ff
from core.scene.formfactors import DEFAULT_RAYS_PER_PATCH
from core.scene.raycast import RayScene, face_normals

#: mm of position that one unit of normal difference weighs in the neighbour search
NORMAL_WEIGHT_MM = 100.0


def nearest_same_side(centroids: np.ndarray, normals: np.ndarray, candidates: np.ndarray,
                      query_points: np.ndarray, query_normals: np.ndarray) -> np.ndarray:
    """For each query (Q, 3) point with (Q, 3) normal: the candidate patch nearest it facing the same way.

    Distance in (position, NORMAL_WEIGHT_MM * normal): a patch 40 mm away
    facing the same way wins over a coincident one facing the other way
    (200 mm) or one at right angles (141 mm).

    Returns
    -------
    (Q,) int64 patch ids from ``candidates``.
    """
    cand = np.asarray(candidates, dtype=np.int64)
    tree = cKDTree(np.concatenate([centroids[cand], NORMAL_WEIGHT_MM * normals[cand]], axis=1))
    _, k = tree.query(np.concatenate([query_points, NORMAL_WEIGHT_MM * query_normals], axis=1))
    return cand[np.asarray(k, dtype=np.int64)]


def back_side_form_factors(scene: RayScene, face_patch: np.ndarray, n_patches: int, sources: np.ndarray,
                           patch_normals: np.ndarray, rays_per_patch: int = DEFAULT_RAYS_PER_PATCH,
                           rng: np.random.Generator | None = None) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Form factors from the back sides of patches ``sources`` (S,): rays leave against ``patch_normals``.

    Returns
    -------
    front : (S, P) csr, shares of each source's rays whose first hit is the front of patch j.
    back : (S, P) csr, the same for hits on the back of patch j.
    """
    fp = ff._check_face_patch(scene, face_patch, n_patches)
    rng = np.random.default_rng() if rng is None else rng
    pn = np.asarray(patch_normals, dtype=np.float64)
    src = np.unique(np.asarray(sources, dtype=np.int64))
    flipped = pn.copy()
    flipped[src] *= -1.0
    fn, _ = face_normals(scene.vertices, scene.faces)
    fn = np.nan_to_num(fn)
    true_side = np.where((np.einsum("ij,ij->i", fn, pn[np.maximum(fp, 0)]) < 0)[:, None], -fn, fn)
    true_side = true_side.astype(np.float32)
    # the sampler holds the sources' triangles only (its set-up is per triangle)
    mine = np.isin(fp, src)
    sub = SimpleNamespace(vertices=scene.vertices, faces=scene.faces[mine], centre=scene.centre)
    sampler = ff._PatchSampler(sub, fp[mine], n_patches, flipped)  # type: ignore[arg-type]
    todo = src[sampler.area[src] > 0]
    row_of = np.full(n_patches, -1, np.int64)
    row_of[src] = np.arange(src.shape[0])
    per_batch = max(1, ff._BATCH_RAYS // rays_per_patch)
    batches = [todo[s:s + per_batch] for s in range(0, todo.shape[0], per_batch)]
    seeds = rng.spawn(len(batches))
    with ThreadPoolExecutor(thread_count()) as pool:
        parts = list(pool.map(lambda bg: ff._batch(scene, sampler, bg[0], rays_per_patch, n_patches, True, bg[1],
                                                true_side, fp), zip(batches, seeds, strict=True)))
    front = ff._assemble([p[0] for p in parts], [p[1] for p in parts], src.shape[0], n_patches, rays_per_patch, row_of)
    back = ff._assemble([p[2] for p in parts], [p[3] for p in parts], src.shape[0], n_patches, rays_per_patch, row_of)
    return front, back

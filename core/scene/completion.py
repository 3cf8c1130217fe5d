"""Completed geometry: the unscanned back sides of scanned patches.

A ray from a scanned patch that first meets the *back* of patch j has met a
surface nobody scanned: the other side of a thin sheet whose side towards
the ray the scanner never saw (a fold with its crease behind the axis), or,
through a gap of the mesh, the inside of a closed part.  The form factors
count such rays apart (``patch_form_factors_job(back=...)``); :func:`completion`
completes the mesh with these back sides (:class:`Completion`: coincident with
their patches, facing the other way, their form factors, and the nearest
scanned neighbour facing the same way, whose albedo they take).  Their
radiosity: :mod:`core.estimation.completion` and :class:`core.relight.Relighter`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from core.parallel import thread_count
from core.scene import formfactors as ff
from core.scene.formfactors import DEFAULT_RAYS_PER_PATCH
from core.scene.raycast import RayScene, face_normals

if TYPE_CHECKING:
    from core.scene.geometry import SessionGeometry

#: a back side is completed when scanned patches fill at least this share of its hemisphere
#: (a sheet's unscanned side faces the fold; the inside of a closed part glimpsed through a gap
#: of the mesh does not count)
MIN_SIDE_VIEW = 0.005
#: levels of completed sides: those scanned patches see, then those the completed sides see (twice)
MAX_SIDE_DEPTH = 3
#: a deeper side's light test starts this far off it (the inside of a 1 mm board stays dark)
SIDE_LIFT_MM = 0.05
#: a deeper side is completed when completed sides fill at least this share of its hemisphere (a
#: U-channel's walls, its back's; not the glimpses of a closed body's inside through its scan's gaps)
DEEP_SIDE_VIEW = 0.05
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


@dataclass
class Completion:
    """The completed back sides of one session's patches.

    sides : (C,) int64 patch whose back side is completed (sorted).
    f_in : (P, C) csr, form factors from the scanned patches to the completed sides.
    f_front : (C, P) csr, from the completed sides to the fronts of scanned patches.
    f_back : (C, C) csr, from completed sides to other completed sides.
    neighbour : (C,) int64, the scanned patch whose albedo each side takes.
    """

    sides: np.ndarray
    f_in: sp.csr_matrix
    f_front: sp.csr_matrix
    f_back: sp.csr_matrix
    neighbour: np.ndarray

    @property
    def n_sides(self) -> int:
        return int(self.sides.shape[0])

    @cached_property
    def front_cols(self) -> tuple[np.ndarray, sp.csr_matrix]:
        """The scanned patches that the sides see (K,) and ``f_front`` on those columns only (C, K)."""
        cols, inv = np.unique(self.f_front.indices, return_inverse=True)
        f = self.f_front
        return cols, sp.csr_matrix((f.data, inv.ravel(), f.indptr), shape=(f.shape[0], cols.shape[0]))


def completion(geom: SessionGeometry, F: sp.csr_matrix, light_rows=(), deep_light_rows=None) -> Completion | None:
    """The completed back sides that the form factors' rays reached, or None when there is none.

    ``light_rows``: (light, rows) pairs, the patches whose estimate refers to each light.
    Then only the sides that one of those lights reaches from one of the rows' positions
    are completed (the inside of a closed part, glimpsed through a gap of the mesh, is
    dark: completing it would cost rays for nothing).  ``deep_light_rows`` (default
    ``light_rows``) does the same for the sides behind completed sides only; without any,
    none of those is completed (the 512 x 256 duck's inside: 28 088 sides).
    """
    back = geom.back_form_factors
    if back is None or back.nnz == 0:
        return None
    # by reciprocity A_c F_c->i = A_i F_i->c: the share of c's back hemisphere that scanned patches fill
    seen = np.asarray(back.T @ geom.patch_areas).ravel()
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(geom.patch_areas > 0, seen / np.where(geom.patch_areas > 0, geom.patch_areas, 1.0), 0.0)
    sides = np.nonzero(share >= MIN_SIDE_VIEW)[0]
    if sides.shape[0] == 0:
        return None
    back = back.tocsc()
    f_in = back[:, sides].tocsr()
    if light_rows:
        lit = _lit_sides(geom, sides, f_in, light_rows)
        sides, f_in = sides[lit], f_in[:, np.nonzero(lit)[0]].tocsr()
        if sides.shape[0] == 0:
            return None
    deep = light_rows if deep_light_rows is None else deep_light_rows
    sides, f_in, f_front, f_back_all = _sides_seen_by_sides(geom, back, sides, deep)
    col = np.full(geom.n_patches, -1, np.int64)
    col[sides] = np.arange(sides.shape[0])
    fb = f_back_all.tocoo()
    keep = col[fb.col] >= 0
    f_back = sp.csr_matrix((fb.data[keep], (fb.row[keep], col[fb.col[keep]])), shape=(sides.shape[0],) * 2)
    scanned = np.setdiff1d(np.arange(geom.n_patches), sides) if sides.shape[0] < geom.n_patches else sides
    neighbour = nearest_same_side(geom.patch_centroids, geom.patch_normals, scanned,
                                  geom.patch_centroids[sides], -geom.patch_normals[sides])
    return Completion(sides, f_in, f_front, f_back, neighbour)


def _sides_seen_by_sides(geom: SessionGeometry, back: sp.csc_matrix, sides: np.ndarray, light_rows
                         ) -> tuple[np.ndarray, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """The sides, their f_in (P, C), f_front (C, P) and back hits (C, P), with the back sides that completed
    sides see (at least MIN_SIDE_VIEW of their hemisphere) added, up to MAX_SIDE_DEPTH levels.

    A U-channel open away from the axis shows only a strip of its inside: its walls' inner sides
    are the scanned outer sides' back sides, and what they see of the channel's back, the back
    of its scanned outside, no scanned patch sees.  Such a side counts when a light reaches it
    from :func:`side_light_positions` (as its radiosity is computed) by :func:`_reaches`, and
    does not face the mesh within an edge (:func:`_faces_close`).
    """
    scene, face_patch = geom.form_factor_scene
    pos = [_row_weighted_positions(geom, back[:, sides].tocsr(), light, rows) for light, rows in light_rows]
    new, fronts, backs = sides, [], []
    for level in range(MAX_SIDE_DEPTH):
        rng = np.random.default_rng([geom.seed, 12] if level == 0 else [geom.seed, 12, level])
        front, back_hits = back_side_form_factors(scene, face_patch, geom.n_patches, new, geom.patch_normals,
                                                  geom.rays_per_patch, rng)
        fronts.append(front)
        backs.append(back_hits)
        seen = np.asarray(back_hits.T @ geom.patch_areas[new]).ravel()
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(geom.patch_areas > 0, seen / np.where(geom.patch_areas > 0, geom.patch_areas, 1.0), 0.0)
        share[sides] = 0.0
        # without lights, none: nothing tells which of them light is (the duck's inside)
        nxt = np.nonzero(share >= DEEP_SIDE_VIEW)[0] if light_rows else np.zeros(0, np.int64)
        if nxt.shape[0]:
            nxt = nxt[~_faces_close(geom, nxt)]
        if nxt.shape[0]:
            hits = back_hits.tocsc()[:, nxt]
            pos = [seen_from(hits, geom.patch_areas[new], p)[0] for p in pos]
            lit = np.zeros(nxt.shape[0], bool)
            for p in pos:
                lit |= _reaches(geom, nxt, p)
            nxt, pos = nxt[lit], [p[lit] for p in pos]
        if nxt.shape[0] == 0 or level == MAX_SIDE_DEPTH - 1:
            break
        new = nxt
        sides = np.concatenate([sides, new])
    order = np.argsort(sides, kind="stable")
    f_in = back[:, sides[order]].tocsr()
    return sides[order], f_in, sp.vstack(fronts).tocsr()[order], sp.vstack(backs).tocsr()[order]


def _faces_close(geom: SessionGeometry, sides: np.ndarray) -> np.ndarray:
    """(N,) bool: the back sides of ``sides`` face the range mesh within a median edge: the inside of
    a thin solid (a board's faces, back to back), which nothing outside it sees."""
    n = -geom.patch_normals[sides]
    return geom.scene.first_hit(geom.patch_centroids[sides] + SIDE_LIFT_MM * n, n, geom.mesh.median_edge_mm).hit


def _reaches(geom: SessionGeometry, sides: np.ndarray, light_pos: np.ndarray) -> np.ndarray:
    """(N,) bool: the back sides of ``sides`` face ``light_pos`` (N, 3) and nothing blocks it from
    :data:`SIDE_LIFT_MM` off them (the range mesh's shadow rays, lifted half an edge, cross a thin solid)."""
    x, n = geom.patch_centroids[sides], -geom.patch_normals[sides]
    to = light_pos - x
    facing = np.einsum("ij,ij->i", to, n) > 0
    origin = x[facing] + SIDE_LIFT_MM * n[facing]
    seg = light_pos[facing] - origin
    dist = np.linalg.norm(seg, axis=1)
    out = np.zeros(sides.shape[0], bool)
    out[np.nonzero(facing)[0]] = ~geom.scene.occluded(origin, seg / dist[:, None], dist)
    return out


def _row_weighted_positions(geom: SessionGeometry, f_in: sp.csr_matrix, light: int, rows: np.ndarray) -> np.ndarray:
    """(C, 3): each side's light position, the F-weighted mean of the rows' that see it."""
    return side_light_positions(f_in[rows], geom.patch_light_positions(light)[rows])


def seen_from(hits: sp.csc_matrix, areas: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) light positions of N sides from the S sides that see them, and (N,) bool: seen at all.

    hits : (S, N) shares of the S sides' rays that meet the N sides' backs; areas, positions : (S,), (S, 3).
    Reciprocity weighs each S side by its area times its share.
    """
    w = sp.csr_matrix(hits).multiply(np.asarray(areas, float)[:, None]).T.tocsr()
    wsum = np.asarray(w.sum(axis=1)).ravel()
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(wsum[:, None] > 0, (w @ positions) / np.where(wsum > 0, wsum, 1.0)[:, None],
                       positions.mean(axis=0))
    return out, wsum > 0


def side_light_positions(f_rows: sp.csr_matrix, row_positions: np.ndarray, f_back: sp.csr_matrix | None = None,
                         side_areas: np.ndarray | None = None) -> np.ndarray:
    """(C, 3): the light position each completed side is lit from: the F-weighted mean of the rows' (R, 3)
    positions that see it (``f_rows`` (R, C)); a side no row sees takes that of the sides that see it
    (``f_back`` (C, C), their ``side_areas``), level by level; else the rows' mean."""
    w = f_rows.T.tocsr()
    wsum = np.asarray(w.sum(axis=1)).ravel()
    known = wsum > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(known[:, None], (w @ row_positions) / np.where(known, wsum, 1.0)[:, None],
                     row_positions.mean(axis=0))
    if f_back is None or side_areas is None:
        return p
    for _ in range(MAX_SIDE_DEPTH - 1):
        if known.all() or not known.any():
            break
        src = np.nonzero(known)[0]
        q, seen = seen_from(f_back[src].tocsc(), side_areas[src], p[src])
        fill = seen & ~known
        p[fill], known = q[fill], known | fill
    return p


def _lit_sides(geom: SessionGeometry, sides: np.ndarray, f_in: sp.csr_matrix, light_rows) -> np.ndarray:
    """(C,) bool: sides with direct light from some row's light position (one shadow ray per entry)."""
    lit = np.zeros(sides.shape[0], bool)
    for light, rows in light_rows:
        pos = geom.patch_light_positions(light)
        f_rows = f_in[rows]
        r = np.repeat(np.arange(rows.shape[0]), np.diff(f_rows.indptr))
        c = f_rows.indices
        todo = ~lit[c]
        j = sides[c[todo]]
        h = geom.irradiance(geom.patch_centroids[j], -geom.patch_normals[j], pos[rows][r[todo]], shadows=True)
        lit[c[todo][h > 0]] = True
    return lit

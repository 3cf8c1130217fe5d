"""Form factors by cosine-weighted hemisphere ray casting (Malley's method).

The share of cosine-distributed rays leaving a point (or a patch) that first hit triangle (or
patch) ``j`` estimates the form factor to ``j``; rays that leave the object hit nothing (the dark
room is not modelled).  Results are sparse.  :func:`gather`: from given points to every triangle
(the simulator); :func:`patch_form_factors`: between patches, groups of triangles (the range
mesh's quads), origins uniform over each patch.  With ``N`` rays per patch an entry's standard
error is at most ``sqrt(F (1 - F) / N)``.  docs/formfactors.md, "The estimator".
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from core.errors import InvalidInput
from core.parallel import ordered_map, thread_count
from core.progress import Job, Progress, run
from core.scene.raycast import RayScene, face_normals
from core.scene.sampling import stratified_grid, stratified_unit_square, tangent_frames

#: origins are lifted this far (mm) along their normal before casting
RAY_OFFSET_MM = 1e-3

#: rays per patch by default (see docs/formfactors.md for the choice)
DEFAULT_RAYS_PER_PATCH = 128

#: golden-ratio conjugate, the rank-1 lattice that stratifies the triangle choice
_GOLDEN = (5**0.5 - 1) / 2

#: patches of at most this many triangles (quads with boundary strips) choose one by a scan of their cumulative areas
_FEW = 8
#: rays per batch handed to embree by one worker (below RayScene's own split)
_BATCH_RAYS = 32768


def gather(scene: RayScene, origins: np.ndarray, normals: np.ndarray, n_rays: int,
           rng: np.random.Generator, *, front_only: bool = True, chunk: int = 4096) -> sp.csr_matrix:
    """Point-to-triangle form factors by cosine-weighted rays.

    Parameters
    ----------
    scene : the occluding and receiving geometry.
    origins : (n, 3) mm, points on the surface.
    normals : (n, 3) unit, the side the points look at.
    n_rays : rays per point (stratified when a square number).
    front_only : a ray that hits the back of a triangle counts for nothing
        (it looks into a closed part: no light there).

    Returns
    -------
    (n, F) csr float64: entry (i, j) is the share of point i's rays whose
    first hit is triangle j; a row sums to at most 1.
    """
    origins = np.asarray(origins, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    n = origins.shape[0]
    fn, _ = face_normals(scene.vertices, scene.faces)
    rows, cols = [], []
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        m = e - s
        u1, u2 = stratified_unit_square(n_rays, m, rng)
        # the cosine_hemisphere construction, with the frame built once per point
        nrm = normals[s:e]
        t, bt = tangent_frames(nrm)
        frame = np.stack([t, bt, nrm], axis=1)                   # (m, 3, 3)
        rad = np.sqrt(u1)
        phi = 2.0 * np.pi * u2
        local = np.stack([rad * np.cos(phi), rad * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u1))], axis=2)
        dirs = np.matmul(local, frame).reshape(-1, 3)
        org = np.repeat(origins[s:e] + RAY_OFFSET_MM * nrm, n_rays, axis=0)
        hits = scene.first_hit(org, dirs)
        ok = hits.hit
        if front_only:
            ok &= np.einsum("ij,ij->i", fn[np.maximum(hits.prim, 0)], dirs) < 0
        idx = np.nonzero(ok)[0]
        rows.append(s + idx // n_rays)
        cols.append(hits.prim[idx])
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    mat = sp.csr_matrix((np.full(r.shape[0], 1.0 / n_rays), (r, c)), shape=(n, scene.n_triangles))
    mat.sum_duplicates()
    return mat


# ----------------------------------------------------------------------------------------------
# patch to patch


def patch_areas(scene: RayScene, face_patch: np.ndarray, n_patches: int) -> np.ndarray:
    """Area of each patch.

    Parameters
    ----------
    face_patch : (F,) int, patch of each triangle of ``scene``; -1 for none.

    Returns
    -------
    (P,) float64, mm^2.
    """
    fp = _check_face_patch(scene, face_patch, n_patches)
    _, area = face_normals(scene.vertices, scene.faces)
    area = np.nan_to_num(area)
    keep = fp >= 0
    return np.bincount(fp[keep], weights=area[keep], minlength=n_patches).astype(np.float64)


def _check_face_patch(scene: RayScene, face_patch: np.ndarray, n_patches: int) -> np.ndarray:
    fp = np.asarray(face_patch)
    if fp.shape != (scene.n_triangles,) or not np.issubdtype(fp.dtype, np.integer):
        raise InvalidInput(f"face_patch must be ({scene.n_triangles},) integers, one patch id per "
                           f"triangle of the scene; got shape {fp.shape} dtype {fp.dtype}")
    fp = fp.astype(np.int64)
    if fp.size and (fp.max() >= n_patches or fp.min() < -1):
        raise InvalidInput(f"face_patch holds ids outside [-1, {n_patches - 1}] "
                           f"(min {fp.min()}, max {fp.max()})")
    return fp


class _PatchSampler:
    """Everything about the mesh that the per-batch work reads (read-only, thread-safe).

    Rays are made in float32, in the frame of the scene's ``centre`` (embree's own),
    and cast with ``RayScene.first_prim(..., centred=True)``.
    """

    def __init__(self, scene: RayScene, fp: np.ndarray, n_patches: int, patch_normals: np.ndarray | None):
        fn, area = face_normals(scene.vertices, scene.faces)
        bad = ~np.isfinite(fn).all(axis=1) | ~(area > 0)
        fn[bad] = (0.0, 0.0, 1.0)
        area[bad] = 0.0
        if patch_normals is not None:
            pn = np.asarray(patch_normals, dtype=np.float64)
            if pn.shape != (n_patches, 3):
                raise InvalidInput(f"patch_normals must be ({n_patches}, 3); got {pn.shape}")
            side = np.einsum("ij,ij->i", fn, pn[np.maximum(fp, 0)])
            fn[(side < 0) & (fp >= 0)] *= -1.0
        self.normals = fn.astype(np.float32)    # (F, 3) oriented triangle normals
        self.face_patch = fp
        self.centre = np.asarray(getattr(scene, "centre", np.zeros(3)), dtype=np.float64)
        tri = scene.vertices[scene.faces]
        t, bt = tangent_frames(fn)
        # one gather per ray: corner, two edges, normal, tangent, bitangent (float32, centred)
        self.pack = np.empty((fn.shape[0], 18), np.float32)
        for c, x in enumerate((tri[:, 0] - self.centre, tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], fn, t, bt)):
            self.pack[:, 3 * c:3 * c + 3] = x
        member = np.nonzero((fp >= 0) & (area > 0))[0]
        order = member[np.argsort(fp[member], kind="stable")]
        self.order = order                      # triangles of patch 0, then 1, ...
        self.cum = np.cumsum(area[order])       # running area along ``order``
        self.area = np.bincount(fp[order], weights=area[order], minlength=n_patches)
        count = np.bincount(fp[order], minlength=n_patches)
        self.first = first = np.cumsum(count) - count    # index in ``order`` of each patch's first triangle
        self.last = first + count - 1
        self.start = np.concatenate([[0.0], self.cum])[first]
        self.table: np.ndarray | None = None
        width = int(count.max(initial=0))
        if order.size and width <= _FEW:
            # (P, width) triangles of each patch (padded with its last) and the (P, width - 1)
            # shares of area before each but the first (inf past the last: never chosen)
            j = np.arange(width)[None, :]
            self.table = order[np.minimum(first[:, None] + j, np.maximum(self.last, 0)[:, None])]
            a = np.where(j < count[:, None], area[self.table], 0.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                share = np.cumsum(a, axis=1)[:, :-1] / np.where(self.area > 0, self.area, 1.0)[:, None]
            self.shares = np.where(j[:, 1:] < count[:, None], share, np.inf).astype(np.float32)

    def _triangles(self, patches: np.ndarray, w: np.ndarray) -> np.ndarray:
        """(m n,) triangle of each ray: the area-weighted choice ``w`` (m, n) in [0, 1) within its patch."""
        if self.table is not None:
            shares = self.shares[patches]                                    # (m, width - 1)
            k = np.repeat(patches * self.table.shape[1], w.shape[1]).reshape(w.shape)     # flat (P, width) index
            for c in range(shares.shape[1]):
                k += w >= shares[:, c:c + 1]
            return self.table.ravel()[k.ravel()]
        target = self.start[patches, None] + w * self.area[patches, None]
        k = np.searchsorted(self.cum, target, side="right")
        k = np.clip(k, self.first[patches, None], self.last[patches, None])  # rounding at the ends
        return self.order[k.ravel()]

    def rays(self, patches: np.ndarray, n_rays: int, rng: np.random.Generator):
        """Origins (m n, 3) float32 mm about ``centre``, directions (m n, 3) float32 and source triangle (m n,)."""
        m = patches.shape[0]
        f32 = np.float32
        # area-weighted triangle choice, stratified over the patch's rays by a rank-1
        # lattice with a random shift per patch: each ray's choice is uniform and
        # independent of its direction jitter, so the estimate stays unbiased
        w = (np.arange(n_rays) * _GOLDEN) % 1.0 + rng.random((m, 1))
        w -= w >= 1                              # mod 1
        tri = self._triangles(patches, w)
        g = np.take(self.pack, tri, axis=0).reshape(-1, 6, 3)   # (m n, 6, 3); a third of fancy indexing's time
        # uniform point on the triangle: a + sqrt(r1) (1 - r2) e1 + sqrt(r1) r2 e2, lifted along the normal
        r = rng.random((2, tri.shape[0]), dtype=f32)
        c = np.empty((tri.shape[0], 4), f32)
        s = np.sqrt(r[0])
        c[:, 0] = 1.0
        c[:, 2] = s * r[1]
        c[:, 1] = s - c[:, 2]
        c[:, 3] = RAY_OFFSET_MM
        org = _combine_rows(c, g, 0)
        # cosine-weighted direction about the (oriented) triangle normal: z n + x t + y b
        u1, u2 = (u.ravel() for u in stratified_grid(n_rays, m, rng, dtype=f32))
        rad = np.sqrt(u1)
        phi = f32(2.0 * np.pi) * u2
        c = c[:, 1:]
        c[:, 0] = np.sqrt(np.maximum(f32(0.0), f32(1.0) - u1))
        c[:, 1] = rad * np.cos(phi)
        c[:, 2] = rad * np.sin(phi)
        dirs = _combine_rows(c, g, 3)
        return org, dirs, tri


def _combine_rows(c: np.ndarray, g: np.ndarray, first: int) -> np.ndarray:
    """(n, 3) ``sum_k c[:, k] g[:, first + k]`` for ``c`` (n, K) and ``g`` (n, 6, 3) (einsum's sum, twice as fast)."""
    out = np.empty((c.shape[0], 3), c.dtype)
    for j in range(3):
        acc = c[:, 0] * g[:, first, j]
        for k in range(1, c.shape[1]):
            acc += c[:, k] * g[:, first + k, j]
        out[:, j] = acc
    return out


def _batch(scene: RayScene, sampler: _PatchSampler, patches: np.ndarray, n_rays: int, n_patches: int,
           front_only: bool, rng: np.random.Generator, dest_normals: np.ndarray | None = None,
           dest_patch: np.ndarray | None = None, own: np.ndarray | None = None) -> tuple:
    """Sorted unique (row * P + col) keys and ray counts of one batch of patches: front hits, then back hits;
    with ``own`` (F,) bool, also (m, 2) int64 per patch: its rays that left ``own`` triangles, and those
    of them counted as front hits (else None).

    Back hits (a ray reaching the back of patch j: a part of j's other side
    that nobody scanned, or the inside of a closed part) are kept apart when
    ``front_only``; otherwise they count as hits and the second pair is empty.
    ``dest_normals`` (F, 3) float32 orient the hit triangles and ``dest_patch`` (F,) name
    their patches (default the sampler's).
    """
    org, dirs, tri = sampler.rays(patches, n_rays, rng)
    prim = scene.first_prim(org, dirs, centred=True, normals=lambda i: np.take(sampler.normals, tri[i], axis=0))
    hit = np.maximum(prim, 0)
    fp = sampler.face_patch if dest_patch is None else dest_patch
    dst = np.where(prim >= 0, np.take(fp, hit), -1)
    src = np.repeat(patches, n_rays)
    ok = (dst >= 0) & (dst != src)
    back = np.zeros_like(ok)
    if front_only:
        fn = sampler.normals if dest_normals is None else dest_normals
        facing = np.einsum("ij,ij->i", np.take(fn, hit, axis=0), dirs) < 0
        back = ok & ~facing
        ok &= facing
    keys = src[ok] * np.int64(n_patches) + dst[ok]
    bkeys = src[back] * np.int64(n_patches) + dst[back]
    mine = None
    if own is not None:
        local, m = np.repeat(np.arange(patches.shape[0]), n_rays), patches.shape[0]
        from_own = np.take(own, tri)
        mine = np.stack([np.bincount(local[from_own], minlength=m), np.bincount(local[from_own & ok], minlength=m)], 1)
    return (*np.unique(keys, return_counts=True), *np.unique(bkeys, return_counts=True), mine)


def _assemble(keys: list[np.ndarray], counts: list[np.ndarray], n_rows: int, n_patches: int, n_rays: int,
              row_of: np.ndarray | None = None) -> sp.csr_matrix:
    """(rows, P) csr of sorted per-batch keys; ``row_of`` maps source patch ids to rows (default identity)."""
    key = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    cnt = np.concatenate(counts) if counts else np.zeros(0, np.int64)
    # batches hold disjoint, increasing patch ranges and np.unique sorts: rows come sorted
    rows, cols = np.divmod(key, np.int64(n_patches))
    if row_of is not None:
        rows = row_of[rows]
    indptr = np.zeros(n_rows + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=n_rows), out=indptr[1:])
    idx_dtype = np.int32 if max(n_patches, key.shape[0]) < 2**31 else np.int64
    return sp.csr_matrix((cnt / float(n_rays), cols.astype(idx_dtype), indptr.astype(idx_dtype)),
                         shape=(n_rows, n_patches))


def patch_form_factors_job(scene: RayScene, face_patch: np.ndarray, n_patches: int,
                           rays_per_patch: int = DEFAULT_RAYS_PER_PATCH,
                           rng: np.random.Generator | None = None, *, front_only: bool = True,
                           patch_normals: np.ndarray | None = None, back: dict | None = None,
                           own: np.ndarray | None = None) -> Job[sp.csr_matrix]:
    """Patch-to-patch form factors as a job: yields :class:`Progress`, returns the matrix.

    See :func:`patch_form_factors` for the parameters.  ``back``: a dict that
    receives ``"back"``, the (P, P) csr shares of rays whose first hit is the
    back of patch j (with ``front_only``; what the front form factors leave out),
    and with ``own`` ((F,) bool: the surface's own triangles, the others complete it)
    ``"own"``, (P,) float64: the share of the rays leaving a patch's own triangles
    that F counts (NaN where none left them).
    """
    fp = _check_face_patch(scene, face_patch, n_patches)
    if rays_per_patch < 1:
        raise InvalidInput(f"rays_per_patch must be at least 1; got {rays_per_patch}")
    rng = np.random.default_rng() if rng is None else rng
    if own is not None and np.shape(own) != fp.shape:
        raise InvalidInput(f"own must be ({fp.shape[0]},) bools, one per triangle; got shape {np.shape(own)}")
    own = None if own is None else np.asarray(own, bool)
    sampler = _PatchSampler(scene, fp, n_patches, patch_normals)
    todo = np.nonzero(sampler.area > 0)[0]
    per_batch = max(1, _BATCH_RAYS // rays_per_patch)
    batches = [todo[s:s + per_batch] for s in range(0, todo.shape[0], per_batch)]
    seeds = rng.spawn(len(batches))
    parts: list[tuple] = []
    stage = "form factors"
    yield Progress(stage, 0, todo.shape[0])
    done = 0
    # a sliding window of batches (closed early, a cancel: only the batches already running finish)
    results = ordered_map(lambda n: _batch(scene, sampler, batches[n], rays_per_patch, n_patches, front_only,
                                           seeds[n], own=own), range(len(batches)), ahead=4 * thread_count())
    try:
        for n, part in enumerate(results):
            parts.append(part)
            done += batches[n].shape[0]
            yield Progress(stage, done, todo.shape[0])
    finally:
        results.close()
    keys, counts, bkeys, bcounts = ([p[i] for p in parts] for i in range(4))
    F = _assemble(keys, counts, n_patches, n_patches, rays_per_patch)
    if back is not None:
        back["back"] = _assemble(bkeys, bcounts, n_patches, n_patches, rays_per_patch)
        if own is not None:
            mine = np.zeros((n_patches, 2), np.int64)
            if batches:
                mine[np.concatenate(batches)] = np.concatenate([p[4] for p in parts])
            with np.errstate(invalid="ignore", divide="ignore"):
                back["own"] = np.where(mine[:, 0] > 0, mine[:, 1] / mine[:, 0], np.nan)
    return F


def patch_form_factors(scene: RayScene, face_patch: np.ndarray, n_patches: int,
                       rays_per_patch: int = DEFAULT_RAYS_PER_PATCH,
                       rng: np.random.Generator | None = None, *, front_only: bool = True,
                       patch_normals: np.ndarray | None = None) -> sp.csr_matrix:
    """Patch-to-patch form factors by Malley's method.

    From each patch, ``rays_per_patch`` rays leave points spread uniformly over
    its area (area-weighted triangle choice, uniform barycentric point) in
    cosine-weighted directions about their triangle's normal (stratified).  The
    share that first hits patch ``j`` estimates F_ij.  Rays that miss, or hit a
    triangle outside every patch (``face_patch == -1``: an occluder only), or
    hit their own patch, count for nothing; the diagonal stays empty.

    Parameters
    ----------
    scene : ray scene holding every triangle (patch members and occluders).
    face_patch : (F,) int, patch id of each triangle of ``scene``, -1 for none.
    n_patches : P, number of patches (ids 0 .. P-1; a patch may be empty).
    rays_per_patch : N rays cast from each patch.
    rng : random generator (results are reproducible for a seeded one,
        whatever the number of threads).
    front_only : a ray counts only when it arrives on the front of the patch it
        hits (the side its oriented normal points to); a ray reaching a
        back face looks into a closed part, where no light is.
    patch_normals : optional (P, 3), for thin surfaces whose triangles may face
        either way: each triangle is turned to the side of its patch's normal
        (for a range mesh, the side toward the camera) before casting and
        before the front-face test.  Without it the winding (right-hand rule)
        decides.

    Returns
    -------
    (P, P) csr float64: F_ij, each a multiple of 1 / N; rows sum to at most 1.
    """
    return run(patch_form_factors_job(scene, face_patch, n_patches, rays_per_patch, rng,
                                      front_only=front_only, patch_normals=patch_normals))

"""Form factors against closed forms (Howell's catalogue) and their exact properties.

Each geometry is tessellated into many small quad patches, as a range mesh is,
and cast at the default rays per patch; the surface-to-surface form factor is
the area-weighted mean of the patch rows summed over the receiving surface.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidInput
from core.scene import RayScene
from core.scene.formfactors import DEFAULT_RAYS_PER_PATCH, gather, patch_areas, patch_form_factors

N = DEFAULT_RAYS_PER_PATCH


# ---------------------------------------------------------------------------------------------
# meshes


def grid(p0, du, dv, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parallelogram ``p0 + s du + t dv`` (s, t in [0, 1]) as nu x nv quads of two triangles.

    The front (right-hand rule) is ``du x dv``.

    Returns
    -------
    vertices (V, 3), faces (2 nu nv, 3), face_patch (2 nu nv,) quad index.
    """
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    v = (np.asarray(p0, float) + s[..., None] * np.asarray(du, float) + t[..., None] * np.asarray(dv, float))
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return v.reshape(-1, 3), faces, np.tile(np.arange(nu * nv), 2)


def disc(radius: float, z: float, rings: int, segments: int, *, up: bool) -> tuple[np.ndarray, ...]:
    """Disc of ``radius`` (mm) in the plane ``z``, facing +z when ``up``.

    Polar quads (the centre ring: triangles), one patch each.
    """
    r = radius * np.arange(1, rings + 1) / rings
    phi = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([r[:, None] * np.cos(phi), r[:, None] * np.sin(phi), np.full((rings, segments), z)], -1)
    v = np.concatenate([[[0.0, 0.0, z]], ring.reshape(-1, 3)])
    idx = 1 + np.arange(rings * segments).reshape(rings, segments)
    nxt = np.roll(idx, -1, axis=1)
    centre = np.stack([np.zeros(segments, int), idx[0], nxt[0]], 1)
    a, b, c, d = idx[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel(), nxt[:-1].ravel()
    faces = np.concatenate([centre, np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    quads = np.arange(segments, rings * segments)
    patch = np.concatenate([np.arange(segments), quads, quads])
    if not up:
        faces = faces[:, ::-1]
    return v, faces, patch


def combine(*parts: tuple[np.ndarray, ...]) -> tuple[RayScene, np.ndarray, int, list[np.ndarray]]:
    """One scene of several (vertices, faces, face_patch); patch ids renumbered per part."""
    vs, fs, ps, groups = [], [], [], []
    nv = npatch = 0
    for v, f, p in parts:
        vs.append(v)
        fs.append(f + nv)
        ps.append(p + npatch)
        k = int(p.max()) + 1
        groups.append(np.arange(npatch, npatch + k))
        nv += len(v)
        npatch += k
    return RayScene(np.concatenate(vs), np.concatenate(fs)), np.concatenate(ps), npatch, groups


def surface_factor(F, areas: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """Area-weighted form factor from the union of patches ``src`` to that of ``dst``."""
    rows = np.asarray(F[src][:, dst].sum(axis=1)).ravel()
    return float(np.sum(areas[src] * rows) / np.sum(areas[src]))


# ---------------------------------------------------------------------------------------------
# closed forms


def coaxial_discs(r1: float, r2: float, h: float) -> float:
    """F from disc 1 (radius r1) to a parallel coaxial disc 2 (r2) at distance h."""
    R1, R2 = r1 / h, r2 / h
    X = 1 + (1 + R2**2) / R1**2
    return (X - np.sqrt(X**2 - 4 * (R2 / R1) ** 2)) / 2


def perpendicular_rectangles(l: float, w: float, h: float) -> float:
    """F from rectangle 1 (l x w) to rectangle 2 (l x h) at right angles along the common edge l."""
    W, H = w / l, h / l
    a = (1 + W**2) * (1 + H**2) / (1 + W**2 + H**2)
    b = (W**2 * (1 + W**2 + H**2) / ((1 + W**2) * (W**2 + H**2))) ** (W**2)
    c = (H**2 * (1 + W**2 + H**2) / ((1 + H**2) * (W**2 + H**2))) ** (H**2)
    s = np.hypot(W, H)
    return float((W * np.arctan(1 / W) + H * np.arctan(1 / H) - s * np.arctan(1 / s)
                  + 0.25 * np.log(a * b * c)) / (np.pi * W))


def test_closed_forms_reproduce_catalogue_values():
    assert perpendicular_rectangles(1.0, 1.0, 1.0) == pytest.approx(0.20004, abs=1e-5)
    assert coaxial_discs(1.0, 1.0, 1.0) == pytest.approx((3 - np.sqrt(5)) / 2, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# validation at the default sample count


@pytest.mark.parametrize("r1, r2, h", [(50.0, 50.0, 50.0), (30.0, 60.0, 40.0)])
def test_coaxial_discs_within_one_percent(r1, r2, h):
    scene, fp, P, (d1, d2) = combine(disc(r1, 0.0, 16, 128, up=True), disc(r2, h, 16, 128, up=False))
    F = patch_form_factors(scene, fp, P, N, np.random.default_rng(1))
    A = patch_areas(scene, fp, P)
    f12, f21 = surface_factor(F, A, d1, d2), surface_factor(F, A, d2, d1)
    assert f12 == pytest.approx(coaxial_discs(r1, r2, h), rel=0.01)
    assert f21 == pytest.approx(coaxial_discs(r2, r1, h), rel=0.01)


@pytest.mark.parametrize("l, w, h", [(100.0, 100.0, 100.0), (100.0, 50.0, 150.0)])
def test_perpendicular_rectangles_within_one_percent(l, w, h):
    s1 = grid((0, 0, 0), (l, 0, 0), (0, w, 0), 40, 40)     # z = 0, facing +z
    s2 = grid((0, 0, 0), (0, 0, h), (l, 0, 0), 40, 40)     # y = 0, facing +y
    scene, fp, P, (g1, g2) = combine(s1, s2)
    F = patch_form_factors(scene, fp, P, N, np.random.default_rng(2))
    A = patch_areas(scene, fp, P)
    assert surface_factor(F, A, g1, g2) == pytest.approx(perpendicular_rectangles(l, w, h), rel=0.01)
    assert surface_factor(F, A, g2, g1) == pytest.approx(perpendicular_rectangles(l, h, w), rel=0.01)


def test_reciprocity_within_binomial_error():
    """A_i F_ij = A_j F_ji pair by pair, within 4 binomial standard errors.

    With G = (A_i F_ij + A_j F_ji) / 2 the pooled estimate, each side is a
    binomial proportion over N rays: sd(A_i F_ij - A_j F_ji)^2 =
    A_i^2 p_i (1 - p_i) / N + A_j^2 p_j (1 - p_j) / N with p_i = G / A_i.
    Stratification keeps the spread below that; the mean squared z-score
    checks it.
    """
    n_rays = 1024
    s1 = grid((0, 0, 0), (100, 0, 0), (0, 50, 0), 4, 4)
    s2 = grid((0, 0, 0), (0, 0, 150), (100, 0, 0), 6, 4)       # patches of another size
    scene, fp, P, (g1, g2) = combine(s1, s2)
    F = patch_form_factors(scene, fp, P, n_rays, np.random.default_rng(3)).toarray()
    A = patch_areas(scene, fp, P)
    gi, gj = np.meshgrid(g1, g2, indexing="ij")
    ai, aj = A[gi], A[gj]
    fwd, back = ai * F[gi, gj], aj * F[gj, gi]
    G = (fwd + back) / 2
    pi, pj = G / ai, G / aj
    sd = np.sqrt(ai**2 * pi * (1 - pi) / n_rays + aj**2 * pj * (1 - pj) / n_rays)
    seen = G > 0                                  # pairs never hit either way agree exactly
    assert seen.mean() > 0.9
    z = (fwd[seen] - back[seen]) / sd[seen]
    assert np.all(np.abs(z) <= 4.0)
    assert np.mean(z**2) < 1.2


def test_closed_box_rows_sum_to_one():
    """Every ray from inside a closed box hits a front face of another patch."""
    e = 100.0
    faces = [  # (origin, du, dv) with du x dv pointing into the cube
        ((0, 0, 0), (e, 0, 0), (0, e, 0)), ((0, 0, e), (0, e, 0), (e, 0, 0)),
        ((0, 0, 0), (0, 0, e), (e, 0, 0)), ((0, e, 0), (e, 0, 0), (0, 0, e)),
        ((0, 0, 0), (0, e, 0), (0, 0, e)), ((e, 0, 0), (0, 0, e), (0, e, 0)),
    ]
    scene, fp, P, _ = combine(*(grid(o, u, v, 4, 4) for o, u, v in faces))
    F = patch_form_factors(scene, fp, P, 256, np.random.default_rng(4))
    rows = np.asarray(F.sum(axis=1)).ravel()
    np.testing.assert_allclose(rows, 1.0, atol=1e-3)
    assert F.diagonal().max() == 0.0


def test_back_faces_count_for_nothing_unless_asked():
    """Two squares both facing +z: the lower one sees only the back of the upper one."""
    low = grid((0, 0, 0), (100, 0, 0), (0, 100, 0), 20, 20)
    high = grid((0, 0, 100), (100, 0, 0), (0, 100, 0), 20, 20)
    scene, fp, P, (g1, g2) = combine(low, high)
    A = patch_areas(scene, fp, P)
    front = patch_form_factors(scene, fp, P, N, np.random.default_rng(5))
    both = patch_form_factors(scene, fp, P, N, np.random.default_rng(5), front_only=False)
    assert front.nnz == 0
    # Howell C-11, unit squares at unit distance: 0.19982
    assert surface_factor(both, A, g1, g2) == pytest.approx(0.19982, rel=0.01)
    assert surface_factor(both, A, g2, g1) == 0.0     # the upper one faces away


def test_thin_surface_with_patch_normals_ignores_winding():
    """Triangles wound at random, oriented by per-patch normals: the closed form again."""
    s1 = grid((0, 0, 0), (100, 0, 0), (0, 100, 0), 40, 40)
    s2 = grid((0, 0, 0), (0, 0, 100), (100, 0, 0), 40, 40)
    scene, fp, P, (g1, g2) = combine(s1, s2)
    rng = np.random.default_rng(6)
    faces = scene.faces.copy()
    flip = rng.random(len(faces)) < 0.5
    faces[flip] = faces[flip][:, ::-1]
    messy = RayScene(scene.vertices, faces)
    normals = np.zeros((P, 3))
    normals[g1] = (0, 0, 1)
    normals[g2] = (0, 1, 0)
    A = patch_areas(messy, fp, P)
    F = patch_form_factors(messy, fp, P, N, rng, patch_normals=normals)
    assert surface_factor(F, A, g1, g2) == pytest.approx(0.20004, rel=0.01)
    assert surface_factor(F, A, g2, g1) == pytest.approx(0.20004, rel=0.01)
    # without the normals the flipped triangles cast away and are hit from behind
    G = patch_form_factors(messy, fp, P, N, np.random.default_rng(6))
    assert surface_factor(G, A, g1, g2) < 0.15


def test_concave_patch_does_not_see_itself():
    """A patch folded at 90 degrees: rays between its halves are excluded (empty diagonal)."""
    v = np.array([[0, 0, 0], [100, 0, 0], [100, 100, 0], [0, 0, 100], [100, 0, 100]], float)
    faces = np.array([[0, 1, 2], [0, 3, 4], [0, 4, 1]])   # floor triangle (+z), wall quad (+y)
    scene = RayScene(v, faces)
    F = patch_form_factors(scene, np.array([0, 0, 0]), 1, 256, np.random.default_rng(7))
    assert F.nnz == 0 and F.shape == (1, 1)
    # the same geometry as two patches: they see each other
    F2 = patch_form_factors(scene, np.array([0, 1, 1]), 2, 256, np.random.default_rng(7))
    assert F2[0, 1] > 0.1 and F2[1, 0] > 0.05 and F2.diagonal().max() == 0


def test_occluders_and_unassigned_triangles_block_rays():
    """A screen (patch id -1) between two discs takes their exchange to zero."""
    d1, d2 = disc(50, 0, 4, 16, up=True), disc(50, 50, 4, 16, up=False)
    sv, sf, sp_ = grid((-200, -200, 25), (400, 0, 0), (0, 400, 0), 1, 1)
    scene, fp, P, (g1, g2, g3) = combine(d1, d2, (sv, sf, sp_))
    fp = np.where(np.isin(fp, g3), -1, fp)
    F = patch_form_factors(scene, fp, P, 64, np.random.default_rng(8), front_only=False)
    assert F.nnz == 0


def test_seeded_results_are_reproducible_and_entries_are_ray_shares():
    s1 = grid((0, 0, 0), (100, 0, 0), (0, 100, 0), 8, 8)
    s2 = grid((0, 0, 0), (0, 0, 100), (100, 0, 0), 8, 8)
    scene, fp, P, _ = combine(s1, s2)
    a = patch_form_factors(scene, fp, P, 64, np.random.default_rng(9))
    b = patch_form_factors(scene, fp, P, 64, np.random.default_rng(9))
    assert (a != b).nnz == 0
    np.testing.assert_allclose(a.data * 64, np.round(a.data * 64), atol=1e-9)
    assert np.asarray(a.sum(axis=1)).max() <= 1.0


def test_patches_without_area_or_triangles_give_empty_rows():
    scene = RayScene(np.eye(3), np.array([[0, 1, 2]]))
    F = patch_form_factors(scene, np.array([-1]), 2, 16, np.random.default_rng(0))
    assert F.shape == (2, 2) and F.nnz == 0


def test_bad_face_patch_is_refused():
    scene, fp, P, _ = combine(grid((0, 0, 0), (1, 0, 0), (0, 1, 0), 2, 2))
    with pytest.raises(InvalidInput, match="face_patch"):
        patch_form_factors(scene, fp[:-1], P, 16, np.random.default_rng(0))
    with pytest.raises(InvalidInput, match="outside"):
        patch_form_factors(scene, fp + 10, P, 16, np.random.default_rng(0))
    with pytest.raises(InvalidInput, match="patch_normals"):
        patch_form_factors(scene, fp, P, 16, np.random.default_rng(0), patch_normals=np.ones((P + 1, 3)))


# ---------------------------------------------------------------------------------------------
# the point-to-triangle gather the simulator uses


def test_gather_unit_squares_sharing_an_edge():
    """Points spread over square 1 gather 0.20004 (Howell C-14, W = H = 1) from square 2."""
    s1 = grid((0, 0, 0), (1, 0, 0), (0, 1, 0), 1, 1)
    s2 = grid((0, 0, 0), (0, 0, 1), (1, 0, 0), 1, 1)
    scene, fp, _, _ = combine(s1, s2)
    k = 48
    rng = np.random.default_rng(10)
    u = (np.arange(k)[:, None] + rng.random((k, k))) / k     # jittered grid over square 1
    w = (np.arange(k)[None, :] + rng.random((k, k))) / k
    pts = np.stack([u.ravel(), w.ravel(), np.zeros(k * k)], 1)
    nrm = np.tile([0.0, 0.0, 1.0], (k * k, 1))
    M = gather(scene, pts, nrm, 144, rng)
    assert M.shape == (k * k, 4)
    to_square2 = np.asarray(M[:, 2:].sum(axis=1)).ravel()
    assert to_square2.mean() == pytest.approx(0.20004, rel=0.01)
    assert M[:, :2].nnz == 0


# ---------------------------------------------------------------------------------------------
# the patch sampler's float32 rays, made about the scene's centre


def test_sampler_rays_leave_their_triangle_into_its_hemisphere_area_weighted():
    """Far from the origin (float32 is used about the scene's centre): origins on the chosen triangle,
    lifted by RAY_OFFSET_MM, unit cosine-weighted directions, triangles chosen in proportion to area,
    and ``first_prim(centred=True)`` hits what the same rays in world coordinates hit."""
    from core.scene.formfactors import RAY_OFFSET_MM, _PatchSampler

    far = np.array([5000.0, -3000.0, 2000.0])
    # patch 0: a quad of triangles with areas 0.5 and 2 (z = 0, facing +z); patch 1: a roof 2 mm above, facing down
    v = far + np.array([[0, 0, 0], [1, 0, 0], [4, 1, 0], [0, 1, 0], [-5, -5, 2], [9, -5, 2], [9, 9, 2], [-5, 9, 2]],
                       float)
    faces = np.array([[0, 1, 3], [1, 2, 3], [4, 6, 5], [4, 7, 6]])
    scene = RayScene(v, faces)
    fp = np.array([0, 0, 1, 1])
    sampler = _PatchSampler(scene, fp, 2, None)
    org, d, tri = sampler.rays(np.array([0]), 1024, np.random.default_rng(3))
    assert org.dtype == np.float32 and d.dtype == np.float32
    assert abs(np.mean(tri == 0) - 0.2) < 2 / 1024           # stratified area-weighted choice
    world = org.astype(np.float64) + sampler.centre
    assert np.allclose(world[:, 2] - far[2], RAY_OFFSET_MM, atol=1e-5)
    for t in (0, 1):                                          # inside its triangle (barycentrics >= 0)
        a, b, c = v[faces[t], :2]
        p = world[tri == t, :2]
        m = np.column_stack([b - a, c - a])
        uv = np.linalg.solve(m, (p - a).T).T
        assert uv.min() > -1e-4 and (uv.sum(1)).max() < 1 + 1e-4
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-5)
    assert d[:, 2].min() >= 0.0 and abs(d[:, 2].mean() - 2 / 3) < 0.02   # E[cos] of a cosine lobe
    hit = scene.first_prim(org, d, centred=True)
    assert np.array_equal(hit, scene.first_prim(world, d))
    assert np.isin(hit[hit >= 0], (2, 3)).all() and (hit >= 0).mean() > 0.5

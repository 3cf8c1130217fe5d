"""Normals of the range image and its patch mesh, against closed forms and the simulator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from core.scene import RangeMesh, face_normals
from core.scene.normals import (
    MAX_JUMP,
    angular_error_deg,
    cross_normals,
    jump_limits,
    pitches,
    pixel_pitch,
    quadratic_normals,
)
from core.scene.window_fit import column_offsets, offsets
from core.session import Rig
from core.sim import SimOptions, Simulator, load_object

W, H = 128, 64


@pytest.fixture(scope="module")
def rig() -> Rig:
    return Rig.load(width=W)


def quadratic_surface(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Points exactly quadratic in the pixel indices, and their exact normals.

    ``X(k, h) = (k, -h, 0.01 k^2 + 0.02 k h - 0.015 h^2)`` (mm, with k the
    column and h the row), so ``dX/du = (1, 0, 0.02 k + 0.02 h)`` and
    ``dX/dv = (0, -1, 0.02 k - 0.03 h)``.
    """
    hh, kk = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([kk, -hh, 0.01 * kk**2 + 0.02 * kk * hh - 0.015 * hh**2], axis=-1)
    xu = np.stack([np.ones_like(kk), np.zeros_like(kk), 0.02 * kk + 0.02 * hh], axis=-1)
    xv = np.stack([np.zeros_like(kk), -np.ones_like(kk), 0.02 * kk - 0.03 * hh], axis=-1)
    n = np.cross(xu, xv)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return pts, n


def test_exact_on_a_quadratic_surface_with_holes_and_borders():
    pts, n_true = quadratic_surface(20, 30)
    pts[5, 7] = np.nan
    pts[10:12, 14:17] = np.nan
    camera = np.tile([15.0, -10.0, 500.0], (30, 1))   # above the surface: +Z side
    n_true = np.where(n_true[..., 2:] < 0, -n_true, n_true)
    n = quadratic_normals(pts, camera, 5, wrap=False, max_jump=None)
    ok = ~np.isnan(pts[..., 0])
    assert np.all(~np.isnan(n[ok, 0])), "every valid pixel, even at borders and holes, gets a normal"
    assert np.all(np.isnan(n[~ok, 0]))
    err = angular_error_deg(n[ok], n_true[ok])
    assert err.max() < 1e-4


def test_plane_fit_fallback_where_the_quadratic_is_undetermined():
    # a single valid row pair: v^2 is not separable from v, the plane still is
    pts, _ = quadratic_surface(2, 12)
    pts[..., 2] = 3.0 * pts[..., 0] + 2.0 * pts[..., 1]          # a plane z = 3x + 2y
    camera = np.tile([0.0, 0.0, -500.0], (12, 1))
    n = quadratic_normals(pts, camera, 5, min_valid=4, wrap=False, max_jump=None)
    expect = np.array([3.0, 2.0, -1.0]) / np.sqrt(14.0)
    assert np.max(angular_error_deg(n.reshape(-1, 3), expect)) < 1e-6


def test_columns_wrap_around_360_degrees(rig):
    sim = Simulator(load_object("sphere"), rig, H)
    pts = sim.range_image()
    gt = sim.ground_truth["normals"]
    wrapped = angular_error_deg(quadratic_normals(pts, rig.camera_world()), gt)
    cut = angular_error_deg(quadratic_normals(pts, rig.camera_world(), wrap=False), gt)
    ok = sim.range_scan.valid
    seam = ok.copy()
    seam[:, 2:-2] = False
    # the sphere is rotation symmetric: the seam columns are as good as any column with wrap
    assert np.nanmedian(wrapped[seam]) < np.nanmedian(wrapped[ok]) + 0.2
    assert np.nanmedian(cut[seam]) > np.nanmedian(wrapped[seam])


def test_sphere_with_range_noise_median_error_within_one_degree(rig):
    sim = Simulator(load_object("sphere"), rig, H, SimOptions(range_noise=0.2, seed=3))
    pts = sim.range_image()
    gt = sim.ground_truth["normals"]
    quad = angular_error_deg(quadratic_normals(pts, rig.camera_world(), 5), gt)
    raw = angular_error_deg(cross_normals(pts, rig.camera_world()), gt)
    ok = sim.range_scan.valid
    assert np.all(~np.isnan(quad[ok]))
    assert np.median(quad[ok]) <= 1.0
    assert np.median(quad[ok]) < 0.5 * np.nanmedian(raw[ok])


def test_flat_panel_error_below_half_a_degree_away_from_edges(rig):
    for noise, stat in ((0.0, np.max), (0.1, np.median)):
        sim = Simulator(load_object("panel"), rig, H, SimOptions(range_noise=noise, seed=5))
        pts = sim.range_image()
        n = quadratic_normals(pts, rig.camera_world())
        # the big faces of the board (not its 4 mm sides), and 3 pixels away from any edge
        big = np.abs(sim.range_scan.face_normals[..., 2]) > 0.99
        interior = ndimage.binary_erosion(big, np.ones((7, 7)), border_value=0)
        assert interior.sum() > 1000
        err = angular_error_deg(n, sim.ground_truth["normals"])[interior]
        assert stat(err) < 0.5, (noise, stat(err))


def test_range_discontinuity_neighbours_are_skipped(rig):
    # the squat duck's head hangs over its body: windows straddle the jump
    sim = Simulator(load_object("duck-lying"), rig, H)
    pts = sim.range_image()
    gt = sim.range_scan.normals
    with_jump = angular_error_deg(quadratic_normals(pts, rig.camera_world()), gt)
    without = angular_error_deg(quadratic_normals(pts, rig.camera_world(), max_jump=None), gt)
    # fewer gross errors (> 30 degrees: a fit across two surfaces)
    assert np.nanmean(with_jump > 30) < 0.8 * np.nanmean(without > 30)
    assert np.nanmedian(with_jump) < np.nanmedian(without)


def test_normals_face_the_camera(rig):
    sim = Simulator(load_object("vfold-matte"), rig, H)
    pts = sim.range_image()
    n = quadratic_normals(pts, rig.camera_world())
    v = rig.view_vectors(pts.astype(np.float64))
    nv = np.einsum("...i,...i->...", n, v)
    assert np.all(nv[~np.isnan(nv)] >= 0)


def test_invalid_window_size_rejected(rig):
    pts = np.zeros((4, W, 3))
    with pytest.raises(ValueError):
        quadratic_normals(pts, rig.camera_world(), 4)


# ----------------------------------------------------------------- mesh
def test_mesh_quads_follow_valid_neighbours_with_wrap():
    h, w = 4, 6
    k = np.arange(w)
    phi = 2 * np.pi * k / w
    pts = np.zeros((h, w, 3))
    pts[..., 0] = 50 * np.sin(phi)
    pts[..., 2] = 50 * np.cos(phi)
    pts[..., 1] = np.linspace(10, -10, h)[:, None]
    pts[1, 2] = np.nan
    cam = np.stack([500 * np.sin(phi), np.zeros(w), 500 * np.cos(phi)], axis=1)
    mesh = RangeMesh(pts, cam, wrap=True, max_edge_factor=None)
    # (h-1) * w quads with wrap, minus the 4 quads touching pixel (1, 2)
    assert mesh.n_quads == 3 * 6 - 4
    assert mesh.n_triangles == 2 * mesh.n_quads
    assert np.array_equal(mesh.face_quad, np.repeat(np.arange(mesh.n_quads), 2))
    assert np.any(mesh.quad_pixels[:, 1] % w == 0) and np.any(mesh.quad_pixels[:, 0] % w == w - 1)
    assert RangeMesh(pts, cam, wrap=False, max_edge_factor=None).n_quads == 3 * 5 - 4
    # every quad's corners are valid pixels, and the vertex maps agree
    assert np.all(mesh.vertex_of_pixel.ravel()[mesh.quad_pixels] == mesh.quad_vertices)
    assert np.all(mesh.quad_vertices >= 0)
    # front faces look at the camera of their column
    fn, area = face_normals(mesh.vertices, mesh.faces)
    col = np.repeat(mesh.quad_pixels[:, 0] % w, 2)
    assert np.all(np.einsum("ij,ij->i", fn, cam[col] - mesh.vertices[mesh.faces].mean(1)) > 0)
    # the two triangles of a quad tile it: areas add up to the quad's area
    assert np.allclose(mesh.quad_areas(), area.reshape(-1, 2).sum(1))
    scene = mesh.scene()
    assert scene is mesh.scene() and scene.n_triangles == mesh.n_triangles
    mesh.close()


def test_mesh_drops_quads_bridging_a_range_jump(rig):
    sim = Simulator(load_object("vfold-matte"), rig, H)
    pts = sim.range_image()
    keep_all = RangeMesh(pts, rig.camera_world(), max_edge_factor=None)
    mesh = RangeMesh(pts, rig.camera_world())
    p = mesh.vertices[mesh.quad_vertices]
    longest = np.linalg.norm(p - np.roll(p, -1, axis=1), axis=2).max(1)
    assert longest.max() <= 4.0 * np.median(np.linalg.norm(
        keep_all.vertices[keep_all.quad_vertices] - np.roll(keep_all.vertices[keep_all.quad_vertices], -1, axis=1),
        axis=2))
    assert 0 < keep_all.n_quads - mesh.n_quads < 0.1 * keep_all.n_quads  # the V-fold seen edge-on: ~8 % bridge jumps
    assert pixel_pitch(pts) > 0


def _grazing_plane(last_mm: float, behind_mm: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A plane z = x sampled at 0, 3, 6, 9, 12 mm and ``last_mm`` along it (columns), 6 rows 4 mm apart;
    the last column moved ``behind_mm`` along the plane's back normal.  Returns points (6, 6, 3), cameras (6, 3)."""
    s = np.array([0.0, 3.0, 6.0, 9.0, 12.0, last_mm])
    pts = np.zeros((6, 6, 3))
    pts[..., 0] = s / np.sqrt(2)
    pts[..., 2] = s / np.sqrt(2)
    pts[..., 1] = np.linspace(10.0, -10.0, 6)[:, None]
    pts[:, -1] += behind_mm * np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    return pts, np.tile([-300.0, 0.0, 300.0], (6, 1))


def test_mesh_keeps_a_plane_seen_at_grazing_angles_and_drops_a_jump_behind_it():
    """The last column, 68 mm on along a plane seen edge-on, has no normal of its own (its
    neighbours lie beyond the range-jump distance), but its quads lie in the tangent plane
    of their known corners: a surface, kept.  Moved 60 mm behind the plane it is a jump."""
    pts, cam = _grazing_plane(80.0)
    n = quadratic_normals(pts, cam, 5, wrap=False)
    assert np.isnan(n[:, -1]).all() and np.isfinite(n[:, :-1]).all()
    assert RangeMesh(pts, cam, wrap=False, normals=n).n_quads == 25
    pts, cam = _grazing_plane(80.0, behind_mm=60.0)
    n = quadratic_normals(pts, cam, 5, wrap=False)
    assert RangeMesh(pts, cam, wrap=False, normals=n).n_quads == 20


def test_crease_aware_in_row_bands_equals_the_whole_image(rig, monkeypatch):
    import core.scene.crease_fit as crease_fit
    sim = Simulator(load_object("vfold-matte"), rig, H, SimOptions(range_noise=0.2))
    pts = sim.range_image()
    whole = quadratic_normals(pts, rig.camera_world(), 5, crease_aware=True)
    monkeypatch.setattr(crease_fit, "CREASE_BUDGET", 20 * W * 25)       # bands of 20 rows
    banded = quadratic_normals(pts, rig.camera_world(), 5, crease_aware=True)
    assert np.array_equal(np.isnan(whole), np.isnan(banded))
    assert np.nanmax(np.abs(whole - banded)) < 1e-12


def test_normals_of_every_window_size_exact_on_a_quadratic_surface():
    pts, exact = quadratic_surface(40, 60)
    camera = np.tile([30.0, -20.0, 500.0], (60, 1))
    exact = np.where(exact[..., 2:] < 0, -exact, exact)
    for w in (5, 7, 9, 13):                 # complete windows as filters, the borders' as systems
        n = quadratic_normals(pts, camera, w, wrap=False, max_jump=None)
        err = angular_error_deg(n, exact)
        assert np.nanmax(err) < 1e-4, w          # arccos resolution near 0
        assert np.all(np.isfinite(n[..., 0]))


def test_row_bands_in_threads_equal_one_band(rig, monkeypatch):
    import core.scene.window_fit as window_fit
    sim = Simulator(load_object("duck-lying"), rig, H, SimOptions(range_noise=0.2))
    pts = sim.range_image()                                  # range jumps, holes and noise
    monkeypatch.setattr(window_fit, "thread_count", lambda: 4)
    monkeypatch.setattr(window_fit, "MIN_ROWS_PER_THREAD", 10**6)
    one = quadratic_normals(pts, rig.camera_world(), 7)
    monkeypatch.setattr(window_fit, "MIN_ROWS_PER_THREAD", 8)   # four bands of 16 rows
    four = quadratic_normals(pts, rig.camera_world(), 7)
    assert np.array_equal(np.isnan(one), np.isnan(four))
    assert np.nanmax(np.abs(one - four)) == 0.0


def sphere_scan(angles: np.ndarray, height: int = 48, radius: float = 80.0):
    """A rig with the columns ``angles`` (deg), its exact range image of a sphere about the origin, the normals."""
    rig = Rig.from_dict({"type": "cylindrical", "column_angles_deg": [float(a) for a in angles],
                         "camera_head_mm": [0.0, 0.0, 500.0], "lights_head_mm": [[0.0, 0.0, 480.0]],
                         "light_intensity": 1.0, "range_rows_mm": {"top": 60.0, "bottom": -60.0}}, len(angles))
    o, d = rig.camera_rays(height)
    b = np.einsum("hwi,hwi->hw", o, d)
    t = -b - np.sqrt(b * b - (np.einsum("hwi,hwi->hw", o, o) - radius ** 2))
    p = o + t[..., None] * d
    return rig, p, p / radius


def uneven_angles(w: int, span: float, seed: int = 1) -> np.ndarray:
    steps = np.random.default_rng(seed).uniform(0.6, 1.4, w)      # 0.6 to 1.4 mean steps
    return 10.0 + np.concatenate([[0.0], np.cumsum(steps)[:-1]]) * span / steps.sum()


@pytest.mark.parametrize("crease_aware", [False, True])
def test_uneven_columns_are_fitted_in_head_angle(crease_aware):
    """A rig may list uneven column angles.  The quadratic was fitted in the column index, which bends a sphere's
    rows: 0.37 degrees median error with steps of 0.6-1.4 times their mean (what the fit of the same points
    gave, taken as evenly spaced); in head angle 0.0075 degrees, as on even columns (0.004), either way round."""
    for sign in (1.0, -1.0):
        rig, p, n = sphere_scan(sign * uneven_angles(128, 360.0))
        err = angular_error_deg(quadratic_normals(p, rig.camera_world(), 5, crease_aware=crease_aware), n)
        assert np.all(np.isfinite(err)) and np.median(err) < 0.015
    even = Rig.from_dict({**rig.to_dict(), "column_angles_deg": {"start": 10.0, "step": 360.0 / 128}}, 128)
    rig, p, n = sphere_scan(uneven_angles(128, 360.0))
    as_index = angular_error_deg(quadratic_normals(p, even.camera_world(), 5, crease_aware=crease_aware), n)
    assert np.median(as_index) > 0.3
    rig, p, n = sphere_scan(uneven_angles(128, 180.0))          # half a turn: an open image
    err = angular_error_deg(quadratic_normals(p, rig.camera_world(), 5, wrap=False, crease_aware=crease_aware), n)
    assert np.median(err) < 0.05


def test_even_columns_keep_the_integer_offsets(rig):
    """Evenly spaced columns (either way round, any start) are fitted with the window's integer offsets, as before
    uneven columns were allowed for: every even rig's normals are unchanged."""
    u, _ = offsets(5)
    assert column_offsets(rig.camera_world(), u, True) is None
    down = Rig.from_dict({**rig.to_dict(), "column_angles_deg": {"start": 200.0, "step": -360.0 / W}}, W)
    assert column_offsets(down.camera_world(), u, True) is None
    listed = Rig.from_dict({**rig.to_dict(), "column_angles_deg": [0.0, 1.0, 3.0, 4.0]}, 4)
    got = column_offsets(listed.camera_world(), np.array([-1.0, 0.0, 1.0]), False)
    np.testing.assert_allclose(got, [[-1.0, -0.75, -1.5, -0.75], [0, 0, 0, 0], [0.75, 1.5, 0.75, 1.0]], atol=1e-12)


@pytest.mark.parametrize("crease_aware", [False, True])
def test_rows_far_apart_against_the_columns_still_get_normals(crease_aware):
    """A wide, short image (512 x 12 over 120 mm: rows 10 mm apart, columns 1 mm on a sphere of 80 mm) took the
    median pitch of both directions as one jump limit: every neighbour in another row lay beyond 4 of them, no
    pixel had a normal, and the estimate refused.  Each direction's own pitch now counts where it is larger."""
    rig, p, n = sphere_scan(np.arange(512) * 360.0 / 512, height=12)
    pu, pv = pitches(p)
    assert pv > 4.0 * pixel_pitch(p) and pv > 8.0 * pu                  # the old limit took every row for a jump
    err = angular_error_deg(quadratic_normals(p, rig.camera_world(), 5, crease_aware=crease_aware), n)
    inner = err[2:-2]                # rows with a whole window; its quadratic spans 40 mm of the sphere: 0.3-0.4 deg
    assert np.all(np.isfinite(inner)) and np.median(inner) < 1.0
    ju, jv = jump_limits(p, MAX_JUMP)
    assert ju == pytest.approx(MAX_JUMP * pixel_pitch(p)) and jv == pytest.approx(MAX_JUMP * pv / 2.0)

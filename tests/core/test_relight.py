"""Relighting: a sphere against the closed form, the V-fold's interreflection against the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidInput
from core.relight import Relighter, indirect_per_column, parse_view, render, view_camera
from core.scene import angular_error_deg, direct_radiance, session_geometry
from core.session import Session, images
from core.sim import simulate_session

LIGHT = 27


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Session:
    return simulate_session(tmp_path_factory.mktemp("sphere") / "s", "sphere", size=(128, 64), lights="none")


def closed_form(rl: Relighter, x: np.ndarray, light: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """The contract's formula with the sphere's analytic normals and the ground-truth maps."""
    n = x / np.linalg.norm(x, axis=1, keepdims=True)
    lv = light - x
    d = np.linalg.norm(lv, axis=1)
    vv = eye - x
    return direct_radiance(n, vv / np.linalg.norm(vv, axis=1, keepdims=True), lv / d[:, None], d,
                           rl.rho, rl.ks, rl.sigma, rl.intensity)


def test_relit_sphere_matches_the_closed_form_where_normals_are_accurate(sphere):
    rl = Relighter.from_session(sphere, "ground_truth")
    light, eye = np.array([40.0, 60.0, 200.0]), np.array([0.0, 0.0, 500.0])
    got = rl.shade(light, eye)                       # shadows + interreflection (none on a convex sphere)
    ref = closed_form(rl, rl.x, light, eye)
    n_true = rl.x / np.linalg.norm(rl.x, axis=1, keepdims=True)
    cos_i = np.einsum("ij,ij->i", n_true, (light - rl.x) / np.linalg.norm(light - rl.x, axis=1, keepdims=True))
    # pixels whose estimated normal is within 0.25 degrees, away from the terminator
    good = (angular_error_deg(rl.n, n_true) < 0.25) & (cos_i > 0.1) & (ref.sum(1) > 0)
    assert good.sum() > 300
    rel = np.abs(got[good] - ref[good]).sum(1) / ref[good].sum(1)
    assert np.median(rel) < 0.005
    assert np.percentile(rel, 95) < 0.03
    # the specular lobe is really there: the brightest pixels are far above the diffuse level
    diffuse = direct_radiance(n_true, n_true, n_true, np.full(len(n_true), 200.0), rl.rho, rl.ks * 0, rl.sigma,
                              rl.intensity)
    assert ref[good].max() > 1.5 * diffuse[good].max()


def test_offline_render_of_the_sphere_matches_ray_sphere_intersection(sphere):
    rl = Relighter.from_session(sphere, "ground_truth")
    cam, light = view_camera(rl, "front", (0.0, 0.0, 200.0), size=(64, 64))
    img = render(rl, cam, light, interreflection=False)
    org, d = cam.rays()
    # analytic first hit on the sphere of radius 60 at the origin
    b = np.einsum("ij,ij->i", org, d)
    disc = b ** 2 - (np.einsum("ij,ij->i", org, org) - 60.0 ** 2)
    hit = disc > 0
    t = -b - np.sqrt(np.where(hit, disc, 0.0))
    x = org + t[:, None] * d
    n = x / 60.0
    lv = light - x
    dist = np.linalg.norm(lv, axis=1)
    # the ground-truth maps are uniform on the sphere
    m = sphere.maps("ground_truth")
    rho, ks = np.nanmean(m.albedo, axis=(0, 1)), np.nanmean(m.specular, axis=(0, 1))
    sig = float(np.nanmean(m.roughness))
    ref = direct_radiance(n, -d, lv / dist[:, None], dist, np.broadcast_to(rho, x.shape), np.broadcast_to(ks, x.shape),
                          np.full(len(x), sig), rl.intensity).reshape(64, 64, 3)
    mask = img.mask & hit.reshape(64, 64)
    # silhouette: mesh and sphere disagree there; compare where the analytic hit is well inside
    inside = (disc.reshape(64, 64) > 0.2 * 60.0 ** 2) & mask
    assert inside.sum() > 1000
    rel = np.abs(img.image[inside] - ref[inside]).sum(-1) / ref[inside].sum(-1)
    assert np.median(rel) < 0.01
    assert np.percentile(rel, 90) < 0.05
    assert np.count_nonzero(img.mask & ~hit.reshape(64, 64)) < 0.02 * img.mask.sum()
    assert img.to_uint8().dtype == np.uint8


def test_views_turn_the_object_about_its_vertical_axis(sphere):
    rl = Relighter.from_session(sphere, "ground_truth")
    front, lf = view_camera(rl, "front", (0, 0, 200))
    right, lr = view_camera(rl, "right", (0, 0, 200))
    assert front.eye[2] > 0 and abs(front.eye[0]) < 1e-6
    # turning the object to the right is the camera going to its left (-X), light too
    assert right.eye[0] < -100 and abs(right.eye[2]) < 1e-6 and lr[0] < -150
    assert parse_view("30") == 30.0 and parse_view("left") == -90.0
    with pytest.raises(InvalidInput):
        parse_view("up")


#: V-fold comparison size: the column pitch (0.7 deg) must sample the inner faces up to
#: their outer edges (coverage of the inner faces by range-mesh quads, 96 columns: 73 %
#: of their area, 512: 96 %); the light that never reaches the unscanned strips is what
#: relighting cannot know
VFOLD_SIZE = (512, 128)
#: pixels closer than this to the crease are not compared: the simulator interpolates G
#: linearly between the vertices of its 3.5 mm mesh, across the steep rise of G at the
#: fold (measured against exact per-point gathers: -68 % within 1 mm, -14 % at 2-5 mm)
CREASE_BAND_MM = 5.0


@pytest.fixture(scope="module")
def vfold_pair(tmp_path_factory):
    root = tmp_path_factory.mktemp("vfold")
    obj = "vfold-matte"
    with_ir = simulate_session(root / "ir", obj, size=VFOLD_SIZE, lights=[LIGHT])
    direct = simulate_session(root / "direct", obj, size=VFOLD_SIZE, lights=[LIGHT], interreflection=False)
    return with_ir, direct


def vfold_interreflection(session: Session, direct: Session) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The simulator's and relighting's interreflected light (green), and the compared pixels.

    Compared: the inner faces (true normal towards +Z), pixels with a full range-mesh
    neighbourhood (four patches: not on the scan's boundary, where a vertex's G is the
    mean of fewer patches), further than :data:`CREASE_BAND_MM` from the crease.
    """
    sim = session.texture(LIGHT).astype(np.float64) - direct.texture(LIGHT).astype(np.float64)
    geom = session_geometry(session)
    rl = Relighter.from_session(session, "ground_truth", geometry=geom)
    # the simulator's angle grid at this width (64 head angles), so both interpolate alike
    g = indirect_per_column(rl, session.rig, LIGHT, angle_samples=64)
    mine = np.full((session.height * session.width, 3), np.nan)
    mine[rl.mesh.pixel_of_vertex] = rl.rho / np.pi * g
    mine = mine.reshape(sim.shape)
    normals = images.read_channels(session.root / "ground_truth" / "normals.exr", ("X", "Y", "Z"))
    crease_mm = np.abs(geom.points[..., 0]) * np.sqrt(2.0)     # the crease is the line x = 0
    inner = ((normals[..., 2] > 0.5) & np.isfinite(sim).all(-1) & (sim[..., 1] > 0)
             & (geom.pixel_patch_count == 4) & (crease_mm > CREASE_BAND_MM))
    return sim[..., 1], mine[..., 1], inner


@pytest.fixture(scope="module")
def vfold_ir(vfold_pair):
    return vfold_interreflection(*vfold_pair)


def test_interreflected_light_on_the_inner_faces_agrees_with_the_simulator_in_total(vfold_pair, vfold_ir):
    """Summed over the inner faces, the relit interreflected light is within 4 % of the simulator's.

    Measured (512x128, light 27): sum ratio 0.982.
    """
    s, _ = vfold_pair
    sim, mine, inner = vfold_ir
    assert inner.sum() > 5000
    ratio = mine[inner].sum() / sim[inner].sum()
    assert abs(ratio - 1.0) < 0.04
    # the interreflected light really is a large share of what the camera sees there
    assert np.median(sim[inner] / s.texture(LIGHT)[..., 1][inner]) > 0.1


def test_interreflection_over_the_inner_faces_matches_the_simulator_within_3_percent(vfold_ir):
    """Per pixel, median within 3 % (measured -1.85 %, p10 -6.8 %, p90 +1.9 %).

    The remaining deficit grows with the distance from the crease (-1.5 % at 5-10 mm,
    -6 % beyond 60 mm) and shrinks with the column count (256: -4.1 %, 384: -2.7 %):
    it is the light from the strips along the boards' outer edges that the scan never
    sampled.
    """
    sim, mine, inner = vfold_ir
    rel = (mine[inner] - sim[inner]) / sim[inner]
    assert abs(np.median(rel)) < 0.03
    assert np.percentile(np.abs(rel), 80) < 0.08


def test_vfold_boards_are_closed_solids_without_a_floor_across_the_opening():
    """The caps of the V-fold boards cover the boards only (ear-clipped chevron), not the V's
    opening: a fan from the chevron's centroid made a floor and a ceiling that the range scan
    saw and relighting lit (+100 % interreflection in the bottom rows)."""
    import trimesh

    from core.sim.objects import vfold
    obj = vfold("matte")
    mesh = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    s = 100 / np.sqrt(2)
    # the chevron's area: two 1 mm boards of mean length 100 + 0.5 mm, 200 mm tall
    assert mesh.volume == pytest.approx(2 * (100 + 0.5) * 1.0 * 200.0, rel=1e-6)
    caps = np.abs(obj.vertices[obj.faces].mean(1)[:, 1]) > 99.99
    cap_centroids = obj.vertices[obj.faces[caps]].mean(1)
    # every cap triangle lies within 1 mm of a board's inner line |x| = z - c (before the lean)
    assert caps.sum() > 0 and np.all(np.abs(cap_centroids[:, 0]) < s + 1.0)


def test_range_mesh_keeps_obliquely_sampled_surface_and_drops_bridges():
    """Long quads of a coarsely sampled plane stay (their plane is the surface's, as the
    estimated normals say); a quad bridging a near and a far plane does not."""
    from core.scene import RangeMesh
    xs = np.array([0.0, 2, 4, 6, 8, 10, 30, 50, 70, 90])      # 2 mm, then 20 mm apart
    h, w = 6, len(xs)
    pts = np.zeros((h, w, 3))
    pts[..., 0] = xs[None, :]
    pts[..., 1] = (np.arange(h)[::-1] * 2.0)[:, None]         # rows 2 mm apart
    pts[..., 2] = 10.0
    cam = np.tile([0.0, 0.0, 500.0], (w, 1))
    normals = np.tile([0.0, 0.0, 1.0], (h, w, 1))
    every = (h - 1) * (w - 1)
    assert RangeMesh(pts, cam, wrap=False).n_quads == (h - 1) * 5       # edge length alone drops them
    assert RangeMesh(pts, cam, wrap=False, normals=normals).n_quads == every
    step = pts.copy()
    step[:, 7:, 2] -= 60.0                                  # a far plane from column 7 on
    assert RangeMesh(step, cam, wrap=False, normals=normals).n_quads == every - (h - 1)


@pytest.mark.parametrize("name", ["duck", "duck-lying"])
def test_duck_seams_have_no_cracks(name):
    """Every camera ray's first hit on the duck is a front face: the union of its parts is
    closed along the seams (dropping seam triangles by centroid let 6 rays through the slits
    at 128x64, into the inside of the head's far side: deep range points, then holes)."""
    from core.sim import make_simulator
    sim = make_simulator(name, (128, 64))
    o, d = sim.camera_rays()
    hits = sim.scene.first_hit(o.reshape(-1, 3), d.reshape(-1, 3))
    facing = np.einsum("ij,ij->i", sim.fnormals[hits.prim[hits.hit]], d.reshape(-1, 3)[hits.hit])
    assert hits.hit.sum() > 3000 and np.all(facing < 0)


@pytest.fixture(scope="module")
def duck(tmp_path_factory) -> Session:
    return simulate_session(tmp_path_factory.mktemp("duck") / "s", "duck-lying", size=(128, 64), lights="none")


def test_front_render_of_the_duck_has_no_hole_at_the_beak(duck):
    """The squat duck's long beak hides part of its face from the scanner.  What the beak hid from the scanner
    is a gap of the range mesh; the front view looks through it (the mesh's back, or nothing): those pixels are
    filled and flagged."""
    from scipy import ndimage
    rl = Relighter.from_session(duck, "ground_truth")
    cam, light = view_camera(rl, "front", (0.0, 0.0, 200.0), size=(128, 128))
    img = render(rl, cam, light)
    assert np.array_equal(ndimage.binary_fill_holes(img.mask), img.mask)     # no hole in the outline
    assert img.filled is not None and 0 < img.filled.sum() < 0.03 * img.mask.sum()
    # the gap is around the beak (upper middle of the picture), mostly filled with lit values
    # (some nearest pixels are in the beak's own cast shadow)
    rows, cols = np.nonzero(img.filled)
    assert np.mean(img.image[img.filled].sum(-1) > 0) > 0.6
    assert np.median(rows) < 0.4 * 128 and abs(np.median(cols) - 64) < 10
    org, d = cam.rays()
    hits = rl.mesh.scene().first_hit(org, d)
    assert np.all(hits.hit.reshape(128, 128)[~img.mask] == False)            # noqa: E712  outside: misses only

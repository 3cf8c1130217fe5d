"""Sheets of zero thickness scanned from both sides: two coincident surfaces facing opposite ways.

Every ray query takes the side that faces the ray (core/scene/raycast.py), so a
folded sheet behaves like a thin board in the form factors, the estimation,
the shadows, the measurability and relighting; the simulator renders open
meshes two-sided.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.estimation import classify, estimate_diffuse
from core.progress import run
from core.relight import Relighter, predict_texture
from core.scene import RangeMesh, RayScene, SessionGeometry
from core.scene.formfactors import patch_form_factors
from core.selection import predict
from core.sim import SimOptions, load_object, make_simulator, simulate_session_job
from core.sim.objects import VFOLD_CREASE_Z, VFOLD_TILT_DEG, vfold_sheet

LIGHTS = [2, 30, 32, 33, 35, 56]
SIZE = (128, 64)


def _crease(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (mm) to the crease and the concave side's pixels (true normal into the V)."""
    tilt = np.deg2rad(VFOLD_TILT_DEG)
    rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    q = points @ rx
    return np.hypot(q[..., 0], q[..., 2] - VFOLD_CREASE_Z), (normals @ rx)[..., 2] > 0.5


def test_a_ray_takes_the_side_that_faces_it():
    # one square, twice: front facing +z, and reversed (front facing -z), on the same vertices' places
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    up = np.array([[0, 1, 2], [0, 2, 3]])
    scene = RayScene(np.concatenate([v, v]), np.concatenate([up, up[:, ::-1] + 4]))
    o = np.array([[0.1, 0.2, 5.0], [0.3, -0.4, -3.0]])
    d = np.array([[0, 0, -1.0], [0, 0, 1.0]])
    for _ in range(3):  # whatever embree's order of the coincident pair
        h = scene.first_hit(o, d)
        assert list(h.prim < 2) == [True, False]       # from above the +z side, from below the -z side
        np.testing.assert_allclose(h.t, [5.0, 3.0], atol=1e-5)   # distances to the surface itself
        np.testing.assert_allclose(scene.points(h), [[0.1, 0.2, 0], [0.3, -0.4, 0]], atol=1e-5)
        assert list(scene.first_prim(o, d) < 2) == [True, False]
        assert scene.occluded(o, d, [6.0, 6.0]).all() and not scene.occluded(o, d, [4.9, 2.9]).any()
    # without the side offset, embree picks one of the coincident pair for both rays
    raw = RayScene(np.concatenate([v, v]), np.concatenate([up, up[:, ::-1] + 4]), side_offset_mm=0.0)
    assert len(set((raw.first_prim(o, d) < 2).tolist())) == 1


def _sheet_v(n: int = 24):
    """Two 100 x 100 mm panels at 90 degrees, each as two coincident opposite grids: (scene, face_patch, P)."""
    t = np.linspace(0, 1, n + 1)
    verts, faces, fp = [], [], []
    s = 100 / np.sqrt(2)
    count = 0
    for side in (-1.0, 1.0):
        for flip in (False, True):
            a, b = np.meshgrid(t, t, indexing="ij")
            p = np.stack([side * s * a, 100 * b - 50, s * a], -1).reshape(-1, 3)
            r, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            q = (r * (n + 1) + c).ravel()
            quads = np.stack([q, q + 1, q + n + 2, q + n + 1], 1)
            tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
            nrm = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
            inward = np.array([-side, 0, 1.0])
            if (np.einsum("ij,j->i", nrm, inward) < 0).any() != flip:
                tri = tri[:, ::-1]
            verts.append(p)
            faces.append(tri + count)
            fp.append(np.repeat(np.arange(n * n), 2) + len(fp) * n * n)
            count += len(p)
    return RayScene(np.concatenate(verts), np.concatenate(faces)), np.concatenate(fp), 4 * n * n


def test_form_factors_of_a_sheet_fold_are_those_of_the_plates():
    """Inner panel to inner panel: the closed form of two perpendicular squares sharing an edge, 0.2000."""
    scene, fp, P = _sheet_v()
    F = patch_form_factors(scene, fp, P, 256, np.random.default_rng(0))
    n2 = P // 4
    # groups: 0 left inner, 1 left outer, 2 right inner, 3 right outer (order of _sheet_v)
    inner_l = np.arange(0, n2)
    inner_r = np.arange(2 * n2, 3 * n2)
    blocks = [np.arange(g * n2, (g + 1) * n2) for g in range(4)]
    to_right = np.asarray(F[inner_l][:, inner_r].sum(1)).ravel().mean()
    assert abs(to_right - 0.2000) < 0.004
    # nothing reaches an outer side, nothing leaves one towards the fold
    for g in (1, 3):
        assert F[:, blocks[g]].nnz == 0 and F[blocks[g]].nnz == 0
    assert F[inner_l][:, blocks[2]].nnz > 0


def test_range_mesh_does_not_join_the_two_sides_of_a_sheet():
    # a flat sheet z = 0 seen from +z by columns 0-1 and from -z by columns 2-3 (its rim between)
    x = np.array([-3.0, -1.0, 1.0, 3.0])
    pts = np.zeros((3, 4, 3))
    pts[..., 0] = x[None]
    pts[..., 1] = np.arange(3)[:, None] * 2.0
    cams = np.array([[0, 0, 500.0], [0, 0, 500.0], [0, 0, -500.0], [0, 0, -500.0]])
    mesh = RangeMesh(pts, cams, wrap=False)
    cols = mesh.quad_pixels % 4
    assert mesh.n_quads == 4
    assert set(map(tuple, cols[:, :2].tolist())) == {(0, 1), (2, 3)}


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    """The matte V-fold as a sheet and as 1 mm boards (same inner faces), simulated, with geometry."""
    out = {}
    for name, obj in (("sheet", vfold_sheet()), ("board", "vfold-matte")):
        s = run(simulate_session_job(tmp_path_factory.mktemp(name) / "s", make_simulator(obj, SIZE), LIGHTS))
        geom = SessionGeometry(s, rays_per_patch=512, use_cache=False)
        out[name] = (s, geom)
    yield out
    for _, g in out.values():
        g.close()


def test_simulated_sheet_and_board_look_alike_inside_the_fold(sheet):
    (s, _), (b, _) = sheet["sheet"], sheet["board"]
    dist, inner = _crease(s.points, _normals(s))
    same = inner & s.valid & b.valid & (np.linalg.norm(s.points - b.points, axis=-1) < 0.05)
    assert same.sum() > 1000
    for light in LIGHTS:
        ts, tb = s.texture(light)[..., 1], b.texture(light)[..., 1]
        lit = same & (tb > 0.01 * np.nanmax(tb))
        assert abs(np.median(ts[lit] / tb[lit] - 1)) < 0.005


def _normals(s):
    from core.session import images
    return images.read_channels(s.root / "ground_truth" / "normals.exr", ("X", "Y", "Z"))


def _albedo_error(s, geom, method):
    tex = np.stack([s.texture(light) for light in LIGHTS])
    cls = run(classify(geom, LIGHTS, tex))
    r = run(estimate_diffuse(geom, cls, tex, geom.form_factors() if method != "conventional" else None, method))
    err = (r.albedo / s.maps("ground_truth").albedo - 1)[..., 1]
    dist, inner = _crease(s.points, _normals(s))
    return err, dist, inner & np.isfinite(err)


@pytest.mark.parametrize("method", ["radiosity", "refined"])
def test_sheet_albedo_near_the_crease_within_1_percent(sheet, method):
    """Measured (128x64): refined (the default) +0.06 %, radiosity -1.89 % median within 20 mm
    (conventional +48 %); the boards: -0.05 %, -2.51 % (the paper's form over-corrects: eq. 7 scales
    the neighbours' interreflected light too, docs/estimation.md).  The sheet's radiosity reading
    depends on the machine: at 609e44a -1.06 % where it was first measured and -1.59 % on the AVX2
    AMD EPYC machine of 2026-12-17 (the boards -2.09 and -2.06 %), since then -1.89 % there."""
    s, geom = sheet["sheet"]
    err, dist, ok = _albedo_error(s, geom, method)
    near = ok & (dist <= 20)
    assert near.sum() > 400
    med = np.median(err[near])
    if method == "refined":
        assert abs(med) < 0.01
    else:                   # over-corrects, within the 1.5-7 % the CLI's help names for a fold
        assert -0.03 < med < 0.0


def test_sheet_form_factors_reach_the_other_face(sheet):
    """Before the fix about half the rays across the fold hit the other panel's outer side (its back)
    and counted for nothing: the inner patches' rows summed to about half the boards'."""
    (_, gs), (_, gb) = sheet["sheet"], sheet["board"]
    rows_s = np.asarray(gs.form_factors().sum(1)).ravel()
    rows_b = np.asarray(gb.form_factors().sum(1)).ravel()
    inner_s = gs.patch_normals[:, 2] > 0.5
    inner_b = gb.patch_normals[:, 2] > 0.5
    wb = np.sum(gb.patch_areas[inner_b] * rows_b[inner_b]) / gb.patch_areas[inner_b].sum()
    ws = np.sum(gs.patch_areas[inner_s] * rows_s[inner_s]) / gs.patch_areas[inner_s].sum()
    assert abs(ws / wb - 1) < 0.03
    assert np.all(rows_s[gs.patch_normals[:, 2] < -0.5] < 0.02)    # the convex side sees (almost) nothing


def test_relit_sheet_with_the_true_maps_predicts_the_fold(sheet):
    """Re-rendered textures with the true maps inside the fold, against the captured ones.

    Measured (128x64, lights 30, 33): sheet -3.6 %, boards -3.2 % median (the strips along the
    faces' outer edges that a 128-column scan never samples; before the fix the sheet's
    interreflection was half lost: about -20 %).
    """
    rel = {}
    for name in ("sheet", "board"):
        s, geom = sheet[name]
        rl = Relighter.from_session(s, "ground_truth", geometry=geom)
        dist, inner = _crease(s.points, _normals(s))
        for light in (30, 33):
            pred = predict_texture(rl, s.rig, light)
            tex = s.texture(light)[..., 1]
            m = inner & s.valid & (dist > 5) & (dist < 60) & (tex > 0.05 * np.nanmax(tex))
            assert m.sum() > 300
            rel[name, light] = np.median(pred[..., 1][m] / tex[m] - 1)
    for light in (30, 33):
        assert abs(rel["sheet", light]) < 0.05
        assert abs(rel["sheet", light] - rel["board", light]) < 0.01


def test_sheet_shadows_and_measurability_match_the_boards(sheet):
    """Cast shadows (patch irradiance) and the selection's measurability agree on the inner faces."""
    (s, gs), (b, gb) = sheet["sheet"], sheet["board"]
    dist, inner = _crease(s.points, _normals(s))
    # (the crease line itself is degenerate: its shadow rays start in the other face's plane)
    same = inner & s.valid & b.valid & (np.linalg.norm(s.points - b.points, axis=-1) < 0.05) & (dist > 2)
    ms = run(predict(gs.points, gs.normals, s.rig, gs.mesh))
    mb = run(predict(gb.points, gb.normals, b.rig, gb.mesh))
    for light in range(s.rig.n_lights):
        assert (ms.shadowed[light] == mb.shadowed[light])[same].mean() > 0.99
        assert (ms.measurable[light] == mb.measurable[light])[same].mean() > 0.99
    for light in LIGHTS:  # and the irradiance with cast shadows the estimation uses
        pos = gs.light_positions(light)[np.nonzero(same)[1]]
        es = gs.irradiance(gs.points[same], gs.normals[same], pos)
        eb = gb.irradiance(gb.points[same], gb.normals[same], pos)
        assert ((es > 0) == (eb > 0)).mean() > 0.99
    # the lights measure different shares of the inner faces (the comparison is not between uniform maps)
    share = [ms.measurable[light][same].mean() for light in range(s.rig.n_lights)]
    assert max(share) > 0.95 and min(share) < 0.85


def test_open_two_panel_obj_keeps_its_interreflection(tmp_path):
    """An OBJ of two open panels: with interreflection the fold is brighter than without by the
    same amount as the closed boards (before: identical textures, the light path dropped)."""
    import dataclasses

    import trimesh
    obj = vfold_sheet(edge_mm=4.0)
    path = tmp_path / "panels.obj"
    trimesh.Trimesh(obj.vertices, obj.faces, process=False).export(path)
    panels = load_object(path, albedo=(0.8, 0.8, 0.8))
    assert panels.sheet and not load_object("vfold-matte").sheet
    with_ir = make_simulator(panels, SIZE, SimOptions())
    without = make_simulator(panels, SIZE, SimOptions(interreflection=False))
    # the file is recentred on its bounding box: the boards moved alike
    centre = (obj.vertices.min(0) + obj.vertices.max(0)) / 2
    boards = load_object("vfold-matte")
    boards = dataclasses.replace(boards, vertices=boards.vertices - centre)
    board = make_simulator(boards, SIZE, SimOptions())
    board_d = make_simulator(boards, SIZE, SimOptions(interreflection=False))
    assert with_ir.obj.faces.shape[0] == 2 * obj.faces.shape[0]
    rs = with_ir.range_scan
    dist, inner = _crease(rs.points + centre, rs.normals)
    close = np.linalg.norm(rs.points - board.range_scan.points, axis=-1) < 0.05
    same = inner & rs.valid & board.range_scan.valid & close
    near = same & (dist <= 20)
    assert near.sum() > 300
    for light in (30, 33):
        ir = (with_ir.texture(light) - without.texture(light))[..., 1][near]
        ir_b = (board.texture(light) - board_d.texture(light))[..., 1][near]
        tot = with_ir.texture(light)[..., 1][near]
        assert np.median(ir / np.maximum(tot, 1e-12)) > 0.2       # a large share of what the camera sees
        assert abs(np.median(ir) / np.median(ir_b) - 1) < 0.03


def test_open_obj_of_inconsistently_wound_panels_loads_consistently(tmp_path):
    """An open OBJ whose panels are wound against each other (a user's mesh, or the bands of a
    printed sheet exported one by one) loads as a sheet with one winding: every shared edge is
    used once in each direction (before: trimesh's winding repair needed networkx, not installed,
    and `simulate` ended in a traceback)."""
    path = tmp_path / "bands.obj"
    # two 50 x 50 mm panels meeting at x = 0, the second wound the other way round
    path.write_text("v -50 -25 0\nv 0 -25 0\nv 0 25 0\nv -50 25 0\nv 50 -25 0\nv 50 25 0\n"
                    "f 1 2 3\nf 1 3 4\nf 2 6 5\nf 2 3 6\n")
    obj = load_object(path, albedo=(0.5, 0.5, 0.5))
    assert obj.sheet
    edges = np.concatenate([obj.faces[:, [0, 1]], obj.faces[:, [1, 2]], obj.faces[:, [2, 0]]])
    directed = {tuple(e) for e in edges.tolist()}
    shared = [e for e in directed if (e[1], e[0]) in directed]
    assert len(shared) == 6                       # 3 interior edges, each used both ways
    assert len(directed) == len(edges)            # no edge used twice the same way


@pytest.mark.parametrize("flip", ["two triangles", "all"])
def test_closed_obj_wound_the_wrong_way_loads_with_normals_outward(tmp_path, flip):
    """A closed box whose triangles were exported the wrong way round (two of them, or all: inside
    out) loads with every triangle facing out, so it renders as the well-wound box does (before: the
    flipped triangles faced in, and their pixels were black)."""
    import trimesh
    box = trimesh.creation.box(extents=(80.0, 80.0, 80.0))
    faces = box.faces.copy()
    sel = slice(0, 2) if flip == "two triangles" else slice(None)
    faces[sel] = faces[sel][:, ::-1]
    path = tmp_path / "box.obj"
    trimesh.Trimesh(box.vertices, faces, process=False).export(path)
    obj = load_object(path, albedo=(0.5, 0.5, 0.5))
    assert not obj.sheet
    tri = obj.vertices[obj.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = np.einsum("ij,ij->i", n, tri.mean(axis=1) - obj.vertices.mean(axis=0))
    assert (out > 0).all()

"""The simulator's physics against closed forms and independent solutions."""

from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
import pytest

from core.progress import run
from core.session import Rig, Session
from core.sim import SimOptions, Simulator, make_simulator, meshgen, simulate_session
from core.sim.objects import OBJECTS, SampleObject, _uniform, load_object

W, H = 128, 64


def contract_value(X, N, cam, lpos, rho, ks, sigma, intensity):
    """The session contract's pixel value, written out independently of core.shading."""
    V = cam - X
    V /= np.linalg.norm(V, axis=-1, keepdims=True)
    Lv = lpos - X
    d = np.linalg.norm(Lv, axis=-1)
    L = Lv / d[..., None]
    cos_i = np.sum(N * L, -1)
    cos_r = np.sum(N * V, -1)
    mirror = 2 * cos_i[..., None] * N - L
    theta = np.arccos(np.clip(np.sum(V * mirror, -1), -1, 1))
    spec = ks * (np.exp(-theta ** 2 / (2 * sigma ** 2)) / cos_r)[..., None]
    val = intensity / d[..., None] ** 2 * (rho / np.pi * cos_i[..., None] + spec)
    return np.where((cos_i > 0)[..., None], val, 0.0)


def test_direct_light_on_sphere_matches_closed_form(tmp_path):
    s = simulate_session(tmp_path / "s", "sphere", size=(W, H), lights=[3, 32])
    rig = s.rig
    X = s.points.astype(np.float64)
    N = X / np.linalg.norm(X, axis=-1, keepdims=True)          # sphere about the origin
    cam = rig.camera_world()[None]
    for light in (3, 32):
        lpos = rig.light_world(light)[None]
        want = contract_value(X, N, cam, lpos, np.array([0.7, 0.5, 0.3]), np.array([0.3] * 3), 0.12,
                              rig.light_intensity)
        got = s.texture(light)
        v = s.valid
        assert v.sum() > 0.3 * v.size
        # the faceted mesh may shadow itself within a few degrees of the terminator
        L = lpos - X
        cos_i = np.sum(N * L, -1) / np.linalg.norm(L, axis=-1)
        away = v & (np.abs(cos_i) > 0.1)
        assert away.sum() > 0.9 * v.sum()
        np.testing.assert_allclose(got[away], want[away], rtol=2e-5, atol=1e-7)
        assert np.all(np.isnan(got[~v]))
        assert (got[v].sum(-1) > 0).mean() > 0.3      # lit part exists
        assert np.all(got[v & (cos_i <= 0)] == 0)   # the part facing away from the light is black


def two_panels(edge_mm=2.0, albedo=0.8):
    """An untilted 90-degree V of two 1 mm boards, 100 x 200 mm, crease on x = 0, z = -35."""
    s = 100 / np.sqrt(2)
    t = 1.0
    c = -35.0
    poly = np.array([(-s, c + s), (0.0, c), (s, c + s), (s + t / np.sqrt(2), c + s - t / np.sqrt(2)),
                     (0.0, c - t * np.sqrt(2)), (-s - t / np.sqrt(2), c + s - t / np.sqrt(2))])
    v, f, n = meshgen.prism(poly, 100, -100, edge_mm)
    return SampleObject("two-panels", v, f, n, _uniform((albedo,) * 3, (0, 0, 0), 0.3))


def lambert_polygon_ff(x, nx, poly):
    """Exact form factor from points x (n,3) with normals nx to a convex polygon (k,3), unoccluded.

    Lambert's contour formula: F = 1/(2 pi) sum_k gamma_k * n . (R_k x R_k+1)/|R_k x R_k+1|.
    """
    r = poly[None, :, :] - x[:, None, :]
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    r2 = np.roll(r, -1, axis=1)
    cr = np.cross(r, r2)
    norm = np.linalg.norm(cr, axis=-1, keepdims=True)
    gamma = np.arccos(np.clip(np.sum(r * r2, -1), -1, 1))
    return np.abs(np.sum(gamma * np.sum(nx[:, None, :] * cr / norm, -1), axis=1)) / (2 * np.pi)


def test_interreflection_between_panels_matches_independent_radiosity():
    """G from the simulator against a patch radiosity with exact (contour-integral) form factors."""
    rig = Rig.load(width=W)
    obj = two_panels()
    sim = Simulator(obj, rig, H, SimOptions(angle_samples=W))
    light = 33
    g_sim = run(sim.indirect_irradiance(light))
    # the independent model: each inner face cut into 4 x 4 mm patches
    s = 100 / np.sqrt(2)
    crease = np.array([0.0, 0.0, -35.0])
    tips = [np.array([-s, 0, -35 + s]), np.array([s, 0, -35 + s])]
    patches, normals, side = [], [], []
    for i, tip in enumerate(tips):
        u = (tip - crease) / 100.0
        nrm = np.cross(u, [0.0, 1.0, 0.0])
        nrm = nrm if nrm[2] > 0 else -nrm
        for a in np.arange(0, 100, 4.0):
            for b in np.arange(-100, 100, 4.0):
                p0 = crease + a * u + np.array([0, b, 0])
                patches.append(np.array([p0, p0 + 4 * u, p0 + 4 * u + [0, 4, 0], p0 + [0, 4, 0]]))
                normals.append(nrm)
                side.append(i)
    patches, normals, side = np.array(patches), np.array(normals), np.array(side)
    cent = patches.mean(1)
    n_p = len(cent)
    F = np.zeros((n_p, n_p))
    for j in range(n_p):
        F[:, j] = np.where(side != side[j], lambert_polygon_ff(cent, normals, patches[j]), 0.0)
    rel = []
    for col in (4, 7, 11, 117, 121):          # the camera looks into the V from either side
        lpos = rig.light_world(light)[col]
        to = lpos - cent
        d = np.linalg.norm(to, axis=1)
        e = rig.light_intensity * np.maximum(0, np.sum(normals * to, 1) / d) / d ** 2
        B = np.linalg.solve(np.eye(n_p) - 0.8 * F, 0.8 * e)
        rs = sim.range_scan
        pts, nrm = rs.points[:, col], rs.normals[:, col]
        ok = rs.valid[:, col] & (np.abs(pts[:, 1]) < 80)
        along = np.abs(pts[:, 0]) * np.sqrt(2)            # distance from the crease, mm
        ok &= (along > 3) & (along < 90)
        if not ok.any():
            continue
        on = (pts[ok, 0] > 0).astype(int)
        want = np.zeros(ok.sum())
        for j in range(n_p):
            want += np.where(on != side[j], lambert_polygon_ff(pts[ok], nrm[ok], patches[j]) * B[j], 0.0)
        rel.append(np.abs(g_sim[ok, col, 0] - want) / want)
    rel = np.concatenate(rel)
    assert len(rel) > 40
    assert np.median(rel) < 0.02, np.median(rel)
    assert np.percentile(rel, 90) < 0.05, np.percentile(rel, 90)


def test_blocker_casts_shadow_where_geometry_says(tmp_path):
    """A box in front of a board: board pixels are black exactly where the segment to the light crosses the box."""
    board = meshgen.prism(np.array([[-80, -20], [80, -20], [80, -24], [-80, -24]], float), 100, -100, 3.0)
    lo, hi = np.array([-15.0, 10.0, 20.0]), np.array([15.0, 40.0, 50.0])
    box = meshgen.prism(np.array([[lo[0], hi[2]], [hi[0], hi[2]], [hi[0], lo[2]], [lo[0], lo[2]]]), hi[1], lo[1], 3.0)
    v, f, n, parts = meshgen.merge(board, box)
    obj = SampleObject("board-and-box", v, f, n, _uniform((0.6,) * 3, (0, 0, 0), 0.3))
    rig = Rig.load(width=W)
    sim = Simulator(obj, rig, H, SimOptions(interreflection=False))
    light = 2                                  # top row of the panel: shadow falls below the box
    img = sim.texture(light)
    rs = sim.range_scan
    on_board = rs.valid & (parts[np.maximum(rs.prim, 0)] == 0)
    X = rs.points[on_board]
    cols = np.nonzero(on_board)[1]
    L = rig.light_world(light)[cols]
    # slab test of the segment X -> L against the box
    d = L - X
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - X) / d
        t2 = (hi - X) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    blocked = (tmax >= np.maximum(tmin, 0)) & (tmin < 1)
    facing = np.sum(rs.face_normals[on_board] * d, axis=1) > 0
    dark = img[on_board].sum(-1) == 0
    assert blocked[facing].sum() > 20           # the shadow is on the board
    agree = dark[facing] == blocked[facing]
    assert agree.mean() > 0.995, (agree.mean(), (~agree).sum())


@pytest.mark.parametrize("name", ["duck", "vfold-matte", "vfold-glossy", "vfold-colour", "vase"])
def test_sample_objects_give_valid_sessions(tmp_path, name):
    s = simulate_session(tmp_path / name, name, size=(64, 32), lights=[0, 27])
    from reflectscan.cli import main
    assert main(["info", str(s.root)]) == 0
    s2 = Session.open(s.root)
    s2.validate_pixels()
    assert s2.lights == [0, 27]
    assert 0.1 < s2.valid.mean() < 0.95
    gt = s2.maps("ground_truth")
    assert np.array_equal(np.isnan(gt.albedo[..., 0]), ~s2.valid)
    assert np.all((gt.albedo[s2.valid] >= 0) & (gt.albedo[s2.valid] <= 1))
    # an independent reader: plain json and OpenImageIO
    manifest = json.loads((s.root / "session.json").read_text())
    inp = oiio.ImageInput.open(str(s.root / manifest["textures"][0]["file"]))
    assert inp.spec().channelnames == ("B", "G", "R") or set(inp.spec().channelnames) == {"R", "G", "B"}
    assert (inp.spec().width, inp.spec().height) == (64, 32)
    inp.close()


@pytest.mark.parametrize("name", ["vfold-matte", "duck", "vase"])
def test_a_camera_ray_through_an_edge_of_a_closed_object_sees_its_front(name):
    """The fold's apex seen from behind along its plane of symmetry (column W/2): the ray slipped through the
    edge between the two outer faces (embree's crack), hit the inner face's back, and that pixel was black
    under every light (41 pixels, estimated albedo 0).  Now no camera ray of a closed object meets a back face,
    and the apex is lit like its faces."""
    sim = make_simulator(name, (128, 64), SimOptions(), None)
    rs = sim.range_scan
    _, d = sim.camera_rays()
    facing = np.einsum("hwj,hwj->hw", sim.fnormals[np.maximum(rs.prim, 0)], d)
    assert not (rs.valid & (facing > 0)).any()
    if name == "vfold-matte":
        col = rs.valid[:, 64]
        assert col.sum() > 30
        tex = sim.texture(30)[:, 64, 1][col]
        assert (tex > 0).all()


def test_interreflection_brightens_the_crease_only(tmp_path):
    rig = Rig.load(width=W)
    obj = load_object("vfold-matte", edge_mm=3.0)
    on = Simulator(obj, rig, H, SimOptions())
    off = Simulator(obj, rig, H, SimOptions(interreflection=False))
    a, b = on.texture(33), off.texture(33)
    v = on.range_scan.valid & (b.sum(-1) > 0)
    gain = a[v].sum(-1) / b[v].sum(-1)
    assert np.all(gain >= 1 - 1e-6)
    assert gain.max() > 1.2                       # the concave crease gains a lot
    sphere = Simulator(load_object("sphere", edge_mm=3.0), rig, H, SimOptions())
    assert run(sphere.indirect_irradiance(33)).max() == 0.0      # a convex object sees nothing of itself


def test_noise_and_quantization_are_deterministic(tmp_path):
    kw = dict(size=(64, 32), lights=[27], noise=0.01, quantize=8, seed=5)
    a = simulate_session(tmp_path / "a", "vase", **kw).texture(27)
    b = simulate_session(tmp_path / "b", "vase", **kw).texture(27)
    c = simulate_session(tmp_path / "c", "vase", **{**kw, "seed": 6}).texture(27)
    np.testing.assert_array_equal(a, b)
    v = ~np.isnan(a)
    assert not np.array_equal(a[v], c[v])
    fs = Rig.load().full_scale
    levels = a[v] / fs * 255
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-3)
    assert a[v].max() <= fs


def test_range_noise_is_along_the_ray(tmp_path):
    sim = make_simulator("sphere", (W, H), SimOptions(range_noise=0.2, seed=1))
    rs = sim.range_scan
    err = (rs.measured.astype(np.float64) - rs.points)[rs.valid]
    o, d = sim.camera_rays()
    along = np.sum(err * d[rs.valid], axis=1)
    assert 0.18 < along.std() < 0.22
    np.testing.assert_allclose(np.linalg.norm(err - along[:, None] * d[rs.valid], axis=1), 0, atol=1e-4)


def test_catalogue_is_complete():
    for name in ("duck", "vfold-matte", "vfold-glossy", "vase"):
        assert name in OBJECTS


def test_glossy_bounce_matches_area_integration():
    """One glossy bounce between two glossy panels against a direct integral over the other panel."""
    from core.sim import glossy
    rig = Rig.load(width=W)
    obj = two_panels()
    ks, sigma = 0.3, 0.15
    obj.material = _uniform((0.5,) * 3, (ks,) * 3, sigma)
    sim = Simulator(obj, rig, H, SimOptions(glossy_bounce=True, glossy_rays=1024))
    light = 33
    g = glossy.glossy_irradiance(sim, sim._glossy_rays, sim._used_vertices, light)
    s = 100 / np.sqrt(2)
    crease = np.array([0.0, 0.0, -35.0])
    # the other panel sampled on a 1 mm grid
    a, b = np.meshgrid(np.arange(0.5, 100, 1.0), np.arange(-99.5, 100, 1.0), indexing="ij")
    rs = sim.range_scan
    got, want = [], []
    for col in (4, 7, 11, 117, 121):
        lpos = rig.light_world(light)[col][None]
        for row in range(0, H, 3):
            if not rs.valid[row, col]:
                continue
            p, n_p = rs.points[row, col], rs.normals[row, col]
            along = abs(p[0]) * np.sqrt(2)
            if not (3 < along < 30 and abs(p[1]) < 70):
                continue
            tip = np.array([s, 0, -35 + s]) if p[0] < 0 else np.array([-s, 0, -35 + s])
            u = (tip - crease) / 100.0
            n_q = np.cross(u, [0.0, 1.0, 0.0])
            n_q = n_q if n_q[2] > 0 else -n_q
            q = crease + a.reshape(-1, 1) * u + b.reshape(-1, 1) * np.array([0, 1.0, 0])
            d = p - q
            r = np.linalg.norm(d, axis=1)
            cos_q = d @ n_q / r
            cos_p = -(d @ n_p) / r
            lum = contract_value(q, np.tile(n_q, (len(q), 1)), p[None], lpos, np.zeros(3), np.full(3, ks), sigma,
                                 rig.light_intensity)[:, 0]
            e = np.sum(lum * np.clip(cos_p, 0, None) * np.clip(cos_q, 0, None) / r ** 2) * 1.0
            if e > 1e-4:
                got.append(g[row, col, 0])
                want.append(e)
    got, want = np.array(got), np.array(want)
    assert len(got) > 15
    rel = np.abs(got - want) / want
    assert np.median(rel) < 0.05, np.median(rel)
    assert np.percentile(rel, 90) < 0.15, np.percentile(rel, 90)


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl"])
def test_user_mesh_files_are_simulated(tmp_path, suffix):
    """A mesh file in mm, with vertex colours where the format has them, becomes a scannable object."""
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=4, radius=50.0)
    m.apply_translation([200.0, 10.0, 0.0])          # off the axis: the reader centres it
    colours = np.tile([200, 40, 40, 255], (len(m.vertices), 1)).astype(np.uint8)
    m.visual = trimesh.visual.ColorVisuals(m, vertex_colors=colours)
    path = tmp_path / f"ball{suffix}"
    m.export(path)
    obj = load_object(path)
    assert np.allclose((obj.vertices.min(0) + obj.vertices.max(0)) / 2, 0, atol=1e-6)
    s = simulate_session(tmp_path / "s", str(path), size=(64, 32), lights=[27], interreflection=False)
    alb = s.maps("ground_truth").albedo[s.valid]
    if suffix in (".ply", ".obj"):                    # vertex colours, sRGB 200/255 -> linear
        np.testing.assert_allclose(alb[:, 0], ((200 / 255 + 0.055) / 1.055) ** 2.4, rtol=1e-3)
    else:                                             # uniform default material
        np.testing.assert_allclose(alb, 0.7)
    assert 0.1 < s.valid.mean() < 0.9


def test_unknown_object_and_missing_file_are_clear_errors(tmp_path, capsys):
    from reflectscan.cli import main
    assert main(["simulate", "teapot", "--out", str(tmp_path / "x")]) == 2
    assert "unknown object 'teapot'" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path / "none.ply"), "--out", str(tmp_path / "y")]) == 2
    assert "mesh file not found" in capsys.readouterr().err


def test_simulate_never_writes_over_a_session(tmp_path, capsys):
    import json

    from reflectscan.cli import main
    out = tmp_path / "s"
    assert main(["simulate", "sphere", "--out", str(out), "--size", "32x16", "--lights", "3,5"]) == 0
    capsys.readouterr()
    # a second run into the same folder is refused: the first session stays as it was
    assert main(["simulate", "vase", "--out", str(out), "--size", "32x16", "--lights", "7"]) == 2
    assert "already holds a session" in capsys.readouterr().err
    assert json.loads((out / "session.json").read_text())["object"]["name"] == "sphere"
    # --replace deletes the simulated session first: no texture of the old one is left behind
    assert main(["simulate", "vase", "--out", str(out), "--size", "32x16", "--lights", "7", "--replace"]) == 0
    assert sorted(p.name for p in (out / "textures").iterdir()) == ["light_07.exr"]
    # a captured session is never deleted, --replace or not
    m = json.loads((out / "session.json").read_text())
    m["object"] = {"name": "bust", "source": "CyberScan 3030 SN 17 on /dev/ttyUSB0"}
    (out / "session.json").write_text(json.dumps(m))
    assert main(["simulate", "vase", "--out", str(out), "--size", "32x16", "--replace"]) == 2
    assert "not a simulated session" in capsys.readouterr().err
    assert (out / "textures" / "light_07.exr").is_file()

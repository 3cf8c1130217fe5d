"""Exports re-opened with independent readers: trimesh for the meshes, OpenImageIO for the maps."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest
import trimesh

from core.export import build_model
from core.export.texture import sample_texture
from core.session import srgb_decode
from core.sim import simulate_session
from reflectscan.cli import main


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    s = simulate_session(tmp_path_factory.mktemp("duck") / "s", "duck", size=(96, 48), lights="none")
    # knock a hole in the albedo estimate: it must be filled and flagged, never NaN
    alb = s.maps("ground_truth").albedo.copy()
    alb[20:24, 10:14] = np.nan
    s.maps("ground_truth").write(albedo=alb)
    s.maps("ground_truth")._cache.clear()
    return s


def read_float(path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    a = inp.read_image(oiio.FLOAT)
    inp.close()
    return np.asarray(a)


def range_bounds(s) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the range points that belong to a quad (readers drop unreferenced vertices)."""
    m = build_model(s, "ground_truth")
    used = np.unique(m.atlas.faces)
    p = m.atlas.positions[used]
    np.testing.assert_allclose(p, s.points.reshape(-1, 3)[m.atlas.pixel[used]], atol=1e-4)
    return p.min(0), p.max(0)


def referenced(model, *, seams: bool = True) -> int:
    """Vertices the faces use (seam duplicates counted unless ``seams`` is False)."""
    f = model.atlas.faces if seams else np.searchsorted(model.atlas.pixel[:model.atlas.n_original],
                                                         model.atlas.pixel)[model.atlas.faces]
    return int(np.unique(f).shape[0])


def test_obj_geometry_uvs_and_texture_values(session, tmp_path):
    assert main(["export", str(session.root), "--format", "obj", "--results", "ground_truth",
                 "--out", str(tmp_path / "duck.obj")]) == 0
    model = build_model(session, "ground_truth")
    mesh = trimesh.load(tmp_path / "duck.obj", process=False, force="mesh")
    assert len(mesh.vertices) == referenced(model)
    assert referenced(model) > referenced(model, seams=False)               # seam duplicates
    lo, hi = range_bounds(session)
    np.testing.assert_allclose(mesh.bounds, [lo, hi], atol=1e-4)
    uv = mesh.visual.uv                                                      # OBJ convention
    tex = np.asarray(mesh.visual.material.image.convert("RGB"), dtype=np.float64) / 255.0
    vals = sample_texture(srgb_decode(tex), np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1))
    truth = model.vertex_values(model.maps.albedo)
    assert np.percentile(np.abs(vals - truth), 99) < 0.01                   # 8-bit sRGB quantisation
    # the float maps beside it, read by OpenImageIO: finite, equal to the filled maps
    exr = read_float(tmp_path / "duck_albedo.exr")
    assert np.all(np.isfinite(exr))
    np.testing.assert_allclose(exr, model.maps.albedo)
    tif = read_float(tmp_path / "duck_roughness.tif")[..., 0]
    np.testing.assert_allclose(tif, model.maps.roughness)
    gt = session.maps("ground_truth").roughness
    np.testing.assert_allclose(tif[session.valid], gt[session.valid])
    sixteen = oiio.ImageInput.open(str(tmp_path / "duck_albedo16.png"))
    assert sixteen.spec().format == oiio.UINT16
    sixteen.close()
    mask = read_float(tmp_path / "duck_mask.png")[..., 0] * 255
    assert np.all(np.round(mask[20:24, 10:14]) == 128)
    assert np.all(np.round(mask[~session.valid]) == 0)
    assert np.count_nonzero(np.round(mask) == 255) == int(session.valid.sum()) - 16


def test_seam_triangles_interpolate_across_the_wrap_not_the_atlas(session):
    model = build_model(session, "ground_truth")
    uv = model.atlas.uv[model.atlas.faces]                                  # (F, 3, 2)
    span = uv[..., 0].max(1) - uv[..., 0].min(1)
    assert span.max() < 2.5 / session.width                                 # no triangle spans the atlas
    assert np.any(uv[..., 0] > 1.0)


def test_ply_holds_per_vertex_reflectance(session, tmp_path):
    assert main(["export", str(session.root), "--format", "ply", "--results", "ground_truth",
                 "--out", str(tmp_path / "duck.ply")]) == 0
    mesh = trimesh.load(tmp_path / "duck.ply", process=False)
    assert len(mesh.vertices) == referenced(build_model(session, "ground_truth"), seams=False)
    lo, hi = range_bounds(session)
    np.testing.assert_allclose(mesh.bounds, [lo, hi], atol=1e-4)
    data = mesh.metadata["_ply_raw"]["vertex"]["data"]
    rows, cols = data["row"], data["column"]
    gt = session.maps("ground_truth")
    np.testing.assert_allclose(data["ks_g"], gt.specular[rows, cols, 1], rtol=1e-6)
    np.testing.assert_allclose(data["sigma"], gt.roughness[rows, cols], rtol=1e-6)
    np.testing.assert_allclose(mesh.vertices, session.points[rows, cols], atol=1e-4)
    alb = np.stack([data["albedo_r"], data["albedo_g"], data["albedo_b"]], 1)
    assert np.all(np.isfinite(alb))
    hole = (rows >= 20) & (rows < 24) & (cols >= 10) & (cols < 14)
    assert np.all(data["estimate"][hole] == 128) and np.all(data["estimate"][~hole] == 255)


def test_glb_opens_with_texture_and_material(session, tmp_path):
    assert main(["export", str(session.root), "--format", "glb", "--results", "ground_truth",
                 "--out", str(tmp_path / "duck.glb")]) == 0
    scene = trimesh.load(tmp_path / "duck.glb", process=False)
    mesh = next(iter(scene.geometry.values()))
    model = build_model(session, "ground_truth")
    assert len(mesh.vertices) == model.atlas.positions.shape[0] == referenced(model)
    lo, hi = range_bounds(session)
    np.testing.assert_allclose(mesh.bounds * 1000.0, [lo, hi], atol=1e-2)   # glTF metres
    mat = mesh.visual.material
    tex = np.asarray(mat.baseColorTexture.convert("RGB"), dtype=np.float64) / 255.0
    uv = mesh.visual.uv                                                      # trimesh flips to OBJ convention
    vals = sample_texture(srgb_decode(tex), np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1))
    assert np.percentile(np.abs(vals - model.vertex_values(model.maps.albedo)), 99) < 0.01
    assert mat.metallicFactor == 0.0


def test_bad_input_exits_2_with_one_line(session, tmp_path, capsys):
    assert main(["export", str(session.root), "--format", "obj", "--out", str(tmp_path / "x.obj")]) == 2
    assert "no albedo.exr" in capsys.readouterr().err
    assert main(["export", str(session.root), "--format", "ply", "--results", "ground_truth",
                 "--out", str(tmp_path / "x.obj")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ".ply" in err
    assert main(["render", str(session.root), "--light", "0,0", "--out", str(tmp_path / "x.png")]) == 2
    assert main(["render", str(session.root), "--light", "0,0,200", "--view", "up", "--results", "ground_truth",
                 "--out", str(tmp_path / "x.png")]) == 2
    assert main(["render", str(session.root), "--light", "0,0,200", "--results", "ground_truth", "--size", "48x32",
                 "--view", "left", "--out", str(tmp_path / "x.png")]) == 0
    assert (tmp_path / "x.png").stat().st_size > 0


def test_glb_of_a_sheet_is_single_sided_with_each_side_facing_its_camera(tmp_path):
    """A sheet scanned from both sides exports as two coincident surfaces facing apart.

    The material is single-sided, so a viewer culls each side from behind instead of
    drawing both (they fight in its depth buffer); that needs every triangle's winding to
    agree with its vertex normals (towards the camera that scanned it).
    """
    import json
    import shutil
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "data" / "reference" / "fold-sheet-front"
    root = tmp_path / "sheet"
    shutil.copytree(src, root)
    out = tmp_path / "sheet.glb"
    assert main(["export", str(root), "--format", "glb", "--results", "ground_truth", "--out", str(out)]) == 0
    raw = out.read_bytes()
    doc = json.loads(raw[20:20 + int.from_bytes(raw[12:16], "little")])
    assert doc["materials"][0]["doubleSided"] is False
    mesh = next(iter(trimesh.load(out, process=False).geometry.values()))
    tri = mesh.vertices[mesh.faces]
    wind = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    agree = np.einsum("ij,ij->i", wind, mesh.vertex_normals[mesh.faces].mean(1))
    assert (agree > 0).mean() > 0.99, (agree > 0).mean()
    # both sides are there: the concave one faces +Z (the camera at head angle 0), the convex one -Z
    up = wind[:, 2] > 0
    assert 0.3 < up.mean() < 0.7, up.mean()


@pytest.mark.parametrize("obj, stem", [({"name": "duck"}, "duck"), ({"name": "cup\nend_header"}, "cup_end_header"),
                                       ({"name": "a/b\\c"}, "a_b_c"), ({"name": "x" * 300}, "x" * 100),
                                       ({"name": "  "}, "model"), ({"name": ".."}, "model"), ("vase", "model"),
                                       (None, "model")])
def test_the_offered_file_name_is_one_plain_name(obj, stem):
    """The export dialog offered the manifest's object name as it was: a newline or a slash in it made a name
    the export refused, or a file named across two lines."""
    from core.export import export_target, file_stem
    assert file_stem(obj) == stem
    assert export_target("/tmp", file_stem(obj), "obj").name == f"{stem}.obj"

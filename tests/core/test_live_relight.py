"""Per-vertex colours of the interactive view: textures at the vertices, the relit model frame by frame."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.relight import (
    LiveRelight,
    Relighter,
    exposure_for,
    light_from_view,
    method_folders,
    relative_light,
    srgb8,
    texture_colours,
    view_camera,
)
from core.scene import session_geometry
from core.session import Session, srgb_encode
from core.sim import simulate_session


@pytest.fixture(scope="module")
def duck(tmp_path_factory) -> Session:
    return simulate_session(tmp_path_factory.mktemp("duck") / "s", "duck", size=(64, 32), lights=[7, 27],
                            interreflection=False)


def test_texture_colours_are_the_texture_at_each_vertex_pixel(duck):
    mesh = session_geometry(duck).mesh
    col, k = texture_colours(duck, 27, mesh)
    assert col.shape == (mesh.vertices.shape[0], 3) and col.dtype == np.uint8
    tex = duck.texture(27)
    w = duck.width
    for v in (0, len(col) // 3, len(col) - 1):
        y, x = divmod(int(mesh.pixel_of_vertex[v]), w)
        expect = np.round(np.clip(srgb_encode(np.clip(tex[y, x] * k, 0, 1)), 0, 1) * 255)
        assert np.array_equal(col[v], expect.astype(np.uint8)), (v, col[v], expect)
    # the exposure leaves 0.5 % of the vertices at full white in their brightest channel
    top = tex.reshape(-1, 3)[mesh.pixel_of_vertex].max(axis=1) * k
    assert 0.002 < np.mean(top >= 1 - 1e-6) <= 0.01
    col2, k2 = texture_colours(duck, 7, mesh, exposure=k)
    assert k2 == k and not np.array_equal(col, col2)           # another light: another picture


def test_frame_is_the_relighters_shading_direct_then_with_interreflection(duck):
    rl = Relighter.from_session(duck, "ground_truth")
    live = LiveRelight(rl)
    light, eye = light_from_view(rl, "left")
    cam, l2 = view_camera(rl, "left", (0.0, 0.0, 200.0))
    assert np.allclose(light, l2) and np.allclose(eye, cam.eye)
    f = live.frame(light, eye, interreflection=True)
    assert not f.with_indirect                                  # never solved inside a frame
    np.testing.assert_allclose(f.values, rl.shade(light, eye, interreflection=False), rtol=1e-12, atol=0)
    live.solve_indirect(light)
    f2 = live.frame(light, eye, interreflection=True)
    assert f2.with_indirect
    np.testing.assert_allclose(f2.values, rl.shade(light, eye), rtol=1e-9, atol=1e-12)
    assert np.all(f2.values >= f.values - 1e-12) and (f2.values - f.values).max() > 0
    np.testing.assert_array_equal(f2.colours, srgb8(f2.values, live.exposure))
    moved = light + np.array([50.0, 0.0, 0.0])
    assert not live.frame(moved, eye, interreflection=True).with_indirect   # G belongs to the old light
    nosh = live.frame(light, eye, shadows=False)
    np.testing.assert_allclose(nosh.values, rl.shade(light, eye, shadows=False, interreflection=False))


def test_exposure_is_fixed_so_a_farther_light_is_darker(duck):
    rl = Relighter.from_session(duck, "ground_truth")
    live = LiveRelight(rl)
    light, eye = light_from_view(rl)
    near = live.frame(light, eye).colours.astype(int)
    far = live.frame(relative_light(rl, (0.0, 0.0, 400.0)), eye).colours.astype(int)
    lit = near.sum(1) > 30
    assert far[lit].mean() < 0.8 * near[lit].mean()
    assert exposure_for(np.zeros((5, 3))) == 1.0
    assert exposure_for(np.array([[2.0, 1.0, 0.0]] * 10)) == pytest.approx(0.5)


def test_method_folders_reads_each_results_method(duck):
    (duck.root / "conv").mkdir()
    gt = duck.root / "ground_truth" / "albedo.exr"
    (duck.root / "conv" / "albedo.exr").write_bytes(gt.read_bytes())
    (duck.root / "conv" / "estimation.json").write_text(json.dumps({"method": "conventional"}))
    assert method_folders(duck) == {"conv": "conventional", "ground_truth": ""}


def test_srgb8_is_the_rounded_srgb_code():
    from core.session import srgb_encode, to_uint8
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-0.1, 1.2, 200000), rng.uniform(0, 0.01, 50000), [0.0, 1.0, np.nan]])
    got = srgb8(x[:, None].repeat(3, 1), 1.0)[:, 0]
    want = to_uint8(srgb_encode(np.nan_to_num(x)))
    np.testing.assert_array_equal(got, want)
    assert got[-3:].tolist() == [0, 255, 0]
    half = srgb8(np.array([[2.0, 0.5, 0.25]]), 0.5)
    assert np.array_equal(half, to_uint8(srgb_encode(np.array([[1.0, 0.25, 0.125]]))))

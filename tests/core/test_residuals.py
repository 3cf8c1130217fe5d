"""Re-render residuals on noise-free simulated scans with ground-truth maps."""

from __future__ import annotations

import numpy as np
import pytest

from core.progress import run
from core.relight import Relighter, compare, predict_texture, session_residuals, write_residuals
from core.session import images
from core.sim import simulate_session
from reflectscan.cli import main

LIGHTS = [22, 27, 37]


@pytest.fixture(scope="module")
def duck(tmp_path_factory):
    return simulate_session(tmp_path_factory.mktemp("duck") / "s", "duck", size=(128, 64), lights=LIGHTS)


def test_direct_prediction_equals_the_simulators_direct_term_almost_everywhere(tmp_path):
    s = simulate_session(tmp_path / "sph", "sphere", size=(128, 64), lights=[27], interreflection=False)
    rl = Relighter.from_session(s, "ground_truth")
    pred = predict_texture(rl, s.rig, 27, interreflection=False)
    res = compare(s.texture(27), pred, s.valid, 27)
    # the sphere's only error is the estimated normals (quadratic fit at 128x64)
    assert res.relative < 0.03
    r = np.abs(res.residual[..., 1])
    ref = np.nanmax(s.texture(27)[..., 1])
    assert np.nanmedian(r) < 5e-3 * ref


def test_noise_free_duck_residuals_are_small(duck, capsys):
    res = run(session_residuals(duck, "ground_truth"))
    assert [x.light for x in res.lights] == LIGHTS
    for x in res.lights:
        assert x.pixels == int(duck.valid.sum())
        # measured 12.7 / 11.7 / 13.7 % (all), 11.1 / 9.6 / 9.0 % (interior); about half of it is
        # the estimated normals (ground-truth normals: 5.6 / 4.8 / 4.4 % interior)
        assert x.relative < 0.15, x
        assert 0.8 * x.pixels < x.interior_pixels < x.pixels
        assert x.interior_relative < 0.12, x
    # the interreflection term helps: direct only is worse
    direct = run(session_residuals(duck, "ground_truth", interreflection=False))
    assert np.mean([x.rmse for x in direct.lights]) > np.mean([x.rmse for x in res.lights])
    files = write_residuals(duck, res)
    back = images.read_channels(files[0], ("R", "G", "B"))
    np.testing.assert_allclose(back, res.lights[0].residual, equal_nan=True)


def test_residuals_command_prints_rmse_per_light_and_writes_maps(duck, capsys):
    assert main(["residuals", str(duck.root), "--results", "ground_truth"]) == 0
    out = capsys.readouterr().out
    for light in LIGHTS:
        assert f"{light:>5}  " in out
    for light in LIGHTS:
        assert (duck.root / "ground_truth" / "residuals" / f"light_{light:02d}.exr").is_file()
    assert (duck.root / "ground_truth" / "residuals.json").is_file()
    assert main(["residuals", str(duck.root)]) == 2          # no results folder
    assert "no albedo.exr" in capsys.readouterr().err


def near_far_residual(session, light: int) -> tuple[float, float, float]:
    """Interior relative RMSE 5-20 mm from the V-fold's crease and beyond 40 mm, and the
    signed mean residual near the crease (relative to the captured RMS there)."""
    from core.scene import session_geometry
    res = run(session_residuals(session, "ground_truth", lights=[light]))
    geom = session_geometry(session)
    crease_mm = np.abs(geom.points[..., 0]) * np.sqrt(2.0)             # the crease is the line x = 0
    r = res.lights[0].residual.astype(np.float64)
    cap = session.texture(light).astype(np.float64)
    ok = np.isfinite(r).all(-1) & (geom.pixel_patch_count == 4)
    near, far = ok & (crease_mm > 5) & (crease_mm < 20), ok & (crease_mm > 40)

    def rel(m):
        return float(np.sqrt(np.mean(r[m] ** 2)) / np.sqrt(np.mean(cap[m] ** 2)))
    return rel(near), rel(far), float(np.mean(r[near]) / np.sqrt(np.mean(cap[near] ** 2)))


def test_residual_grows_near_the_crease_with_a_glossy_bounce(tmp_path):
    """The paper's diffuse-only interreflection misses the highlights one glossy face throws
    onto the other (its Fig. 10): with the simulator's glossy bounce the re-render residual
    grows near the crease, much less far from it.

    Measured (256x64, light 27, ground-truth maps), interior RMSE 5-20 mm from the crease /
    beyond 40 mm: matte 1.81 / 2.87 %, glossy without the bounce 1.71 / 2.73 %, glossy with
    it 2.41 / 3.13 %; signed mean near the crease +0.97 %, +0.90 %, +1.53 %.
    """
    light = 27
    size = (256, 64)
    matte = near_far_residual(simulate_session(tmp_path / "m", "vfold-matte", size=size, lights=[light]), light)
    plain = near_far_residual(simulate_session(tmp_path / "g", "vfold-glossy", size=size, lights=[light]), light)
    bounce = near_far_residual(simulate_session(tmp_path / "b", "vfold-glossy", size=size, lights=[light],
                                                glossy_bounce=True), light)
    assert bounce[0] > 1.2 * matte[0] and bounce[0] > 1.25 * plain[0]
    assert bounce[0] / matte[0] > bounce[1] / matte[1] + 0.1            # it is the crease that grows
    assert bounce[2] - matte[2] > 0.003                                  # light the model does not predict

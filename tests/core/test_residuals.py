"""Re-render residuals on noise-free simulated scans with ground-truth maps."""

from __future__ import annotations

import numpy as np
import pytest

from core import imageio
from core.relight import Relighter
from core.residuals import compare, predict_texture, session_residuals, write_residuals
from core.progress import run
from core.simsession import simulate_session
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
        assert x.relative < 0.15, x
    # the interreflection term helps: direct only is worse
    direct = run(session_residuals(duck, "ground_truth", interreflection=False))
    assert np.mean([x.rmse for x in direct.lights]) > np.mean([x.rmse for x in res.lights])
    files = write_residuals(duck, res)
    back = imageio.read_channels(files[0], ("R", "G", "B"))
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

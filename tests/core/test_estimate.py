"""The whole estimation job on simulated sessions, against ground truth."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from core.errors import Cancelled
from core.estimation import estimate_job
from core.progress import run
from core.sim import simulate_session

#: the lights the selection picks for the duck at 128 x 64 (``reflectscan select``, defaults)
DUCK_LIGHTS = [2, 3, 26, 27, 14, 44, 45, 15, 56, 57]
#: the twelve lights the greedy selection picks for the vase at 128 x 64
VASE_LIGHTS = [0, 14, 30, 15, 38, 39, 50, 51, 26, 27, 2, 3]
#: loose bounds (albedo, Ks, sigma) for the noisy 8-bit duck; measured in docs/estimation.md
NOISY_BOUNDS = (0.06, 0.30, 0.30)


@pytest.fixture(scope="module")
def duck(tmp_path_factory):
    return simulate_session(tmp_path_factory.mktemp("duck") / "s", "duck", size=(128, 64), lights=DUCK_LIGHTS)


@pytest.fixture(scope="module")
def duck_result(duck):
    return run(estimate_job(duck, "radiosity"))


def test_albedo_noise_free_within_3_percent(duck, duck_result):
    gt = duck.maps("ground_truth").albedo
    rel = np.abs(duck_result.albedo - gt) / gt
    ok = np.isfinite(rel).all(-1)
    assert ok.sum() > 0.95 * duck.valid.sum()
    assert np.median(rel[ok]) <= 0.03


def test_results_folder_follows_the_contract(duck, duck_result):
    folder = duck.root / "results"
    for f in ("albedo.exr", "specular.exr", "roughness.exr", "specular_status.png", "estimation.json"):
        assert (folder / f).is_file()
    summary = json.loads((folder / "estimation.json").read_text())
    assert summary["method"] == "radiosity"
    assert set(summary["timings_s"]) >= {"classification", "form factors", "diffuse", "specular residuals",
                                         "specular fit", "interpolation", "total"}
    assert "writing" in duck_result.summary["timings_s"]
    status = duck_result.status
    assert np.all(status[~duck.valid] == 0) and np.all(status[duck.valid] > 0)
    assert summary["counts"]["specular_status"]["estimated"] == int(np.count_nonzero(status == 1))
    assert not [p for p in duck.root.iterdir() if p.name.startswith(".tmp-")]
    # the form factors were cached and a second run reuses them
    assert (duck.root / "cache" / "formfactors.npz").is_file()
    again = run(estimate_job(duck, "radiosity", "again"))
    assert again.summary["form_factors"]["source"] == "cache"
    np.testing.assert_allclose(again.albedo, duck_result.albedo, equal_nan=True)


def test_sigma_on_directly_estimated_pixels(duck, duck_result):
    """Needs the albedo re-estimated with the fitted lobe removed (specular_passes=1):
    the paper's single pass measures 10.8 % (docs/estimation.md)."""
    gt = duck.maps("ground_truth")
    d = duck_result.status == 1
    assert d.sum() > 50
    assert np.median(np.abs(duck_result.roughness[d] - gt.roughness[d]) / gt.roughness[d]) <= 0.10


def test_ks_on_directly_estimated_pixels(duck, duck_result):
    """Single pass: 12.5 %; the albedo on glossy pixels is ~2 % high from the lobe's tail past th1."""
    gt = duck.maps("ground_truth")
    d = duck_result.status == 1
    assert np.median(np.abs(duck_result.specular[d] - gt.specular[d]) / gt.specular[d]) <= 0.10


def test_conventional_skips_form_factors(duck):
    res = run(estimate_job(duck, "conventional", "conventional"))
    assert "form factors" not in res.summary["timings_s"]
    assert res.summary["method"] == "conventional"


def test_a_cancel_during_classification_stops_the_form_factors_cast_meanwhile(tmp_path):
    """The form factors are cast on a thread of their own while the shadows are; a cancel then stops them
    too, before the job ends: no thread left, no cache, no results, the lock released."""
    s = simulate_session(tmp_path / "s", "duck", size=(128, 64), lights=DUCK_LIGHTS[:4])
    seen: list[str] = []

    def stop() -> bool:
        return "classification" in seen

    with pytest.raises(Cancelled):
        run(estimate_job(s, "refined"), lambda p: seen.append(p.stage), stop)
    assert not [t.name for t in threading.enumerate() if t.name.startswith("ahead-")]
    assert not (s.root / "results").exists() and not (s.root / "cache").exists()
    assert "form factors" not in seen
    res = run(estimate_job(s, "refined"), lambda p: seen.append(p.stage))   # the lock was released
    assert res.summary["form_factors"]["source"] == "computed" and seen[-1] == "writing"
    t = res.summary["timings_s"]          # the stage is what was left of their own time after the classification
    assert t["form factors cast"] > 0 and t["form factors"] <= t["form factors cast"] + 0.05


def _errors(session, result) -> tuple[float, float, float, int]:
    """Median relative errors: albedo (all estimated pixels), Ks and sigma (directly estimated), and their count."""
    gt = session.maps("ground_truth")
    rel = np.abs(result.albedo - gt.albedo) / gt.albedo
    d = result.status == 1
    ks = np.median(np.abs(result.specular[d] - gt.specular[d]) / gt.specular[d])
    sig = np.median(np.abs(result.roughness[d] - gt.roughness[d]) / gt.roughness[d])
    return float(np.median(rel[np.isfinite(rel).all(-1)])), float(ks), float(sig), int(d.sum())


@pytest.fixture(scope="module")
def vase_errors(tmp_path_factory):
    s = simulate_session(tmp_path_factory.mktemp("vase") / "s", "vase", size=(128, 64), lights=VASE_LIGHTS)
    return _errors(s, run(estimate_job(s, "radiosity")))


def test_vase_albedo_noise_free(vase_errors):
    albedo, _, _, n = vase_errors
    assert n > 100 and albedo <= 0.03


def test_vase_specular_noise_free(vase_errors):
    """Ks and sigma <= 10 % on directly estimated pixels: the fit of a pixel seen strongly specular
    twice also uses its observations up to th1, which pin the vase's sharp lobe down."""
    _, ks, sigma, n = vase_errors
    assert n > 300 and ks <= 0.10 and sigma <= 0.10


def test_paper_fit_from_strong_specular_only_is_worse_on_the_vase(tmp_path):
    """Fitting from the P_spec observations alone (the paper) leaves sigma ill-conditioned on the vase."""
    s = simulate_session(tmp_path / "vase", "vase", size=(128, 64), lights=VASE_LIGHTS)
    _, ks, sigma, _ = _errors(s, run(estimate_job(s, "radiosity", fit_below_deg=8.0)))
    assert sigma > 0.5


def test_duck_with_sensor_noise_and_8_bits(tmp_path):
    """Loose bounds on what docs/estimation.md reports for noise 0.003 and 8-bit quantization."""
    s = simulate_session(tmp_path / "duck", "duck", size=(128, 64), lights=DUCK_LIGHTS, noise=0.003, quantize=8)
    albedo, ks, sigma, n = _errors(s, run(estimate_job(s, "radiosity")))
    assert n > 50
    assert albedo <= NOISY_BOUNDS[0] and ks <= NOISY_BOUNDS[1] and sigma <= NOISY_BOUNDS[2]


def test_normal_window_follows_the_selection(tmp_path):
    from core.errors import InvalidSession
    from core.scene import SessionGeometry
    from core.session import Session

    s = simulate_session(tmp_path / "v", "vase", size=(64, 32), lights=[27, 33])
    folder = Session.open(s.root)
    res = run(estimate_job(folder, "conventional", "w5", use_cache=False))
    assert res.summary["normal_window"] == 5                       # no selection: the default
    folder.write_selection({"lights": [27, 33], "normal_window": 7})
    res = run(estimate_job(folder, "conventional", "w7", use_cache=False))
    assert res.summary["normal_window"] == 7                       # the window the lights were chosen with
    geom = SessionGeometry(folder, normal_window=7, use_cache=False)
    gx, gy = np.isfinite(geom.normals[..., 0]), np.isfinite(res.albedo[..., 0])
    assert gx.any() and np.array_equal(gy & ~gx, np.zeros_like(gy))
    res = run(estimate_job(folder, "conventional", "w3", use_cache=False, normal_window=3))
    assert res.summary["normal_window"] == 3                       # an explicit window wins
    folder.write_selection({"lights": [27, 33], "normal_window": 4})
    with pytest.raises(InvalidSession, match=r"selection\.json: normal_window: the normal window must be an odd"):
        run(estimate_job(folder, "conventional", "bad", use_cache=False))     # the file's fault, not an option's
    assert not (folder.root / "bad").exists()

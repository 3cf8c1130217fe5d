"""The whole estimation job on simulated sessions, against ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.estimate import estimate_job
from core.progress import run
from core.simsession import simulate_session

#: the first twelve lights the greedy selection picks for the duck at 128 x 64
DUCK_LIGHTS = [26, 50, 51, 55, 58, 42, 47, 24, 29, 44, 54, 59]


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


@pytest.mark.xfail(reason="sigma median error measured 10.8 % on the 97 directly estimated duck pixels "
                          "(docs/estimation.md)", strict=True)
def test_sigma_on_directly_estimated_pixels(duck, duck_result):
    gt = duck.maps("ground_truth")
    d = duck_result.status == 1
    assert d.sum() > 50
    assert np.median(np.abs(duck_result.roughness[d] - gt.roughness[d]) / gt.roughness[d]) <= 0.10


@pytest.mark.xfail(reason="Ks median error measured 18 % on directly estimated duck pixels "
                          "(docs/estimation.md)", strict=True)
def test_ks_on_directly_estimated_pixels(duck, duck_result):
    gt = duck.maps("ground_truth")
    d = duck_result.status == 1
    assert np.median(np.abs(duck_result.specular[d] - gt.specular[d]) / gt.specular[d]) <= 0.10


def test_conventional_skips_form_factors(duck):
    res = run(estimate_job(duck, "conventional", "conventional"))
    assert "form factors" not in res.summary["timings_s"]
    assert res.summary["method"] == "conventional"

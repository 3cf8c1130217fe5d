"""``reflectscan report`` at a small size: the numbers it shows, a self-contained page, bad input."""

from __future__ import annotations

import json
import math
import re

import pytest

from reflectscan.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "r"
    code = main(["report", "--objects", "duck,vfold-matte", "--size", "64x32", "--sweep-size", "48x24",
                 "--sweep-objects", "duck", "--seed", "3", "--out", str(out)])
    assert code == 0
    return out, json.loads((out / "report.json").read_text())


def test_fig7d_table(report):
    _, doc = report
    rows = {r["object"]: r for r in doc["fig7d"]}
    assert set(rows) == {"duck", "vfold-matte"}
    for r in rows.values():
        assert 1 <= r["diffuse_complete_after"] <= r["lights"] <= 60
        assert 0.95 <= r["diffuse_ratio"] <= 1.0
        # the selection reaches what all 60 candidates reach, within the greedy's target (0.98)
        assert 0.97 * r["specular_ratio_all"] <= r["specular_ratio"] <= r["specular_ratio_all"] + 1e-9
    # the coverage gap the report explains: far below the paper's 83-89 % with th2 = 8 deg
    assert rows["duck"]["specular_ratio_all"] < 0.6
    assert rows["vfold-matte"]["specular_ratio_all"] < 0.2


def test_error_tables_finite_and_interreflection_removed(report):
    _, doc = report
    for name, rows in doc["errors"].items():
        albedo = {(r["method"], r["region"]): r for r in rows if r["map"] == "albedo"}
        assert albedo[("proposed", "all")]["n"] > 100, name
        for r in rows:
            if r["n"] and r["rel_n"]:
                assert math.isfinite(r["rel_median"]) and r["rel_median"] >= 0
    fold = {(r["method"], r["region"]): r for r in doc["errors"]["vfold-matte"] if r["map"] == "albedo"}
    # near the crease the conventional estimate takes the interreflected light for albedo; the proposed does not
    assert fold[("proposed", "near crease")]["n"] > 20
    assert fold[("conventional", "near crease")]["rel_median"] > 2 * fold[("proposed", "near crease")]["rel_median"]
    assert fold[("conventional", "near crease")]["rel_median"] > 0.2


def test_sweeps(report):
    _, doc = report
    th = [r for r in doc["threshold_sweep"] if r["object"] == "duck" and r["sweep"] == "th2"]
    cov = [r["specular_ratio_all"] for r in sorted(th, key=lambda r: r["th2"])]
    assert len(cov) >= 5 and cov[-1] > cov[0]          # a wider th2 counts more pixels strongly specular
    assert all(b >= a - 1e-12 for a, b in zip(cov, cov[1:], strict=False))
    cost = doc["threshold_cost"]
    assert {r["th2"] for r in cost} >= {8.0, 25.0}
    assert all(r["ks_rel_median"] is None or r["ks_rel_median"] >= 0 for r in cost)
    panels = doc["panel_sweep"]
    assert len({r["panel"] for r in panels}) == 6
    assert any(r.get("ks_rel_median") is not None for r in panels)


def test_page_is_self_contained(report):
    out, doc = report
    page = (out / "report.html").read_text()
    assert not re.search(r"https?://", page)
    assert not re.search(r"<(script|link)\b", page)
    assert re.search(r"src='(?!data:image/png;base64,)", page) is None
    assert page.count("data:image/png;base64,") >= 3 + 3 * 2      # fold, two sweeps; Fig. 8, 11, 12 per object
    for text in ("Fig. 7(d)", "83.46 %", "89.17 %", "near crease", "Run times per stage", doc["commit"]):
        assert text in page
    assert doc["timings_s"]["total"] > 0 and doc["versions"]["numpy"] != "missing"


def test_deterministic_for_a_seed(tmp_path):
    runs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        assert main(["report", "--objects", "vfold-colour", "--size", "32x16", "--no-sweep", "--seed", "5",
                     "--out", str(out)]) == 0
        doc = json.loads((out / "report.json").read_text())
        runs.append((doc["fig7d"], doc["errors"]))
    assert runs[0] == runs[1]


@pytest.mark.parametrize("argv, needle", [
    (["--objects", "teapot"], "--objects: unknown object 'teapot'"),
    (["--size", "64"], "--size must be WxH"),
    (["--objects", "", "--reference", "nowhere"], "--reference nowhere: not a session folder"),
    (["--objects", ""], "nothing to report on"),
])
def test_bad_input(tmp_path, capsys, argv, needle):
    assert main(["report", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_reference_session(tmp_path):
    """A session folder with ground_truth/ and textures (as the independent renderer writes) is reported on."""
    from core.sim import simulate_session
    ref = simulate_session(tmp_path / "ref", "sphere", size=(32, 16), lights="all").root
    out = tmp_path / "o"
    assert main(["report", "--objects", "", "--reference", str(ref), "--size", "32x16", "--no-sweep",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "report.json").read_text())
    (row,) = doc["fig7d"]
    assert row["source"].startswith("reference") and row["lights"] >= 1
    assert not (ref / "results").exists()          # the reference folder itself is left alone

"""``reflectscan estimate`` and ``reflectscan compare`` end to end, and their bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from core.session import images
from core.sim import simulate_session
from reflectscan.cli import main


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    s = simulate_session(tmp_path_factory.mktemp("cli") / "s", "sphere", size=(64, 32), lights=[26, 29, 33])
    return s.root


def _copy(session, tmp_path):
    dst = tmp_path / "s"
    shutil.copytree(session, dst)
    return dst


def test_estimate_then_compare(session, tmp_path, capsys):
    d = _copy(session, tmp_path)
    assert main(["estimate", str(d)]) == 0
    assert main(["estimate", str(d), "--method", "conventional", "--results", "conv"]) == 0
    assert (d / "results" / "albedo.exr").is_file() and (d / "conv" / "albedo.exr").is_file()
    capsys.readouterr()
    assert main(["compare", str(d), "results", "conv"]) == 0
    out = capsys.readouterr().out
    assert "median" in out
    diff = images.read_channels(d / "compare_results_conv.exr", ("Y",))[..., 0]
    a = images.read_channels(d / "results" / "albedo.exr", ("R", "G", "B"))
    b = images.read_channels(d / "conv" / "albedo.exr", ("R", "G", "B"))
    np.testing.assert_allclose(diff, np.abs(a - b).sum(-1), rtol=1e-5, equal_nan=True)
    # a second compare to the same name would replace the first (or a file of the user's of that name)
    first = (d / "compare_results_conv.png").read_bytes()
    assert main(["compare", str(d), "results", "conv"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--replace" in err and "compare_results_conv.exr" in err
    assert (d / "compare_results_conv.png").read_bytes() == first
    assert main(["compare", str(d), "results", "conv", "--replace"]) == 0


def test_selection_naming_uncaptured_light(session, tmp_path, cli):
    d = _copy(session, tmp_path)
    (d / "selection.json").write_text(json.dumps({"lights": [26, 40]}))
    rc, _, err = cli(["estimate", str(d)])
    assert rc == 2 and "40" in err and "not captured" in err
    assert not (d / "results").exists() and not [p for p in d.iterdir() if p.name.startswith(".tmp-")]


def test_missing_texture_file(session, tmp_path, cli):
    d = _copy(session, tmp_path)
    (d / "textures" / "light_29.exr").unlink()
    rc, _, err = cli(["estimate", str(d)])
    assert rc == 2 and "light_29" in err
    assert not (d / "results").exists()


def test_all_nan_texture(session, tmp_path, cli):
    d = _copy(session, tmp_path)
    images.write_exr(d / "textures" / "light_33.exr", np.full((32, 64, 3), np.nan), ("R", "G", "B"))
    rc, _, err = cli(["estimate", str(d)])
    assert rc == 2 and "light_33" in err
    assert not (d / "results").exists() and not [p for p in d.iterdir() if p.name.startswith(".tmp-")]


def test_results_not_writable(session, tmp_path, cli):
    """The results path is taken by a regular file (works as root, unlike a read-only folder)."""
    d = _copy(session, tmp_path)
    (d / "results").write_text("not a folder\n")
    before = sorted(p.name for p in d.iterdir())
    rc, _, err = cli(["estimate", str(d)])
    assert rc == 2 and "cannot write" in err and "results" in err
    assert (d / "results").read_text() == "not a folder\n"
    assert sorted(p.name for p in d.iterdir()) == before, "nothing half-written"


def test_results_name_refused(session, tmp_path, cli):
    d = _copy(session, tmp_path)
    rc, _, err = cli(["estimate", str(d), "--results", "../elsewhere"])
    assert rc == 2 and "not allowed" in err


def test_normal_window_takes_auto_or_an_odd_width_as_in_select(session, tmp_path, capsys):
    d = _copy(session, tmp_path)
    assert main(["estimate", str(d), "--method", "conventional", "--normal-window", "auto"]) == 0
    summary = json.loads((d / "results" / "estimation.json").read_text())
    assert summary["normal_window"] == 5          # a clean scan: METHOD.md's window, as select picks it
    assert main(["estimate", str(d), "--method", "conventional", "--normal-window", "7", "--results", "w7"]) == 0
    assert json.loads((d / "w7" / "estimation.json").read_text())["normal_window"] == 7
    capsys.readouterr()
    assert main(["estimate", str(d), "--normal-window", "4", "--results", "w4"]) == 2
    assert "normal window" in capsys.readouterr().err
    assert not (d / "w4").exists()
    with pytest.raises(SystemExit) as e:
        main(["estimate", str(d), "--normal-window", "wide"])
    assert e.value.code == 2


def test_estimate_says_when_the_textures_noise_raised_the_lobes_bar(session, tmp_path, capsys):
    """Sensor noise of 0.05 on values of about 0.17: the reading (about 15 % per observation) is printed
    with the share a lobe then has to reach, and recorded; a noise-free session prints neither."""
    d = _copy(session, tmp_path)
    assert main(["estimate", str(d), "--method", "conventional"]) == 0
    assert "noisy" not in capsys.readouterr().out
    noisy = simulate_session(tmp_path / "noisy", "sphere", size=(64, 32), lights=[26, 29, 33], noise=0.05).root
    assert main(["estimate", str(noisy), "--method", "conventional"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "noisy" in x)
    doc = json.loads((noisy / "results" / "estimation.json").read_text())["texture_noise"]
    assert 0.05 < doc["relative"] < 0.5 and doc["lobe_share"] == pytest.approx(5 * doc["relative"], rel=1e-3)
    assert f"({100 * doc['relative']:.1f} % per observation)" in line and f"{100 * doc['lobe_share']:.0f} %" in line


def test_specular_passes_is_recorded_and_bounded(session, tmp_path, cli):
    d = _copy(session, tmp_path)
    assert main(["estimate", str(d), "--specular-passes", "0", "--results", "paper"]) == 0
    assert main(["estimate", str(d), "--specular-passes", "2"]) == 0
    paper = json.loads((d / "paper" / "estimation.json").read_text())
    two = json.loads((d / "results" / "estimation.json").read_text())
    assert (paper["specular_passes"], two["specular_passes"]) == (0, 2)
    assert paper["counts"]["lobes_settled"] == 0                 # nothing to settle without a pass
    for bad in ("6", "-1", "1.5", "two"):
        rc, _, err = cli(["estimate", str(d), "--specular-passes", bad, "--results", "bad"])
        assert rc == 2 and len(err.strip().splitlines()) == 1 and "--specular-passes" in err, err
    assert not (d / "bad").exists()

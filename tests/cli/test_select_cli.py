"""``reflectscan select DIR``: the step table, selection.json per the contract, pictures, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.session import Rig, Session, read_uint8
from core.sim import simulate_session
from reflectscan.cli import main
from reflectscan.commands.select import PICTURES


@pytest.fixture(scope="module")
def vase_session(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sel") / "vase"
    simulate_session(out, "vase", size=(96, 48), lights=[])
    return out


def test_select_writes_contract_json_table_and_pictures(vase_session, capsys):
    assert main(["select", str(vase_session), "--th1", "25", "--th2", "7", "--tr", "0.95"]) == 0
    out, err = capsys.readouterr()
    sel = json.loads((vase_session / "selection.json").read_text())
    assert sel["thresholds"] == {"th1_deg": 25.0, "th2_deg": 7.0, "tr": 0.95, "tr_diffuse": 1.0}
    assert isinstance(sel["lights"], list) and len(sel["lights"]) == len(sel["steps"]) > 0
    assert [s["light"] for s in sel["steps"]] == sel["lights"]
    for s in sel["steps"]:
        assert set(s) >= {"light", "diffuse_ratio", "specular_ratio"} and s["purpose"] in ("diffuse", "specular")
        assert 0.0 <= s["diffuse_ratio"] <= sel["diffuse_ratio_all"] + 1e-12
        assert 0.0 <= s["specular_ratio"] <= sel["specular_ratio_all"] + 1e-12
    last = sel["steps"][-1]
    assert last["diffuse_ratio"] >= 0.95 * sel["diffuse_ratio_all"]
    assert last["specular_ratio"] >= 0.95 * sel["specular_ratio_all"]
    # the session reader accepts it, and the table printed every step
    assert Session.open(vase_session).selection()["lights"] == sel["lights"]
    lines = [ln for ln in out.splitlines() if ln.strip()[:1].isdigit()]
    assert len(lines) == len(sel["lights"])
    assert [int(ln.split()[1]) for ln in lines] == sel["lights"]
    assert "shadows" in err            # progress on stderr
    for name in PICTURES:
        img = read_uint8(vase_session / "selection" / name)
        assert img.shape[2] == 3 and img.std() > 0, name


def test_dropping_and_diffuse_share_options(vase_session, capsys):
    assert main(["select", str(vase_session)]) == 0
    out = capsys.readouterr().out
    pruned = json.loads((vase_session / "selection.json").read_text())
    assert pruned["pruned"] and f"dropped light(s) {', '.join(map(str, pruned['pruned']))}" in out
    assert main(["select", str(vase_session), "--no-prune"]) == 0
    kept = json.loads((vase_session / "selection.json").read_text())
    assert kept["pruned"] == [] and "dropped" not in capsys.readouterr().out
    # the dropped lights were chosen, and are all that differ
    assert sorted(kept["lights"]) == sorted(pruned["lights"] + pruned["pruned"])
    assert pruned["steps"][-1]["diffuse_ratio"] == kept["steps"][-1]["diffuse_ratio"] == pruned["diffuse_ratio_all"]
    assert pruned["normal_window"] == 5
    assert main(["select", str(vase_session), "--normal-window", "7"]) == 0
    assert json.loads((vase_session / "selection.json").read_text())["normal_window"] == 7
    assert main(["select", str(vase_session), "--tr-diffuse", "0.5", "--no-prune"]) == 0
    loose = json.loads((vase_session / "selection.json").read_text())
    assert loose["thresholds"]["tr_diffuse"] == 0.5
    assert 0.5 * loose["diffuse_ratio_all"] <= loose["steps"][-1]["diffuse_ratio"]


def test_maps_show_coverage(vase_session):
    assert main(["select", str(vase_session)]) == 0
    s = Session.open(vase_session)
    img = read_uint8(vase_session / "selection" / "diffuse_coverage.png")
    scale = img.shape[1] // s.width
    small = img[::scale, ::scale]
    assert np.all(small[~s.valid] == 0)              # no surface: black
    assert np.all(small[s.valid].sum(-1) > 0)       # every surface pixel has a colour


@pytest.mark.parametrize("opts, words", [(["--th1", "8", "--th2", "20"], "th2"), (["--th1", "95"], "th1"),
                                         (["--tr", "0"], "tr"), (["--tr", "1.5"], "tr"), (["--th2", "0"], "th2"),
                                         (["--tr-diffuse", "1.2"], "tr_diffuse"),
                                         (["--normal-window", "4"], "normal window"),
                                         (["--normal-window", "17"], "normal window")])
def test_thresholds_out_of_range_exit_2(vase_session, opts, words, cli_process):
    r = cli_process("select", str(vase_session), *opts)
    assert r.code == 2
    msg = r.err.strip().splitlines()
    assert len(msg) == 1 and words in msg[0]


def test_session_without_range_data_exit_2(tmp_path, capsys):
    rig = Rig.load(width=32)
    s = Session.create(tmp_path / "empty", rig, 32, 16)
    assert main(["select", str(s.root)]) == 2                       # range.exr missing
    assert "range.exr" in capsys.readouterr().err
    s.write_range(np.full((16, 32, 3), np.nan, np.float32))           # present but no surface
    assert main(["select", str(s.root)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no valid range pixel" in err[0]


def test_rig_without_candidates_exit_2(vase_session, tmp_path, capsys):
    import shutil
    bad = tmp_path / "nolights"
    shutil.copytree(vase_session, bad)
    m = json.loads((bad / "session.json").read_text())
    m["rig"]["lights_head_mm"] = []
    (bad / "session.json").write_text(json.dumps(m))
    assert main(["select", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "light" in err[0]

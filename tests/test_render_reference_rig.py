"""``scripts/render_reference.py --rig``: the rig a reference session is rendered on (no Mitsuba needed: the rig
is read and refused before anything renders)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from core.errors import InvalidRig

ROOT = Path(__file__).resolve().parents[1]
RIGS = ROOT / "scripts" / "reference" / "rigs"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("render_reference", ROOT / "scripts" / "render_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_rigs_own_columns_are_rendered(script):
    """Descending, listed unevenly, half a turn: the columns the rig file gives (Rig.load alone resamples a full
    turn ascending, which would render every rig on the default's columns)."""
    down = script.load_rig(str(RIGS / "descending.json"), 256, [27, 32])
    np.testing.assert_allclose(down.column_angles_deg[:3], [90.0, 90.0 - 360 / 256, 90.0 - 720 / 256])
    half = script.load_rig(str(RIGS / "halfturn.json"), 256, [])
    assert half.column_angles_deg[0] == -90.0 and half.column_angles_deg[-1] == pytest.approx(90.0 - 180 / 256)
    listed = script.load_rig(str(RIGS / "uneven.json"), 256, [])
    steps = np.diff(listed.column_angles_deg) % 360.0
    assert steps.min() < 1.2 < 1.5 < steps.max()
    far = script.load_rig(str(RIGS / "far800.json"), 256, [])
    assert far.camera_head.tolist() == [0.0, 0.0, 800.0] and far.light_intensity == 640000.0
    default = script.load_rig(None, 128, [27, 32])
    assert default.column_angles_deg[1] == 360 / 128 and default.camera_head[2] == 500.0


def test_a_sessions_manifest_gives_its_rig(script, tmp_path):
    rig = json.loads((RIGS / "side.json").read_text())
    (tmp_path / "session.json").write_text(json.dumps({"format": "reflectscan.session", "rig": rig}))
    got = script.load_rig(str(tmp_path / "session.json"), 256, [27])
    assert got.lights_head[:, 0].min() == 175.0 and got.lights_head[:, 0].max() == 425.0


@pytest.mark.parametrize("rig, extra, says", [
    ("none.json", "27,32", "--rig '{d}/none.json': rig file not found"),
    ("two.json", "27,32", "--extra-lights 27: not a candidate of the rig (0..1)"),
    ("short.json", "", "column_angles_deg lists 3 angles for width 256"),
])
def test_a_bad_rig_is_one_line_and_exit_2_before_rendering(script, tmp_path, capsys, rig, extra, says):
    base = {"type": "cylindrical", "camera_head_mm": [0, 0, 500], "light_intensity": 1.0}
    (tmp_path / "two.json").write_text(json.dumps({**base, "column_angles_deg": {"start": 0, "step": 1.40625},
                                                   "lights_head_mm": [[0, 0, 480], [50, 0, 480]]}))
    (tmp_path / "short.json").write_text(json.dumps({**base, "column_angles_deg": [0, 1, 2],
                                                     "lights_head_mm": [[0, 0, 480]]}))
    out = tmp_path / "out"
    code = script.main(["fold-sheet-front", "--rig", str(tmp_path / rig), "--extra-lights", extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("render_reference: ")
    assert says.format(d=tmp_path) in err
    assert not out.exists()


def test_load_rig_names_the_option(script):
    with pytest.raises(InvalidRig, match=r"^--rig 'x\.json': rig file not found$"):
        script.load_rig("x.json", 16, [])


def test_a_rig_that_spans_part_of_a_turn_is_said(script, tmp_path, capsys, monkeypatch):
    """The default rig's file has the step of 512 columns: at 256 it spans half a turn, which is rendered as the
    rig says, with a note (the renders themselves are not run here)."""
    monkeypatch.setattr(script, "render_object", lambda *a, **k: {"lights": [], "timing_s": {"total": 0}})
    rig = ROOT / "resources" / "rigs" / "cyberware3030.json"
    assert script.main(["fold-sheet-front", "--rig", str(rig), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "spans 0 to 179.297 degrees, not a full turn" in out
    assert script.main(["fold-sheet-front", "--rig", str(RIGS / "uneven.json"), "--out", str(tmp_path)]) == 0
    assert "not a full turn" not in capsys.readouterr().out

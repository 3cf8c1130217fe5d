"""What results rest on (``estimation.json``'s ``inputs``) and every reader's check of it: results copied between
two sessions of one size, or made before a re-scan, are of other geometry (refused); a texture re-captured,
added or removed since makes them stale (said, not refused); results without a record are read as before."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.errors import InvalidSession, ResultsMismatch
from core.estimation import result_maps
from core.export import ExportMaps
from core.progress import run
from core.relight import Relighter
from core.session import Session, copy_job
from core.session.provenance import check_inputs, file_digest, require_inputs, rig_digest

SIZE = (64, 32)
LIGHTS = [2, 27]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def summary(folder: Path) -> dict[str, Any]:
    return json.loads((folder / "results" / "estimation.json").read_text())


def test_the_estimation_records_the_digests_of_its_range_textures_and_rig(prov_duck: Path) -> None:
    rec = summary(prov_duck)["inputs"]
    assert rec["range_sha256"] == sha256(prov_duck / "range.exr")
    assert rec["textures"] == [{"light": x, "sha256": sha256(prov_duck / f"textures/light_{x:02d}.exr")}
                               for x in LIGHTS]
    assert rec["captured"] == LIGHTS
    m = json.loads((prov_duck / "session.json").read_text())
    rig, spec = m["rig"], m["rig"]["column_angles_deg"]
    values = {"column_angles_deg": [round((spec["start"] + k * spec["step"]) % 360, 9) for k in range(m["width"])],
              "camera_head_mm": [float(x) for x in rig["camera_head_mm"]],
              "lights_head_mm": [[float(x) for x in p] for p in rig["lights_head_mm"]],
              "light_intensity": float(rig["light_intensity"]),
              "sensor_full_scale": float(rig.get("sensor_full_scale", 2.0)), "width": m["width"],
              "height": m["height"]}
    canonical = json.dumps(values, sort_keys=True, separators=(",", ":"))
    assert rec["rig_sha256"] == hashlib.sha256(canonical.encode()).hexdigest() == rig_digest(Session.open(prov_duck))
    assert "inputs" not in summary(prov_duck)["timings_s"]
    assert check_inputs(Session.open(prov_duck)).state == "current"


def test_results_copied_from_another_session_of_the_same_size_are_refused_by_every_reader(
        prov_copied: Path) -> None:
    s = Session.open(prov_copied)
    check = check_inputs(s)
    assert check.state == "other geometry" and check.differs == ("range.exr",)
    file = prov_copied / "results" / "estimation.json"
    for read in (lambda: require_inputs(s), lambda: result_maps(s), lambda: Relighter.from_session(s),
                 lambda: ExportMaps.from_session(s)):
        with pytest.raises(ResultsMismatch) as e:
            read()
        assert str(e.value).startswith(f"{file}: ") and "range.exr differs" in str(e.value)
        assert "estimate again" in str(e.value)
    assert result_maps(s, "ground_truth")        # the sphere's own ground truth is no estimation: read


def test_a_new_range_scan_or_another_rig_is_other_geometry(prov_duck: Path) -> None:
    s = Session.open(prov_duck)
    s.write_range(np.where(np.isnan(s.points), np.nan, s.points * np.float32(1.01)))
    assert check_inputs(Session.open(prov_duck)).differs == ("range.exr",)
    m = json.loads((prov_duck / "session.json").read_text())
    m["rig"]["light_intensity"] *= 2
    (prov_duck / "session.json").write_text(json.dumps(m))
    assert check_inputs(Session.open(prov_duck)).differs == ("range.exr", "the rig (session.json)")


def test_the_rig_alone_differing_is_other_geometry(prov_duck: Path) -> None:
    m = json.loads((prov_duck / "session.json").read_text())
    m["rig"]["camera_head_mm"][2] += 1.0
    (prov_duck / "session.json").write_text(json.dumps(m))
    with pytest.raises(ResultsMismatch, match=r"the rig \(session.json\) differs"):
        require_inputs(Session.open(prov_duck))


def test_a_recaptured_added_or_removed_texture_makes_the_maps_stale_not_refused(prov_duck: Path) -> None:
    s = Session.open(prov_duck)
    s.add_texture(2, s.texture(2) * np.float32(1.01))
    check = require_inputs(Session.open(prov_duck))
    assert check.state == "stale" and check.recaptured == (2,) and not check.removed and not check.added
    assert "light 2 re-captured" in check.message() and "estimation.json" in check.message()
    s.add_texture(40, s.texture(27))
    m = json.loads((prov_duck / "session.json").read_text())
    m["textures"] = [e for e in m["textures"] if e["light"] != 27]
    (prov_duck / "session.json").write_text(json.dumps(m))
    check = require_inputs(Session.open(prov_duck))
    assert (check.recaptured, check.removed, check.added) == ((2,), (27,), (40,))
    assert "light 27 removed" in check.message() and "light 40 captured" in check.message()
    assert ExportMaps.from_session(Session.open(prov_duck)).albedo.shape == (SIZE[1], SIZE[0], 3)   # still read


def test_results_without_a_record_are_read_as_before_and_not_checked(prov_copied: Path) -> None:
    p = prov_copied / "results" / "estimation.json"
    d = json.loads(p.read_text())
    del d["inputs"]
    p.write_text(json.dumps(d))
    s = Session.open(prov_copied)
    assert check_inputs(s).state == "not checked" and not check_inputs(s).recorded
    assert "albedo" in result_maps(s)
    p.unlink()                                   # maps from another tool: no estimation.json at all
    assert check_inputs(s).state == "not checked" and "albedo" in result_maps(s)


@pytest.mark.parametrize("record", ["x", {"range_sha256": "00", "rig_sha256": "1" * 64, "textures": []},
                                    {"range_sha256": "a" * 64, "rig_sha256": "b" * 64, "textures": [{"light": 2}]}])
def test_a_bad_record_is_refused_naming_estimation_json(prov_duck: Path, record: Any) -> None:
    p = prov_duck / "results" / "estimation.json"
    d = json.loads(p.read_text())
    d["inputs"] = record
    p.write_text(json.dumps(d))
    with pytest.raises(InvalidSession, match=str(p)):
        check_inputs(Session.open(prov_duck))


def test_save_as_and_a_rewritten_manifest_keep_the_results_current(prov_duck: Path, tmp_path: Path) -> None:
    copy = run(copy_job(prov_duck, tmp_path / "saved"))
    assert check_inputs(Session.open(copy)).state == "current"
    m = json.loads((copy / "session.json").read_text())
    m["rig"]["column_angles_deg"]["start"] = 0        # 0.0 written as an integer, keys reordered, indented
    (copy / "session.json").write_text(json.dumps(dict(reversed(list(m.items()))), indent=4))
    s = Session.open(copy)
    s.save_manifest()
    assert check_inputs(Session.open(copy)).state == "current"


def test_digests_are_cached_by_file_identity_and_follow_a_rewrite(tmp_path: Path, monkeypatch: Any) -> None:
    p = tmp_path / "a.bin"
    p.write_bytes(b"one")
    first = file_digest(p)
    calls = []
    real = hashlib.file_digest
    monkeypatch.setattr(hashlib, "file_digest", lambda *a: calls.append(1) or real(*a))
    assert file_digest(p) == first and not calls           # from the cache: not read again
    p.write_bytes(b"two")                                   # same size, same inode: the mtime tells
    st = p.stat()
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 1000))
    assert file_digest(p) == hashlib.sha256(b"two").hexdigest() and calls == [1]
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(InvalidSession, match="not a regular file"):
        file_digest(tmp_path / "fifo")                      # refused, never opened (it would block)


def test_a_rig_rewritten_in_another_form_is_the_same_rig(prov_duck: Path) -> None:
    """The column angles as a list instead of {start, step} (every other one written 360 degrees lower), the rig
    renamed, integers for floats and a key
    the estimation does not read: the same geometry (the digest had covered the manifest's form)."""
    m = json.loads((prov_duck / "session.json").read_text())
    spec = m["rig"]["column_angles_deg"]
    m["rig"]["column_angles_deg"] = [spec["start"] + k * spec["step"] - 360.0 * (k % 2) for k in range(m["width"])]
    m["rig"]["name"] = "renamed by another lab"
    m["rig"]["camera_head_mm"] = [int(x) if float(x).is_integer() else x for x in m["rig"]["camera_head_mm"]]
    m["rig"]["their_calibration_note"] = "re-measured 2026-12-01"
    (prov_duck / "session.json").write_text(json.dumps(m, indent=1))
    assert check_inputs(Session.open(prov_duck)).state == "current"

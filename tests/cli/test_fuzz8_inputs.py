"""fuzz8: outputs that landed on the session's own files, options no later step could take, text from a manifest."""

from __future__ import annotations

import json

import pytest

from tests.cli.test_bad_input import one_line_error


def _rename_range(session, name: str) -> bytes:
    """Move ``session``'s range to ``name`` (the manifest's paths are free); returns its bytes."""
    (session / "range.exr").rename(session / name)
    manifest = json.loads((session / "session.json").read_text())
    manifest["range"] = name
    (session / "session.json").write_text(json.dumps(manifest))
    return (session / name).read_bytes()


def test_export_never_writes_over_the_sessions_range_or_textures(session_copy, cli):
    """An OBJ's maps go beside it as ``NAME_albedo.exr``...: ``export --out DIR/scan.obj --replace`` wrote its
    albedo over a range the manifest names ``scan_albedo.exr`` (exit 0; ``info`` then refused the session)."""
    before = _rename_range(session_copy, "scan_albedo.exr")
    out = session_copy / "scan.obj"
    code, _, err = cli(["export", str(session_copy), "--format", "obj", "--out", str(out), "--replace"])
    one_line_error(code, err, "--out", str(out), "scan_albedo.exr", "own images", command="export")
    assert (session_copy / "scan_albedo.exr").read_bytes() == before
    assert not out.exists()


@pytest.mark.parametrize("folder", ["results", "ground_truth", "textures"])
def test_export_never_writes_into_the_sessions_own_folders(session_copy, cli, folder):
    """``export --out DIR/results/m.obj`` wrote 14 files into results/ (``render`` refuses that folder), and the
    next ``estimate`` then refused the session, as results/ held files that are not the estimation's."""
    out = session_copy / folder / "m.ply"
    before = sorted(p.name for p in (session_copy / folder).iterdir())
    code, _, err = cli(["export", str(session_copy), "--format", "ply", "--out", str(out)])
    one_line_error(code, err, "--out", str(out), f"{folder}/ holds the session's own", command="export")
    assert sorted(p.name for p in (session_copy / folder).iterdir()) == before
    inside = session_copy / "export" / "m.ply"        # a folder of the user's inside the session is fine
    assert cli(["export", str(session_copy), "--format", "ply", "--out", str(inside)]).code == 0
    assert inside.is_file()

"""fuzz12: names a writer's clean-up takes for a crashed writer's leftovers (``.tmp-*``, ``.old-*``).

Every writer removes ``.tmp-*`` files and ``.old-*`` folders from the session, ``textures/`` and ``cache/``
(a crashed writer's).  A manifest listing another lab's ``textures/.tmp-light_05.exr`` lost that capture to
the next ``estimate`` (the session then refused as missing an image), and ``render --out DIR/.tmp-mine.png``
or ``export --out DIR/.old-results-1/e.obj`` wrote the user's files where the next writer deletes them.
"""

from __future__ import annotations

import json

import pytest

from tests.cli.test_bad_input import one_line_error


def test_a_listed_image_of_a_temporarys_name_survives_the_next_writer(session_copy, cli):
    m = json.loads((session_copy / "session.json").read_text())
    entry = next(e for e in m["textures"] if e["light"] == 5)
    (session_copy / entry["file"]).rename(session_copy / "textures" / ".tmp-light_05.exr")
    entry["file"] = "textures/.tmp-light_05.exr"
    (session_copy / ".old-scan-1").mkdir()
    (session_copy / "range.exr").rename(session_copy / ".old-scan-1" / "range.exr")
    m["range"] = ".old-scan-1/range.exr"
    (session_copy / "session.json").write_text(json.dumps(m))
    (session_copy / "textures" / ".tmp-light_07.exr.abcd").write_bytes(b"a crashed write")    # unlisted: removed
    ran = cli(["estimate", str(session_copy), "--results", "again"])
    assert ran.code == 0, ran.err
    assert (session_copy / "textures" / ".tmp-light_05.exr").is_file()
    assert (session_copy / ".old-scan-1" / "range.exr").is_file()
    assert not (session_copy / "textures" / ".tmp-light_07.exr.abcd").exists()
    assert cli(["info", str(session_copy)]).code == 0


@pytest.mark.parametrize("argv, name", [
    (["render", "{s}", "--light", "0,0,200", "--size", "16x16", "--out", "{s}/.tmp-mine.png"], ".tmp-mine.png"),
    (["export", "{s}", "--format", "ply", "--out", "{s}/.old-results-1/e.ply"], ".old-results-1"),
    (["export", "{s}", "--format", "ply", "--out", "{s}/.tmp-exports/e.ply"], ".tmp-exports"),
])
def test_an_output_named_as_a_writers_leftover_in_the_session_is_refused(session_copy, cli, argv, name):
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    code, _, err = cli([a.format(s=session_copy) for a in argv])
    one_line_error(code, err, "--out", name, "next writer removes", command=argv[0])
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before


def test_such_a_name_outside_a_session_is_written(session_copy, tmp_path, cli):
    ran = cli(["render", str(session_copy), "--light", "0,0,200", "--size", "16x16",
               "--out", str(tmp_path / ".tmp-mine.png")])
    assert ran.code == 0, ran.err
    assert (tmp_path / ".tmp-mine.png").is_file()


@pytest.mark.parametrize("where", ["results/new/e.ply", "textures/x/e.ply"])
def test_a_refused_export_leaves_no_folder_it_would_have_made(session_copy, cli, where):
    """The export made its --out folder before it refused it: ``results/new/`` then made the next estimate
    refuse the results folder (``new`` is not a file of the estimation) until the user removed it."""
    code, _, err = cli(["export", str(session_copy), "--format", "ply", "--out", str(session_copy / where)])
    one_line_error(code, err, "--out", command="export")
    assert not (session_copy / where).parent.exists()
    assert cli(["estimate", str(session_copy)]).code == 0


def test_a_failed_export_removes_the_folders_it_made(session_copy, tmp_path, cli, monkeypatch):
    """The disk fills while the PLY is written: the export leaves none of its files, nor the three folders
    it made for --out (a folder above them that was there stays)."""
    from reflectscan.commands import export

    def full_disk(model, target):
        raise OSError(28, "No space left on device", str(target))

    monkeypatch.setitem(export.WRITERS, "ply", full_disk)
    out = tmp_path / "a" / "b" / "c" / "e.ply"
    code, _, err = cli(["export", str(session_copy), "--format", "ply", "--out", str(out)])
    one_line_error(code, err, str(out), "No space left", command="export")
    assert not (tmp_path / "a").exists() and tmp_path.is_dir()

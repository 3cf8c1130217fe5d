"""fuzz11: numbers typed in other scripts' digits, lists that name an item twice, a view angle past any meaning,
sizes beyond the memory, a render racing an estimate, results named as the session's own files.

Python's ``int`` and ``float`` read Arabic-Indic and full-width digits and underscores: ``--th1 ٣٠`` selected
with 30 degrees and ``--size ８x８`` rendered 8 x 8 (exit 0), numbers no JSON file, rig or other tool takes.
``--lights 0,5,0`` captured two lights and ``report --objects sphere,sphere`` reported the sphere twice;
``render --view 1e300`` turned the object by whatever the float's rounding left (exit 0).
"""

from __future__ import annotations

import pytest

from core.textlist import integer, number
from tests.cli.test_bad_input import one_line_error

RENDER = ["--light", "0,0,200", "--size", "16x16"]


@pytest.mark.parametrize("argv, named", [
    (["select", "{s}", "--th1", "\u0663\u0660"], "--th1"),                      # ٣٠
    (["estimate", "{s}", "--normal-window", "\u0665"], "--normal-window"),      # ٥
    (["estimate", "{s}", "--th2", "1_0"], "--th2"),
    (["residuals", "{s}", "--angle-samples", "\uff18"], "--angle-samples"),      # full-width 8
    (["render", "{s}", "--light", "\u0661,\u0662,\u0663\u0660\u0660", "--out", "{o}/r.png"], "--light"),
    (["render", "{s}", *RENDER, "--view", "\u0669\u0660", "--out", "{o}/r.png"], "--view"),
    (["render", "{s}", *RENDER, "--view", "1e300", "--out", "{o}/r.png"], "--view"),
    (["render", "{s}", "--light", "0,0,200", "--size", "\uff18x\uff18", "--out", "{o}/r.png"], "--size"),
    (["render", "{s}", *RENDER, "--exposure", "\u0661", "--out", "{o}/r.png"], "--exposure"),
    (["compare", "{s}", "results", "ground_truth", "--scale", "\u0662"], "--scale"),
    (["simulate", "sphere", "--out", "{o}/n", "--size", "16x8", "--seed", "1_0"], "--seed"),
    (["simulate", "sphere", "--out", "{o}/n", "--size", "16x8", "--quantize", "\u0668"], "--quantize"),
    (["simulate", "sphere", "--out", "{o}/n", "--size", "16x8", "--lights", "\u0660"], "--lights"),
    (["simulate", "sphere", "--out", "{o}/n", "--size", "16x8", "--lights", "0,5,0"], "--lights"),
    (["scan", "--scanner", "sim:sphere", "--out", "{o}/n", "--size", "16x8", "--lights", "3, 3"], "--lights"),
    (["scan", "--scanner", "sim:sphere", "--out", "{o}/n", "--size", "16x8", "--lights", "0",
      "--faults", "corrupt@\u0661"], "corrupt@"),
    (["report", "--out", "{o}/n", "--size", "16x8", "--no-sweep", "--objects", "sphere,sphere"], "--objects"),
])
def test_a_number_in_other_digits_a_repeated_item_or_a_view_past_meaning_is_refused(session_copy, tmp_path, cli,
                                                                                    argv, named):
    before = sorted(p.relative_to(session_copy) for p in session_copy.rglob("*"))
    code, _, err = cli([a.format(s=session_copy, o=tmp_path) for a in argv])
    one_line_error(code, err, named)
    assert sorted(p.relative_to(session_copy) for p in session_copy.rglob("*")) == before
    assert not (tmp_path / "n").exists() and not (tmp_path / "r.png").exists()


def test_numbers_in_ascii_digits_read_as_before(session_copy, tmp_path, cli):
    for view in ("-90", "+450", " 3.6e2 ", "999999"):
        code, _, err = cli(["render", str(session_copy), "--light", "+0, -0.0, 2e2", "--size", " 16 x 16 ",
                            "--view", view, "--out", str(tmp_path / "r.png"), "--replace"])
        assert code == 0, err


@pytest.mark.parametrize("text, as_integer, as_number", [
    ("3", 3, 3.0), (" -3 ", -3, -3.0), ("+3", 3, 3.0), ("3.", None, 3.0), (".5", None, 0.5), ("1E-5", None, 1e-5),
    ("nan", None, "nan"), ("-Infinity", None, float("-inf")), ("\u0663", None, None), ("1_0", None, None),
    ("0x10", None, None), ("1e", None, None), (".", None, None), ("", None, None), ("\uff11", None, None),
])
def test_the_one_grammar_of_typed_numbers(text, as_integer, as_number):
    for parse, want in ((integer, as_integer), (number, as_number)):
        if want is None:
            with pytest.raises(ValueError):
                parse(text)
        elif want == "nan":
            assert parse(text) != parse(text)
        else:
            assert parse(text) == want


@pytest.mark.parametrize("argv", [
    ["render", "{s}", "--light", "0,0,200", "--size", "4096x4096", "--out", "{o}/r.png"],
    ["simulate", "sphere", "--out", "{o}/n", "--size", "4096x2048", "--lights", "0"],
    ["scan", "--scanner", "sim:sphere", "--out", "{o}/n", "--size", "4096x2048", "--lights", "0"],
    ["report", "--out", "{o}/n", "--objects", "sphere", "--no-sweep", "--size", "4096x2048"],
])
def test_a_size_the_memory_cannot_hold_is_refused_before_the_work(session_copy, tmp_path, cli, monkeypatch, argv):
    """``render --size 8192x8192`` grew to 18 GB in 7 minutes (the machine has 23): the out-of-memory killer
    would have ended it without a word.  Here 2 GB are available; 4096 x 4096 needs about 5.7 GB."""
    from reflectscan import options
    monkeypatch.setattr(options, "available_memory", lambda: 2_000_000_000)
    code, _, err = cli([a.format(s=session_copy, o=tmp_path) for a in argv])
    line = one_line_error(code, err, "--size 4096x")
    assert "GB of memory and 2.0 GB are available" in line
    assert not (tmp_path / "n").exists() and not (tmp_path / "r.png").exists()
    code, _, err = cli([a.format(s=session_copy, o=tmp_path).replace("4096x", "16x").replace("x4096", "x16")
                        .replace("x2048", "x8") for a in argv])
    assert code == 0, err


def test_the_memory_available_is_read_from_the_kernel():
    from reflectscan.options import available_memory
    free = available_memory()
    assert free is not None and 1e7 < free < 1e15


def test_a_render_that_races_a_new_estimate_is_refused_not_mixed(session_copy, tmp_path, cli, monkeypatch):
    """Only export checked that its three maps came from one results folder: render read albedo.exr, built the
    geometry (seconds), then read specular.exr and roughness.exr, from whatever folder an estimate had published
    meanwhile (exit 0, the old albedo with the new lobe).  The check is shared now (``read_together``)."""
    from tests.cli.test_fuzz7_inputs import publish_after_the_albedo
    publish_after_the_albedo(monkeypatch, tmp_path)
    out = tmp_path / "r.png"
    code, _, err = cli(["render", str(session_copy), *RENDER, "--out", str(out)])
    one_line_error(code, err, str(session_copy / "results"), "replaced while it was read", command="render")
    assert not out.exists()


@pytest.mark.parametrize("name", ["selection.json", "session.json", "range.exr"])
def test_a_results_folder_may_not_take_a_name_the_session_format_gives_its_own_files(session_copy, cli, name):
    """``estimate --results selection.json`` before any selection made a folder of that name: select then
    refused to write the selection ('is a folder, not a file') and info refused the session, for good."""
    (session_copy / "selection.json").unlink(missing_ok=True)
    if name == "range.exr":
        (session_copy / "range.exr").rename(session_copy / "scan.exr")
        manifest = (session_copy / "session.json").read_text()
        (session_copy / "session.json").write_text(manifest.replace('"range.exr"', '"scan.exr"'))
    code, _, err = cli(["estimate", str(session_copy), "--results", name])
    one_line_error(code, err, name, "not allowed", command="estimate")
    assert not (session_copy / name).is_dir()


@pytest.mark.parametrize("recorded", [[1], "x", 5])
def test_resume_refuses_a_scanner_record_that_is_no_object(tmp_path, cli, recorded):
    """A manifest's ``scanner`` of another type than an object was not compared at all: the scan resumed with
    any scanner, exit 0."""
    import json
    scan = ["scan", "--scanner", "sim:sphere", "--size", "16x8", "--out", str(tmp_path / "s")]
    assert cli([*scan, "--lights", "0"])[0] == 0
    m = json.loads((tmp_path / "s" / "session.json").read_text())
    m["scanner"] = recorded
    (tmp_path / "s" / "session.json").write_text(json.dumps(m))
    code, _, err = cli([*scan, "--lights", "0,5", "--resume"])
    one_line_error(code, err, "session.json", "'scanner' must be a JSON object", command="scan")
    assert sorted(p.name for p in (tmp_path / "s" / "textures").iterdir()) == ["light_00.exr"]

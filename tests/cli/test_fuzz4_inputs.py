"""fuzz4: bad input found by fuzzing the readers once more; each ends in one line naming the culprit, exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from core.errors import InvalidSession
from core.estimation.inspect import estimation_settings
from core.relight import method_folders
from core.session import Session
from tests.cli.conftest import simulated_and_estimated
from tests.cli.test_bad_input import one_line_error

# ------------------------------------------------------- results/estimation.json
#: (estimation.json text, what the one line says, whether info refuses it: since fuzz5 info checks the values of
#: thresholds and normal window as the pixel inspector does, so it refuses every one)
BAD_SUMMARIES = [
    ('{"thresholds": {"th1_deg": "x"}}', "thresholds must be numbers", True),           # was ValueError
    ('{"normal_window": 4}', "normal window must be an odd number", True),              # was ValueError
    ('{"normal_window": 100000}', "normal window must be an odd number", True),
    ('{"thresholds": {"th1_deg": NaN}}', "NaN is not valid JSON", True),                # json.loads took NaN
    ('{"thresholds": [1]}', "'thresholds' must be an object", True),                    # was silently ignored
    ('{"method": 5}', "'method' must be a string", True),
    ("[" * 100000 + "]" * 100000, "nested too deeply", True),                           # was RecursionError
    ("1" * 5000, "beyond the range of a 64-bit float", True),                           # was ValueError
    ('{"a": 1, "a": 2}', "key 'a' appears twice", True),
    ("{", "not valid JSON", True),
]


@pytest.mark.parametrize("text, says, info_refuses", BAD_SUMMARIES)
def test_a_bad_estimation_summary_is_one_line_naming_it(session_copy, cli, text, says, info_refuses):
    """estimation.json was read with plain json.loads by the pixel inspector and the relight panel (NaN and
    duplicate keys accepted; a string threshold, a bad normal window or deep nesting raised ValueError or
    RecursionError without naming the file) and not at all by info."""
    summary = session_copy / "results" / "estimation.json"
    summary.write_text(text)
    code, _, err = cli(["info", str(session_copy)])
    if info_refuses:
        one_line_error(code, err, str(summary), says, command="info")
    else:
        assert code == 0, err
    with pytest.raises(InvalidSession, match=says) as e:
        estimation_settings(Session.open(session_copy), "results")
    assert e.value.path == summary
    assert method_folders(Session.open(session_copy))["results"] == ""   # no method to show, no exception


def test_a_good_estimation_summary_still_reads(session_copy):
    s = Session.open(session_copy)
    assert estimation_settings(s, "results")["normal_window"] == 5
    assert method_folders(s)["results"] == "refined"


# ------------------------------------------------------- cache/formfactors.npz
@pytest.fixture(scope="module")
def fold_once(tmp_path_factory):
    """A small matte fold (its faces see each other: the form factors are not empty), estimated once."""
    return simulated_and_estimated(tmp_path_factory, "vfold-matte")


def _tamper(z: dict, how: str) -> None:
    n = int(z["shape"][0])
    if how == "indptr-past-end":
        z["indptr"] = z["indptr"].copy()
        z["indptr"][1:] = len(z["indices"]) + 10**6
    elif how == "index-outside":
        z["back_indices"] = z["back_indices"].copy()
        z["back_indices"][0] = n + 5
    elif how == "negative-index":
        z["indices"] = z["indices"].copy()
        z["indices"][0] = -1
    elif how == "nan-factor":
        z["data"] = z["data"].copy()
        z["data"][0] = np.nan
    elif how == "short-own":
        z["own"] = z["own"][:-1]
    elif how == "text-data":
        z["data"] = np.array(["x"] * len(z["data"]))


@pytest.mark.parametrize("how", ["indptr-past-end", "index-outside", "negative-index", "nan-factor", "short-own",
                                 "text-data"])
def test_a_well_formed_cache_file_with_malformed_matrices_is_rebuilt(fold_once, tmp_path, cli_process, how):
    """fuzz4: the cache's arrays were handed to scipy unchecked once the key matched: an ``indptr`` past the
    end of ``indices`` (an intact zip, its CRC fine) made ``estimate`` die of a segmentation fault (exit
    -11, no message), an index outside the matrix or a NaN factor went into the radiosity.  Now the file is
    damaged: rebuilt with a note, and the results are those of a fresh cache."""
    folder = Path(shutil.copytree(fold_once, tmp_path / "fold"))
    cache = folder / "cache" / "formfactors.npz"
    good = cache.read_bytes()
    z = dict(np.load(cache, allow_pickle=False))
    assert len(z["data"]) > 0 and len(z["back_data"]) > 0
    _tamper(z, how)
    np.savez(cache, **z)
    code, _, err = cli_process("estimate", str(folder), "--results", "again")
    assert code == 0, err
    assert f"note: {cache}: damaged cache file, rebuilt" in err
    assert cache.read_bytes() == good
    s = Session.open(folder)
    np.testing.assert_array_equal(s.maps("again").albedo, s.maps("results").albedo)


# ------------------------------------------------------- scan --out
def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("name, lights", [("range.exr", "0"), ("selection.json", "auto")])
def test_scan_never_writes_over_a_users_file_in_its_folder(tmp_path, cli, name, lights):
    """fuzz4: ``scan --out`` into a folder of the user's without a manifest wrote its range over the user's
    ``range.exr`` (another scan's, say) and its selection over a ``selection.json``; now refused, naming the
    file, before the devices move, and the folder is left as it was."""
    folder = tmp_path / "mine"
    (folder / "textures").mkdir(parents=True)
    (folder / name).write_bytes(b"the user's own file")
    (folder / "textures" / "light_00.exr").write_bytes(b"another user's file")
    before = _tree(folder)
    code, _, err = cli(["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", lights,
                        "--out", str(folder)])
    one_line_error(code, err, str(folder / name), "would write over it", command="scan")
    assert _tree(folder) == before
    assert sorted(p.name for p in folder.iterdir()) == sorted([name, "textures"])


def test_scan_into_a_folder_with_other_files_still_works(tmp_path, cli):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("the user's notes")
    code, _, err = cli(["scan", "--scanner", "sim:sphere", "--size", "16x8", "--lights", "0", "--out", str(folder)])
    assert code == 0, err
    assert (folder / "notes.txt").read_text() == "the user's notes" and Session.open(folder).lights == [0]


# ------------------------------------------------------- report --reference
def test_a_reference_with_a_dangling_or_looping_link_is_reported(session_copy, tmp_path, cli):
    """fuzz4: the report copied a reference folder whole (links followed): a dangling link or a link loop
    beside the session's files (anything else in the folder is no part of the session) ended the report
    with a Python list of copy errors on one line, exit 2.  Such links are left out of the copy now."""
    shutil.rmtree(session_copy / "results")
    (session_copy / "old-notes").symlink_to("/nonexistent/notes.txt")
    (session_copy / "loop").symlink_to("loop")
    out = tmp_path / "report"
    code, _, err = cli(["report", "--objects", "", "--reference", str(session_copy), "--out", str(out), "--no-sweep"])
    assert code == 0, err
    copied = out / "sessions" / f"ref-{session_copy.name}"
    assert Session.open(copied).lights == [0, 5, 20, 33, 40]
    assert not any(p.is_symlink() for p in copied.rglob("*"))
    assert (session_copy / "loop").is_symlink() and (session_copy / "old-notes").is_symlink()   # the source kept


# ------------------------------------------------------- estimate over a results folder
@pytest.mark.parametrize("extra", ["notes.txt", "model.obj", "preview/mine.png"])
def test_estimate_never_deletes_a_users_file_in_its_results_folder(session_copy, cli, extra):
    """fuzz4: new results replace their folder as a whole: a user's notes or an export written into
    results/ (``export --out DIR/results/model.obj``) were deleted without a word by the next estimate.
    Now refused naming the file, and the folder is left as it was."""
    (session_copy / "results" / extra).write_text("the user's own file")
    before = _tree(session_copy / "results")
    code, _, err = cli(["estimate", str(session_copy)])
    one_line_error(code, err, str(session_copy / "results" / extra), "--results", command="estimate")
    assert _tree(session_copy / "results") == before
    (session_copy / "results" / extra).unlink()
    code, _, err = cli(["estimate", str(session_copy)])       # the estimation's own files are replaced
    assert code == 0, err


def test_estimate_again_after_residuals_replaces_them(session_copy, cli):
    """The residuals command writes results/residuals/ and residuals.json beside the maps: they are the
    estimation's own (refused as a user's files at first, so estimate, residuals, estimate failed)."""
    assert cli(["residuals", str(session_copy)])[0] == 0
    assert (session_copy / "results" / "residuals.json").is_file()
    code, _, err = cli(["estimate", str(session_copy)])
    assert code == 0, err
    assert not (session_copy / "results" / "residuals.json").exists()

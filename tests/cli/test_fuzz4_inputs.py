"""fuzz4: bad input found by fuzzing the readers once more; each ends in one line naming the culprit, exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from core.errors import InvalidSession
from core.estimation.inspect import estimation_settings
from core.relight import method_folders
from core.session import Session
from reflectscan.cli import main
from tests.cli.test_bad_input import one_line_error


@pytest.fixture(scope="module")
def estimated_once(tmp_path_factory):
    """A small simulated sphere with its results (built once; tests copy it)."""
    out = tmp_path_factory.mktemp("fuzz4") / "sphere"
    assert main(["simulate", "sphere", "--out", str(out), "--size", "32x16", "--lights", "0,5,20,33,40"]) == 0
    assert main(["estimate", str(out)]) == 0
    return out


@pytest.fixture
def session_copy(estimated_once, tmp_path) -> Path:
    return Path(shutil.copytree(estimated_once, tmp_path / "sphere", symlinks=True))


# ------------------------------------------------------- results/estimation.json
#: (estimation.json text, what the one line says, whether info refuses it: info checks JSON and types, the values
#: of thresholds and normal window are refused by the pixel inspector that uses them)
BAD_SUMMARIES = [
    ('{"thresholds": {"th1_deg": "x"}}', "thresholds must be numbers", False),          # was ValueError
    ('{"normal_window": 4}', "normal window must be an odd number", False),             # was ValueError
    ('{"normal_window": 100000}', "normal window must be an odd number", False),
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

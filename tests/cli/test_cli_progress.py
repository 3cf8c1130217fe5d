"""The command line's progress: a rich bar on a terminal, plain lines in a log."""

from __future__ import annotations

import io

from core.progress import Progress
from reflectscan.progress import run_with_progress


def _job():
    for i in range(4):
        yield Progress("form factors", i + 1, 4)
    yield Progress("diffuse", 1, 1)
    return "done"


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_one_plain_line_per_stage_and_the_result_comes_back():
    log = io.StringIO()
    assert run_with_progress(_job(), log) == "done"
    lines = log.getvalue().splitlines()
    assert lines[0] == "form factors: 1/4 (25%)"
    assert "form factors: 4/4 (100%)" in lines and lines[-1] == "diffuse: 1/1 (100%)"
    assert all("\r" not in line and "\x1b" not in line for line in lines)


def test_a_terminal_gets_a_bar_per_stage_with_counts():
    term = _Terminal()
    assert run_with_progress(_job(), term) == "done"
    out = term.getvalue()
    assert "form factors" in out and "diffuse" in out
    assert "4/4" in out and "1/1" in out

"""Jobs as generators: run, relay and the partial results a stage hands on."""

from __future__ import annotations

import pytest

from core.errors import Cancelled
from core.progress import Progress, only_progress, relay, run


def _job(n: int, log: list[str]):
    try:
        for i in range(n):
            yield Progress("count", i + 1, n)
            yield f"item {i}"
        return n * 10
    finally:
        log.append("closed")


def test_relay_translates_filters_and_returns_the_result():
    log: list[str] = []

    def outer():
        value = yield from relay(_job(3, log), only_progress)
        return value + 1

    seen: list[Progress] = []
    assert run(outer(), seen.append) == 31
    assert [(p.stage, p.done, p.total) for p in seen] == [("count", 1, 3), ("count", 2, 3), ("count", 3, 3)]
    assert log == ["closed"]
    renamed = list(relay(_job(2, []),
                         lambda p: Progress("other", p.done, p.total) if isinstance(p, Progress) else None))
    assert [p.stage for p in renamed] == ["other", "other"]


def test_closing_a_relay_closes_the_inner_job():
    log: list[str] = []
    outer = relay(_job(5, log))
    next(outer)
    outer.close()
    assert log == ["closed"]


def test_run_cancels_between_steps_and_closes_the_job():
    log: list[str] = []
    with pytest.raises(Cancelled):
        run(_job(5, log), should_stop=lambda: True)
    assert log == ["closed"]


def test_partial_results_do_not_change_equality():
    a = Progress("diffuse", 1, 1, partial={"albedo": [1.0]})
    assert a == Progress("diffuse", 1, 1)
    assert a.partial == {"albedo": [1.0]} and a.fraction == 1.0

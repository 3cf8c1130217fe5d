"""Jobs as generators: run, relay and the partial results a stage hands on."""

from __future__ import annotations

import time

import pytest

from core.errors import Cancelled
from core.progress import Ahead, Progress, only_progress, relay, run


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


def _slow_job(n: int, log: list[str], step_s: float = 0.01):
    try:
        for i in range(n):
            time.sleep(step_s)
            log.append(f"step {i}")
            yield Progress("slow", i + 1, n)
        return n
    finally:
        log.append("closed")


def test_a_job_run_ahead_returns_its_result_and_its_progress_in_order():
    log: list[str] = []
    ahead = Ahead(_slow_job(5, log))
    time.sleep(0.2)                                  # it runs meanwhile, with nobody asking
    assert "step 4" in log
    seen: list[Progress] = []
    assert run(ahead.join(), seen.append) == 5
    assert log[-1] == "closed"
    assert [p.done for p in seen] == sorted({p.done for p in seen}) and seen[-1].done == 5


def test_a_job_run_ahead_hands_its_error_to_the_joining_thread():
    def bad():
        yield Progress("bad", 0, 1)
        raise ValueError("no such light")

    with pytest.raises(ValueError, match="no such light"):
        run(Ahead(bad()).join())


def test_stopping_or_closing_the_join_closes_a_job_run_ahead_at_its_next_step():
    log: list[str] = []
    ahead = Ahead(_slow_job(1000, log))
    time.sleep(0.05)
    ahead.stop()
    n = len(log)
    assert log[-1] == "closed" and n < 100
    time.sleep(0.05)
    assert len(log) == n                             # nothing ran after the stop

    log2: list[str] = []
    join = Ahead(_slow_job(1000, log2)).join()
    next(join)
    join.close()                                     # a cancel of the job that waited for it
    assert log2[-1] == "closed" and len(log2) < 100

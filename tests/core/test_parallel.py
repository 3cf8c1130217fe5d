"""The one thread-count policy of the numeric stages."""

from __future__ import annotations

import os
import time

from core import parallel


def test_thread_count_follows_the_cores_this_process_may_use(monkeypatch):
    monkeypatch.delenv("REFLECTSCAN_THREADS", raising=False)
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: {0, 3, 5})
    assert parallel.thread_count() == 3
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: set(range(64)))
    assert parallel.thread_count() == parallel.MAX_THREADS


def test_the_environment_sets_the_count_and_bad_values_are_ignored(monkeypatch):
    monkeypatch.setattr(parallel.os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setenv("REFLECTSCAN_THREADS", "1")
    assert parallel.thread_count() == 1
    monkeypatch.setenv("REFLECTSCAN_THREADS", "12")
    assert parallel.thread_count() == 12
    for bad in ("0", "-3", "two", "", "\u00b2", "\u0663", "1_0"):   # '²' and '٣' pass str.isdigit
        monkeypatch.setenv("REFLECTSCAN_THREADS", bad)
        assert parallel.thread_count() == 2
    monkeypatch.setenv("REFLECTSCAN_THREADS", "9" * 30)
    assert parallel.thread_count() == parallel.MAX_ASKED_THREADS


def test_without_affinity_the_cpu_count_is_used(monkeypatch):
    monkeypatch.delenv("REFLECTSCAN_THREADS", raising=False)
    monkeypatch.delattr(parallel.os, "sched_getaffinity")
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: None)
    assert parallel.available_cores() == 1
    assert os.cpu_count() is None


def test_ordered_map_keeps_the_order_and_runs_ahead_of_a_slow_item():
    started: list[int] = []

    def fn(i: int) -> int:
        started.append(i)
        if i == 0:
            time.sleep(0.3)                          # the head of the queue is slow
        return i * i

    out = parallel.ordered_map(fn, range(12), threads=2, ahead=8)
    assert next(out) == 0
    assert len(started) >= 9                         # the other thread went on meanwhile
    assert list(out) == [i * i for i in range(1, 12)]


def test_closing_ordered_map_early_waits_only_for_the_calls_running():
    done: list[int] = []

    def fn(i: int) -> int:
        time.sleep(0.02)
        done.append(i)
        return i

    out = parallel.ordered_map(fn, range(200), threads=2, ahead=4)
    assert next(out) == 0
    out.close()
    assert len(done) <= 7

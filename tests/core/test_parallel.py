"""The one thread-count policy of the numeric stages."""

from __future__ import annotations

import os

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
    for bad in ("0", "-3", "two", ""):
        monkeypatch.setenv("REFLECTSCAN_THREADS", bad)
        assert parallel.thread_count() == 2


def test_without_affinity_the_cpu_count_is_used(monkeypatch):
    monkeypatch.delenv("REFLECTSCAN_THREADS", raising=False)
    monkeypatch.delattr(parallel.os, "sched_getaffinity")
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: None)
    assert parallel.available_cores() == 1
    assert os.cpu_count() is None

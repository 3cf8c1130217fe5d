"""The window's job runner (app/jobs.py): order, threads, cancel, and a flood of items."""

from __future__ import annotations

import threading
import time

import pytest
from PySide6.QtCore import QThreadPool

from core.errors import Cancelled
from core.progress import Progress

pytestmark = pytest.mark.gui

TIMEOUT = 10000


def _counting(n: int, pause_s: float = 0.0, gate: threading.Event | None = None):
    for i in range(n):
        if gate is not None:
            gate.wait(5)
        yield Progress("counting", i, n)
        yield i
        time.sleep(pause_s)
    return n


def test_items_then_result_then_end_in_the_gui_thread(qtbot, jobs_notifier):
    """Yielded items in order, the result, then running(False), each called in the GUI thread; the
    job's thread is a plain Python thread, none of Qt's pool (no worker ever emits a Qt signal)."""
    jobs, _ = jobs_notifier
    main = threading.get_ident()
    seen: list = []
    threads: set = set()
    progress: list = []
    jobs.progress.connect(lambda kind, stage, done, total: progress.append((kind, done)))
    gate = threading.Event()

    def note(kind):
        return lambda v: (seen.append((kind, v)), threads.add(threading.get_ident()))
    with qtbot.waitSignal(jobs.running, check_params_cb=lambda kind, on: not on, timeout=TIMEOUT):
        run = jobs.start("count", _counting, 50, gate=gate, on_item=note("item"), on_result=note("result"))
        assert run is not None and jobs.busy("count")
        assert run.thread.name == "job-count" and run.thread.is_alive()
        assert QThreadPool.globalInstance().activeThreadCount() == 0
        gate.set()
    assert seen == [("item", i) for i in range(50)] + [("result", 50)]
    assert threads == {main}
    assert progress == [("count", i) for i in range(50)]
    assert not jobs.busy() and not run.thread.is_alive()


def test_an_error_and_a_cancel_reach_on_error(qtbot, jobs_notifier):
    jobs, _ = jobs_notifier
    errors: list = []

    def failing():
        yield Progress("x", 0, 1)
        raise ValueError("bad range")
    with qtbot.waitSignal(jobs.running, check_params_cb=lambda kind, on: not on, timeout=TIMEOUT):
        jobs.start("fail", failing, on_error=errors.append, on_result=lambda v: errors.append("result"))
    assert len(errors) == 1 and isinstance(errors[0], ValueError)
    with qtbot.waitSignal(jobs.running, check_params_cb=lambda kind, on: not on, timeout=TIMEOUT):
        jobs.start("slow", _counting, 10000, 0.001, on_error=errors.append)
        qtbot.wait(50)
        jobs.cancel("slow")
    assert isinstance(errors[1], Cancelled)


def test_a_flood_of_items_is_taken_in_slices(qtbot, jobs_notifier):
    """A job that yields far faster than its view takes the items: one drain stops after its budget
    (the window gets its turn), the next ones take the rest, in order."""
    jobs, _ = jobs_notifier
    got: list = []
    done = threading.Event()

    def flood():
        yield from range(2000)
        done.set()
    jobs._timer.setInterval(60000)                  # drained by hand below
    jobs.start("flood", flood, on_item=lambda v: (got.append(v), time.sleep(0.001)))
    assert done.wait(10)
    jobs.drain()
    assert 0 < len(got) < 500                       # about 40 of the 1 ms items
    while jobs.busy("flood"):
        jobs.drain()
    assert got == list(range(2000))


def test_shutdown_waits_for_the_thread_and_starts_nothing(qtbot, jobs_notifier):
    jobs, _ = jobs_notifier
    run = jobs.start("slow", _counting, 100000, 0.001)
    assert jobs.shutdown(5000)
    assert not run.thread.is_alive()
    assert jobs.start("again", _counting, 1) is None


def test_two_jobs_are_drained_in_turn(qtbot, jobs_notifier):
    """A job flooding its queue does not keep another's items waiting: one drain takes from both."""
    jobs, _ = jobs_notifier
    got: list = []
    done = [threading.Event(), threading.Event()]

    def flood(tag, ev):
        for i in range(1000):
            yield (tag, i)
        ev.set()
    jobs._timer.setInterval(60000)                  # drained by hand below
    slow = lambda v: (got.append(v), time.sleep(0.001))   # noqa: E731
    jobs.start("a", flood, "a", done[0], on_item=slow)
    jobs.start("b", flood, "b", done[1], on_item=slow)
    assert done[0].wait(10) and done[1].wait(10)
    jobs.drain()
    tags = [t for t, _ in got]
    assert 0 < tags.count("a") < 1000 and abs(tags.count("a") - tags.count("b")) <= 1
    while jobs.busy():
        jobs.drain()
    assert [v for v in got if v[0] == "b"] == [("b", i) for i in range(1000)]

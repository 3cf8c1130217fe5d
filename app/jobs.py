"""Long jobs off the GUI thread: a plain Python thread per job, drained by a timer of the GUI thread.

A job is a generator yielding :class:`core.progress.Progress` (and other items a view wants,
such as range columns or selection steps) and returning its result, as everywhere in ``core``.
:class:`Jobs` runs one job per *kind* (``"range"``, ``"capture"``, ``"selection"``, ...) in a
``threading.Thread`` that only puts what the job yields, returns or raises on a queue; a
``QTimer`` of the GUI thread drains the queues and calls the views.  So no worker thread ever
calls into Qt: an emit from a worker holds a Qt mutex while it waits for the GIL, and the GUI
thread, destroying a garbage-collected widget under the GIL, waits for that mutex (PySide's
deadlock).  Errors go to the :class:`app.notify.Notifier`.  After :meth:`Jobs.shutdown` (the
window's ``closeEvent``) no job starts and items still in flight are dropped.  docs/gui.md, "Threads".
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

from PySide6.QtCore import QObject, QTimer, Signal

from core.errors import Cancelled
from core.progress import Progress

log = logging.getLogger("reflectscan.app")

#: kinds of jobs that only compute what a view shows (no device, no session file written): they do not
#: keep a scan, a capture or a homing from starting (``inspect``, the pixel inspector's classification after
#: every open, greyed Home, Range, Move and Save as for seconds)
VIEW_KINDS = frozenset({"relight_model", "interreflection", "range_mesh", "maps", "texture",
                        "export_check", "inspect"})

#: how often the GUI thread takes what the running jobs produced, and for how long at most, ms
DRAIN_MS = 15
DRAIN_BUDGET_MS = 40


def cancellable(job: Generator[Any, Any, Any], stop: threading.Event) -> Generator[Any, None, Any]:
    """Drive ``job``, yielding what it yields; after ``stop`` is set, close it and raise Cancelled.

    Closing the generator runs its ``finally`` blocks (the acquisition aborts
    the scanner and stops the mover there), so a cancel leaves no device busy.
    """
    while True:
        try:
            item = next(job)
        except StopIteration as done:
            return done.value
        yield item
        if stop.is_set():
            job.close()
            raise Cancelled("stopped by the operator")


@dataclass(eq=False)
class JobRun:
    """One running job: its thread, its stop request and what it produced for the GUI thread.

    ``events`` holds ``("item", value)``, then ``("result", value)`` or ``("error", exception)``,
    then ``("end", None)``, in that order.
    """

    kind: str
    stop: threading.Event
    on_item: Callable[[Any], None] | None
    on_result: Callable[[Any], None] | None
    on_error: Callable[[BaseException], None] | None
    on_end: Callable[[], None] | None = None
    events: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)
    thread: threading.Thread | None = None

    def work(self, gen: Generator[Any, None, Any]) -> None:
        """The thread's body: drive ``gen`` and queue everything it gives (no Qt here)."""
        try:
            while True:
                try:
                    item = next(gen)
                except StopIteration as done:
                    self.events.put(("result", done.value))
                    break
                self.events.put(("item", item))
        except Exception as exc:              # the job's failure is the GUI thread's to report
            self.events.put(("error", exc))
        finally:
            self.events.put(("end", None))


class Jobs(QObject):
    """Runs and tracks the window's background jobs, one per kind.

    Signals
    -------
    progress(kind, stage, done, total) : a job yielded a Progress.
    running(kind, bool) : a job of ``kind`` started (True) or ended (False).

    Attributes
    ----------
    outcome : kind -> "done", "cancelled" or "failed", how its last job ended ("running" while it runs).
    """

    progress = Signal(str, str, int, int)
    running = Signal(str, bool)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self._runs: dict[str, JobRun] = {}
        self._cancel_hooks: dict[str, Callable[[], None]] = {}
        self.outcome: dict[str, str] = {}
        self._closed = False
        self._timer = QTimer(self)
        self._timer.setInterval(DRAIN_MS)
        self._timer.timeout.connect(self.drain)

    @property
    def closed(self) -> bool:
        """Whether :meth:`shutdown` was called (no job starts any more)."""
        return self._closed

    def kinds(self) -> list[str]:
        """Kinds of the jobs running now."""
        return sorted(self._runs)

    def busy(self, kind: str | None = None) -> bool:
        """Whether a job of ``kind`` (any kind when None) is running."""
        return bool(self._runs) if kind is None else kind in self._runs

    def start(self, kind: str, job: Callable[..., Generator[Any, Any, Any]], *args: Any,
              on_item: Callable[[Any], None] | None = None, on_result: Callable[[Any], None] | None = None,
              on_error: Callable[[BaseException], None] | None = None, on_cancel: Callable[[], None] | None = None,
              on_end: Callable[[], None] | None = None, **kwargs: Any) -> JobRun | None:
        """Run ``job(*args, **kwargs)`` in a worker thread (None, and nothing runs, after :meth:`shutdown`).

        Parameters
        ----------
        on_item : called in the GUI thread with every yielded value that is not a Progress.
        on_result : called in the GUI thread with the returned value.
        on_error : called in the GUI thread with the exception.
        on_cancel : called (GUI thread) by :meth:`cancel` right after the stop request,
            e.g. to abort a device revolution the job is waiting on.
        on_end : called (GUI thread) last, however the job ended.

        Raises
        ------
        RuntimeError if a job of this kind is already running.
        """
        if self._closed:
            log.info("the window is closing: the %s job is not started", kind)
            return None
        if kind in self._runs:
            raise RuntimeError(f"a {kind} job is already running")
        run = JobRun(kind, threading.Event(), on_item, on_result, on_error, on_end)
        gen = cancellable(job(*args, **kwargs), run.stop)
        run.thread = threading.Thread(target=run.work, args=(gen,), name=f"job-{kind}", daemon=True)
        self._runs[kind] = run
        if on_cancel is not None:
            self._cancel_hooks[kind] = on_cancel
        self.outcome[kind] = "running"
        self.running.emit(kind, True)
        run.thread.start()
        self._timer.start()
        return run

    def drain(self) -> None:
        """Hand what the jobs produced to the views, in order (GUI thread; the timer calls it).

        At most :data:`DRAIN_BUDGET_MS` per call, the jobs in turn: a job that yields faster than
        the views take its items does not hold the window still; the rest waits for the next tick.
        """
        end = time.monotonic() + DRAIN_BUDGET_MS / 1000.0
        runs = list(self._runs.values())
        while runs and time.monotonic() < end:
            for run in list(runs):                      # in turn: one job's flood does not starve another's
                try:
                    what, value = run.events.get_nowait()
                except queue.Empty:
                    runs.remove(run)
                    continue
                self._deliver(run, what, value)
                if what == "end":
                    runs.remove(run)
        if not self._runs:
            self._timer.stop()

    def _deliver(self, run: JobRun, what: str, value: Any) -> None:
        if what == "item":
            if self._closed:
                return
            if isinstance(value, Progress):
                self.progress.emit(run.kind, value.stage, value.done, value.total)
            elif run.on_item is not None:
                run.on_item(value)
        elif what == "result":
            self._ended(run, "done")
            if run.on_result is not None:
                run.on_result(value)
        elif what == "error":
            self._ended(run, "cancelled" if isinstance(value, Cancelled) else "failed")
            if run.on_error is not None:
                run.on_error(value)
            else:
                log.error("the %s job failed: %s", run.kind, value)
        elif self._runs.get(run.kind) is run:          # "end"
            del self._runs[run.kind]
            self._cancel_hooks.pop(run.kind, None)
            self.running.emit(run.kind, False)
            if run.on_end is not None:
                run.on_end()

    def _ended(self, run: JobRun, outcome: str) -> None:
        if self._runs.get(run.kind) is run:           # not an older run of the kind, replaced meanwhile
            self.outcome[run.kind] = outcome

    def cancel(self, kind: str) -> None:
        """Ask the job of ``kind`` to stop after its next yield (it ends with Cancelled); a no-op if none runs."""
        run = self._runs.get(kind)
        if run is not None:
            run.stop.set()
        hook = self._cancel_hooks.get(kind)
        if hook is not None:
            hook()

    def cancel_all(self) -> None:
        for kind in list(self._runs):
            self.cancel(kind)

    def wait(self, timeout_ms: int = 10000) -> bool:
        """Cancel every job and wait for the worker threads; return whether all ended."""
        self.cancel_all()
        end = time.monotonic() + timeout_ms / 1000.0
        for run in list(self._runs.values()):
            if run.thread is not None:
                run.thread.join(max(0.0, end - time.monotonic()))
        return not any(r.thread is not None and r.thread.is_alive() for r in self._runs.values())

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """No job starts from now on; cancel every job and wait for the workers; return whether all ended."""
        self._closed = True
        return self.wait(timeout_ms)

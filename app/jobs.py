"""Long jobs off the GUI thread: superqt generator workers driving our progress generators.

A job is a generator yielding :class:`core.progress.Progress` (and other items a view wants,
such as range columns or selection steps) and returning its result, as everywhere in ``core``.
:class:`Jobs` runs one job per *kind* (``"range"``, ``"capture"``, ``"selection"``, ...) in a
``superqt.utils.GeneratorWorker``; yielded values reach the GUI thread through the worker's
queued signal, errors go to the :class:`app.notify.Notifier`.  Qt is never touched from a worker
or a device thread: device callbacks only fill queues the job drains
(:class:`app.device_jobs.ColumnTap`).  After :meth:`Jobs.shutdown` (the window's ``closeEvent``)
no job starts and items still in flight are dropped.  docs/gui.md, "Threads".
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Generator
from typing import Any

from PySide6.QtCore import QObject, QThreadPool, Signal
from superqt.utils import GeneratorWorker

from core.errors import Cancelled
from core.progress import Progress

log = logging.getLogger("reflectscan.app")

#: kinds of jobs that only compute what a view shows (no device, no session file written): they do not
#: keep a scan, a capture or a homing from starting
VIEW_KINDS = frozenset({"relight_model", "interreflection"})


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


class Jobs(QObject):
    """Runs and tracks the window's background jobs, one per kind.

    Signals
    -------
    progress(kind, stage, done, total) : a job yielded a Progress.
    running(kind, bool) : a job of ``kind`` started (True) or ended (False).
    """

    progress = Signal(str, str, int, int)
    running = Signal(str, bool)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self._workers: dict[str, GeneratorWorker] = {}
        self._cancel_hooks: dict[str, Callable[[], None]] = {}
        self._stops: dict[str, threading.Event] = {}
        self._closed = False

    @property
    def closed(self) -> bool:
        """Whether :meth:`shutdown` was called (no job starts any more)."""
        return self._closed

    def kinds(self) -> list[str]:
        """Kinds of the jobs running now."""
        return sorted(self._workers)

    def busy(self, kind: str | None = None) -> bool:
        """Whether a job of ``kind`` (any kind when None) is running."""
        return bool(self._workers) if kind is None else kind in self._workers

    def busy_devices(self) -> bool:
        """Whether a job other than a view's (:data:`VIEW_KINDS`) is running."""
        return any(k not in VIEW_KINDS for k in self._workers)

    def start(self, kind: str, job: Callable[..., Generator[Any, Any, Any]], *args: Any,
              on_item: Callable[[Any], None] | None = None, on_result: Callable[[Any], None] | None = None,
              on_error: Callable[[BaseException], None] | None = None, on_cancel: Callable[[], None] | None = None,
              **kwargs: Any) -> GeneratorWorker | None:
        """Run ``job(*args, **kwargs)`` in a worker thread (None, and nothing runs, after :meth:`shutdown`).

        Parameters
        ----------
        on_item : called in the GUI thread with every yielded value that is not a Progress.
        on_result : called in the GUI thread with the returned value.
        on_error : called in the GUI thread with the exception.
        on_cancel : called (GUI thread) by :meth:`cancel` right after the stop request,
            e.g. to abort a device revolution the job is waiting on.

        Raises
        ------
        RuntimeError if a job of this kind is already running.
        """
        if self._closed:
            log.info("the window is closing: the %s job is not started", kind)
            return None
        if kind in self._workers:
            raise RuntimeError(f"a {kind} job is already running")
        stop = threading.Event()
        worker = GeneratorWorker(cancellable, job(*args, **kwargs), stop)

        def yielded(item: Any) -> None:
            if self._closed:
                return
            if isinstance(item, Progress):
                self.progress.emit(kind, item.stage, item.done, item.total)
            elif on_item is not None:
                on_item(item)

        worker.yielded.connect(yielded)
        if on_result is not None:
            worker.returned.connect(on_result)
        if on_error is not None:
            worker.errored.connect(on_error)
        worker.finished.connect(lambda: self._ended(kind, worker))
        self._workers[kind] = worker
        self._stops[kind] = stop
        if on_cancel is not None:
            self._cancel_hooks[kind] = on_cancel
        self.running.emit(kind, True)
        worker.start()
        return worker

    def _ended(self, kind: str, worker: GeneratorWorker) -> None:
        if self._workers.get(kind) is worker:
            del self._workers[kind]
            self._cancel_hooks.pop(kind, None)
            self._stops.pop(kind, None)
            self.running.emit(kind, False)

    def cancel(self, kind: str) -> None:
        """Ask the job of ``kind`` to stop after its next yield (it ends with Cancelled); a no-op if none runs."""
        stop = self._stops.get(kind)
        if stop is not None:
            stop.set()
        hook = self._cancel_hooks.get(kind)
        if hook is not None:
            hook()

    def cancel_all(self) -> None:
        for kind in list(self._workers):
            self.cancel(kind)

    def wait(self, timeout_ms: int = 10000) -> bool:
        """Cancel every job and wait for the worker threads; return whether all ended."""
        self.cancel_all()
        return QThreadPool.globalInstance().waitForDone(timeout_ms)

    def shutdown(self, timeout_ms: int = 10000) -> bool:
        """No job starts from now on; cancel every job and wait for the workers; return whether all ended."""
        self._closed = True
        return self.wait(timeout_ms)

"""Status of a device operation: returned at once, finished exactly once.

Like ophyd's ``StatusBase``: a move or a revolution returns a :class:`Status`
immediately; the device finishes it later, from its own thread, with a result
(:meth:`Status.set_finished`) or an exception (:meth:`Status.set_exception`).
Callers wait with a timeout, poll :attr:`Status.done`, or register callbacks.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from hardware.errors import DeviceTimeout

log = logging.getLogger(__name__)


class StatusAlreadyFinished(RuntimeError):
    """A device tried to finish a status twice (a driver bug, never an operator error)."""


class Status:
    """One device operation in progress.

    Parameters
    ----------
    device : name used in timeout messages (``"scanner on /dev/pts/3"``).
    what : the operation (``"move to candidate 7"``).

    Notes
    -----
    Thread-safe.  Callbacks run in the thread that finishes the status (or at
    once, in the caller's thread, when added to a finished status); an
    exception in a callback is logged and never reaches the device thread.
    """

    def __init__(self, device: str = "device", what: str = "operation"):
        self.device = device
        self.what = what
        #: s the device itself allows the operation (its own watchdogs end it sooner if it stalls), or None;
        #: a waiter's shorter timeout gives way to it (:func:`hardware.polling.status_job`)
        self.time_bound_s: float | None = None
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._result: Any = None
        self._exception: BaseException | None = None
        self._fraction = 0.0
        self._callbacks: list[Callable[[Status], None]] = []
        self._progress_callbacks: list[Callable[[float], None]] = []

    # ---------------------------------------------------------------- state
    @property
    def done(self) -> bool:
        """True once finished, with success or failure."""
        return self._event.is_set()

    @property
    def success(self) -> bool:
        """True once finished without an exception."""
        return self._event.is_set() and self._exception is None

    @property
    def fraction(self) -> float:
        """Progress in [0, 1] (1 once finished successfully)."""
        return self._fraction

    def exception(self) -> BaseException | None:
        """The exception it finished with, or None (also None while running)."""
        return self._exception

    @property
    def result(self) -> Any:
        """The result; raises the stored exception if it failed, RuntimeError while running."""
        if not self._event.is_set():
            raise RuntimeError(f"{self.device}: {self.what} is still running")
        if self._exception is not None:
            raise self._exception
        return self._result

    # --------------------------------------------------------------- waiting
    def wait(self, timeout: float | None = None) -> Any:
        """Block until finished; return the result or raise its exception.

        Parameters
        ----------
        timeout : seconds; None waits forever.

        Raises
        ------
        DeviceTimeout if not finished within ``timeout`` (the operation keeps
        running: stop or abort the device to end it).
        """
        if not self._event.wait(timeout):
            raise DeviceTimeout(self.device, f"{self.what} did not finish within {timeout:g} s",
                                "stop the device, check it, re-home and resume")
        return self.result

    # ------------------------------------------------------------- finishing
    def set_finished(self, result: Any = None) -> None:
        """Finish successfully with ``result``.

        Raises
        ------
        StatusAlreadyFinished if the status was already finished.
        """
        self._finish(result, None)

    def set_exception(self, exc: BaseException) -> None:
        """Finish with an exception.

        Raises
        ------
        StatusAlreadyFinished if the status was already finished.
        """
        if not isinstance(exc, BaseException):
            raise TypeError(f"set_exception needs an exception, got {type(exc).__name__}")
        self._finish(None, exc)

    def try_set_exception(self, exc: BaseException) -> bool:
        """Finish with ``exc`` unless already finished; return whether it did."""
        try:
            self._finish(None, exc)
        except StatusAlreadyFinished:
            return False
        return True

    def _finish(self, result: Any, exc: BaseException | None) -> None:
        with self._lock:
            if self._event.is_set():
                raise StatusAlreadyFinished(f"{self.device}: {self.what} was already finished "
                                            f"({'failed' if self._exception else 'succeeded'})")
            self._result, self._exception = result, exc
            if exc is None:
                self._fraction = 1.0
            self._event.set()
            callbacks, self._callbacks = self._callbacks, []
            progress_cbs = list(self._progress_callbacks) if exc is None else []
        for cb in progress_cbs:
            self._call(cb, 1.0)
        for done_cb in callbacks:
            self._call(done_cb, self)

    # -------------------------------------------------------------- progress
    def update_progress(self, fraction: float) -> None:
        """Report progress (clipped to [0, 1]); ignored once finished."""
        with self._lock:
            if self._event.is_set():
                return
            self._fraction = min(1.0, max(0.0, float(fraction)))
            cbs = list(self._progress_callbacks)
        for cb in cbs:
            self._call(cb, self._fraction)

    def add_progress_callback(self, cb: Callable[[float], None]) -> None:
        """Call ``cb(fraction)`` on every progress update (and 1.0 on success)."""
        with self._lock:
            self._progress_callbacks.append(cb)

    def add_callback(self, cb: Callable[[Status], None]) -> None:
        """Call ``cb(status)`` once when finished (at once if already finished)."""
        with self._lock:
            if not self._event.is_set():
                self._callbacks.append(cb)
                return
        self._call(cb, self)

    @staticmethod
    def _call(cb: Callable[..., None], arg: Any) -> None:
        try:
            cb(arg)
        except Exception:  # a broken observer must not break the device thread
            log.exception("status callback %r failed", cb)

    def __repr__(self) -> str:
        state = "running" if not self.done else ("done" if self.success else f"failed: {self._exception!r}")
        return f"<Status {self.device}: {self.what} {state} {self._fraction:.0%}>"


def finished(result: Any = None, device: str = "device", what: str = "operation") -> Status:
    """A status that is already finished with ``result``."""
    st = Status(device, what)
    st.set_finished(result)
    return st


def failed(exc: BaseException, device: str = "device", what: str = "operation") -> Status:
    """A status that is already finished with ``exc``."""
    st = Status(device, what)
    st.set_exception(exc)
    return st

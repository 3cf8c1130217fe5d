"""The one place errors are shown: a notifier, and an excepthook that logs instead of crashing.

``core`` and ``hardware`` raise (:mod:`core.errors`, :mod:`hardware.errors`);
workers and slots hand what they catch to :meth:`Notifier.report`, which logs
it and emits :attr:`Notifier.problem` with one clear message and the next
steps the window can offer (reconnect, re-home, resume).
"""

from __future__ import annotations

import logging
import sys
import time
import traceback
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from PySide6.QtCore import QObject, Signal

from core.errors import Cancelled, InvalidInput, InvalidSession, ReflectScanError
from hardware.errors import DeviceAlarm, DeviceError, DeviceTimeout, Disconnected, NeedsHoming

log = logging.getLogger("reflectscan.app")
#: the same problem reported again within this many seconds (another view read the same file) is shown once
REPEAT_S = 2.0


@dataclass(frozen=True)
class Problem:
    """What the window shows: ``message`` and the ``actions`` it offers.

    ``actions`` are among ``"reconnect"``, ``"home"``, ``"resume"``;
    ``device`` is the failing device's name or "".
    """

    message: str
    actions: tuple[str, ...]
    device: str = ""
    cancelled: bool = False


def describe(exc: BaseException, *, resumable: bool = False) -> Problem:
    """The message and next steps for ``exc`` (the device errors' own text says what to do)."""
    resume = ("resume",) if resumable else ()
    if isinstance(exc, Cancelled):
        return Problem(f"Cancelled: {exc}", resume, cancelled=True)
    if isinstance(exc, Disconnected):
        return Problem(str(exc), ("reconnect",) + resume, exc.device)
    if isinstance(exc, (NeedsHoming, DeviceAlarm)):
        return Problem(str(exc), ("home",) + resume, exc.device)
    if isinstance(exc, DeviceTimeout):
        return Problem(str(exc), ("reconnect", "home") + resume, exc.device)
    if isinstance(exc, DeviceError):
        return Problem(str(exc), ("reconnect", "home") + resume, exc.device)
    if isinstance(exc, (InvalidSession, InvalidInput, ReflectScanError)):
        return Problem(str(exc), ())
    if isinstance(exc, OSError) and exc.filename and exc.strerror:   # a full disk, a folder removed meanwhile
        return Problem(f"{exc.filename}: {exc.strerror}", resume)
    return Problem(f"Unexpected error ({type(exc).__name__}: {exc}); details are in the log. "
                   "The session on disk is unchanged.", resume)


class Notifier(QObject):
    """Receives every error of the window and its workers; emits :attr:`problem`.

    Signals
    -------
    problem(Problem) : one problem to show.
    """

    problem = Signal(object)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.history: list[Problem] = []
        self._last: tuple[str, float] = ("", -REPEAT_S)

    def report(self, exc: BaseException, *, resumable: bool = False, once: bool = False) -> Problem:
        """Log ``exc`` and emit its :class:`Problem`.

        ``once``: for what a view reports on its own while it draws (not in answer to an action): a
        :class:`ReflectScanError` whose message was the last one shown, less than :data:`REPEAT_S` ago, is
        then logged only, so two views reading the same broken file (the 3-D view's texture and the pixel
        inspector; both meshing a one-row range) say it once.  An action's refusal is always shown.
        """
        p = describe(exc, resumable=resumable)
        now = time.monotonic()
        if (once and isinstance(exc, ReflectScanError) and not p.cancelled and self._last[0] == p.message
                and now - self._last[1] < REPEAT_S):
            log.info("(again) %s", p.message)
            return p
        self._last = (p.message, now)
        if p.cancelled:
            log.info("%s", p.message)
        elif isinstance(exc, ReflectScanError):
            log.error("%s", p.message)
        else:
            log.error("%s", p.message, exc_info=(type(exc), exc, exc.__traceback__))
        self.history.append(p)
        self.problem.emit(p)
        return p


class ExceptHook:
    """``sys.excepthook`` replacement: log and notify, never abort the event loop.

    Use as a context manager or call :meth:`install` / :meth:`uninstall`.
    """

    def __init__(self, notifier: Notifier):
        self.notifier = notifier
        self._old: Any = None

    def __call__(self, etype: type[BaseException], value: BaseException, tb: TracebackType | None) -> None:
        if issubclass(etype, KeyboardInterrupt):
            self._old(etype, value, tb) if self._old else None
            return
        log.debug("uncaught: %s", "".join(traceback.format_exception(etype, value, tb)))
        value.__traceback__ = tb
        self.notifier.report(value)

    def install(self) -> ExceptHook:
        self._old, sys.excepthook = sys.excepthook, self
        return self

    def uninstall(self) -> None:
        if self._old is not None:
            sys.excepthook = self._old
            self._old = None

    def __enter__(self) -> ExceptHook:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.uninstall()

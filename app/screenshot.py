"""``reflectscan gui --session DIR [--light X,Y,Z] --screenshot FILE.png``: draw, save the window, exit.

:class:`ScreenshotWhenReady` polls :meth:`app.main.MainWindow.is_ready`
(every view has drawn what it was asked, no job runs: the relit model with
its interreflection, and whatever other views add to ``ready_checks``),
saves the whole window (``QWidget.grab``) and ends the event loop with 0;
a problem reported meanwhile ends it with 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, QSettings, QTimer
from PySide6.QtWidgets import QApplication

from core.errors import InvalidInput
from core.relight import parse_light
from core.session import parent_problem
from core.session.atomic import SPECIAL, is_special

#: longest wait for the views, s
TIMEOUT_S = 300.0
#: polls in a row that must find the window ready (a paint between two polls)
READY_POLLS = 2


def light_problem(text: str | None) -> str | None:
    """Why ``--light`` ``text`` cannot be used, or None (also when it is not given)."""
    if not text:
        return None
    try:
        parse_light(text)
    except InvalidInput as e:
        return str(e)
    return None


def check_screenshot_args(args: argparse.Namespace) -> str | None:
    """The reason the screenshot cannot be made (bad folder, output or light), or None."""
    from core.errors import ReflectScanError
    from core.session import Session

    out = Path(args.screenshot)
    if out.suffix.lower() != ".png":
        return f"{out}: --screenshot must end in .png"
    problem = parent_problem(out)
    if problem:
        return f"--screenshot {out}: {problem}"
    if not out.parent.is_dir():
        return f"{out.parent}: the output folder does not exist"
    if is_special(out):                 # Qt would open a FIFO and wait for a reader: a frozen window
        return f"--screenshot {out}: {SPECIAL}"
    if not args.session:
        return "--screenshot needs --session DIR"
    problem = light_problem(args.light)
    if problem:
        return problem
    try:
        Session.open(args.session).validate_pixels()
    except ReflectScanError as e:
        return str(e)
    except OSError as e:
        return f"{e.filename or args.session}: {e.strerror or e}"
    return None


def fresh_settings() -> QSettings:
    """Settings in a new temporary file: the default layout and no recent sessions."""
    folder = tempfile.mkdtemp(prefix="reflectscan-shot-")
    return QSettings(str(Path(folder) / "settings.ini"), QSettings.Format.IniFormat)


class ScreenshotWhenReady(QObject):
    """Save ``win`` to ``path`` once it is ready, then exit the event loop (0; 2 on a problem; 1 on timeout)."""

    def __init__(self, win: Any, path: str | Path, *, timeout_s: float = TIMEOUT_S, interreflection: bool = True):
        super().__init__(win)
        self.win, self.path = win, Path(path)
        self.done = False
        self._ready_polls = 0
        self._left = int(timeout_s * 10)
        if interreflection:
            win.relight_panel.interreflection.setChecked(True)
        win.notifier.problem.connect(self._problem)
        self._timer = QTimer(self)
        self._timer.setInterval(100)
        self._timer.timeout.connect(self._poll)
        self._timer.start()

    def _finish(self, code: int, message: str = "") -> None:
        if self.done:
            return
        self.done = True
        self._timer.stop()
        if message:
            print(message, file=sys.stderr if code else sys.stdout)
        QApplication.exit(code)

    def _problem(self, p: Any) -> None:
        self._finish(2, f"reflectscan gui: error: {p.message}")

    def _poll(self) -> None:
        self._left -= 1
        if self._left < 0:
            self._finish(1, f"reflectscan gui: error: the views did not finish drawing within {TIMEOUT_S:g} s")
            return
        size = self.win.view.plotter.interactor.size()
        stable = size == getattr(self, "_last_size", None)     # a layout change (docks appearing) has settled
        self._last_size = size
        self._ready_polls = self._ready_polls + 1 if stable and self.win.is_ready() else 0
        if self._ready_polls >= READY_POLLS:
            self.win.view.plotter.render()                   # the 3-D view at its final size
            if self.win.save_screenshot(self.path):
                self._finish(0, f"wrote {self.path}")
            else:
                self._finish(2, f"reflectscan gui: error: {self.path}: could not write the screenshot")

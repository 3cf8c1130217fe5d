"""The rig controller: devices, the session folder, the range scan and the capture.

No widget: the window's panels take this object in ``__init__``, call its
methods and listen to its signals, so the workflow can be driven and tested
without a window.  Device work runs in :class:`app.jobs.Jobs` workers; the
scan and the capture are the one acquisition procedure,
:func:`hardware.acquisition.acquire` (the range scan is ``acquire`` with no
lights, the capture ``acquire(resume=True)`` with the chosen lights).  Homing and light moves:
:mod:`app.device_actions`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.device_actions import MOVES, DeviceActions
from app.device_jobs import Column, ColumnTap, tapped
from app.devices import DeviceSpec, open_mover, open_scanner, rig_of
from app.gone import gone
from app.jobs import Jobs
from app.notify import Notifier
from core.errors import Cancelled, InvalidInput
from core.session import Rig, Session, copy_job, open_job
from core.textlist import names
from hardware.acquisition import acquire, refuse_unreachable
from hardware.errors import OutsideTravel
from hardware.protocols import LightMover, Scanner

log = logging.getLogger("reflectscan.app")

#: jobs that end by making their session the current one: no other session opens while one runs
SESSION_WRITERS = ("range", "capture", "save_as")


class RigController(DeviceActions, QObject):
    """Devices, session and device jobs of the window.

    Parameters
    ----------
    jobs, notifier : the window's job runner and error notifier.
    scanner, mover : devices already open (the window receives its devices);
        None to connect later with :meth:`connect_scanner` / :meth:`connect_mover`.
    session_root : folder for a new session when a scan starts without one.
    object_name : recorded in the manifest of new sessions.

    Signals
    -------
    devices_changed() : a device was connected, closed or its state changed.
    column(int, object) : range column k, (H, 3) float32 mm, arrived (GUI thread).
    scan_started(int, int) : a range revolution of W x H pixels started.
    session_changed(object) : the current :class:`core.session.Session` (or None).
    light_moved(int) : the mover reached candidate ``light``.
    captured(object) : a capture ended; the session.
    resumable(str) : a job of this kind failed and can be resumed ("" when nothing is pending).
    scan_updated(int) : column k of :attr:`scan_points` was filled (GUI thread).

    Attributes
    ----------
    scan_points : (H, W, 3) float32 mm, the range image as it is scanned (NaN
        where not yet received or invalid), or the session's range image.
    """

    devices_changed = Signal()
    column = Signal(int, object)
    scan_started = Signal(int, int)
    session_changed = Signal(object)
    light_moved = Signal(int)
    captured = Signal(object)
    resumable = Signal(str)
    scan_updated = Signal(int)

    def __init__(self, jobs: Jobs, notifier: Notifier, scanner: Scanner | None = None,
                 mover: LightMover | None = None, *,
                 session_root: str | Path | None = None, object_name: str = "object",
                 parent: QObject | None = None):
        super().__init__(parent)
        self.jobs = jobs
        self.notifier = notifier
        self.scanner: Scanner | None = None
        self.mover: LightMover | None = None
        self.rig: Rig = Rig.load()
        self.session: Session | None = None
        self.session_root = Path(session_root) if session_root else Path.home() / "ReflectScan"
        self.object_name = object_name
        self.light: int | None = None
        self.pending: str = ""
        self._capture_lights: list[int] = []
        self.scan_points: np.ndarray | None = None
        self._opened_points: np.ndarray | None = None
        self._open_next: Path | None = None
        self.column.connect(self._on_column)
        self.session_changed.connect(self._on_session)
        if scanner is not None:
            self.set_scanner(scanner)
        if mover is not None:
            self.set_mover(mover)

    # ------------------------------------------------------------- devices
    def set_scanner(self, scanner: Scanner) -> None:
        """Use an open scanner (the previous one is closed); the rig follows its width."""
        if self.scanner is not None and self.scanner is not scanner:
            self.scanner.close()
        self.scanner = scanner
        self.rig = rig_of(scanner, self.rig)
        log.info("scanner connected: %s", scanner.name)
        self.devices_changed.emit()

    def set_mover(self, mover: LightMover) -> None:
        if self.mover is not None and self.mover is not mover:
            self.mover.close()
        self.mover = mover
        self.light = None
        log.info("light mover connected: %s", mover.name)
        self.devices_changed.emit()

    def connect_scanner(self, spec: str | DeviceSpec, **kw: Any) -> bool:
        """Open and use the scanner of ``spec`` (``sim[:OBJECT]`` or ``serial:PORT``); False on error."""
        from hardware.device_spec import parse_spec
        try:
            s = parse_spec(spec, "scanner") if isinstance(spec, str) else spec
            if s.kind == "sim" and s.arg:
                self.object_name = s.arg
            self.set_scanner(open_scanner(s, **kw))
        except Exception as e:
            self.notifier.report(e)
            return False
        return True

    def connect_mover(self, spec: str | DeviceSpec, **kw: Any) -> bool:
        """Open and use the light mover of ``spec`` (``sim`` or ``serial:PORT``); False on error."""
        from hardware.device_spec import parse_spec
        try:
            s = parse_spec(spec, "mover", sim_arg=False) if isinstance(spec, str) else spec
            self.set_mover(open_mover(s, self.rig, **kw))
        except Exception as e:
            self.notifier.report(e)
            return False
        return True

    def close_devices(self) -> None:
        """Stop the jobs' devices and release both devices."""
        for dev in (self.scanner, self.mover):
            if dev is not None:
                dev.close()
        self.scanner = self.mover = None
        self.devices_changed.emit()

    def _on_column(self, k: int, col: np.ndarray) -> None:
        if self.scan_points is not None and 0 <= k < self.scan_points.shape[1]:
            self.scan_points[:, k] = col
            self.scan_updated.emit(k)

    def _on_session(self, session: Session | None) -> None:
        if session is None:
            self.scan_points = None
        elif self._opened_points is not None:        # read by the open job
            self.scan_points, self._opened_points = self._opened_points, None
        elif (session.root / session.manifest.get("range", "range.exr")).is_file():
            self.scan_points = np.array(session.points, dtype=np.float32)
        self.scan_updated.emit(-1)

    # ------------------------------------------------------------- session
    def _new_folder(self) -> Path:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        root = self.session_root / f"{self.object_name}-{stamp}"
        n = 1
        while root.exists():
            n += 1
            root = self.session_root / f"{self.object_name}-{stamp}-{n}"
        return root

    def new_session(self, folder: str | Path | None = None) -> None:
        """Forget the current session; the next range scan writes into ``folder`` (default: a new one)."""
        self.session = None
        self._next_folder = Path(folder) if folder else None
        self.pending = ""
        self.resumable.emit("")
        self.session_changed.emit(None)

    def open_session(self, folder: str | Path) -> bool:
        """Open a session folder in a worker (``open`` job: :func:`core.session.open_job`); False if refused.

        The folder is validated and its range read there, not first by a view: a truncated or impossible
        ``range.exr`` is one message naming it and the window keeps the session it had.  An open asked
        for while another is still reading replaces it; none starts while a device job runs (it would
        put its own session back when it ends).  :attr:`session_changed` follows once it is read.
        """
        if self.jobs.busy("open"):
            self._open_next = Path(folder)
            self.jobs.cancel("open")
            return True
        busy = [k for k in SESSION_WRITERS if self.jobs.busy(k)]
        if busy:
            self.notifier.report(InvalidInput(f"cannot open a session now: the {' and '.join(busy)} job is "
                                              "still running; wait for it or cancel it"))
            return False
        return self.jobs.start("open", open_job, Path(folder), on_result=self._opened,
                               on_error=self._report_unless_cancelled, on_end=self._open_ended) is not None

    def _opened(self, result: tuple[Session, np.ndarray | None]) -> None:
        if self._open_next is not None:              # a newer open was asked for meanwhile
            return
        s, self._opened_points = result
        self.session = s
        self.rig = s.rig
        log.info("opened session %s (%d x %d, %d texture(s))", s.root, s.width, s.height, len(s.lights))
        self.pending = ""
        self.resumable.emit("")
        self.session_changed.emit(s)

    def _report_unless_cancelled(self, exc: BaseException) -> None:
        if not isinstance(exc, Cancelled):
            self.notifier.report(exc)

    def _open_ended(self) -> None:
        folder, self._open_next = self._open_next, None
        if folder is not None:
            self.open_session(folder)

    def save_as(self, folder: str | Path) -> bool:
        """Copy the session folder to ``folder`` in a worker (``save_as`` job) and continue there; False if refused.

        Every file of a session is written (atomically) as soon as it is
        acquired, so there is nothing unsaved: "save as" makes a copy.
        """
        problem = InvalidInput("there is no session to save: scan or open one first") if self.session is None \
            else gone(self.session, "no copy is made")          # (a folder gone: an empty copy, opened)
        if problem is not None:
            self.notifier.report(problem)
            return False
        if not self._idle("save the session", ignore=MOVES):       # a copy beside an estimation could mix its results
            return False
        copied: list[Path] = []
        return self.jobs.start("save_as", copy_job, self.session.root, Path(folder), on_result=copied.append,
                               on_error=self._report_unless_cancelled,
                               on_end=lambda: copied and self.open_session(copied[0])) is not None

    # -------------------------------------------------------- acquisition
    def range_scan(self, folder: str | Path | None = None) -> None:
        """Home, one range revolution (columns streamed by :attr:`column`), write ``range.exr``.

        A job of kind ``"range"``; the result becomes the current session.
        """
        if not self._need("scanner", "mover") or not self._idle("start a range scan"):
            return
        out = Path(folder) if folder else (getattr(self, "_next_folder", None) or self._new_folder())
        self._next_folder = None
        try:
            info = self.scanner.identify()
        except Exception as e:
            self._failed_device(e)
            return
        self.scan_points = np.full((info.height, info.width, 3), np.nan, np.float32)
        self.scan_started.emit(info.width, info.height)
        self.scan_updated.emit(-1)
        tap = ColumnTap(self.scanner)
        self._last_out = out
        log.info("range scan into %s", out)
        scan = acquire(out, tap, self.mover, self.rig, lights=[],
                       object_info={"name": self.object_name, "source": self.scanner.name})
        self.jobs.start("range", tapped, scan, tap, on_item=self._column_item, on_result=self._scanned,
                        on_error=lambda e: self._failed("range", e), on_cancel=self._stop_devices)

    def _column_item(self, item: Any) -> None:
        if isinstance(item, Column):
            self.column.emit(item.k, item.points)

    def _scanned(self, session: Session) -> None:
        self.session = session
        self.pending = ""
        self.resumable.emit("")
        log.info("range scan written: %s", session.root / "range.exr")
        self.session_changed.emit(session)
        self.devices_changed.emit()

    def capture(self, lights: Sequence[int]) -> None:
        """Capture a texture for each of ``lights`` missing from the session (kind ``"capture"``).

        Runs :func:`hardware.acquisition.acquire` with ``resume=True``: the range scan and the textures captured stay.
        """
        if not self._need("scanner", "mover") or not self._idle("capture"):
            return
        problem = InvalidInput("no session: run a range scan or open a session first") if self.session is None \
            else gone(self.session, "the capture is not started")
        if problem is not None:
            self.notifier.report(problem)
            return
        lights = [int(x) for x in lights]
        if not lights:
            self.notifier.report(InvalidInput("no light to capture: run the selection or pick lights on the panel"))
            return
        try:        # a reopened session's saved selection may name one: refused here, no job and no Resume
            refuse_unreachable(self.mover, lights)
        except OutsideTravel as e:
            self.notifier.report(e)
            return
        self._capture_lights = lights
        log.info("capturing lights %s into %s", names(lights), self.session.root)
        self.jobs.start("capture", acquire, self.session.root, self.scanner, self.mover, self.rig,
                        lights=lights, resume=True, on_result=self._captured,
                        on_error=lambda e: self._failed("capture", e), on_cancel=self._stop_devices)

    def _captured(self, session: Session) -> None:
        self.session = session
        self.pending = ""
        self.resumable.emit("")
        log.info("captured; the session holds lights %s", names(session.lights))
        self.session_changed.emit(session)
        self.devices_changed.emit()
        self.captured.emit(session)

    def _failed(self, kind: str, exc: BaseException) -> None:
        # the session on disk keeps every completed revolution: reopen it so the window shows that
        if kind == "capture" and self.session is not None:
            try:
                self.session = Session.open(self.session.root)
                self.session_changed.emit(self.session)
            except Exception as e:  # pragma: no cover - acquire writes atomically
                log.error("could not reopen %s: %s", self.session.root, e)
        self.pending = kind
        self.notifier.report(exc, resumable=True)
        self.resumable.emit(kind)
        self.devices_changed.emit()

    def resume(self) -> None:
        """Rerun the job that failed: the capture resumes with what is missing; a range scan restarts."""
        kind, self.pending = self.pending, ""
        if kind == "capture":
            self.capture(self._capture_lights)
        elif kind == "range":
            self.range_scan(getattr(self, "_last_out", None))

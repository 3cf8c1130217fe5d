"""Light mover driver: an XY gantry running Grbl 1.1, over any ``serial.Serial``-like line.

:class:`GrblMover` (the line protocol is :mod:`hardware.grbl_link`): connect waits for the
``Grbl 1.1h`` banner and checks ``$$`` / ``$#`` against the rig
(:func:`hardware.grbl_setup.check_settings`, :class:`SettingsMismatch` naming the setting);
:meth:`GrblMover.home` homes and sets the rig's work offset (``G10 L2 P1``, verified with ``$#``);
a move outside the travel is refused before sending (:class:`OutsideTravel`), and ``G4P0``'s
``ok`` marks its arrival; ``ALARM:N`` fails the operation with :class:`hardware.errors.DeviceAlarm`
(:meth:`GrblMover.unlock` recovers those that keep position); :meth:`GrblMover.stop` sends 0x18.
Positions (``move_to_xy``) are mm in the work frame.  A reader thread owns the port's input, a
worker thread runs the operations one at a time; :meth:`GrblMover.close` ends both.
docs/hardware.md, "Light mover: GRBL 1.1".
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.session import Rig
from hardware import transport
from hardware.errors import (
    Disconnected,
    NeedsHoming,
    OutsideTravel,
    ProtocolError,
    SettingsMismatch,
)
from hardware.grbl_connect import connect
from hardware.grbl_frame import apply_work_offset, check_reachable, refresh_after_reset
from hardware.grbl_light import ask_light, light_after_reset, light_back_off
from hardware.grbl_link import SOFT_RESET, GrblLink
from hardware.grbl_lockout import RESET_PAUSE_S, expect_stop_banner, not_in_check_mode, rehome_action
from hardware.grbl_progress import HoldWatch, HomingDoor, MoveWatch
from hardware.grbl_report import GrblReport, parse_parameters, parse_report
from hardware.grbl_setup import MoverFrame, arrival_tolerance, homing_time_bound, inside, move_time_bound
from hardware.status import Status

__all__ = ["GrblMover", "GrblReport", "parse_report", "SOFT_RESET"]
log = logging.getLogger(__name__)
#: the modes G10, G92.1 and the moves rely on; a startup line ($N) may leave G20, G91, G55 or G80 (motion
#: cancel: then every block with axis words, G10 L2/L20 too, is error:31, gcode.c); G0 with no axis moves nothing
_MODES = "G0G21G90G54"


class GrblMover(GrblLink):
    """A Grbl 1.1 XY light mover.

    Parameters
    ----------
    transport : an open ``serial.Serial`` (or alike: ``read``, ``write``,
        ``in_waiting``, ``close``; a read timeout of ~0.05 s).
    rig : the rig: ``mover_xy_mm`` (candidates' work XY, mm) and the ``mover`` block.
    name : device name for messages (default from the port).
    poll_hz : status polling rate while moving (progress display only), Hz.
    reply_timeout : s allowed for an ``ok``/``error`` or a status report.
    banner_timeout : s to wait for the welcome banner at connect and after a reset.
    homing_timeout : s for a whole homing cycle, at least (the driver allows what Grbl itself
        may take at the controller's ``$24``/``$25``/``$27``/``$13x``: :func:`homing_time_bound`).
    move_timeout : s a move may go without getting closer to its target (the wait starts again
        while the reports show it moving or held: a long move at a slow rate does not time out).
    tolerance_mm : how close to the target the final position must be, beyond half a step
        (``$100``/``$101``: Grbl stops on the nearest whole step).

    Raises
    ------
    DeviceTimeout if no GRBL banner arrives (wrong port, baud rate or device); DeviceError if the
    banner is not Grbl 1.1's;
    SettingsMismatch if the controller's settings do not fit the rig.
    """

    def __init__(self, transport: Any, rig: Rig, *, name: str | None = None, poll_hz: float = 5.0,
                 reply_timeout: float = 2.0, banner_timeout: float = 2.5, homing_timeout: float = 90.0,
                 move_timeout: float = 120.0, tolerance_mm: float = 0.01):
        self.rig = rig
        self.frame = MoverFrame.from_rig(rig)
        self.name = name or f"light mover on {getattr(transport, 'port', None) or 'serial line'}"
        self.poll_s = 1.0 / poll_hz
        self.reply_timeout = reply_timeout
        self.banner_timeout = banner_timeout
        self.homing_timeout = homing_timeout
        self.move_timeout = move_timeout
        self.tolerance_mm = tolerance_mm
        self.settings: dict[int, float] = {}
        self.warnings: list[str] = []
        self.origin_by_hand = False
        self.unreachable: frozenset[int] = frozenset()   # outside the travel (grbl_frame.set_travel)
        self.startup_light = ""    # the $N line switching the light on after a reset (grbl_light.startup_light)
        self._box = (np.full(2, -np.inf), np.full(2, np.inf))
        self._jobs: queue.Queue[tuple[Callable[[Status], Any], Status] | None] = queue.Queue()
        self._worker = threading.Thread(target=self._work_loop, name="reflectscan-grbl-worker", daemon=True)
        self._start_link(transport)
        try:
            self._connect()
        except BaseException:
            self.close()
            raise
        self._worker.start()

    @classmethod
    def open(cls, port: str, rig: Rig, *, baudrate: int = 115200, **kw: Any) -> GrblMover:
        """Open ``port`` with pyserial and connect.

        Raises
        ------
        Disconnected if the port cannot be opened; DeviceTimeout if no GRBL answers.
        """
        import serial

        try:
            t = serial.Serial(port, baudrate, timeout=0.05, write_timeout=2.0)
        except (serial.SerialException, OSError) as e:
            raise Disconnected(f"light mover on {port}", f"cannot open the port ({e})",
                               "check the port name (reflectscan ports), the cable and permissions") from None
        return cls(t, rig, name=f"light mover on {port}", **kw)

    # ================================================================ public
    @property
    def homed(self) -> bool:
        """True while the controller's position is trusted (homed, no reset or lossy alarm since)."""
        return self._homed

    @property
    def homes(self) -> bool:
        """Whether the controller runs a homing cycle (``$22=1``); else its origin is set by hand (set_origin_here)."""
        return bool(self.settings.get(22))

    @property
    def travel(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x_lo, y_lo), (x_hi, y_hi)) work-frame travel, mm: moves outside are refused."""
        lo, hi = self._box
        return (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))

    def home(self) -> Status:
        """Homing cycle, then the rig's work offset (result None); its ``time_bound_s`` is what the
        firmware may take at the controller's rates, and the startup lines' motion after it."""
        st = self._submit("homing", self._do_home)
        st.time_bound_s = self._homing_bound() + self.move_timeout + 4 * self.reply_timeout
        return st

    def set_origin_here(self, x: float = 0.0, y: float = 0.0) -> Status:
        """Without homing (``$22=0``): declare the light's present place as work (x, y) mm.

        The operator has put the light there by hand; nothing checks it.  A
        warning is logged and kept in :attr:`warnings`.
        """
        return self._submit(f"set origin at ({x:g}, {y:g}) mm", lambda st: self._do_origin(float(x), float(y)))

    def move_to_candidate(self, index: int) -> Status:
        try:
            x, y = self.rig.mover_xy(index)
        except Exception as e:  # InvalidRig: reported through the status like a device error
            return self._failed(e, f"move to candidate {index}")
        return self.move_to_xy(x, y, f"move to candidate {index} ({x:g}, {y:g}) mm", candidate=index)

    def move_to_xy(self, x: float, y: float, what: str = "", *, candidate: int | None = None) -> Status:
        """A move (to ``candidate``: refused if it is :attr:`unreachable`); its ``time_bound_s`` is a move across
        the whole travel at the controller's rates."""
        st = self._submit(what or f"move to ({x:g}, {y:g}) mm",
                          lambda st: self._do_move(st, float(x), float(y), candidate))
        st.time_bound_s = move_time_bound(self.settings, tuple(self._box[1] - self._box[0])) + self.move_timeout
        return st

    def position(self) -> tuple[float, float]:
        r = self._report
        if r is None:
            return (float("nan"), float("nan"))
        w = self._work_pos(r)
        return (float(w[0]), float(w[1]))

    def light_on(self) -> Status:
        return self._submit("light on", lambda st: self._switch(True))

    def light_off(self) -> Status:
        return self._submit("light off", lambda st: self._switch(False))

    def light_interruptions(self) -> int:
        """Times the controller switched the light off by itself since connecting (door, alarm, reset, the
        flood toggle 0xA0 or an M9 not ours); asks for status reports until one tells whether the light's
        relay changed since the last (:mod:`hardware.grbl_light`)."""
        return ask_light(self)

    def unlock(self) -> Status:
        """Clear an alarm that kept the position (``ALARM:2`` soft limit: soft reset, then ``$X``).

        Fails with :class:`NeedsHoming` when the position is not trusted;
        does nothing (and says so in the log) when nothing is locked.
        """
        return self._submit("unlock", lambda st: self._do_unlock())

    def stop(self) -> None:
        """Soft reset (0x18) at once: motion stops; the running operation fails with ``Cancelled``; a light a
        startup line switches on again is switched off once that line has run (``light_after_reset``)."""
        with self._cv:
            self._cancels += 1
            expect_stop_banner(self)
            self._reset_sent = True
            # ALARM:1/2's pause: Grbl would drop the reset; the reader sends it with [MSG:Reset to continue]
            # (or after RESET_PAUSE_S if that line is lost: hardware.grbl_lockout.late_reset)
            self._stop_deferred = time.monotonic() + RESET_PAUSE_S if self._critical and not self._critical_msg else 0.0
            self._cv.notify_all()
            if self._stop_deferred:
                return
        with contextlib.suppress(Disconnected):
            self._write(SOFT_RESET)
        if self.startup_light:     # at rest Grbl runs it again (>M8:ok): off once it has run, not at the next move
            self._submit("switch off the startup line's light", lambda st: light_after_reset(self))

    def close(self) -> None:
        """Stop both threads and close the port (idempotent)."""
        self._closing.set()
        self._jobs.put(None)
        with self._cv:
            self._cv.notify_all()
        transport.release(self._t, self._worker, self._reader)
        transport.close(self._t)

    def __enter__(self) -> GrblMover:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ============================================================ jobs
    def _submit(self, what: str, fn: Callable[[Status], Any]) -> Status:
        st = Status(self.name, what)
        if self._closing.is_set():
            st.set_exception(Disconnected(self.name, "the driver is closed", "reconnect the mover"))
            return st
        self._jobs.put((fn, st))
        return st

    def _failed(self, exc: BaseException, what: str) -> Status:
        st = Status(self.name, what)
        st.set_exception(exc)
        return st

    def _work_loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                break
            fn, st = job
            if self._closing.is_set():
                st.try_set_exception(Disconnected(self.name, "the driver was closed", "reconnect the mover"))
                continue
            try:
                if self._disconnected is not None:
                    raise self._disconnected
                self._settle_reset()
                self._set_mark()
                result = fn(st)
            except BaseException as e:  # every failure ends the status, none kills the worker
                st.try_set_exception(e)
            else:
                if not st.done:
                    st.set_finished(result)
        while True:  # fail whatever was queued after close()
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                return
            if job is not None:
                job[1].try_set_exception(Disconnected(self.name, "the driver was closed", "reconnect the mover"))

    # ============================================================ operations
    def _connect(self) -> None:
        connect(self)

    def _read_offsets(self) -> np.ndarray:
        """``$#``: returns G54 (3,) and updates the driver's WCO (G54 + G92)."""
        params = parse_parameters(self._command("$#", self.reply_timeout))
        if "G54" not in params or len(params["G54"]) < 3:
            raise ProtocolError(self.name, "the '$#' answer has no [G54:x,y,z] line")
        g54 = np.array(params["G54"][:3])
        g92 = np.array(params.get("G92", (0.0, 0.0, 0.0))[:3])
        with self._cv:
            self._wco = g54 + g92
            self._g92 = g92
        return g54

    def _do_home(self, st: Status) -> None:
        if not self.settings.get(22):
            raise SettingsMismatch(self.name, 22, "homing is disabled on the controller ($22=0)",
                                   "fit limit switches and set $22=1, or put the light at the rig origin by hand "
                                   "and call set_origin_here() (positions are then only as good as that placement)")
        not_in_check_mode(self, "home")
        if self._critical or self._asleep:
            self._soft_reset()
        self._command("$H", self._homing_bound(), poll=HomingDoor(self))
        self._command(_MODES, self.reply_timeout)
        # the startup lines ($N) ran before $H's ok: one may move (G28: '$#' is error:8 until G4P0's ok), one
        # switch the light on (M8: off again, so the range scan and the moves start in the dark)
        self._command("G4P0", self.move_timeout, poll=HoldWatch(self, "the motion of its startup lines"))
        apply_work_offset(self)
        light_back_off(self)
        r = self._query()
        if r.state != "Idle":
            raise ProtocolError(self.name, f"homing ended in state {r.state!r}, not Idle")
        with self._cv:
            self._homed, self._alarm_code, self.origin_by_hand = True, None, False
        st.update_progress(1.0)

    def _do_origin(self, x: float, y: float) -> None:
        if self.settings.get(22):
            raise SettingsMismatch(self.name, 22, "homing is enabled ($22=1): the origin comes from the "
                                   "limit switches", "call home() instead of set_origin_here()")
        self._check_travel(x, y)
        if self._critical or self._asleep:
            self._soft_reset()
        if self._query().state == "Alarm":
            self._command("$X", self.reply_timeout)
        self._command(_MODES, self.reply_timeout)
        self._command("G92.1", self.reply_timeout)    # a G92 (startup line) would be part of L20's offset
        self._command(f"G10L20P1X{x:.3f}Y{y:.3f}", self.reply_timeout)
        g54 = self._read_offsets()
        self._g54_set, self._frame_stale = (float(g54[0]), float(g54[1])), False
        here = self._work_pos(self._query())
        if not np.allclose(here[:2], (x, y), atol=max(self.tolerance_mm, 1e-3)):
            raise ProtocolError(self.name, f"after G10 L20 the controller reports ({here[0]:.3f}, {here[1]:.3f}) "
                                f"mm, not ({x:.3f}, {y:.3f}) mm")
        msg = (f"{self.name}: origin set by hand, the light taken to be at ({x:g}, {y:g}) mm: homing is "
               "disabled ($22=0), so every position is only as good as that placement and is lost by a stall "
               "or a reset during a move; fit limit switches and set $22=1 to home instead")
        log.warning("%s", msg)
        self.warnings.append(msg)
        with self._cv:
            self._homed, self._alarm_code, self.origin_by_hand = True, None, True

    def _do_unlock(self) -> None:
        if not self._homed:
            raise NeedsHoming(self.name, f"unlocking is not safe: {self._lost_reason}",
                              rehome_action(self, " instead (it resets the controller first when needed)"))
        if self._critical:
            self._soft_reset()      # ALARM:2: only a reset is heard; the position is kept
        if self._query().state != "Alarm":
            log.info("%s: unlock: nothing is locked", self.name)
        else:
            self._command("$X", self.reply_timeout)
        with self._cv:
            self._alarm_code = None

    def _switch(self, on: bool) -> None:
        """``M8`` / ``M9``: the light watch expects the change this line makes; refused in check mode."""
        what = "switch the light " + ("on" if on else "off")
        not_in_check_mode(self, what)
        with self._cv:
            self._light.sending(on)
        self._plain("M8" if on else "M9")
        not_in_check_mode(self, what, self._query())

    def _homing_bound(self) -> float:
        """s ``$H`` may take: Grbl answers no '?' while homing, so what the firmware itself may take (a quarter
        more for the acceleration), however short homing_timeout is."""
        return max(self.homing_timeout, 1.25 * homing_time_bound(self.settings) + self.reply_timeout)

    def _plain(self, line: str) -> None:
        """A line whose answer is only ``ok`` (M8/M9 wait for the planner: allow a whole move; a hold
        at rest holds them back until cycle start)."""
        self._command(line, self.move_timeout, poll=HoldWatch(self, repr(line)))

    def _check_travel(self, x: float, y: float) -> None:
        lo, hi = self._box
        if np.all((lo - 1e-6 <= (x, y)) & ((x, y) <= hi + 1e-6)):
            return
        raise OutsideTravel(self.name, f"target ({x:g}, {y:g}) mm is outside the travel X [{lo[0]:g}, {hi[0]:g}], "
                            f"Y [{lo[1]:g}, {hi[1]:g}] mm ($130={self.settings.get(130, 0):.3f}, "
                            f"$131={self.settings.get(131, 0):.3f} and the work offset); nothing was sent")

    def _do_move(self, st: Status, x: float, y: float, candidate: int | None = None) -> tuple[float, float]:
        check_reachable(self, candidate, x, y)
        if not self._homed:
            raise NeedsHoming(self.name, f"cannot move: {self._lost_reason}", rehome_action(self))
        self._check_travel(x, y)
        not_in_check_mode(self, "move")
        refresh_after_reset(self)       # a reset at rest ran the startup lines: G92 or G10 may have come back
        target = np.array([x, y])
        start = self._work_pos(self._report)[:2] if self._report is not None else target
        # the modes travel with the move: a reset at rest re-runs the controller's startup lines ($N,
        # grbl/protocol.c protocol_main_loop), which may leave G20, G91 or G55 behind
        (x0, y0), (x1, y1) = self.travel
        sx, sy = inside(x, x0, x1), inside(y, y0, y1)
        self._command(f"G21G90G54G0X{sx:.3f}Y{sy:.3f}", self.reply_timeout, poll=HoldWatch(self))
        # its 'ok' comes when the motion has ended; the timeout starts again while held or getting closer
        self._command("G4P0", self.move_timeout, poll=MoveWatch(self, st, target, start))
        r = self._query()
        not_in_check_mode(self, "move", r)
        pos = self._work_pos(r)[:2]
        if float(np.linalg.norm(target - pos)) > arrival_tolerance(self.settings, self.tolerance_mm):
            raise ProtocolError(self.name, f"controller is Idle at ({pos[0]:.3f}, {pos[1]:.3f}) mm, "
                                f"not at the target ({x:.3f}, {y:.3f}) mm")
        return float(pos[0]), float(pos[1])


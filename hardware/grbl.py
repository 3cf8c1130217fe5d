"""Light mover driver: an XY gantry running GRBL 1.1, over any ``serial.Serial``-like line.

The GRBL 1.1 interface (gnea/grbl ``doc/markdown/interface.md``) as used here:

- connect: wait for the welcome banner ``Grbl 1.1h ['$' for help]``; if none
  comes (the board does not reset on open), send a soft reset (0x18) to get it;
- line commands, one at a time, each answered by exactly one ``ok`` or
  ``error:N`` (raised as :class:`CommandRefused` with the code);
- ``$H`` homes (the ``ok`` comes when the cycle ends); ``G21G90`` then makes
  every ``G0 X.. Y..`` an absolute millimetre move in the work frame;
- the real-time ``?`` status report ``<Idle|MPos:x,y,z|FS:..|WCO:..>`` is
  polled at ``poll_hz`` until ``Idle`` at the target (``WPos = MPos - WCO``;
  either form is accepted);
- ``ALARM:N`` fails the running operation with :class:`DeviceAlarm`; alarms
  that lose position (1, 3, 6-9) require re-homing; ``$X`` unlock is only sent
  by :meth:`GrblMover.unlock` after an alarm that keeps position (2, 4, 5);
  a critical alarm (``[MSG:Reset to continue]``) is reset before homing;
- :meth:`GrblMover.stop` sends a soft reset (0x18); a reset during motion
  gives ``ALARM:3`` and therefore re-homing;
- a welcome banner we did not cause means the controller rebooted: the running
  operation fails, and nothing moves until the mover is homed again.

Threads: a reader thread owns the input side of the port; a worker thread runs
the operations one after another.  Both end in :meth:`GrblMover.close`.
"""

from __future__ import annotations

import queue
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.errors import Cancelled
from core.session import Rig
from hardware import transport
from hardware.errors import (
    GRBL_ALARMS,
    GRBL_ALARMS_KEEP_POSITION,
    GRBL_ERRORS,
    CommandRefused,
    DeviceAlarm,
    DeviceError,
    DeviceTimeout,
    Disconnected,
    NeedsHoming,
    ProtocolError,
)
from hardware.status import Status

_BANNER = re.compile(r"^Grbl (\S+) \[.*\]$")
_REPORT = re.compile(r"^<([A-Za-z]+)(?::\d+)?\|(.*)>$")
SOFT_RESET = b"\x18"


@dataclass(frozen=True)
class GrblReport:
    """One parsed ``?`` status report.

    Attributes
    ----------
    state : ``Idle``, ``Run``, ``Hold``, ``Jog``, ``Alarm``, ``Door``, ``Check``, ``Home``, ``Sleep``.
    mpos : (3,) machine position, mm, or None if the report gave WPos.
    wpos : (3,) work position, mm, or None if the report gave MPos.
    wco : (3,) work coordinate offset, mm, when the report carried it.
    feed : current feed rate, mm/min.
    """

    state: str
    mpos: tuple[float, ...] | None
    wpos: tuple[float, ...] | None
    wco: tuple[float, ...] | None
    feed: float


def parse_report(line: str) -> GrblReport | None:
    """Parse ``<State|MPos:..|FS:..|WCO:..>``; None if ``line`` is not a valid report."""
    m = _REPORT.match(line)
    if not m:
        return None
    fields: dict[str, tuple[float, ...]] = {}
    try:
        for item in m.group(2).split("|"):
            key, _, value = item.partition(":")
            if key in ("MPos", "WPos", "WCO", "FS", "F"):
                fields[key] = tuple(float(v) for v in value.split(","))
    except ValueError:
        return None
    if "MPos" not in fields and "WPos" not in fields:
        return None
    feed = fields.get("FS", fields.get("F", (0.0,)))[0]
    return GrblReport(m.group(1), fields.get("MPos"), fields.get("WPos"), fields.get("WCO"), feed)


class GrblMover:
    """A GRBL 1.1 XY light mover.

    Parameters
    ----------
    transport : an open ``serial.Serial`` (or alike: ``read``, ``write``,
        ``in_waiting``, ``close``; a read timeout of ~0.05 s).
    rig : the rig whose ``mover_xy_mm`` table maps candidates to XY, mm.
    name : device name for messages (default from the port).
    poll_hz : status polling rate while moving, Hz (GRBL advises <= 5-10).
    reply_timeout : s allowed for an ``ok``/``error`` or a status report.
    banner_timeout : s to wait for the welcome banner at connect and after a reset.
    homing_timeout, move_timeout : s for a whole homing cycle / a whole move.
    tolerance_mm : how close to the target counts as arrived.

    Raises
    ------
    DeviceTimeout if no GRBL banner arrives (wrong port, baud rate or device).
    """

    def __init__(self, transport: Any, rig: Rig, *, name: str | None = None, poll_hz: float = 5.0,
                 reply_timeout: float = 2.0, banner_timeout: float = 2.5, homing_timeout: float = 90.0,
                 move_timeout: float = 120.0, tolerance_mm: float = 0.01):
        self._t = transport
        self.rig = rig
        self.name = name or f"light mover on {getattr(transport, 'port', None) or 'serial line'}"
        self.poll_s = 1.0 / poll_hz
        self.reply_timeout = reply_timeout
        self.banner_timeout = banner_timeout
        self.homing_timeout = homing_timeout
        self.move_timeout = move_timeout
        self.tolerance_mm = tolerance_mm
        self.version: str | None = None
        self.messages: list[str] = []
        self.garbage_lines = 0
        self._cv = threading.Condition()
        self._wlock = threading.Lock()
        self._responses: list[tuple[str, int]] = []
        self._report: GrblReport | None = None
        self._report_seq = 0
        self._wco = np.zeros(3)
        self._banners = 0
        self._expected_banners = 0
        self._unexpected_banners = 0
        self._alarm_count = 0
        self._alarm_code: int | None = None
        self._critical = False
        self._cancels = 0
        self._disconnected: Disconnected | None = None
        self._homed = False
        self._lost_reason = "it has not been homed since connecting"
        self._closing = threading.Event()
        self._jobs: queue.Queue[tuple[Callable[[Status], Any], Status] | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read_loop, name="reflectscan-grbl-reader", daemon=True)
        self._worker = threading.Thread(target=self._work_loop, name="reflectscan-grbl-worker", daemon=True)
        self._reader.start()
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

    def home(self) -> Status:
        return self._submit("homing", self._do_home)

    def move_to_candidate(self, index: int) -> Status:
        try:
            x, y = self.rig.mover_xy(index)
        except Exception as e:  # InvalidRig: reported through the status like a device error
            return self._failed(e, f"move to candidate {index}")
        return self._submit(f"move to candidate {index} ({x:g}, {y:g}) mm", lambda st: self._do_move(st, x, y))

    def move_to_xy(self, x: float, y: float) -> Status:
        return self._submit(f"move to ({x:g}, {y:g}) mm", lambda st: self._do_move(st, float(x), float(y)))

    def position(self) -> tuple[float, float]:
        r = self._report
        if r is None:
            return (float("nan"), float("nan"))
        w = self._work_pos(r)
        return (float(w[0]), float(w[1]))

    def light_on(self) -> Status:
        return self._submit("light on", lambda st: self._command("M8", self.reply_timeout))

    def light_off(self) -> Status:
        return self._submit("light off", lambda st: self._command("M9", self.reply_timeout))

    def unlock(self) -> Status:
        """Send ``$X`` -- only after an alarm that kept position (GRBL alarms 2, 4, 5).

        The status fails with :class:`NeedsHoming` otherwise: unlocking a
        machine that lost its position would let it move to wrong places.
        """
        return self._submit("unlock", self._do_unlock)

    def stop(self) -> None:
        """Soft reset (0x18) at once: motion stops; the running operation fails with ``Cancelled``."""
        with self._cv:
            self._cancels += 1
            self._expected_banners += 1
            self._cv.notify_all()
        try:
            self._write(SOFT_RESET)
        except Disconnected:
            pass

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

    # ============================================================ reading
    def _read_loop(self) -> None:
        buf = b""
        while not self._closing.is_set():
            try:
                data = self._t.read(max(1, self._t.in_waiting))
            except Exception as e:  # SerialException is an OSError; anything else is fatal too
                if not self._closing.is_set():
                    self._lost(Disconnected(self.name, f"the serial line failed ({e})"))
                return
            if not data:
                continue
            buf += data
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                self._on_line(raw.decode("ascii", "replace").strip())

    def _lost(self, exc: Disconnected) -> None:
        with self._cv:
            self._disconnected = exc
            self._homed = False
            self._lost_reason = "the serial line was lost"
            self._cv.notify_all()

    def _on_line(self, line: str) -> None:
        with self._cv:
            if not line:
                return
            if line == "ok" or line.startswith("error:"):
                code = 0
                if line != "ok":
                    try:
                        code = int(line[6:])
                    except ValueError:
                        self.garbage_lines += 1
                        return
                self._responses.append(("ok" if code == 0 else "error", code))
            elif line.startswith("<"):
                r = parse_report(line)
                if r is None:
                    self.garbage_lines += 1
                    return
                if r.wco is not None:
                    self._wco = np.array(r.wco[:3])
                self._report = r
                self._report_seq += 1
            elif line.startswith("ALARM:"):
                try:
                    code = int(line[6:])
                except ValueError:
                    self.garbage_lines += 1
                    return
                self._alarm_code = code
                self._alarm_count += 1
                if code not in GRBL_ALARMS_KEEP_POSITION:
                    self._homed = False
                    self._lost_reason = f"ALARM:{code} ({GRBL_ALARMS.get(code, 'unknown alarm')})"
            elif _BANNER.match(line):
                self.version = _BANNER.match(line).group(1)  # type: ignore[union-attr]
                self._banners += 1
                self._critical = False
                self._responses.clear()  # a reset drops every line in flight
                if self._expected_banners > 0:
                    self._expected_banners -= 1
                else:
                    self._unexpected_banners += 1
                    self._homed = False
                    self._lost_reason = "the controller reset itself (welcome banner mid-session)"
            elif line.startswith("[MSG:"):
                self.messages.append(line)
                if "Reset to continue" in line:
                    self._critical = True
            elif line.startswith("[") or line.startswith("$"):
                self.messages.append(line)
            else:
                self.garbage_lines += 1
            self._cv.notify_all()

    # ============================================================ writing
    def _write(self, data: bytes) -> None:
        try:
            transport.write(self._t, self._wlock, data)
        except Exception as e:
            exc = Disconnected(self.name, f"cannot write to the serial line ({e})")
            self._lost(exc)
            raise exc from None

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
                with self._cv:
                    self._mark = (self._alarm_count, self._unexpected_banners, self._cancels)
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

    def _check(self) -> None:
        """Raise if something interrupted the running operation (call with ``_cv`` held)."""
        if self._closing.is_set():
            raise Disconnected(self.name, "the driver was closed", "reconnect the mover")
        if self._disconnected is not None:
            raise self._disconnected
        alarms, banners, cancels = self._mark
        if cancels != self._cancels:
            raise Cancelled(f"{self.name}: stopped by soft reset; "
                            + ("re-home before the next move" if not self._homed else "position kept"))
        if banners != self._unexpected_banners:
            raise DeviceError(self.name, "the controller reset itself (welcome banner mid-session): "
                              "its position is lost and the operation was dropped",
                              "check its power supply, re-home the mover and resume")
        if alarms != self._alarm_count:
            code = self._alarm_code or 0
            keeps = code in GRBL_ALARMS_KEEP_POSITION
            raise DeviceAlarm(self.name, code, f"ALARM:{code}: {GRBL_ALARMS.get(code, 'unknown alarm')}",
                              "clear the cause, then unlock ($X) and resume" if keeps
                              else "clear the cause (limit switch, obstacle), re-home the mover and resume",
                              position_lost=not keeps)

    def _settle_reset(self) -> None:
        """Wait for the banner of a soft reset we sent (so it is not taken for a reboot)."""
        deadline = time.monotonic() + self.banner_timeout
        with self._cv:
            while self._expected_banners > 0 and self._disconnected is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    self._expected_banners = 0
                    raise DeviceTimeout(self.name, f"no welcome banner within {self.banner_timeout:g} s "
                                        "after a soft reset")
                self._cv.wait(left)

    def _command(self, line: str, timeout: float) -> None:
        """Send one line; return on ``ok``.  Raises CommandRefused on ``error:N``."""
        with self._cv:
            self._check()
            self._responses.clear()
        self._write(line.encode("ascii") + b"\n")
        deadline = time.monotonic() + timeout
        with self._cv:
            while True:
                self._check()
                if self._responses:
                    kind, code = self._responses.pop(0)
                    if kind == "ok":
                        return
                    raise CommandRefused(self.name, code, line,
                                         f"GRBL refused {line!r} with error:{code} "
                                         f"({GRBL_ERRORS.get(code, 'see the GRBL error table')})")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DeviceTimeout(self.name, f"no reply to {line!r} within {timeout:g} s")
                self._cv.wait(min(left, 0.1))

    def _query(self) -> GrblReport:
        """Send ``?`` and return the next status report."""
        with self._cv:
            self._check()
            seq = self._report_seq
        self._write(b"?")
        deadline = time.monotonic() + self.reply_timeout
        with self._cv:
            while self._report_seq == seq:
                self._check()
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DeviceTimeout(self.name, f"no status report within {self.reply_timeout:g} s "
                                        "(the controller stopped answering)")
                self._cv.wait(min(left, 0.1))
            assert self._report is not None
            return self._report

    def _work_pos(self, r: GrblReport) -> np.ndarray:
        if r.wpos is not None:
            return np.array(r.wpos[:3])
        return np.array(r.mpos[:3]) - self._wco  # type: ignore[index]

    # ============================================================ operations
    def _connect(self) -> None:
        with self._cv:
            self._expected_banners = 1  # the banner of power-up, or of our reset below
        for attempt in range(2):
            deadline = time.monotonic() + self.banner_timeout
            with self._cv:
                while self._banners == 0 and self._disconnected is None:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self._cv.wait(min(left, 0.1))
                if self._disconnected is not None:
                    raise self._disconnected
                if self._banners:
                    break
            if attempt == 0:
                self._write(SOFT_RESET)  # boards that do not reset on open answer a reset with the banner
        else:
            raise DeviceTimeout(self.name, f"no GRBL welcome banner within {2 * self.banner_timeout:g} s",
                                "check that the port is the light mover, at 115200 baud, and that it is powered")
        with self._cv:
            self._expected_banners = 0
            self._mark = (self._alarm_count, self._unexpected_banners, self._cancels)
        self._query()  # the first report carries WCO and the state

    def _do_home(self, st: Status) -> None:
        if self._critical:
            with self._cv:
                self._expected_banners += 1
            self._write(SOFT_RESET)
            self._settle_reset()
            with self._cv:
                self._mark = (self._alarm_count, self._unexpected_banners, self._cancels)
        self._command("$H", self.homing_timeout)
        self._command("G21G90", self.reply_timeout)
        r = self._query()
        with self._cv:
            self._homed = True
            self._alarm_code = None
        st.update_progress(1.0)
        if r.state != "Idle":
            raise ProtocolError(self.name, f"homing ended in state {r.state!r}, not Idle")

    def _do_unlock(self, st: Status) -> None:
        code = self._alarm_code
        if code is None or code not in GRBL_ALARMS_KEEP_POSITION or not self._homed:
            raise NeedsHoming(self.name, f"unlocking is not safe: {self._lost_reason}")
        self._command("$X", self.reply_timeout)
        with self._cv:
            self._alarm_code = None

    def _do_move(self, st: Status, x: float, y: float) -> tuple[float, float]:
        if not self._homed:
            raise NeedsHoming(self.name, f"cannot move: {self._lost_reason}")
        start = self._work_pos(self._report) if self._report is not None else np.zeros(3)
        target = np.array([x, y])
        total = float(np.linalg.norm(target - start[:2])) or 1.0
        self._command(f"G0X{x:.3f}Y{y:.3f}", self.reply_timeout)
        deadline = time.monotonic() + self.move_timeout
        idle_away = 0
        while True:
            r = self._query()
            pos = self._work_pos(r)[:2]
            left = float(np.linalg.norm(target - pos))
            st.update_progress(1.0 - left / total)
            if r.state == "Idle" and left <= self.tolerance_mm:
                return float(pos[0]), float(pos[1])
            if r.state == "Idle":
                idle_away += 1
                if idle_away > 5:
                    raise ProtocolError(self.name, f"controller is Idle at ({pos[0]:.3f}, {pos[1]:.3f}) mm, "
                                        f"not at the target ({x:.3f}, {y:.3f}) mm")
            elif r.state == "Alarm":
                with self._cv:
                    self._check()
                raise DeviceAlarm(self.name, self._alarm_code or 0, "controller entered Alarm state during the move")
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.name, f"move to ({x:g}, {y:g}) mm not finished within "
                                    f"{self.move_timeout:g} s")
            t_next = time.monotonic() + self.poll_s
            with self._cv:
                while (left_s := t_next - time.monotonic()) > 0:
                    self._cv.wait(left_s)
                    self._check()

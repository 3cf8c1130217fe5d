"""The Grbl 1.1 line protocol as the light-mover driver sees it (base of :class:`hardware.grbl.GrblMover`).

One reader thread owns the input side of the port and sorts every line (gnea/grbl
``doc/markdown/interface.md``): ``ok`` / ``error:N`` answer the one line in flight; ``<...>`` is a
status report (:func:`hardware.grbl_report.parse_report`); ``ALARM:N`` fails the running
operation (1, 3, 6-9 also clear the homed flag; 1 and 2 are critical; 7-9 announce a stray
``ok`` and a self-reset); the welcome banner is a reset, expected after our own 0x18 or a failed
homing, else a reboot that fails the operation and loses the position; ``[...]`` and ``$N=...``
lines are collected for the command in flight; ``>line:ok`` / ``>line:error:N`` report a startup line
the controller ran itself (after a reset or ``$H``: not an answer to ours).  After a critical alarm
(``[MSG:Reset to continue]``) Grbl hears nothing but a soft reset, so no line is sent until one.
docs/hardware.md, "Operations".
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import Cancelled
from hardware import transport
from hardware.errors import CommandRefused, DeviceAlarm, DeviceError, DeviceTimeout, Disconnected
from hardware.grbl_codes import (
    ERROR_ACTIONS,
    GRBL_ALARMS,
    GRBL_ALARMS_CRITICAL,
    GRBL_ALARMS_HOMING_SELF_RESET,
    GRBL_ALARMS_KEEP_POSITION,
    GRBL_ERRORS,
    alarm_action,
)
from hardware.grbl_light import LightWatch
from hardware.grbl_lockout import (
    await_reset_heard,
    check_locked,
    late_reset,
    locked_out,
    no_reply,
    reset_heard,
    stop_message,
)
from hardware.grbl_report import GrblReport, grbl_line, parse_report, shown

_BANNER = re.compile(r"^Grbl (\S+) \[.*\]$")
#: the longest line we wait for the end of, bytes (Grbl 1.1's longest, a $# report, is under 100)
MAX_LINE_BYTES = 4096
SOFT_RESET = b"\x18"
log = logging.getLogger(__name__)


class GrblLink:
    """Reader thread, line accounting and waiting; the driver's operations build on it.

    Subclasses set ``name``, ``reply_timeout``, ``banner_timeout`` and ``poll_s``
    before calling :meth:`_start_link`.
    """

    name: str
    reply_timeout: float
    banner_timeout: float
    poll_s: float

    def _start_link(self, port: Any) -> None:
        self._t = port
        self.version: str | None = None
        self.messages: list[str] = []
        self.garbage_lines = 0
        self.overrides: tuple[float, ...] = (100.0, 100.0, 100.0)  # feed, rapid, spindle %, from Ov: reports
        self._cv = threading.Condition()
        self._wlock = threading.Lock()
        self._responses: list[tuple[str, int]] = []
        self._info: list[str] = []
        self._report: GrblReport | None = None
        self._report_seq = 0
        self._wco = np.zeros(3)
        self._banners = self._expected_banners = self._unexpected_banners = 0
        self._alarm_count = 0
        self._alarm_code: int | None = None
        self._critical = self._asleep = False   # asleep: $SLP ([MSG:Sleeping]), only a reset wakes it
        self._critical_msg = False    # [MSG:Reset to continue] is out: a reset is heard from now on
        self._reset_sent = False      # our 0x18 is out, its banner not yet in
        self._stop_deferred = 0.0     # a stop() during ALARM:1/2's pause: its 0x18 waits for the message (until)
        self._spare_banner_until = 0.0   # a stop's 0x18 in a reset under way: a banner of its own, or none (until)
        self._door = False            # in the safety-door state ([MSG:Check Door], a Door report)
        self._check_mode = False      # in check mode ($C: [MSG:Enabled], a Check report): nothing moves
        self._light = LightWatch()    # times Grbl switched the coolant (our light) off itself
        self._cancels = 0
        self._disconnected: Disconnected | None = None
        self._homed = False
        self._frame_stale = False     # a reset since the work offset was set: startup lines may have moved it
        self._g54_set: tuple[float, float] | None = None   # the G54 XY homing or set_origin_here() left, mm
        self._lost_reason = "it has not been homed since connecting"
        self._mark = (0, 0, 0)
        self._closing = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name="reflectscan-grbl-reader", daemon=True)
        self._reader.start()

    # ============================================================ reading
    def _read_loop(self) -> None:
        buf = b""
        while not self._closing.is_set():
            try:
                data = self._t.read(max(1, self._t.in_waiting))
            except Exception as e:  # SerialException is an OSError; anything else is fatal too
                if not self._closing.is_set():
                    self._lost(Disconnected(self.name, transport.line_failed(e)))
                return
            if self._stop_deferred:
                with self._cv:
                    late_reset(self)
            if not data:
                continue
            buf += data
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                line = grbl_line(raw)          # None: noise; "" an empty line
                if line != "":
                    with self._cv:
                        self._on_line(line) if line is not None else self._on_garbage()
                        self._cv.notify_all()
            if len(buf) > MAX_LINE_BYTES:     # noise without line ends (a wrong baud rate, another device)
                buf = b""
                with self._cv:
                    self._on_garbage()

    def _lost(self, exc: Disconnected) -> None:
        with self._cv:
            self._disconnected = exc
            self._set_lost("the serial line was lost")
            self._cv.notify_all()

    def _set_lost(self, reason: str) -> None:
        self._homed = False
        self._lost_reason = reason

    def _on_garbage(self) -> None:
        self.garbage_lines += 1
        self._light.lost_line()           # it may have been a report: the Ov: clock lost count

    def _on_line(self, line: str) -> None:
        """Sort one line (called with ``_cv`` held).  Grbl writes printable ASCII, and stored bytes as they
        are in ``[VER:...]``, ``$N0=...`` and ``>line:ok`` (``grbl_line``): the read loop takes any other line
        for noise, never a startup line, a message or a report (it reached the terminal)."""
        if line == "ok" or line.startswith("error:"):
            code = 0 if line == "ok" else _int(line[6:])
            if code is None:
                self.garbage_lines += 1
            else:
                self._responses.append(("ok" if code == 0 else "error", code))
                self._light.answered(code == 0)
        elif line.startswith("<"):
            self._on_report(line)
        elif line.startswith("ALARM:"):
            code = _int(line[6:])
            if code is None:
                self.garbage_lines += 1
            else:
                self._on_alarm(code)
        elif _BANNER.match(line):
            self._on_banner(_BANNER.match(line).group(1))  # type: ignore[union-attr]
        elif line.startswith(">"):
            self._on_startup_line(line)
        elif line.startswith("[") or line.startswith("$"):
            self.messages.append(line)
            del self.messages[:-200]
            self._info.append(line)
            if line == "[MSG:Reset to continue]":
                reset_heard(self)
            elif line == "[MSG:Sleeping]":
                self._fall_asleep()
            elif line in ("[MSG:Enabled]", "[MSG:Disabled]"):   # $C on; off: Grbl resets, the position kept
                self._check_mode = line == "[MSG:Enabled]"
                self._expected_banners += line == "[MSG:Disabled]"
            self._enter_door(self._door or line == "[MSG:Check Door]")
        else:
            self._on_garbage()

    def _on_report(self, line: str) -> None:
        r = parse_report(line)
        if r is None:
            self.garbage_lines += 1
            self._light.lost_line()
            return
        if r.wco is not None:
            self._wco = np.array(r.wco[:3])
        self._light.report(r.wco is not None, r.overrides, r.overrides is not None and r.overrides != self.overrides,
                           r.accessories, r.state, r.spindle)
        if r.overrides is not None:
            self._on_overrides(r.overrides)
        self._enter_door(r.state == "Door")
        self._check_mode = r.state == "Check"
        if r.state == "Sleep":
            self._fall_asleep()
        self._report = r
        self._report_seq += 1

    def _on_overrides(self, ov: tuple[float, ...]) -> None:
        """``Ov:feed,rapid[,spindle]`` %: said once per change away from 100 % (moves take longer)."""
        if ov[:2] != self.overrides[:2] and any(v != 100 for v in ov[:2]):
            log.warning("%s: the controller's overrides are feed %g %%, rapid %g %% (set at the controller, not by "
                        "this driver): moves take longer", self.name, *ov[:2])
        self.overrides = tuple(ov)

    def _enter_door(self, door: bool) -> None:
        """The safety-door state from a report or message: entering it switches the light off."""
        if door and not self._door:
            self._light.switched_off()
        self._door = door

    def _fall_asleep(self) -> None:
        """Sleep (system.c ``$SLP``): spindle, coolant (the light) and steppers off; no line runs until a reset."""
        if not self._asleep:
            self._asleep = True
            self._light.switched_off()
            self._set_lost("the controller went to sleep ($SLP): its steppers were off")

    def _on_startup_line(self, line: str) -> None:
        """``>G20:ok``: a stored ``$N`` line Grbl ran at boot or after ``$H`` (interface.md, "Startup Line
        Execution"); its ``:ok`` is not a response to count."""
        self.messages.append(line)
        del self.messages[:-200]
        self._light.startup_line(line)
        if not line.endswith(":ok"):
            log.warning("%s: the controller's startup line failed: %s (see $N)", self.name, shown(line))

    def _on_alarm(self, code: int) -> None:
        self._alarm_code = code
        self._alarm_count += 1
        self._light.switched_off()    # mc_reset() stops the coolant at once
        if code not in GRBL_ALARMS_KEEP_POSITION:
            self._set_lost(f"ALARM:{code} ({GRBL_ALARMS.get(code, 'unknown alarm')})")
        if code in GRBL_ALARMS_CRITICAL:
            self._critical, self._critical_msg = True, False
        if code in GRBL_ALARMS_HOMING_SELF_RESET and not self._reset_sent:
            self._expected_banners += 1   # a stray 'ok' for $H, then the controller resets itself (after our
            # own 0x18 its banner is that reset's: a stop in the pull-off is ALARM:8 on Grbl 1.1h)

    def _on_banner(self, version: str) -> None:
        self.version = version
        self._banners += 1
        self._light.reset()           # a reset boots with the coolant off, its report counters at 0
        self._critical = self._critical_msg = self._door = self._check_mode = self._asleep = False
        self._reset_sent, self._frame_stale = False, True
        self._responses.clear()  # a reset drops every line in flight (and the stray 'ok' before it)
        self._info.clear()
        if self._expected_banners > 0:
            self._expected_banners -= 1
        elif time.monotonic() < self._spare_banner_until:
            self._spare_banner_until = 0.0     # the stop's 0x18 came once Grbl's own reset had begun
        else:
            self._unexpected_banners += 1
            self._set_lost("the controller reset itself (welcome banner mid-session)")

    # ============================================================ writing
    def _write(self, data: bytes) -> None:
        try:
            transport.write(self._t, self._wlock, data)
        except Exception as e:
            exc = Disconnected(self.name, f"cannot write to the serial line ({e})")
            self._lost(exc)
            raise exc from None

    def _soft_reset(self) -> None:
        """Send 0x18 and wait for its banner (the controller keeps its position unless it was moving);
        after ``ALARM:1``/``2`` only once the reset is heard (:func:`hardware.grbl_lockout.await_reset_heard`)."""
        with self._cv:
            await_reset_heard(self)
            self._expected_banners += 1
            self._reset_sent = True
        self._write(SOFT_RESET)
        self._settle_reset()
        self._set_mark()

    # ============================================================ waiting
    def _set_mark(self) -> None:
        with self._cv:
            self._mark = (self._alarm_count, self._unexpected_banners, self._cancels)

    def _check(self) -> None:
        """Raise if something interrupted the running operation (call with ``_cv`` held)."""
        if self._closing.is_set():
            raise Disconnected(self.name, "the driver was closed", "reconnect the mover")
        if self._disconnected is not None:
            raise self._disconnected
        alarms, banners, cancels = self._mark
        if cancels != self._cancels:
            self._wait_banners(time.monotonic() + self.banner_timeout + 1.0)
            if self._disconnected is not None:
                raise self._disconnected
            raise Cancelled(stop_message(self, alarms))
        if banners != self._unexpected_banners:
            raise DeviceError(self.name, "the controller reset itself (welcome banner mid-session): "
                              "its position is lost and the operation was dropped",
                              "check its power supply, re-home the mover and resume")
        if alarms != self._alarm_count:
            code = self._alarm_code or 0
            raise DeviceAlarm(self.name, code, f"ALARM:{code}: {GRBL_ALARMS.get(code, 'unknown alarm')}",
                              alarm_action(code), position_lost=code not in GRBL_ALARMS_KEEP_POSITION)

    def _wait_banners(self, deadline: float) -> None:
        """Wait (``_cv`` held) until every expected banner has come."""
        while self._expected_banners > 0 and self._disconnected is None and not self._closing.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                self._expected_banners = 0
                raise DeviceTimeout(self.name, f"no welcome banner within {self.banner_timeout:g} s "
                                    "after a reset")
            self._cv.wait(min(left, 0.1))

    def _settle_reset(self) -> None:
        """Wait for the banners of resets we caused or expect (so they are not taken for a reboot)."""
        with self._cv:
            self._wait_banners(time.monotonic() + self.banner_timeout + 1.0)

    def _command(self, line: str, timeout: float, poll: Callable[[], bool] | None = None) -> list[str]:
        """Send one line; on ``ok`` return the information lines that came before it.

        ``poll`` is called every ``poll_s`` while waiting (to ask ``?`` for the progress display);
        while it returns True (the controller holds the motion, or is getting there) the
        ``timeout`` starts again.  Raises CommandRefused on ``error:N`` (``error:9`` says why the
        controller is locked: :func:`hardware.grbl_lockout.locked_out`), DeviceTimeout without an answer.
        """
        try:
            return self._exchange(line, timeout, poll)
        except CommandRefused as e:
            if e.code != 9:
                raise
            raise locked_out(self, e) from None

    def _exchange(self, line: str, timeout: float, poll: Callable[[], bool] | None) -> list[str]:
        """:meth:`_command` without the explanation of ``error:9``."""
        with self._cv:
            self._check()
            check_locked(self)
            self._responses.clear()
            self._info.clear()
        self._write(line.encode("ascii") + b"\n")
        deadline = time.monotonic() + timeout
        next_poll = time.monotonic() + self.poll_s
        with self._cv:
            while True:
                self._check()
                if self._responses:
                    kind, code = self._responses.pop(0)
                    if kind == "ok":
                        return list(self._info)
                    raise CommandRefused(self.name, code, line,
                                         f"GRBL refused {line!r} with error:{code} "
                                         f"({GRBL_ERRORS.get(code, 'see the GRBL error table')})",
                                         ERROR_ACTIONS.get(code))
                now = time.monotonic()
                if now >= deadline:
                    raise no_reply(self, line, timeout, poll)
                if poll is not None and now >= next_poll:
                    next_poll = now + self.poll_s
                    self._cv.release()
                    try:
                        if poll():
                            deadline = time.monotonic() + timeout
                    finally:
                        self._cv.acquire()
                    continue
                self._cv.wait(min(deadline - now, (next_poll - now) if poll else 0.1, 0.1))

    def _query(self) -> GrblReport:
        """Send ``?`` and return the next status report."""
        with self._cv:
            self._check()
            check_locked(self)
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


def _int(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None

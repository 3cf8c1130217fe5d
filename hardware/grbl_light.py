"""Noticing that Grbl switched the light (flood coolant, ``M8``) off by itself: the driver's light watch.

Used by :class:`hardware.grbl_link.GrblLink` (reader thread, ``_cv`` held).  Alarms, resets, the safety
door and sleep stop the coolant; anything else (the flood toggle 0xA0, an ``M9`` not ours) shows only in
``A:``, which comes with ``Ov:`` (gnea/grbl ``report.c``; ``$10`` changes neither): every 10 reports idle,
20 busy, never with ``WCO:`` (it moves to the next report), and at once after a coolant, spindle or
override change (``report_ovr_counter = 0``).  :class:`OvClock` follows that counter from the reports
since the banner, so an ``Ov:`` out of turn tells of a toggle off and on again, unless the spindle's
``FS:`` speed or ``A:`` letters changed meanwhile (a foreign spindle command forces it too).
docs/hardware.md, "Acquisition".
"""

from __future__ import annotations

import logging
import re
from typing import Any

from core.errors import Cancelled
from hardware.errors import CommandRefused, DeviceError

#: report states Grbl counts as busy for the refresh (report.c: STATE_HOMING | CYCLE | HOLD | JOG | SAFETY_DOOR)
BUSY_STATES = ("Home", "Run", "Hold", "Jog", "Door")
#: config.h: REPORT_OVR_REFRESH_IDLE_COUNT, REPORT_OVR_REFRESH_BUSY_COUNT
OVR_REFRESH_IDLE, OVR_REFRESH_BUSY = 10, 20
#: a coolant word of a line as Grbl stores it (upper case, no spaces): M7 mist, M8 flood (on), M9 (both off)
_COOLANT = re.compile(r"M0*([789])(?:\.0*)?(?![0-9.])")
log = logging.getLogger("hardware.grbl")


def coolant_of(line: str) -> bool | None:
    """Whether ``line`` leaves the coolant (the light) on (M7, M8) or off (M9); None: it has no coolant word."""
    words = _COOLANT.findall(line)
    return None if not words else words[-1] != "9"


def startup_light(lines: list[str]) -> str:
    """The ``$N`` answer's line that leaves the light on after a reset ("": none), as ``$N0=M8``: Grbl runs the
    stored lines after every reset not in Alarm and after ``$H`` (protocol.c, system.c)."""
    state, which = None, ""
    for line in lines:
        if line.startswith("$N") and "=" in line:
            now = coolant_of(line.split("=", 1)[1])
            if now is not None:
                state, which = now, line
    return which if state else ""


class OvClock:
    """The values Grbl's ``report_ovr_counter`` may hold now (an empty set: not known)."""

    def __init__(self) -> None:
        self.may: set[int] = {0}

    def reset(self) -> None:
        """A reset (welcome banner): ``sys`` is zeroed."""
        self.may = {0}

    def maybe_zeroed(self) -> None:
        """Something of ours may have set the counter to 0 (``M8``/``M9`` when the parser's coolant changed)."""
        if self.may:
            self.may = self.may | {0}

    def lose(self) -> None:
        """A report may have gone by unread (a garbled line, a query unanswered): the count is not known."""
        self.may = set()

    @property
    def known(self) -> bool:
        return bool(self.may)

    def report(self, has_wco: bool, has_ov: bool, state: str) -> bool:
        """Follow one report; True if it carries an ``Ov:`` that no value the counter may hold explains."""
        may = {1 if has_wco and v == 0 else v for v in self.may}
        if has_ov:
            forced = bool(may) and 0 not in may
            self.may = {(OVR_REFRESH_BUSY if state in BUSY_STATES else OVR_REFRESH_IDLE) - 1}
            return forced
        self.may = {v - 1 for v in may if v > 0}
        return False


class LightWatch:
    """Counts the times the controller switched the light off by itself (:attr:`breaks`)."""

    def __init__(self) -> None:
        self.breaks = 0
        self.flood: bool | None = None   # the light relay as last known (None: not yet known)
        self.clock = OvClock()
        self.pending: bool | None = None  # our own M8 (True) / M9 (False) awaiting its answer
        self.speed: float | None = None   # the spindle's FS: speed in the last report (None: not yet known)
        self.letters: str | None = None   # its A: letters (S, C) in the last Ov: report
        self.spindle_moved = False        # the spindle changed since the last Ov: (which forces the next)
        self.by_startup = False           # a startup line switched the light on (the driver switches it off)

    def switched_off(self) -> None:
        """An alarm, a reset or the safety door: Grbl stops the coolant (counted once per event)."""
        self.breaks += 1
        self.flood = False

    def reset(self) -> None:
        self.switched_off()
        self.clock.reset()
        self.pending, self.by_startup = None, False
        self.speed, self.letters, self.spindle_moved = None, None, False

    def lost_line(self) -> None:
        """A line that could have been a report was not read as one: no ``Ov:`` is out of turn until the next."""
        self.clock.lose()

    def sending(self, on: bool) -> None:
        """Our ``M8`` (on) or ``M9`` is about to be sent."""
        self.pending = on

    def answered(self, ok: bool) -> None:
        """The ``ok``/``error`` of the line in flight: ours switched the light (and reported it at once)."""
        if self.pending is not None and ok:
            self.flood = self.pending
            self.clock.maybe_zeroed()
        self.pending = None

    def startup_line(self, line: str) -> None:
        """A ``>line:ok`` (or ``>line:error:N``) the controller ran itself: an M7/M8 in it switched the light on,
        an M9 off (round 14, /work/grblsim/r14/m8.out: ``>M8:ok`` after a stop at rest)."""
        self.clock.maybe_zeroed()
        state = coolant_of(line[1:-3]) if line.endswith(":ok") else None
        if state is not None:
            self.flood = self.by_startup = state

    def report(self, has_wco: bool, overrides: tuple[float, ...] | None, changed: bool, accessories: str,
               state: str, spindle: float = 0.0) -> None:
        """One status report; ``changed``: its ``Ov:`` values differ from the last ones (that forces it too);
        ``spindle``: its ``FS:`` spindle speed.  A spindle change forces ``Ov:`` as well (spindle_set_state()):
        a new speed, or other spindle letters in ``A:``, explain an early one."""
        forced = self.clock.report(has_wco, overrides is not None, state)
        self.spindle_moved |= self.speed is not None and spindle != self.speed
        self.speed = spindle
        if overrides is None:
            return
        letters = "".join(c for c in accessories if c in "SC")
        self.spindle_moved |= self.letters is not None and letters != self.letters
        self.letters = letters
        flood = "F" in accessories
        if self.flood and (not flood or (forced and not changed and not self.spindle_moved)):
            self.breaks += 1     # turned off, or off and on again since the last report (an early Ov:)
        self.flood, self.spindle_moved = flood, False


def ask_light(m: Any) -> int:
    """:meth:`hardware.grbl.GrblMover.light_interruptions`: ``?`` until a report tells whether the light's relay
    changed since the last one (it carries ``Ov:``, or the counter is known and it carries no ``WCO:``, which
    would have pushed a forced ``Ov:`` to the next report); returns the count of breaks."""
    for _ in range(2 * OVR_REFRESH_BUSY + 2):
        try:
            r = m._query()
        except (DeviceError, Cancelled):
            with m._cv:
                m._light.lost_line()   # its report may still come, or never: the clock lost count
            break      # an alarm, a reset, a stop, a lost line: counted already, or the next operation says so
        with m._cv:
            if r.overrides is not None or (r.wco is None and m._light.clock.known):
                break
    with m._cv:
        return int(m._light.breaks)


def light_back_off(m: Any) -> None:
    """Before a move, and after homing: a light a startup line switched on (``$N0=M8``) is switched off
    again (``M9``), so that every move and capture starts with the light off, as the driver holds it."""
    with m._cv:
        on, m._light.by_startup = m._light.by_startup, False
    if on:
        log.info("%s: a startup line switched the light on; switching it off (M9)", m.name)
        m._switch(False)


def light_after_reset(m: Any) -> None:
    """After a reset (a stop at rest, connect): a startup line that switches the light on (``m.startup_light``)
    has it switched off again at once (``M9``), not only before the next move (round 15).  Grbl reads no line
    before system_execute_startup() returns, so ``M9``'s ``ok`` comes after the last ``>line:ok``; in Alarm
    (a reset in motion, the power-up lock) the lines do not run and nothing is sent."""
    if not m.startup_light or m._query().state in ("Alarm", "Sleep", "Door", "Check"):
        return
    log.info("%s: the reset ran the startup line %s, which switched the light on; switching it off (M9)",
             m.name, m.startup_light)
    m._switch(False)
    with m._cv:
        m._light.by_startup = False


def read_startup_light(m: Any) -> str:
    """At connect: ``$N``'s line that switches the light on after every reset (:func:`startup_light`), kept in
    ``m.startup_light`` and returned as a warning ("" if none)."""
    try:
        m.startup_light = startup_light(m._command("$N", m.reply_timeout))
    except CommandRefused:
        m.startup_light = ""
    if not m.startup_light:
        return ""
    return (f"{m.name}: the controller's startup line {m.startup_light} switches the light on after every homing "
            "and every reset at rest; the driver switches it off again (M9) as soon as the line has run, so the "
            f"light is on only for a texture; clear it ({m.startup_light.split('=')[0]}=) if nothing else needs it")

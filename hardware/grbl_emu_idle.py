"""The end of every motion in the Grbl emulator: the stepper's idle lock (``$1``), as Grbl 1.1h runs it.

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`.  When the stepper ISR finds its segment buffer empty
it calls ``st_go_idle()`` (``grbl/stepper.c``), which, unless ``$1=255`` or homing, waits ``delay_ms($1)``
in the interrupt before it flags the cycle stop: the main program is frozen that long (state still ``Run``,
no ``ok``, ``?`` answered after it).  A soft reset meanwhile finds a cycle: ``ALARM:3``, printed ``$1`` ms
later, as in motion (``mc_reset()``'s own ``st_go_idle()`` waits, even at 255); every boot waits ``$1``
too (``st_reset()``).  Host build figures: docs/hardware.md, "Checked against the real firmware (round 14)";
/work/grblsim/r14/timing.py, lockreset.py, bootdelay.py.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

#: ``$1`` (step idle delay, ms) that keeps the motors enabled and skips the delay (stepper.c st_go_idle())
KEEP_ENABLED = 255


class EmulatorIdle:
    """The ``$1`` lock at the end of motion (see the module docstring)."""

    # state provided by GrblEmulator
    state: str
    settings: dict[int, float]
    motion_ended_at: float | None
    planner: Any
    _stuck_home: bool
    _jog_cancel: bool
    _report_pending: bool
    _braking_lock = False          # a hold's braking is over, the lock not yet: the reports still say Hold:1
    _busy_until: float | None
    _after_busy: Callable[[float], None] | None

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _halt(self, now: float) -> None: ...
        def _alarm(self, code: int, now: float, then: Callable[[float], None] | None = None) -> None: ...
        def _reboot(self, now: float) -> None: ...
        def _report(self, now: float) -> None: ...

    def _motion_ended(self, end: float) -> bool:
        """The last block ran out at ``end`` (s, monotonic): at the end of motion Idle at once or after the
        idle lock; at the end of a hold's braking ``Hold:0`` after it (host build at ``$1=100``: the reports
        frozen 110 ms, the one after still ``Hold:1``, ``r14/p2_holdend.real``); a jog cancel's braking waits it
        twice (``p2_jogend.real``: ``Jog`` after the first, Idle after the second).  True if the lock holds now."""
        hold = self.state == "Hold" and not self._stuck_home
        cancel = self.state == "Jog" and self._jog_cancel
        if not hold and not cancel:
            if not (self.planner.empty and self.state in ("Run", "Jog")):
                return False
            self.motion_ended_at = end
            if not self._idle_s():
                self.state = "Idle"
                return False
        if not self._idle_s():
            return False
        self._braking_lock = hold
        self._busy_until, self._after_busy = end + self._idle_s(), self._cycle_stop
        return True

    def _idle_s(self) -> float:
        """st_go_idle()'s wait without an alarm: ``$1`` ms, none at ``$1=255``, s.  main() calls it at every
        boot too (st_reset()): a reset at rest answers with its banner 3 ms + ``$1`` later on the host build
        (``r14/bootdelay.real``: 0.503, 0.528, 0.603, 0.503 s at ``$1`` = 0, 25, 100, 255)."""
        ms = float(self.settings.get(1, 25))
        return 0.0 if ms >= KEEP_ENABLED else ms / 1000.0

    def _cycle_stop(self, now: float) -> None:
        """EXEC_CYCLE_STOP after the lock (protocol.c): the cycle ends, after a ``?`` that came meanwhile is
        answered (protocol_exec_rt_system() reports first: ``<Run|MPos:10.000...`` then Idle on the host build)."""
        if self._report_pending:
            self._report(now)
        self._braking_lock = False
        if self.state == "Jog" and self._jog_cancel:      # protocol.c: the cancel's st_reset() waits $1 again
            self._busy_until, self._after_busy = now + self._idle_s(), self._reset_done
        elif self.state in ("Run", "Jog"):
            self.state = "Idle"

    def _reset_done(self, now: float) -> None:
        """The jog cancel's st_reset() is over: the emulator's tick ends the cancel (Idle)."""

    def _in_idle_lock(self) -> bool:
        return self._busy_until is not None and self._after_busy in (self._cycle_stop, self._reset_done)

    def _reset_in_cycle(self, now: float) -> None:
        """0x18 in motion, in a hold or in the idle lock: the steppers stop now, ALARM:3 after ``$1`` ms."""
        if self._busy_until is not None and self._after_busy == self._abort_alarm:
            return                           # a reset already under way: mc_reset() does nothing
        self._halt(now)
        self._busy_until, self._after_busy = now + float(self.settings.get(1, 25)) / 1000.0, self._abort_alarm

    def _abort_alarm(self, now: float) -> None:
        self._alarm(3, now, then=self._reboot)

"""Feed, rapid and spindle overrides and the coolant toggle of the Grbl emulator, as Grbl 1.1h applies them.

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`.  From ``grbl/serial.c``, ``protocol.c``
(``protocol_exec_rt_system``), ``planner.c`` and ``config.h``: 0x90 feed 100 %, 0x91/0x92 +/-10 %,
0x93/0x94 +/-1 % (10-200 %); 0x95 rapid 100 %, 0x96 50 %, 0x97 25 %; 0x99-0x9D the spindle likewise;
0x9E (spindle stop, only in Hold: no spindle here) and 0xA1 (mist: M7 is off in the stock build)
are ignored; 0xA0 toggles flood coolant (our light) and the parser's M8/M9 in Idle, Run or Hold.
A feed or rapid change re-plans the motion at once (the running block from its present speed):
rapids run at ``r %`` of the axis-limited rate, feeds at ``f %`` of F up to it, jogs and homing
ignore overrides.  A change shows in the next report's ``Ov:`` (``report_ovr_counter = 0``); a
reset sets all three back to 100 % (``main.c``).  docs/hardware.md, "The GRBL emulator".
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hardware import grbl_gcode as gc
from hardware.grbl_motion import Block

#: config.h: feed and spindle override range and steps, rapid override levels, %
OVERRIDE_MIN, OVERRIDE_MAX, COARSE, FINE = 10, 200, 10, 1
RAPID_LEVELS = {0x95: 100, 0x96: 50, 0x97: 25}
_STEPS = {0: 100, 1: COARSE, 2: -COARSE, 3: FINE, 4: -FINE}


class EmulatorOverrides:
    """Override state and real-time override bytes (see the module docstring)."""

    # state provided by GrblEmulator
    state: str
    modal: gc.Modal
    planner: Any
    overrides: list[int]
    _ovr_counter: int
    _ovr_requests: list[int]

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _apply_outputs(self) -> None: ...

    def turn_override(self, byte: int) -> None:
        """For tests: an override real-time byte from outside the line (a pendant), taken up by the next tick."""
        self._ovr_requests.append(int(byte))

    def _override(self, b: int, now: float) -> None:
        """One real-time byte 0x90-0xA1."""
        f, r, s = self.overrides
        if 0x90 <= b <= 0x94:
            f = 100 if b == 0x90 else min(OVERRIDE_MAX, max(OVERRIDE_MIN, f + _STEPS[b - 0x90]))
        elif b in RAPID_LEVELS:
            r = RAPID_LEVELS[b]
        elif 0x99 <= b <= 0x9D:
            s = 100 if b == 0x99 else min(OVERRIDE_MAX, max(OVERRIDE_MIN, s + _STEPS[b - 0x99]))
        elif b == 0xA0 and self.state in ("Idle", "Run", "Hold"):
            self.modal = gc.Modal(**{**vars(self.modal), "coolant": 9 if self.modal.coolant == 8 else 8})
            self._apply_outputs()            # coolant_set_state(): the change is reported at once
        if [f, r, s] == self.overrides:
            return
        motion = (f, r) != tuple(self.overrides[:2])
        self.overrides, self._ovr_counter = [f, r, s], 0
        if motion:
            self.planner.retime(now, self._block_speed)

    def _override_speed(self, programmed: float, limit: float, kind: str) -> float:
        """planner.c plan_compute_profile_nominal_speed(): the cruise speed under the overrides, mm/s."""
        if kind == "rapid":
            return programmed * self.overrides[1] / 100.0
        if kind == "feed":
            return min(programmed * self.overrides[0] / 100.0, limit)
        return programmed

    def _block_speed(self, b: Block) -> float:
        return self._override_speed(*b.rate) if b.rate is not None else b.nominal

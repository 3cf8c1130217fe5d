"""Program flow (M0, M1, M2, M30: modal group M4) of the Grbl emulator, as Grbl 1.1h runs it.

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`.  From ``grbl/gcode.c`` gc_execute_line() step 21,
after the block's motion: M1 is ignored; M0, M2, M30 wait for the planner (protocol_buffer_synchronize()).
M0 then raises a feed hold (``protocol.c``: at rest ``Hold:0`` at once) and its ``ok`` comes after cycle
start; none in check mode.  M2/M30 reset G1 G17 G90 G94 G54 M5 M9 and the overrides (``config.h``
RESTORE_OVERRIDES_AFTER_PROGRAM_END), outside check mode flag the WCO and switch spindle and coolant off
(``spindle_control.c`` / ``coolant_control.c``: ``report_ovr_counter = 0``), then ``[MSG:Pgm End]``
(``report.c``) before the ``ok``.  A reset meanwhile: the message and the stray ``ok`` before the banner.
docs/hardware.md, "The GRBL emulator".
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hardware import grbl_gcode as gc

PROGRAM_END_MSG = "[MSG:Pgm End]"


class EmulatorFlow:
    """M0/M1/M2/M30 for the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    state: str
    modal: gc.Modal
    planner: Any
    overrides: list[int]
    write_line: Any
    _ovr_counter: int
    _dwell_until: float | None
    _flow_wait: int | None          # the line's program flow (0, 2, 30) still to run; its ok after it
    _paused: bool                   # M0's hold: the line's ok waits for the resume

    startup: list[str]

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _feed_hold(self, now: float) -> None: ...
        def run_startup(self, now: float, first: int = 0, then_ok: bool = False) -> None: ...
        def _wco_changed(self) -> None: ...
        def _apply_outputs(self) -> None: ...

    def _block_done(self, b: gc.Block, now: float) -> None:
        """An executed block's ``ok``; with M0, M2 or M30 after its program flow (gcode.c step 21); a stored
        startup line's after the planner empties (``after``: sync), a startup line's none (silent)."""
        if b.after == "silent":
            return
        if b.after.startswith("startup:"):   # a startup line's arc, all planned: its answer, the next lines
            _, index, then_ok = b.after.split(":")
            self.write_line(f">{self.startup[int(index)]}:ok")
            return self.run_startup(now, int(index) + 1, then_ok == "1")
        if b.flow in (None, 1) and not b.after:      # M1: "Optional stop not supported. Ignore."
            return self.write_line("ok")
        self._flow_wait = -1 if b.flow in (None, 1) else b.flow     # -1: no program flow, the sync only
        self._tick_flow(now)

    def _tick_flow(self, now: float) -> None:
        """The waiting program flow, once the planner is empty (protocol_buffer_synchronize()), and M0's ``ok``
        once a cycle start has ended its hold (protocol_exec_rt_suspend() returns)."""
        if self._paused and self.state not in ("Hold", "Door"):
            self._paused = False
            self.write_line("ok")
        if self._flow_wait is None or self._dwell_until is not None or not self.planner.empty \
                or self.state not in ("Idle", "Check"):
            return
        flow, self._flow_wait = self._flow_wait, None
        if flow == 0:
            if self.state != "Check":        # PROGRAM_FLOW_PAUSED: system_set_exec_state_flag(EXEC_FEED_HOLD)
                self._feed_hold(now)
                self._paused = True
                return
        elif flow in (2, 30):
            self._program_end()
        self.write_line("ok")

    def _program_end(self) -> None:
        """M2/M30 (gcode.c, PROGRAM_FLOW_COMPLETED): the modal reset, the overrides, the outputs, the message."""
        self.modal = gc.Modal(**{**vars(self.modal), "motion": 1, "plane": 17, "incremental": False,
                                 "inverse_time": False, "coord": 0, "spindle": 5, "coolant": 9})
        self.overrides = [100, 100, 100]     # RESTORE_OVERRIDES_AFTER_PROGRAM_END (the planner is empty)
        if self.state != "Check":
            self._wco_changed()              # system_flag_wco_change(): "refresh immediately"
            self._apply_outputs()            # spindle_set_state(SPINDLE_DISABLE), coolant_set_state(COOLANT_DISABLE)
            self._ovr_counter = 0            # ... both set report_ovr_counter = 0, changed or not
        self.write_line(PROGRAM_END_MSG)

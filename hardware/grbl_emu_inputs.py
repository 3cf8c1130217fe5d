"""The Grbl emulator's outside inputs: the safety door, the feed-hold button, the planned faults.

The door as Grbl 1.1h's ``protocol.c`` (``protocol_exec_rt_system``, ``protocol_exec_rt_suspend``),
``report.c`` and ``system.c`` handle it without parking: opening it (the pin, or 0x84)
prints ``[MSG:Check Door]`` and brakes as a feed hold does (``Door:2``); once stopped the
outputs are off (the light too) and the state is ``Door:1`` while ajar, ``Door:0`` once closed
(closing fires nothing: the pin interrupt acts only on a triggered pin).  Cycle start with the
door closed restores the light (``Door:3`` for Grbl's 1 s coolant delay) and resumes.  No line
runs meanwhile; ``$H`` and ``$X`` with the door ajar are ``error:13``; the door during homing is
``ALARM:7``; ignored in Alarm and Check.  docs/hardware.md, "The GRBL emulator".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from hardware import grbl_gcode as gc
from hardware.faults import Fault

#: config.h SAFETY_DOOR_COOLANT_DELAY: s between the coolant's restore and the resume
COOLANT_DELAY_S = 1.0


class EmulatorInputs:
    """The door, the button and the faults for the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    state: str
    planner: Any
    light: bool
    _ovr_counter: int
    critical: bool
    modal: gc.Modal
    mpos: Any
    homed: bool
    write_line: Any
    door_ajar: bool
    _door_request: bool | None
    _door_restore_at: float | None
    _door_startup: bool
    _door_off: bool                      # the outputs were switched off in this door suspension
    _resume_at: float | None
    _resume_s: float | None
    _button: float | None
    _homing: Any
    faults: Any
    forced_pins: str
    rng: Any
    _foreign_lines: list[str]
    settings: dict[int, float]
    _limit_pins: str
    _limits_at: float | None
    _jog_cancel: bool
    _stuck_home: bool
    _door_stuck: bool

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _switches(self, pos: Any) -> str: ...
        def _homing_stop(self, code: int, now: float) -> None: ...
        def _alarm(self, code: int, now: float, then: Callable[[float], None] | None = None) -> None: ...
        def _reboot(self, now: float) -> None: ...
        def run_startup(self, now: float, first: int = 0, then_ok: bool = False) -> None: ...
        def _boot(self, *, power_cycle: bool, now: float | None = None) -> None: ...
        def go_silent(self) -> None: ...
        def disconnect(self) -> None: ...
        def write(self, data: bytes) -> None: ...

    def open_door(self) -> None:
        """For tests: the door switch opens (taken up by the next tick)."""
        self._door_request = True

    def close_door(self, resume_s: float | None = None) -> None:
        """For tests: the door switch closes; cycle start ``resume_s`` s later, if given."""
        self._door_request = False
        self._resume_s = resume_s

    def foreign_line(self, line: str) -> None:
        """For tests: a G-code line from another sender (a pendant's macro), run at the next tick, no ``ok``."""
        self._foreign_lines.append(line)

    def press_hold(self, resume_s: float = 1.0) -> None:
        """For tests: the controller's feed-hold button now (at rest too: ``Hold:0``), cycle start
        ``resume_s`` later."""
        self._button = float(resume_s)

    def inject(self, kind: str, code: int | None = None, at: tuple[int, ...] = ()) -> None:
        """Plan one more fault (thread-safe enough for tests: fires from the loop)."""
        self.faults.add(kind, code, at)

    def _feed_hold(self, now: float) -> None:
        """``!`` (protocol_exec_rt_system): Run brakes to Hold:0, Idle holds at once, Jog is cancelled."""
        if self._stuck_home and self.state == "Home":
            self.state = "Hold"              # STATE_HOLD, no suspend: Hold:1 for good, lines still run
            return
        if self.critical or self.state in ("Alarm", "Check", "Home", "Sleep", "Door"):
            return
        if self.state == "Jog":
            self._jog_cancel = True
        else:
            self.state = "Hold"
        self.planner.hold(now, self.mpos)

    def _cycle_start(self, now: float) -> None:
        if self.state == "Door":
            return self._door_resume(now)
        if self.state == "Hold" and not self.planner.blocks and not self._stuck_home:
            self.planner.resume(now)
            self.state = "Idle" if self.planner.empty else "Run"

    def _tick_door(self, now: float) -> None:
        """The button and the door switch (called every tick)."""
        if self._button is not None:
            self._feed_hold(now)
            self._resume_at, self._button = now + self._button, None
        req, self._door_request = self._door_request, None
        if req is not None and req != self.door_ajar:
            self.door_ajar = req
            if not req and self._resume_s is not None:
                self._resume_at, self._resume_s = now + self._resume_s, None
            if req:                          # system.c's pin ISR acts on a pin that reads triggered: closing
                self._door_event(now)        # fires nothing (the suspend loop then sees it closed: Door:0)
        if self.state == "Door" and not self.planner.blocks and self._door_restore_at is None and not self._door_off \
                and not self._door_stuck:
            # protocol_exec_rt_suspend(): spindle_set_state() and coolant_set_state() switch off, even what is
            # already off, and each sets report_ovr_counter = 0: the next report has Ov: (seen on Grbl 1.1h)
            self.light, self._ovr_counter, self._door_off = False, 0, True
        if self._door_restore_at is not None and now >= self._door_restore_at:
            self._door_restore_at = None
            self.state = "Hold"           # then resumed as a hold is
            self._door_resumed(now)

    def _door_event(self, now: float) -> None:
        """EXEC_SAFETY_DOOR: the pin changed (either way) or 0x84 came."""
        if self.critical or self.state in ("Alarm", "Check", "Sleep"):
            return
        if self._homing is not None:
            return self._homing_stop(7, now)
        self.write_line("[MSG:Check Door]")
        if self.state == "Door" and self._door_restore_at is None:
            return                        # already suspended: only the message
        jog = self.state == "Jog"
        self._door_restore_at, self._door_off = None, False
        self.planner.hold(now, self.mpos)
        if jog:
            self.planner.drop_rest()      # a jog is cancelled, not resumed
        self.state = "Door"

    def _door_substate(self) -> int:
        if self._door_stuck:
            return 2                      # a hold that never completes
        if self._door_restore_at is not None:
            return 3
        if self.planner.blocks:
            return 2
        return 1 if self.door_ajar else 0

    def _door_resume(self, now: float) -> None:
        """Cycle start in Door: only once stopped with the door closed; the light first, then the motion."""
        if self.door_ajar or self.planner.blocks or self._door_restore_at is not None or self._door_stuck:
            return
        restore = self.modal.coolant == 8
        self.light = restore
        if restore:
            self._ovr_counter = 0         # coolant_set_state(): reported at once
        self._door_restore_at = now + (COOLANT_DELAY_S if restore else 0.0)

    def _door_resumed(self, now: float) -> None:
        """After the restore: run on as after a hold (the startup lines, if a boot with the door ajar
        deferred them)."""
        self.planner.resume(now)
        self.state = "Idle" if self.planner.empty else "Run"
        if self._door_startup:
            self._door_startup = False
            self.run_startup(now)

    def _tick_limits(self, now: float) -> None:
        """limits.c with hard limits on (``$21=1``): the limit pins' change interrupt (any change, a switch
        pressed or released: HARD_LIMIT_FORCE_STATE_CHECK is off) is ``mc_reset()`` and ``ALARM:1``, the
        critical lock, unless already in Alarm; off during homing (``limits_disable()``).  The axis stops
        on its switch, which stays pressed (``Pn:``, ``[MSG:Check Limits]`` at the next boot).  The pins
        are read along the path since the last tick: the interrupt fires where a switch changed, however
        late this tick runs (a loaded machine), and the axis stops there."""
        since, self._limits_at = self._limits_at, now
        armed = self.settings[21] and self._homing is None and self.state != "Alarm" and not self.critical
        t = self._switch_change(now if since is None or not armed else since, now)
        if t is None:
            return
        self._limit_pins = self._switches(self._path_at(t))
        if armed:
            self.forced_pins = self._limit_pins
            self._alarm(1, t)

    def _path_at(self, t: float) -> Any:
        return self.planner.state(t, self.mpos)[0] if self.planner.blocks else self.mpos

    def _switch_change(self, since: float, now: float, step_s: float = 0.002) -> float | None:
        """The first time in (since, now] at which the pressed switches differ from the last tick's
        (to 0.1 ms), None when they do not."""
        n = min(256, max(1, int((now - since) / step_s)))
        prev = since
        for k in range(1, n + 1):
            t = since + (now - since) * k / n
            if self._switches(self._path_at(t)) != self._limit_pins:
                lo, hi = prev, t
                while hi - lo > 1e-4:
                    mid = (lo + hi) / 2
                    lo, hi = (lo, mid) if self._switches(self._path_at(mid)) != self._limit_pins else (mid, hi)
                return hi
            prev = t
        return None

    def _check_limits_at_boot(self) -> None:
        """protocol_main_loop() (config.h CHECK_LIMITS_AT_INIT): with hard limits on and a switch pressed
        the boot ends in Alarm after ``[MSG:Check Limits]``."""
        if self.settings[21] and any(a in self.forced_pins + self._switches(self.mpos) for a in "XYZ"):
            self.write_line("[MSG:Check Limits]")
            self.state = "Alarm"

    def _fire(self, fault: Fault, now: float) -> None:
        """A planned fault, half-way through its move (:mod:`hardware.faults`)."""
        if fault.kind == "silence":
            self.go_silent()
        elif fault.kind == "disconnect":
            self.disconnect()
        elif fault.kind == "alarm":
            if fault.code == 1:
                self.forced_pins = "X"
            self._alarm(fault.code or 1, now)
        elif fault.kind == "garbage":
            noise = bytes(self.rng.choice([*range(0x80, 0x100), *b"#%&*@^"]) for _ in range(24))
            self.write(noise + b"\r\n")
        elif fault.kind == "reset":
            self.planner.clear()
            self._boot(power_cycle=True)
        elif fault.kind == "hold":          # the feed-hold button, then cycle start ``code`` s later
            self._feed_hold(now)
            self._resume_at = now + (1.0 if fault.code is None else float(fault.code))

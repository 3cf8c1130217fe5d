"""A Grbl 1.1h controller on a pseudo-terminal, for tests and demos.

From Grbl 1.1's documented interface (gnea/grbl ``doc/markdown/interface.md``, ``commands.md``,
``settings.md``, the alarm and error CSVs) and its source (``grbl/serial.c``, ``protocol.c``,
``system.c``, ``limits.c``, ``motion_control.c``).  :class:`GrblEmulator` holds the state machine: banner
and Alarm lock or startup lines after every reset, one answer per line, the 128-byte RX buffer, real-time
bytes, holds, alarms, the stray ``ok`` at a reset.  ``$`` commands: :mod:`hardware.grbl_emu_system`;
g-code and reports: :mod:`hardware.grbl_emu_commands`, :mod:`hardware.grbl_gcode`, arcs and probing:
:mod:`hardware.grbl_emu_arcs`, program flow: :mod:`hardware.grbl_emu_flow`; motion:
:mod:`hardware.grbl_motion`.  Positions are mm, machine frame.  Faults (:mod:`hardware.faults`):
``silence``, ``disconnect``, ``alarm:N``, ``garbage``, ``reset``, ``hold:S``.  docs/hardware.md, "The GRBL
emulator".
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.session import Rig
from hardware import grbl_gcode as gc
from hardware.faults import Fault, FaultPlan
from hardware.grbl_codes import FIRMWARE_SETTINGS, GRBL_ALARMS_CRITICAL
from hardware.grbl_emu_arcs import EmulatorArcs
from hardware.grbl_emu_commands import PLANNER_BLOCKS, EmulatorCommands
from hardware.grbl_emu_eeprom import EmulatorEeprom
from hardware.grbl_emu_flow import PROGRAM_END_MSG, EmulatorFlow
from hardware.grbl_emu_homing import EmulatorHoming, HomingRun
from hardware.grbl_emu_idle import EmulatorIdle
from hardware.grbl_emu_inputs import EmulatorInputs
from hardware.grbl_emu_overrides import EmulatorOverrides
from hardware.grbl_emu_serial import EmulatorSerial
from hardware.grbl_emu_system import EmulatorSystem
from hardware.grbl_motion import Planner
from hardware.grbl_setup import MoverFrame
from hardware.pty_server import PtyServer

BANNER = "Grbl 1.1h ['$' for help]"
UNLOCK_MSG = "[MSG:'$H'|'$X' to unlock]"
CRITICAL_MSG = "[MSG:Reset to continue]"


class GrblEmulator(EmulatorSerial, EmulatorOverrides, EmulatorSystem, EmulatorHoming, EmulatorCommands, EmulatorArcs,
                   EmulatorFlow, EmulatorIdle, EmulatorInputs, EmulatorEeprom, PtyServer):
    """Serve Grbl 1.1h on a pty.

    Parameters
    ----------
    settings : ``$`` settings overriding the factory defaults
        (:data:`hardware.grbl_codes.FIRMWARE_SETTINGS`: ``$22=0``, ``$110=500``...).
    rate_mm_s : if given, sets the max rates ``$110``-``$112`` to this, mm/s.
    homing_s : duration of a successful homing cycle, s (its phases scaled); None: Grbl's own, from the
        settings and the distances (:mod:`hardware.grbl_emu_homing`).
    start_mm : (3,) each axis's distance from its homing switch at the first power-up, mm.
    switches_neg : axis mask of the switches at the negative end (physical: a later ``$23`` does not move
        them; SIM_SWITCH_NEG on the host build); None: where the ``$23`` of ``settings`` homes.
    g54 : (3,) G54 work offset stored in "EEPROM" at start, mm.
    alarm_delay_s : the firmware's pause after printing an alarm, s (0.5 in Grbl).
    boot_s : time from a reset to the welcome banner, s, before ``$1`` (:mod:`hardware.grbl_emu_idle`).
    faults : fault plan, string or list (see :mod:`hardware.faults`).
    seed : random seed of the garbage bytes.
    open_noise : bytes the line carries before the banner when the port is opened (a bootloader's, an
        adapter's noise).
    blank_eeprom : a new chip: the first power-up hangs (:mod:`hardware.grbl_emu_eeprom`).
    """

    def __init__(self, *, settings: dict[int, float] | None = None, rate_mm_s: float | None = None,
                 homing_s: float | None = 0.5, g54: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 alarm_delay_s: float = 0.5, boot_s: float = 0.003,
                 faults: str | list[Fault] | None = None, seed: int = 0, open_noise: bytes = b"",
                 blank_eeprom: bool = False, start_mm: tuple[float, float, float] = (5.0, 5.0, 5.0),
                 switches_neg: int | None = None):
        super().__init__("mover")
        self.settings = {**FIRMWARE_SETTINGS, **{int(k): gc.f32(v) for k, v in (settings or {}).items()}}
        if rate_mm_s is not None:
            for i in range(3):
                self.settings[110 + i] = float(rate_mm_s) * 60.0
        self.homing_s = None if homing_s is None else float(homing_s)
        self.alarm_delay_s, self.boot_s = float(alarm_delay_s), float(boot_s)
        self.faults = faults if isinstance(faults, FaultPlan) else FaultPlan(faults)
        self.rng = random.Random(seed)
        self.open_noise = bytes(open_noise)
        self._cut: tuple[str, int, int] | None = None
        self._cut_left: int | None = None
        self._power_boot = False
        self.coords = [np.zeros(3) for _ in range(8)]      # G54..G59, G28, G30 (persistent)
        self.coords[0] = np.array(g54, dtype=np.float32).astype(np.float64)
        self.startup = ["", ""]       # $N0, $N1 (persistent)
        self.build_info = ""          # $I= (persistent)
        self._init_eeprom(blank=blank_eeprom)
        self.lines_received: list[str] = []
        self.resets = 0
        self.homing_cycles = 0
        #: time (time.monotonic) at which the last motion ended, s
        self.motion_ended_at: float | None = None
        self.planner = Planner()
        self.planner.junction = self._junction
        self.mpos = np.zeros(3)
        self.switches_neg = int(self.settings[23]) if switches_neg is None else int(switches_neg)
        #: physical position minus MPos, mm (the switches sit at machine 0, or -$13x for switches_neg)
        self._offset = np.array([s - self.settings[130 + i] if self.switches_neg >> i & 1 else -s
                                 for i, s in enumerate(start_mm)], dtype=np.float64)
        self._invert_directions(int(self.settings[3]) & 7)    # switches_neg: where they are; $3 mirrors them
        self.state = "Alarm" if self.settings[22] else "Idle"
        self.homed = False
        self.forced_pins = ""
        self._limit_pins = ""             # the switches pressed at the last tick (hard limits: a change alarms)
        self._limits_at: float | None = None     # time of that tick
        self._moves = 0
        self._buf = b""
        self._button: float | None = None
        self.door_ajar = False
        self._door_request: bool | None = None
        self._resume_s: float | None = None
        self._init_volatile()

    def _init_volatile(self) -> None:
        """What a reset clears (gc_init, planner and system struct)."""
        self.planner.clear()
        self.modal = gc.Modal()
        self.g92 = np.zeros(3)
        self.gc_pos = self.mpos.copy()
        self.light = False
        self._spindle_out = (5, 0.0)          # the spindle as last set: mode, S (0 while off)
        self._arc_rest, self._probe_run, self._probe_away = None, None, False
        self.probe_report = (np.zeros(3), False)   # main.c: sys_probe_position zeroed at each reset
        self.critical = False
        self._pending_lines: list[str] = []
        self._sync: gc.Block | None = None
        self._dwell_until: float | None = None
        self._homing: HomingRun | None = None
        self._busy_until: float | None = None
        self._after_busy: Callable[[float], None] | None = None
        self._boot_at: float | None = None
        self._pending_ok = False
        self._pending_end = False             # an M2/M30 line in flight: its [MSG:Pgm End] comes at the reset
        self._flow_wait: int | None = None    # the line's M0/M2/M30, waiting for the planner
        self._paused = False                  # M0's hold: the line's ok waits for the resume
        self._report_pending = False
        self._resume_at: float | None = None      # a ``hold`` fault: the operator's cycle start
        self._jog_cancel = False
        self._door_restore_at: float | None = None
        self._door_startup = self._door_off = False
        self._stuck_home, self._stuck_moves = False, 0   # $HX: Home until a reset, moves queued, none run
        self._stuck_fs = 0.0                  # ... the speed of the first one's prepared segments, mm/s
        self._door_stuck = False              # the door in homing's last debounce: Door:2 until a reset
        self._soft_stop = False      # a soft limit while moving: ALARM:2 once stopped
        self._full: gc.Block | None = None   # a motion line waiting for room in the planner
        self._wco_counter = self._ovr_counter = 0
        self.overrides = [100, 100, 100]     # feed, rapid, spindle %: main.c sets them at every reset
        self._ovr_requests: list[int] = []
        self._foreign_lines: list[str] = []

    @classmethod
    def for_rig(cls, rig: Rig | None = None, **kw: Any) -> GrblEmulator:
        """An emulator configured as the rig file recommends (``mover.grbl_settings``; default rig).

        ``settings`` in ``kw`` override the rig's.
        """
        rig = rig if rig is not None else Rig.load(width=8)
        kw["settings"] = {**(MoverFrame.from_rig(rig).settings or {}), **(kw.get("settings") or {})}
        return cls(**kw)

    @property
    def wpos(self) -> np.ndarray:
        """(3,) work position at rest, mm (``MPos - WCO``)."""
        return self.mpos - self._wco()

    # ---------------------------------------------------------------- boot
    def _boot(self, *, power_cycle: bool, now: float | None = None) -> None:
        """main.c and protocol_main_loop(): the banner, then the Alarm lock (kept over a reset, Sleep
        becomes Alarm) or the startup lines."""
        self._boot_at = None
        self._cut_left, power_cycle, self._power_boot = None, power_cycle or self._power_boot, False
        if power_cycle:
            self._offset = self._offset + self.mpos     # the machine stays, the count restarts
            self.mpos, self.homed = np.zeros(3), False
            if self._power_up_eeprom():
                return self._init_volatile()     # hung in settings_init(): silent and deaf
            self.state = "Alarm" if self.settings[22] else "Idle"
        elif self.state in ("Alarm", "Sleep"):
            self.state = "Alarm"
        else:
            self.state = "Idle"
        self._init_volatile()
        self._buf = b""                  # main.c: serial_reset_read_buffer(), a new line from scratch
        if self._read_lost("G54"):
            self.write_line("error:7")       # gc_init(): G54 unreadable (zeroed), before the banner
        self.write_line("")
        self.write_line(BANNER)
        self._check_limits_at_boot()
        if self.state == "Alarm":
            self.write_line(UNLOCK_MSG)
        elif self.door_ajar:                 # suspended in Door: the startup lines wait for its end
            self.write_line("[MSG:Check Door]")
            self.state, self._door_startup = "Door", True
        else:
            self.run_startup(time.monotonic() if now is None else now)

    def _reset_after(self, now: float, delay: float) -> None:
        """Boot ``delay + boot_s`` and the idle lock ``$1`` from now; input is dropped until then."""
        self._halt(now)
        self._busy_until = None
        self._boot_at = now + delay + self.boot_s + self._idle_s()

    def soft_reset(self, now: float | None = None) -> None:
        """What 0x18 does: the controller boots again, the position kept.

        During homing ``ALARM:6`` comes first (8 on a switch in a pull-off, when the phase sees it:
        :mod:`hardware.grbl_emu_homing`), during motion ``ALARM:3`` (after the firmware's pause); a
        line in flight (homing, a dwell, a line waiting for the planner, the line of a critical alarm)
        then gets its stray ``ok`` before the banner: mc_reset() aborts, the line's function returns
        and protocol_main_loop() reports it (grbl/motion_control.c, protocol.c).
        """
        now = time.monotonic() if now is None else now
        self.resets += 1
        if self._boot_at is not None or (self._busy_until is not None and self._after_busy == self._reboot):
            return                           # booting, or ALARM:3/6-9 with its reset under way: one reset (r16)
        if self._busy_until is not None and self._after_busy == self._lock_critical:
            return                           # ALARM:1/2's pause: Grbl clears EXEC_RESET before its lock loop
        if self._in_idle_lock() or self._after_busy == self._abort_alarm:
            return self._reset_in_cycle(now)     # the cycle not yet stopped, or a reset under way
        if self.critical or self._busy_until is not None:
            self.critical = False
            self._halt(now)
            return self._reboot(now)
        if self._homing is not None:
            self._homing_stop(6, now)
        elif self._stuck_home and self.state == "Home":
            self._alarm(6, now, then=self._reboot)
        elif self.planner.blocks:            # moving (or still braking): position likely lost
            self._reset_in_cycle(now)
        else:
            self._halt(now)
            self._reboot(now)

    def _reboot(self, now: float) -> None:
        """The stray ``ok`` of the line in flight, if any; then the boot."""
        if self._pending_end:
            self.write_line(PROGRAM_END_MSG)
        if self._pending_ok:
            self.write_line("ok")
        self._reset_after(now, 0.0)

    # -------------------------------------------------------------- alarms
    def _halt(self, now: float) -> None:
        """mc_reset(): stop all motion where it is and switch the outputs off at once (the light too,
        before any alarm's pause); a line in flight will get its ``ok`` at the reset."""
        self.light = False
        if self._homing is not None or self._sync is not None or self._dwell_until is not None \
                or self._full is not None or self._flow_wait is not None or self._paused:
            self._pending_ok = True
        self._pending_end = self._pending_end or self._flow_wait in (2, 30)
        self._full, self._flow_wait, self._paused, self._arc_rest = None, None, False, None
        if self._homing is not None:
            self._end_homing(now)
        elif not self.planner.empty:
            self.mpos = self._steps(self.planner.state(now, self.mpos)[0])
        self.planner.clear()
        self.gc_pos = self.mpos.copy()
        self._sync = None
        self._dwell_until = None

    def _alarm(self, code: int, now: float, then: Callable[[float], None] | None = None) -> None:
        """``ALARM:code``; the firmware's pause; then ``then`` (critical: the reset-to-continue lock)."""
        self._halt(now)
        self.state = "Alarm"
        self.write_line(f"ALARM:{code}")
        if code == 1:
            self.homed = False
        self._busy_until = now + self.alarm_delay_s
        self._after_busy = then or (self._lock_critical if code in GRBL_ALARMS_CRITICAL else None)

    def _lock_critical(self, now: float) -> None:
        self.write_line(CRITICAL_MSG)
        self.critical = True

    def _free(self) -> bool:
        """True when the main loop reads the next line (nothing executing, not held, not asleep)."""
        return (self._homing is None and self._sync is None and self._dwell_until is None
                and self._busy_until is None and self._boot_at is None and not self.critical
                and not self._soft_stop and self._full is None and self._flow_wait is None and not self._paused
                and not self._jog_cancel         # a jog cancel is a hold: protocol_exec_rt_suspend() runs no line
                and (self.state not in ("Hold", "Sleep", "Door") or self._stuck_home))

    def _drain(self, now: float) -> None:
        # like Grbl, a line runs only when the previous one is done (homing, sync, dwell), and not while
        # held or asleep (protocol_execute_realtime() at the line's end suspends in protocol_exec_rt_suspend)
        while self._pending_lines and self._free():
            raw = self._pending_lines.pop(0)
            self.lines_received.append(raw)
            self._answering(raw)
            line, overflow = gc.preprocess(raw)
            if overflow:
                self.write_line("error:11")
            elif not line:
                self.write_line("ok")
            elif line.startswith("$"):
                self._system(line, now)
            elif self.state in ("Alarm", "Jog"):
                self.write_line("error:9")
            else:
                self._gcode(line, now)

    def _wco_changed(self) -> None:
        self._wco_counter = 0

    def _apply_outputs(self) -> None:
        """coolant_sync() / spindle_sync() of a block: a change of the coolant, the spindle's mode, or its S while
        it runs, is set and reported at once (``report_ovr_counter = 0`` in coolant_set_state(),
        spindle_set_state())."""
        light = self.modal.coolant == 8
        spindle = (self.modal.spindle, self.modal.speed if self.modal.spindle != 5 else 0.0)
        if light != self.light or spindle != self._spindle_out:
            self._ovr_counter = 0
        self.light, self._spindle_out = light, spindle

    # --------------------------------------------------------------- time
    def tick(self, now: float) -> None:
        if self._boot_at is not None:
            if now >= self._boot_at:
                self._boot(power_cycle=False, now=now)
            return
        if self._busy_until is not None:
            if now < self._busy_until:
                return
            self._busy_until, then, self._after_busy = None, self._after_busy, None
            if then is not None:
                then(now)
            if self._boot_at is not None:
                return
        if self.critical:
            self._report_pending = False
            return
        self._tick_door(now)
        self._take_requests(now)
        if self._boot_at is not None or self._busy_until is not None:
            return                           # the door during homing: ALARM:7
        if self._homing is not None:
            self._tick_homing(now)
        else:
            self._tick_limits(now)       # first: a switch that changed since the last tick stops the axis there
            if self._busy_until is None:
                self._tick_motion(now)
            self._tick_flow(now)
        # limits_go_home() runs no realtime commands: a '?' during homing waits for the cycle's end
        if self._report_pending and self._may_report():
            self._report(now)
        self._drain(now)

    def _take_requests(self, now: float) -> None:
        """The real-time bytes from outside the line (overrides, $C/$SLP), then a foreign line once idle."""
        while self._ovr_requests:
            req = self._ovr_requests.pop(0)
            self._override(req, now) if req >= 0 else self._elsewhere(req, now)
        while self._foreign_lines and self.state == "Idle":
            self._execute_silent(self._foreign_lines.pop(0), now)

    def _fire_due(self, now: float) -> bool:
        """Fire the faults due half-way through the running move; False if one ended the motion."""
        b = self.planner.blocks[0] if self.planner.blocks else None
        if b is not None and now >= b.t0 + b.duration / 2 and getattr(b, "move_no", None):
            for fault in self.faults.take_mover(b.move_no):
                self._fire(fault, now)
                if self._master < 0 or self._silent or self._busy_until is not None:
                    return False
        return True

    def _tick_motion(self, now: float) -> None:
        if self._stuck_home:
            return                           # STATE_HOMING: the cycle never starts
        if self._resume_at is not None and now >= self._resume_at and not self.planner.blocks:
            self._resume_at = None
            self._cycle_start(now)
        if not self._fire_due(now):
            return
        done = self.planner.update(now)
        if done is not None:
            self.mpos = self._steps(done[0])
            if not self.planner.blocks and self._motion_ended(done[1]):
                return                       # st_go_idle()'s $1 lock: the main program waits (grbl_emu_idle)
        if self._soft_stop and not self.planner.blocks:
            self._soft_stop = False
            return self._alarm(2, now)
        if self._full is not None and self.planner.count < PLANNER_BLOCKS:
            b, self._full = self._full, None
            self._finish_block(b, now)
        if self._jog_cancel and not self.planner.blocks:
            self.planner.clear()
            self.gc_pos = self.mpos.copy()
            self._jog_cancel, self.state = False, "Idle"
        if self._sync is not None and self.planner.empty:
            self._finish_block(self._sync, now)
        if self._dwell_until is not None and now >= self._dwell_until:
            self._dwell_done(now)

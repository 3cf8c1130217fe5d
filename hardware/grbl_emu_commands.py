"""G-code blocks, jogging and status reports of the Grbl emulator (``$`` commands: :mod:`hardware.grbl_emu_system`).

Mixed into :class:`hardware.grbl_emulator.GrblEmulator` (which owns the
state used here).  Answers follow Grbl 1.1h's ``gcode.c``, ``jog.c`` and
``report.c``: g-code as :mod:`hardware.grbl_gcode` parses it; the status
report's fields as ``report_realtime_status()`` prints them (``MPos`` or
``WPos`` and ``Bf`` by ``$10``, ``FS``, ``Pn``, ``WCO`` every 10/30
reports, ``Ov`` (the overrides: :mod:`hardware.grbl_emu_overrides`) and ``A``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from hardware import grbl_gcode as gc
from hardware.grbl_emu_eeprom import RECORDS
from hardware.grbl_emu_homing import prepared_s
from hardware.grbl_motion import Block, axis_limited
from hardware.grbl_planner import PLANNER_BLOCKS

#: Grbl's serial receive buffer, bytes (``serial.h`` RX_BUFFER_SIZE; ``[OPT:...,128]``)
RX_BUFFER = 128


class EmulatorCommands:
    """``$`` and g-code execution for the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    settings: dict[int, float]
    state: str
    modal: gc.Modal
    coords: list[np.ndarray]
    g92: np.ndarray
    gc_pos: np.ndarray
    write_line: Any
    planner: Any
    light: bool
    homed: bool
    forced_pins: str
    door_ajar: bool
    mpos: np.ndarray
    _moves: int
    _sync: gc.Block | None
    _dwell_until: float | None
    _dwell_block: gc.Block
    _homing: Any
    _offset: np.ndarray
    _stuck_fs: float
    _wco_counter: int
    _ovr_counter: int
    _soft_stop: bool
    _full: gc.Block | None
    _pending_ok: bool
    _flow_wait: int | None
    overrides: list[int]
    _stuck_home: bool
    _braking_lock: bool             # grbl_emu_idle: a hold braked, the $1 lock not over
    _stuck_moves: int

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _rx_used(self) -> int: ...
        def _alarm(self, code: int, now: float, then: Callable[[float], None] | None = None) -> None: ...
        def _wco_changed(self) -> None: ...
        def _apply_outputs(self) -> None: ...
        def _homing_pos(self, now: float) -> np.ndarray: ...
        def _pressed(self, phys: np.ndarray) -> np.ndarray: ...
        def _feed_hold(self, now: float) -> None: ...
        def _door_substate(self) -> int: ...
        def _override_speed(self, programmed: float, limit: float, kind: str) -> float: ...
        def _block_done(self, b: gc.Block, now: float) -> None: ...
        def _program_end(self) -> None: ...
        def _read_lost(self, name: str) -> bool: ...
        def _where(self, b: gc.Block) -> tuple[np.ndarray, np.ndarray]: ...
        def _arc(self, b: gc.Block, target: np.ndarray, now: float) -> bool: ...
        def _probe(self, b: gc.Block, target: np.ndarray, now: float) -> bool: ...
        def _probe_pin(self) -> bool: ...
        def _go_predefined(self, b: gc.Block, now: float) -> bool: ...

    # ------------------------------------------------------------ g-code
    def _wco(self) -> np.ndarray:
        """report.c: coordinate system + G92 (+ the tool length offset on Z), in float."""
        wco = self.coords[self.modal.coord].astype(np.float32) + self.g92.astype(np.float32)
        wco[2] = np.float32(wco[2] + np.float32(self.modal.tlo))
        return wco.astype(np.float64)

    def _lost_read(self, b: gc.Block) -> int:
        """gcode.c's EEPROM reads, in its order (a new G54-G59, G10's system, G28/G30): 7 at the first
        unreadable record (which Grbl zeroes), else 0."""
        names = [RECORDS[b.modal.coord]] if b.modal.coord != self.modal.coord else []
        if b.nonmodal == "10":
            names.append(RECORDS[b.modal.coord if not int(b.p or 0) else int(b.p or 0) - 1])
        if b.nonmodal in ("28", "30"):
            names.append(RECORDS[6 if b.nonmodal == "28" else 7])
        return next((7 for name in names if self._read_lost(name)), 0)

    def _gcode(self, line: str, now: float) -> None:
        b = gc.parse(line, self.modal, where=self._where)
        if b.error or self._lost_read(b):
            return self.write_line(f"error:{b.error or 7}")
        if self.state == "Check":            # all but motion, outputs and dwells; soft limits still hold
            return self._finish_block(b, now)
        # the line waits for the planner to empty (protocol_buffer_synchronize): M3-M5, M8/M9, G4, a probe, and
        # any change of an offset (config.h FORCE_BUFFER_SYNC_DURING_EEPROM_WRITE / _DURING_WCO_CHANGE)
        offsets = b.nonmodal in ("10", "28.1", "30.1", "92", "92.1") or b.modal.coord != self.modal.coord \
            or b.modal.tlo != self.modal.tlo or b.modal.motion >= 140 and b.axis_command == "motion"
        if (b.sync or b.nonmodal == "4" or offsets) and (not self.planner.empty or self._stuck_moves):
            self._sync = b
            return
        self._finish_block(b, now)

    def _finish_block(self, b: gc.Block, now: float) -> None:
        self._sync = None
        if self._execute(b, now):
            self._block_done(b, now)

    def _dwell_done(self, now: float) -> None:
        """mc_dwell() is over: the rest of the block (gcode.c: its motion, step 20, comes after the dwell, step
        11; then its program flow), then its ``ok``."""
        self._dwell_until = None
        self._finish_block(dataclasses.replace(self._dwell_block, nonmodal=None), now)

    def _execute(self, b: gc.Block, now: float, *, wait: bool = True) -> bool:
        """Apply a valid block; False when its ``ok`` comes later (a dwell) or after a reset (ALARM:2).

        A change of coordinate system flags the WCO for the next report (gcode.c: system_flag_wco_change()).
        In check mode ($C) the parser goes on (offsets, G10 into EEPROM, its position) but nothing moves
        or switches; a target beyond the soft limits is still ALARM:2 (motion_control.c mc_line()).
        """
        check = self.state == "Check"
        if b.modal.coord != self.modal.coord or b.modal.tlo != self.modal.tlo:
            self._wco_changed()
        self.modal = b.modal
        if not check:
            self._apply_outputs()
        if b.nonmodal == "4" and b.p is not None and b.p > 0 and wait and not check:
            self._dwell_until, self._dwell_block = now + float(b.p), b   # the rest when the dwell ends
            return False
        if b.nonmodal in ("10", "28.1", "30.1", "92", "92.1"):
            self._set_parameters(b)
            if b.nonmodal not in ("28.1", "30.1"):
                return True                  # G28.1/G30.1 with axis words: then a move in the motion mode
        if b.nonmodal in ("28", "30"):
            return self._go_predefined(b, now)
        elif b.axes and b.axis_command == "motion":
            target = self._target(b)
            if b.modal.motion in (2, 3) or b.modal.motion >= 140:
                return (self._arc if b.modal.motion < 140 else self._probe)(b, target, now)
            if self._outside_travel(target):
                self._soft_limit(now)
                return False
            if check:
                self.gc_pos = target.copy()
                return True
            if self.planner.count + self._stuck_moves >= PLANNER_BLOCKS:
                self._full = b               # mc_line(): no ok while the planner is full (tick retries)
                return False
            self._queue(target, b.modal.motion, b.modal.feed, now, "Run", inverse_time=b.modal.inverse_time)
        return True

    def _soft_limit(self, now: float) -> None:
        """limits_soft_check(): moving, a controlled stop first (a feed hold, reported ``Hold:1``), then
        ``ALARM:2``; the line is answered after the reset (the position is kept).  Blocks planned in this very
        tick have not started on Grbl (no cycle start yet, the planner not full): no motion then."""
        self._pending_ok = True
        started = self.planner.blocks and (self.planner.blocks[0].t0 < now or self.planner.count >= PLANNER_BLOCKS)
        if started:
            self._feed_hold(now)
            self._soft_stop = True           # tick raises the alarm once stopped
        else:
            self._alarm(2, now)

    def _execute_silent(self, line: str, now: float) -> int:
        """A startup line (``$Nx=`` check, boot, after ``$H``): executed without its own ``ok``; the error code.
        M2/M30 end the program at once (no wait for its motion); M0 does not pause here (not emulated)."""
        b = gc.parse(line, self.modal, where=self._where)
        if b.error or self._lost_read(b):
            return b.error or 7
        if self.state == "Check":
            self.modal = b.modal
        else:
            self._execute(b, now, wait=False)
            if self._full is not None:       # an arc's chords still planning: their ok is the caller's
                self._full = dataclasses.replace(self._full, after="silent")
        if b.flow in (2, 30):
            self._program_end()              # gcode.c step 21: [MSG:Pgm End] before the line's answer
        return 0

    def _set_parameters(self, b: gc.Block) -> None:
        """G10, G92, G92.1; G28.1/G30.1 store the parser's position (machine mm, settings_write_coord_data())."""
        if b.nonmodal in ("28.1", "30.1"):
            self.coords[6 if b.nonmodal == "28.1" else 7] = self.gc_pos.astype(np.float32).astype(np.float64)
        elif b.nonmodal == "10":
            self._set_offsets(b)
        elif b.nonmodal == "92":
            self.g92 = np.array([gc.f32(np.float32(self.gc_pos[i]) - np.float32(self.coords[self.modal.coord][i])
                                        - np.float32(b.axes[i]) - np.float32(self.modal.tlo if i == 2 else 0.0))
                                 if i in b.axes else self.g92[i] for i in range(3)])
            self._wco_changed()
        else:
            self.g92 = np.zeros(3)
            self._wco_changed()

    def _set_offsets(self, b: gc.Block) -> None:
        p = int(b.p or 0)
        idx = self.modal.coord if p == 0 else p - 1
        c = self.coords[idx].copy()
        for i, v in b.axes.items():
            c[i] = v if b.l_word == 2 else gc.f32(np.float32(self.gc_pos[i]) - np.float32(self.g92[i]) - np.float32(v)
                                                  - np.float32(self.modal.tlo if i == 2 else 0.0))
        self.coords[idx] = c
        if idx == self.modal.coord:          # only the active system's change is reported at once
            self._wco_changed()

    def _target(self, b: gc.Block, modal: gc.Modal | None = None, nonmodal: str | None = None) -> np.ndarray:
        m = modal or b.modal
        nm = nonmodal if nonmodal is not None else b.nonmodal
        target = self.gc_pos.astype(np.float32)
        wco = self.coords[m.coord].astype(np.float32) + self.g92.astype(np.float32)
        for i, v in b.axes.items():      # gcode.c, in float: xyz += coord_system + coord_offset (+ TLO on Z)
            x = np.float32(v)
            target[i] = x if nm == "53" else (target[i] + x if m.incremental else x + wco[i])
            if i == 2 and nm != "53" and not m.incremental:
                target[i] = np.float32(target[i] + np.float32(self.modal.tlo))
        return target.astype(np.float64)

    def _outside_travel(self, target: np.ndarray) -> bool:
        """system_check_travel_limits(): ``target > 0`` or ``target < -$13x``, strictly and in float, so a
        target on the travel's edge may be beyond it by a rounding (-9.8 + -290.2 is -300.00003)."""
        if not self.settings[20]:
            return False
        travel = np.array([self.settings[130 + i] for i in range(3)], dtype=np.float32)
        t = target.astype(np.float32)
        return bool(np.any(t > 0) or np.any(t < -travel))

    def _steps(self, v: np.ndarray) -> np.ndarray:
        """``v`` (3,) mm on each axis's nearest whole step: ``lround(v * $10x) / $10x`` (planner.c
        plan_buffer_line(); the reports print the step counts over ``$10x``), the product in float as Grbl's:
        -190 x 6.35 is -1206.49998 in double but -1206.5 in float, so -1207 steps (r16/steps_odd.out)."""
        spm = np.array([self.settings[100 + i] for i in range(3)], dtype=np.float32)
        s = (np.asarray(v, dtype=np.float32) * spm).astype(np.float64)
        return np.sign(s) * np.floor(np.abs(s) + 0.5) / spm

    def _queue(self, target: np.ndarray, motion: int, feed: float, now: float, kind: str, *,
               inverse_time: bool = False, override: bool = True) -> None:
        """Plan a move to ``target`` (the parser's position takes it exactly, the steppers its nearest steps:
        a move of less than half a step makes no block); G93: ``feed`` is 1/min (planner.c: feed *= mm);
        ``override``: False for a probe (PL_COND_FLAG_NO_FEED_OVERRIDE)."""
        start = self.planner.end(self.mpos)
        end = self._steps(target)
        d = end - start
        n = float(np.linalg.norm(d))
        self.gc_pos = target.copy()
        if n <= 1e-12:
            return
        if self._stuck_home:                 # $HX left STATE_HOMING: planned, never started; the report's FS: is
            if not self._stuck_moves:        # the speed at the end of the segments prepared (stepper.c)
                blk = self._block(start, end, motion, feed, kind, inverse_time, override)
                spm = max(abs(d[i]) * self.settings[100 + i] for i in range(3)) / n
                self._stuck_fs = blk.at(prepared_s(blk, spm))[1]
            self._stuck_moves += 1
            return
        block = self._block(start, end, motion, feed, kind, inverse_time, override)
        self._moves += 1
        block.move_no = self._moves
        self.planner.add(block, now)
        if self.state == "Idle":
            self.state = kind

    def _block(self, start: np.ndarray, end: np.ndarray, motion: int, feed: float, kind: str,
               inverse_time: bool, override: bool = True) -> Block:
        """The block from ``start`` to ``end`` (3,) mm, at its rate under the overrides (planner.c)."""
        d = end - start
        n = float(np.linalg.norm(d))
        u = d / n
        if inverse_time:
            feed = feed * n
        rates = np.array([self.settings[110 + i] for i in range(3)]) / 60.0
        accels = np.array([self.settings[120 + i] for i in range(3)])
        limit = axis_limited(u, rates)
        ovr = "none" if kind == "Jog" or not override else ("rapid" if motion == 0 else "feed")   # jogs: none
        programmed = limit if motion == 0 else (feed / 60.0 if ovr == "feed" else min(feed / 60.0, limit))
        block = Block(start, end, self._override_speed(programmed, limit, ovr), axis_limited(u, accels), kind=kind)
        block.rate = (programmed, limit, ovr)
        return block

    def _jog(self, line: str, now: float) -> int:
        """``$J=``: gcode.c with G1 G94 enforced, then jog.c, in Grbl's order (seen on Grbl 1.1h's own
        code): the word errors, N (27), F missing (22), the G4/G10/G92 checks, F0 (22), S or T (36, unused
        words), any command but G20/G21, G90/G91, G53 (16: gcode.c's mask, G0/G1, G40, G54, M8 ... included),
        beyond the soft limits (15).  Without axis words Grbl jogs to machine zero (its target is never
        filled in: ``$J=F100`` goes to MPos 0,0,0)."""
        b = gc.parse(line[3:], self.modal, jog=True)
        if b.error:
            return b.error
        if b.groups - {"distance", "units", "nonmodal"} or b.nonmodal not in (None, "53"):
            return 16
        m = gc.Modal(**{**vars(self.modal), "inches": b.modal.inches, "incremental": b.modal.incremental})
        target = self._target(b, m, b.nonmodal) if b.axes else np.zeros(3)
        if self._outside_travel(target):
            return 15
        self._queue(target, 1, b.modal.feed, now, "Jog")
        return 0

    # ------------------------------------------------------------- report
    def _report(self, now: float) -> None:
        self._report_pending = False
        if self._homing is not None:
            pos, speed = self._homing_pos(now), 0.0    # answered as the cycle ends: st_reset() zeroed the rate
        else:
            pos, speed = self.planner.state(now, self.mpos)[0], self.planner.prepared_speed(now)   # FS: prepared
        if self._stuck_home:
            speed = self._stuck_fs
        pos = self._steps(pos)
        state = self.state
        if state == "Hold":
            state = "Hold:1" if self.planner.blocks or self._stuck_home or self._braking_lock else "Hold:0"
        elif state == "Door":
            state = f"Door:{self._door_substate()}"
        wco = self._wco()
        fields = [state, ("MPos:" + self.coord_text(pos)) if int(self.settings[10]) & 1
                  else ("WPos:" + self.coord_text(pos.astype(np.float32) - wco.astype(np.float32)))]
        if int(self.settings[10]) & 2:       # $10 bit 1: buffer state, available blocks and RX bytes
            fields.append(f"Bf:{PLANNER_BLOCKS - self.planner.count},{RX_BUFFER - self._rx_used()}")
        fields.append(f"FS:{self.rate_text(speed * 60.0)},{gc.print_float(self._spindle_speed(), 0)}")
        pins = self._pins(pos)
        if pins:
            fields.append("Pn:" + pins)
        busy = self.state in ("Run", "Hold", "Jog", "Home", "Door")
        if self._wco_counter > 0:
            self._wco_counter -= 1
        else:
            self._wco_counter = (30 if busy else 10) - 1
            self._ovr_counter = max(self._ovr_counter, 1)
            fields.append("WCO:" + self.coord_text(wco))
        if self._ovr_counter > 0:
            self._ovr_counter -= 1
        else:
            self._ovr_counter = (20 if busy else 10) - 1
            fields.append("Ov:" + ",".join(str(v) for v in self.overrides))
            acc = (({3: "S", 4: "C"}.get(self.modal.spindle, "") if self._spindle_pwm_on() else "")
                   + ("F" if self.light else ""))
            if acc:
                fields.append("A:" + acc)
        self.write_line("<" + "|".join(fields) + ">")

    def coord_text(self, v: Any) -> str:
        """Positions as report.c prints them (printFloat_CoordValue): mm with 3 decimals, or with ``$13=1``
        inches with 4."""
        if int(self.settings[13]):
            return ",".join(gc.print_float(np.float32(x) * np.float32(gc.INCH_PER_MM), 4) for x in np.ravel(v))
        return ",".join(gc.print_float(x, 3) for x in np.ravel(v))

    def rate_text(self, v: float) -> str:
        """A feed as report.c prints it (printFloat_RateValue): mm/min, no decimals; ``$13=1``: in/min, one."""
        if int(self.settings[13]):
            return gc.print_float(np.float32(v) * np.float32(gc.INCH_PER_MM), 1)
        return gc.print_float(v, 0)

    def _spindle_speed(self) -> float:
        """sys.spindle_speed (spindle_control.c spindle_compute_pwm_value()): S under the spindle override,
        $30 at or above it (or when $31 >= $30), $31 below it, 0 at S0 or with the spindle off."""
        if self.modal.spindle == 5:
            return 0.0
        lo, hi = self.settings[31], self.settings[30]
        rpm = self.modal.speed * self.overrides[2] / 100.0
        if lo >= hi or rpm >= hi:
            return hi
        if rpm <= lo:
            return 0.0 if rpm == 0.0 else lo
        return rpm

    def _spindle_pwm_on(self) -> bool:
        """The spindle's PWM runs (spindle_get_state() is not DISABLE): on, and not at S0 (its PWM off value)."""
        if self.modal.spindle == 5:
            return False
        return self.settings[31] >= self.settings[30] or self.modal.speed * self.overrides[2] / 100.0 > 0.0

    def _pins(self, pos: np.ndarray) -> str:
        pins = set(self.forced_pins + self._switches(pos) + "D" * self.door_ajar + "P" * self._probe_pin())
        return "".join(c for c in "PXYZDRHS" if c in pins)     # report.c: probe, limits, door, reset, hold, start

    def _switches(self, pos: np.ndarray) -> str:
        """The axes whose homing switch is pressed at machine position ``pos`` (3,) mm: at or beyond machine 0
        (``$23``: ``-$13x``) of the physical frame (the machine's place before its first homing counts)."""
        pressed = self._pressed(np.asarray(pos, dtype=np.float64) + self._offset)
        return "".join(a for i, a in enumerate("XYZ") if pressed[i])


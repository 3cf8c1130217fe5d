"""Line commands and status reports of the Grbl emulator: ``$`` system commands, g-code blocks, ``?``.

Mixed into :class:`hardware.grbl_emulator.GrblEmulator` (which owns the
state used here).  Answers follow Grbl 1.1h's ``system.c``, ``settings.c``
and ``gcode.c``: ``$`` help, ``$$`` (34 settings), ``$#``, ``$G``, ``$I``,
``$N``, ``$C``, ``$X``, ``$H``, ``$J=``, ``$N=V`` with its error codes
(``error:2`` bad number, ``error:3`` unknown setting or statement,
``error:4`` negative value, ``error:8`` not Idle, ``error:10`` soft limits
without homing); g-code as :mod:`hardware.grbl_gcode` parses it.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from hardware import grbl_gcode as gc
from hardware.grbl_codes import format_setting
from hardware.grbl_motion import Block, axis_limited

HELP = "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]"
BUILD = ("[VER:1.1h.20190830:]", "[OPT:V,15,128]")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)")


def _coords(v: np.ndarray) -> str:
    return ",".join(f"{x:.3f}" for x in v)


class EmulatorCommands:
    """``$`` and g-code execution for the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    settings: dict[int, float]
    state: str
    modal: gc.Modal
    coords: list[np.ndarray]
    g92: np.ndarray
    gc_pos: np.ndarray
    startup: list[str]
    write_line: Any
    planner: Any
    light: bool
    homed: bool
    forced_pins: str
    mpos: np.ndarray
    _moves: int
    _sync: gc.Block | None
    _dwell_until: float | None
    _homing: tuple[float, float, np.ndarray, int | None] | None
    _wco_counter: int
    _ovr_counter: int

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _reset_after(self, now: float, delay: float) -> None: ...
        def _alarm(self, code: int, now: float, then: Callable[[float], None] | None = None) -> None: ...
        def _wco_changed(self) -> None: ...
        def _apply_outputs(self) -> None: ...
        def _start_homing(self, now: float) -> None: ...
        def _homing_pos(self, now: float) -> np.ndarray: ...

    # ------------------------------------------------------------ $ commands
    def _system(self, line: str, now: float) -> None:
        if line == "$":
            self.write_line(HELP)
            return self.write_line("ok")
        if line.startswith("$J"):
            if self.state not in ("Idle", "Jog"):
                return self.write_line("error:8")
            err = self._jog(line, now) if line[2:3] == "=" else 3
            return self.write_line(f"error:{err}" if err else "ok")
        if line[1] in "$GCX":
            if len(line) != 2:
                return self.write_line("error:3")
            return self._short_system(line[1], now)
        if self.state not in ("Idle", "Alarm"):
            return self.write_line("error:8")
        return self._idle_system(line, now)

    def _short_system(self, c: str, now: float) -> None:
        if c == "$":
            if self.state in ("Run", "Hold"):
                return self.write_line("error:8")
            for k, v in sorted(self.settings.items()):
                self.write_line(format_setting(k, v))
        elif c == "G":
            self.write_line(self.modal.report())
        elif c == "X":
            if self.state == "Alarm":
                self.write_line("[MSG:Caution: Unlocked]")
                self.state = "Idle"
        elif self.state == "Check":
            self.write_line("[MSG:Disabled]")
            self.write_line("ok")
            return self._reset_after(now, 0.0)
        elif self.state != "Idle":
            return self.write_line("error:8")
        else:
            self.state = "Check"
            self.write_line("[MSG:Enabled]")
        self.write_line("ok")

    def _idle_system(self, line: str, now: float) -> None:
        if line == "$#":
            for i, name in enumerate(["G54", "G55", "G56", "G57", "G58", "G59", "G28", "G30"]):
                self.write_line(f"[{name}:{_coords(self.coords[i])}]")
            self.write_line(f"[G92:{_coords(self.g92)}]")
            self.write_line("[TLO:0.000]")
            self.write_line("[PRB:0.000,0.000,0.000:0]")
        elif line == "$H":
            if not self.settings[22]:
                return self.write_line("error:5")
            return self._start_homing(now)   # 'ok' when the cycle ends
        elif line == "$I":
            for text in BUILD:
                self.write_line(text)
        elif line == "$N":
            for i, text in enumerate(self.startup):
                self.write_line(f"$N{i}={text}")
        elif re.fullmatch(r"\$N[01]=.*", line):
            self.startup[int(line[2])] = line[4:]
        else:
            err = self._store_setting(line)
            if err:
                return self.write_line(f"error:{err}")
        self.write_line("ok")

    def _store_setting(self, line: str) -> int:
        m = _NUMBER.match(line, 1)
        if not m:
            return 2
        if line[m.end():m.end() + 1] != "=":
            return 3
        v = _NUMBER.match(line, m.end() + 1)
        if not v:
            return 2
        param, value = float(m.group()), float(v.group())
        if v.end() != len(line) or param > 255 or not param.is_integer() or int(param) not in self.settings:
            return 3
        if value < 0:
            return 4
        if int(param) == 20 and value and not self.settings[22]:
            return 10
        self.settings[int(param)] = value
        return 0

    # ------------------------------------------------------------ g-code
    def _wco(self) -> np.ndarray:
        return self.coords[self.modal.coord] + self.g92

    def _gcode(self, line: str, now: float) -> None:
        b = gc.parse(line, self.modal)
        if b.error:
            return self.write_line(f"error:{b.error}")
        if self.state == "Check":
            self.modal = b.modal
            return self.write_line("ok")
        if (b.sync or b.nonmodal == "4") and not self.planner.empty:
            self._sync = b          # the line waits for the planner to empty (protocol_buffer_synchronize)
            return
        self._finish_block(b, now)

    def _finish_block(self, b: gc.Block, now: float) -> None:
        self._sync = None
        self.modal = b.modal
        self._apply_outputs()
        if b.nonmodal == "4" and b.p is not None and b.p > 0:
            self._dwell_until = now + float(b.p)   # 'ok' when the dwell ends
            return
        if b.nonmodal == "10":
            self._set_offsets(b)
        elif b.nonmodal == "92":
            self.g92 = np.array([self.gc_pos[i] - self.coords[self.modal.coord][i] - b.axes[i]
                                 if i in b.axes else self.g92[i] for i in range(3)])
            self._wco_changed()
        elif b.nonmodal == "92.1":
            self.g92 = np.zeros(3)
            self._wco_changed()
        elif b.axes:
            target = self._target(b)
            if self._outside_travel(target):
                self._pending_ok = True          # Grbl answers this line after the reset
                return self._alarm(2, now)
            self._queue(target, b.modal.motion, b.modal.feed, now, "Run")
        self.write_line("ok")

    def _set_offsets(self, b: gc.Block) -> None:
        p = int(b.p or 0)
        idx = self.modal.coord if p == 0 else p - 1
        c = self.coords[idx].copy()
        for i, v in b.axes.items():
            c[i] = v if b.l_word == 2 else self.gc_pos[i] - self.g92[i] - v
        self.coords[idx] = c
        self._wco_changed()

    def _target(self, b: gc.Block, modal: gc.Modal | None = None, nonmodal: str | None = None) -> np.ndarray:
        m = modal or b.modal
        nm = nonmodal if nonmodal is not None else b.nonmodal
        target = self.gc_pos.copy()
        wco = self.coords[m.coord] + self.g92
        for i, v in b.axes.items():
            target[i] = v if nm == "53" else (target[i] + v if m.incremental else v + wco[i])
        return target

    def _outside_travel(self, target: np.ndarray) -> bool:
        if not self.settings[20]:
            return False
        travel = np.array([self.settings[130 + i] for i in range(3)])
        return bool(np.any(target > 1e-9) or np.any(target < -travel - 1e-9))

    def _queue(self, target: np.ndarray, motion: int, feed: float, now: float, kind: str) -> None:
        start = self.gc_pos.copy()
        d = target - start
        n = float(np.linalg.norm(d))
        self.gc_pos = target.copy()
        if n <= 0:
            return
        u = d / n
        rates = np.array([self.settings[110 + i] for i in range(3)]) / 60.0
        accels = np.array([self.settings[120 + i] for i in range(3)])
        speed = axis_limited(u, rates) if motion == 0 else min(feed / 60.0, axis_limited(u, rates))
        block = Block(start, target, speed, axis_limited(u, accels), kind=kind)
        self._moves += 1
        block.move_no = self._moves  # type: ignore[attr-defined]
        self.planner.add(block, now)
        if self.state == "Idle":
            self.state = kind

    def _jog(self, line: str, now: float) -> int:
        b = gc.parse(line[3:], self.modal)
        if b.error:
            return b.error
        if b.modal.spindle != self.modal.spindle or b.modal.coolant != self.modal.coolant or b.p is not None \
                or b.nonmodal not in (None, "53") or b.l_word is not None:
            return 16
        if not b.axes:
            return 26
        if "F" not in line[3:]:
            return 22
        m = gc.Modal(**{**vars(self.modal), "inches": b.modal.inches, "incremental": b.modal.incremental})
        target = self._target(b, m, b.nonmodal)
        if self._outside_travel(target):
            return 15
        self._queue(target, 1, b.modal.feed, now, "Jog")
        return 0

    # ------------------------------------------------------------- report
    def _report(self, now: float) -> None:
        self._report_pending = False
        if self._homing is not None:
            pos, speed = self._homing_pos(now), self.settings[25] / 60.0
        else:
            pos, speed = self.planner.state(now, self.mpos)
        state = self.state
        if state == "Hold":
            state = "Hold:1" if self.planner.blocks else "Hold:0"
        wco = self._wco()
        fields = [state, ("MPos:" + ",".join(f"{v:.3f}" for v in pos)) if int(self.settings[10]) & 1
                  else ("WPos:" + ",".join(f"{v:.3f}" for v in pos - wco))]
        fields.append(f"FS:{speed * 60.0:.0f},{self._spindle_speed():.0f}")
        pins = self._pins(pos)
        if pins:
            fields.append("Pn:" + pins)
        busy = self.state in ("Run", "Hold", "Jog", "Home")
        if self._wco_counter > 0:
            self._wco_counter -= 1
        else:
            self._wco_counter = (30 if busy else 10) - 1
            self._ovr_counter = max(self._ovr_counter, 1)
            fields.append("WCO:" + ",".join(f"{v:.3f}" for v in wco))
        if self._ovr_counter > 0:
            self._ovr_counter -= 1
        else:
            self._ovr_counter = (20 if busy else 10) - 1
            fields.append("Ov:100,100,100")
            acc = {3: "S", 4: "C"}.get(self.modal.spindle, "") + ("F" if self.light else "")
            if acc:
                fields.append("A:" + acc)
        self.write_line("<" + "|".join(fields) + ">")

    def _spindle_speed(self) -> float:
        if self.modal.spindle == 5:
            return 0.0
        return min(max(self.modal.speed, self.settings[31]), self.settings[30])

    def _pins(self, pos: np.ndarray) -> str:
        pins = set(self.forced_pins)
        if self.homed:
            mask = int(self.settings[23])
            for i, a in enumerate("XYZ"):
                at_switch = pos[i] <= -self.settings[130 + i] + 1e-9 if mask >> i & 1 else pos[i] >= -1e-9
                if at_switch:
                    pins.add(a)
        return "".join(c for c in "XYZPDHRS" if c in pins)


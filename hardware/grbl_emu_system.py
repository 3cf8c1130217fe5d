"""``$`` system commands and startup lines of the Grbl emulator, as Grbl 1.1h answers them.

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`.  Follows gnea/grbl ``grbl/system.c``
(``system_execute_line``, ``system_execute_startup``), ``grbl/settings.c``
(``settings_store_global_setting``); homing: :mod:`hardware.grbl_emu_homing`:
``$$ $G $C $X`` only as two characters (else ``error:3``); ``$J=`` in Idle or Jog, the rest in
Idle or Alarm (``error:8``); ``$Nx=`` only in Idle, executed to check it; ``$SLP``, ``$I=``,
``$RST=``; startup lines after the banner (not in Alarm) and after ``$H``, answered ``>line:ok``.
The full list of answers: docs/hardware.md, "The GRBL emulator".
"""

from __future__ import annotations

import dataclasses
import re
from typing import TYPE_CHECKING, Any

import numpy as np

from hardware import grbl_gcode as gc
from hardware.grbl_codes import FIRMWARE_SETTINGS, FLOAT_SETTINGS
from hardware.grbl_emu_eeprom import RECORDS

HELP = "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]"
VERSION = "1.1h.20190830"
#: ``[OPT:]`` of a stock 1.1h build: variable spindle, 15 planner blocks, 128-byte serial RX buffer
OPTIONS = "[OPT:V,15,128]"
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)")


#: the settings Grbl keeps as one bit of settings.flags (settings.c): any value but 0 sets it
FLAG_SETTINGS = frozenset({4, 5, 6, 13, 20, 21, 22, 32})


def _setting_line(n: int, value: float) -> str:
    """One ``$$`` line as report.c prints it: uint8 settings as integers, the others with printFloat() (3
    decimals, ``$30``/``$31`` none)."""
    if n in FLOAT_SETTINGS or n in (30, 31):
        return f"${n}={gc.print_float(value, 0 if n in (30, 31) else 3)}"
    return f"${n}={int(value)}"


#: entries of the real-time request list (beside the override bytes): :meth:`EmulatorSystem.toggle_check_mode`,
#: :meth:`EmulatorSystem.sleep_elsewhere`
CHECK_TOGGLE, SLEEP = -1, -2


class EmulatorSystem:
    """``$`` commands and startup lines for the emulator (see the module docstring)."""

    # state provided by GrblEmulator / EmulatorCommands
    settings: dict[int, float]
    state: str
    modal: gc.Modal
    coords: list[np.ndarray]
    g92: np.ndarray
    startup: list[str]
    _ovr_requests: list[int]
    build_info: str
    write_line: Any
    faults: Any
    forced_pins: str
    door_ajar: bool
    mpos: np.ndarray
    gc_pos: np.ndarray
    _homing: Any
    _offset: np.ndarray
    planner: Any
    _sync: gc.Block | None
    _full: gc.Block | None
    probe_report: tuple[np.ndarray, bool]
    _stuck_home: bool
    eeprom_lost: set[str]

    if TYPE_CHECKING:   # GrblEmulator's and EmulatorCommands' own methods, called from here
        def _reset_after(self, now: float, delay: float) -> None: ...
        def _jog(self, line: str, now: float) -> int: ...
        def _execute_silent(self, line: str, now: float) -> int: ...
        def _report(self, now: float) -> None: ...
        def _invert_directions(self, mask: int) -> None: ...
        def _reboot(self, now: float) -> None: ...
        def _steps(self, v: np.ndarray) -> np.ndarray: ...
        def _start_homing(self, now: float) -> None: ...
        def coord_text(self, v: Any) -> str: ...
        def _wco_changed(self) -> None: ...
        def _read_lost(self, name: str) -> bool: ...
        def _stray_startup_write(self, index: int, text: str) -> None: ...
        def _restore_lines(self, base: bytearray | None = None) -> None: ...
        def rate_text(self, v: float) -> str: ...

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
        status = self._idle_system(line, now)
        if status is not None:
            self.write_line(f"error:{status}" if status else "ok")

    def _short_system(self, c: str, now: float) -> None:
        if c == "$":
            if self.state in ("Run", "Hold"):
                return self.write_line("error:8")
            for k, v in sorted(self.settings.items()):
                self.write_line(_setting_line(k, v))
        elif c == "G":
            self.write_line(self.modal.report(self.rate_text(self.modal.feed)))
        elif c == "X":
            if self.state == "Alarm" and self.door_ajar:
                return self.write_line("error:13")
            if self.state == "Alarm":
                self.write_line("[MSG:Caution: Unlocked]")
                self.state = "Idle"
        elif self.state not in ("Check", "Idle"):
            return self.write_line("error:8")
        else:
            return self._toggle_check(now, answer=True)
        self.write_line("ok")

    def _sleep(self) -> None:
        """``$SLP`` (after its ``ok``): outputs off; only a reset leaves Sleep, into Alarm."""
        self.write_line("[MSG:Sleeping]")
        self.state, self.light = "Sleep", False

    def toggle_check_mode(self) -> None:
        """For tests: ``$C`` from another program sharing the line (its ``ok`` is not this port's), next tick."""
        self._ovr_requests.append(CHECK_TOGGLE)

    def sleep_elsewhere(self) -> None:
        """For tests: ``$SLP`` from another program sharing the line (Idle or Alarm only), next tick."""
        self._ovr_requests.append(SLEEP)

    def _elsewhere(self, req: int, now: float) -> None:
        """A command from another program on the line (its answer is not this port's)."""
        if req == CHECK_TOGGLE:
            self._toggle_check(now, answer=False)
        elif self.state in ("Idle", "Alarm"):
            self._sleep()

    def _toggle_check(self, now: float, *, answer: bool) -> None:
        """``$C``: check mode on (Idle only), or off with a reset (system.c: mc_reset(), then the message)."""
        if self.state == "Check":
            self.write_line("[MSG:Disabled]")
            if answer:
                self.write_line("ok")
            return self._reset_after(now, 0.0)
        if self.state == "Idle":
            self.state = "Check"
            self.write_line("[MSG:Enabled]")
            if answer:
                self.write_line("ok")

    def _idle_system(self, line: str, now: float) -> int | None:
        """The Idle/Alarm commands; the status code to answer (None: answered later or already)."""
        c, rest = line[1], line[2:]
        if c == "#":
            return 3 if rest else self._parameters()
        if c == "H":
            if not self.settings[22]:
                return 5
            if self.door_ajar:
                return 13
            if rest:                         # no single-axis homing built in; system.c has set
                self.state, self._stuck_home = "Home", True   # STATE_HOMING already: Home until a reset
                return 3
            self._start_homing(now)          # 'ok' when the cycle ends
            return None
        if c == "S":
            if rest != "LP":
                return 3
            self.write_line("ok")
            self._sleep()
            return None
        if c == "I":
            return self._build_info(rest)
        if c == "R":
            return self._restore(line, now)
        if c == "N":
            return self._startup_line(rest, now)
        return self._store_setting(line)

    def _parameters(self) -> int:
        for i, name in enumerate(RECORDS):
            if self._read_lost(name):
                self.write_line("error:7")   # report_ngc_parameters() stops at an unreadable record
                return 0
            self.write_line(f"[{name}:{self.coord_text(self.coords[i])}]")
        self.write_line(f"[G92:{self.coord_text(self.g92)}]")
        self.write_line(f"[TLO:{self.coord_text(self.modal.tlo)}]")
        self.write_line(f"[PRB:{self.coord_text(self.probe_report[0])}:{int(self.probe_report[1])}]")
        return 0

    def _build_info(self, rest: str) -> int:
        if not rest:
            self._read_lost("I")             # unreadable: emptied, nothing said
            self.write_line(f"[VER:{VERSION}:{self.build_info}]")
            self.write_line(OPTIONS)
            return 0
        if rest[0] != "=":
            return 3
        self.build_info = rest[1:]
        return 0

    def _restore(self, line: str, now: float) -> int | None:
        """``$RST=$`` settings, ``$RST=#`` offsets, ``$RST=*`` both; then Grbl resets itself."""
        if len(line) != 6 or line[1:5] != "RST=" or line[5] not in "$#*":
            return 3
        if line[5] in "$*":
            self.settings = dict(FIRMWARE_SETTINGS)
        if line[5] in "#*":
            self.coords = [np.zeros(3) for _ in range(8)]
        if line[5] == "*":
            self._restore_lines()            # settings_restore(): their checksums land one byte early
        self.write_line("[MSG:Restoring defaults]")
        self.write_line("ok")
        self._reset_after(now, 0.0)
        return None

    def _startup_line(self, rest: str, now: float) -> int | None:
        if not rest:
            for i in range(len(self.startup)):
                self.write_line("error:7" if self._read_lost(f"N{i}") else f"$N{i}={self.startup[i]}")
            return 0
        if self.state != "Idle":
            return 8                         # stored only when Idle: no motion during Alarm
        m = _NUMBER.match(rest)
        if not m:
            return 2
        if rest[m.end():m.end() + 1] != "=":
            return 3
        block = rest[m.end() + 1:]
        err = self._execute_silent(block, now)   # Grbl executes the line to check it
        if err:
            return err
        index = int(float(m.group()))
        if 0 <= index < len(self.startup):
            self.startup[index] = block
            self.eeprom_lost.discard(f"N{index}")
        else:                                # uint8_t index past the block: written over what lies there
            self._stray_startup_write(index % 256, block)
        if self._full is not None:           # an arc planning its chords (gc_execute_line() returns after the last)
            self._full = dataclasses.replace(self._full, after="sync")
            return None
        if not self.planner.empty:           # settings_store_startup_line() syncs the planner first: a line
            self._sync = gc.parse("G4P0", self.modal)   # that moves gets its ok once the move has ended
            return None
        return 0

    def run_startup(self, now: float, first: int = 0, then_ok: bool = False) -> None:
        """``system_execute_startup``: run each stored line from ``first``, answer ``>line:ok`` /
        ``>line:error:N``; then ``ok`` if ``then_ok`` (``$H``'s).  An arc still planning its chords answers
        once the last is planned, and the lines after it run then (gc_execute_line() returns only then)."""
        for i in range(first, len(self.startup)):
            text = self.startup[i]
            if self._read_lost(f"N{i}"):
                self.write_line(">:error:7")     # unreadable: emptied and reported (system.c)
            elif text:
                err = self._execute_silent(text, now)
                if self._full is not None and not err:
                    self._full = dataclasses.replace(self._full, after=f"startup:{i}:{int(then_ok)}")
                    return
                self.write_line(f">{text}:" + (f"error:{err}" if err else "ok"))
        if then_ok:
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
        param, value = gc.read_float(m.group()), gc.read_float(v.group())
        if v.end() != len(line) or param > 255 or param < 0 or int(param) not in self.settings:
            return 3                         # (uint8_t)parameter: $10.5= is $10
        return self._set(int(param), value)

    def _set(self, n: int, value: float) -> int:
        if value < 0:
            return 4
        if n not in FLOAT_SETTINGS and n not in (30, 31):
            # settings.c: uint8_t int_value = trunc(value), the flags set when it is not 0 (host build: $1=300
            # lists $1=44, $22=256 turns homing off, $20=2 lists 1, $0=258 is error:6; round 14, r14/probe4.real)
            value = float(int(value) % 256)
            value = float(value != 0) if n in FLAG_SETTINGS else value
        if n == 0 and value < 3:
            return 6
        if n == 20 and value and not self.settings[22]:
            return 10
        if n == 22 and not value:
            self.settings[20] = 0.0          # homing off forces soft limits off
        if n in (100, 101, 102):             # sys_position is kept in steps: MPos rescales (seen on Grbl 1.1h)
            i = n - 100
            new = round(self.mpos[i] * self.settings[n]) / value if value else self.mpos[i]
            self._offset[i] += self.mpos[i] - new            # the machine itself stays where it is
            self.mpos[i] = new
        if n == 3:                           # the direction pins: each axis inverted now moves the other way
            self._invert_directions((int(value) ^ int(self.settings[3])) & 7)
        self.settings[n] = value
        if n == 13:
            self._wco_changed()              # settings.c: system_flag_wco_change(), the units of WCO changed
        return 0

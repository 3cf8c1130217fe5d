"""A GRBL 1.1 XY controller on a pseudo-terminal, for tests and demos.

Models what :mod:`hardware.grbl` relies on, as Grbl 1.1h answers (gnea/grbl
``doc/markdown/interface.md``, error and alarm CSVs):

- start-up: ``Grbl 1.1h ['$' for help]``; with homing enabled (``$22=1``) it
  starts in Alarm and adds ``[MSG:'$H'|'$X' to unlock]``;
- line commands answered by exactly one ``ok`` or ``error:N``: ``$H`` (``ok``
  once the cycle ends; ``error:5`` if ``$22=0``), ``$X`` (``[MSG:Caution:
  Unlocked]``), ``$$``, ``$N=V``, ``G0/G1 X Y``, ``G90/G91``, ``G20/G21``,
  ``G4 P``, ``M8/M9`` (the light relay); ``error:20`` for an unsupported
  G-code, ``error:9`` for G-code in Alarm, ``error:3`` for an unknown ``$``;
- real-time bytes: ``?`` status report ``<State|MPos:x,y,z|FS:f,s|WCO:...>``
  (``WPos`` when ``$10=0``; ``WCO`` in the first report after a reset and
  every 10th; no report during homing or a critical alarm), ``0x18`` soft
  reset (position kept; ``ALARM:3`` and Alarm state if it interrupts motion;
  a blank line, then the banner);
- moves take real time at the configured rate (``rate_mm_s``, straight line,
  no acceleration), reported as ``Run``, then ``Idle`` at the target.

Faults (:mod:`hardware.faults`): ``silence``, ``disconnect``, ``alarm:N``
(``ALARM:1`` hard limit is critical: ``[MSG:Reset to continue]``),
``garbage``, ``reset`` (reboot: position lost, banner, Alarm lock).
"""

from __future__ import annotations

import random
import re
import time
from dataclasses import dataclass

import numpy as np

from hardware.faults import Fault, FaultPlan
from hardware.pty_server import PtyServer

BANNER = "Grbl 1.1h ['$' for help]"
UNLOCK_MSG = "[MSG:'$H'|'$X' to unlock]"
DEFAULT_SETTINGS: dict[int, float] = {
    10: 1,       # status report mask: 1 = MPos, 0 = WPos
    13: 0,       # report in mm
    20: 0,       # soft limits
    21: 0,       # hard limits
    22: 1,       # homing cycle enabled
    110: 6000.0, 111: 6000.0, 112: 500.0,   # max rates, mm/min
    120: 500.0, 121: 500.0, 122: 100.0,     # accelerations, mm/s^2 (not modelled)
    130: 300.0, 131: 500.0, 132: 50.0,      # max travel, mm
}
_WORD = re.compile(r"([A-Z])\s*([-+]?(?:\d+\.?\d*|\.\d+))?")


@dataclass
class _Segment:
    start: np.ndarray
    end: np.ndarray
    t0: float
    t1: float
    move_no: int
    fault_time: float


class GrblEmulator(PtyServer):
    """Serve GRBL 1.1 on a pty.

    Parameters
    ----------
    rate_mm_s : travel speed of every move, mm/s (tests use thousands).
    homing_s : duration of the homing cycle, s.
    faults : fault plan, string or list (see :mod:`hardware.faults`).
    settings : ``$`` settings overriding :data:`DEFAULT_SETTINGS`.
    wco : (3,) work coordinate offset, mm (``WPos = MPos - WCO``).
    home_mpos : (3,) machine position after homing, mm.
    seed : random seed of the garbage bytes.
    """

    def __init__(self, *, rate_mm_s: float = 100.0, homing_s: float = 0.5,
                 faults: str | list[Fault] | None = None, settings: dict[int, float] | None = None,
                 wco: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 home_mpos: tuple[float, float, float] = (0.0, 0.0, 0.0), seed: int = 0):
        super().__init__("mover")
        self.rate_mm_s = float(rate_mm_s)
        self.homing_s = float(homing_s)
        self.faults = FaultPlan(faults) if not isinstance(faults, FaultPlan) else faults
        self.settings = {**DEFAULT_SETTINGS, **(settings or {})}
        self.wco = np.array(wco, dtype=np.float64)
        self.home_mpos = np.array(home_mpos, dtype=np.float64)
        self.rng = random.Random(seed)
        self.mpos = np.zeros(3)
        self.state = "Idle"
        self.critical = False        # hard-limit alarm: only a reset is accepted
        self.absolute = True
        self.mm = True
        self.light = False
        self.lines_received: list[str] = []
        self.resets = 0
        self._buf = b""
        self._pending_lines: list[str] = []
        self._plan: list[_Segment] = []
        self._moves = 0
        self._homing_until: float | None = None
        self._dwell_until: float | None = None
        self._reports = 0
        self.state = "Alarm" if self.settings[22] else "Idle"

    def on_connect(self) -> None:
        """Opening the port resets the board (DTR on an Arduino): a power-up banner."""
        self._boot(power_cycle=True)

    # ---------------------------------------------------------------- boot
    def _boot(self, *, power_cycle: bool = True) -> None:
        if power_cycle:
            self.mpos = np.zeros(3)
        self._plan.clear()
        self._homing_until = self._dwell_until = None
        self._pending_lines.clear()
        self._reports = 0
        self.absolute, self.mm, self.light = True, True, False
        if power_cycle and self.settings[22]:
            self.state = "Alarm"
        self.write_line("")
        self.write_line(BANNER)
        if self.state == "Alarm":
            self.write_line(UNLOCK_MSG)

    def soft_reset(self) -> None:
        """What 0x18 does: stop, keep the position, Alarm if it interrupted motion."""
        self.resets += 1
        now = time.monotonic()
        if self._homing_until is not None:
            self._set_alarm(6, now, reset_after=False)
        elif self._plan:
            self.mpos = self._position(now)
            self._set_alarm(3, now, reset_after=False)
        self.critical = False
        self._boot(power_cycle=False)

    # ------------------------------------------------------------ receive
    def on_bytes(self, data: bytes) -> None:
        for b in data:
            if b == 0x18:
                self.soft_reset()
                self._buf = b""
            elif b == ord("?"):
                self._report(time.monotonic())
            elif b in (ord("!"), ord("~")) or b >= 0x80:
                continue  # feed hold / resume / overrides: not modelled
            elif b in (0x0A, 0x0D):
                line, self._buf = self._buf.decode("ascii", "replace"), b""
                self._pending_lines.append(line)  # an empty line is answered 'ok', as Grbl does
            else:
                self._buf += bytes([b])
        self._drain(time.monotonic())

    def _drain(self, now: float) -> None:
        # like GRBL, a line is executed only when the previous blocking one is done
        while self._pending_lines and self._homing_until is None and self._dwell_until is None:
            line = self._pending_lines.pop(0)
            self.lines_received.append(line)
            self._execute(line.strip(), now)

    def _execute(self, line: str, now: float) -> None:
        if self.critical:
            return  # Grbl ignores everything but a reset after a critical alarm
        if not line:
            return self.write_line("ok")
        if line.startswith("$"):
            return self._system(line.upper(), now)
        self._gcode(line.upper().replace(" ", ""), now)

    def _system(self, cmd: str, now: float) -> None:
        if cmd == "$H":
            if not self.settings[22]:
                return self.write_line("error:5")
            self.state = "Home"
            self._homing_until = now + self.homing_s
            return
        if cmd == "$X":
            if self.state == "Alarm":
                self.state = "Idle"
                self.write_line("[MSG:Caution: Unlocked]")
            return self.write_line("ok")
        if cmd == "$$":
            for k, v in sorted(self.settings.items()):
                self.write_line(f"${k}={v:g}" if float(v).is_integer() else f"${k}={v:.3f}")
            return self.write_line("ok")
        m = re.fullmatch(r"\$(\d+)=([-+]?\d*\.?\d+)", cmd)
        if m:
            if self.state not in ("Idle", "Alarm"):
                return self.write_line("error:8")
            self.settings[int(m.group(1))] = float(m.group(2))
            return self.write_line("ok")
        self.write_line("error:3")

    def _gcode(self, line: str, now: float) -> None:
        if self.state == "Alarm":
            return self.write_line("error:9")
        words = []
        pos = 0
        for m in _WORD.finditer(line):
            if m.start() != pos:
                return self.write_line("error:1")
            if m.group(2) is None:
                return self.write_line("error:2")
            words.append((m.group(1), float(m.group(2))))
            pos = m.end()
        if pos != len(line):
            return self.write_line("error:1")
        axes: dict[str, float] = {}
        motion = None
        dwell = None
        for letter, value in words:
            if letter == "G":
                if value in (0, 1):
                    motion = value
                elif value == 90:
                    self.absolute = True
                elif value == 91:
                    self.absolute = False
                elif value == 21:
                    self.mm = True
                elif value == 20:
                    self.mm = False
                elif value == 4:
                    dwell = 0.0
                else:
                    return self.write_line("error:20")
            elif letter == "M":
                if value == 8:
                    self.light = True
                elif value == 9:
                    self.light = False
                else:
                    return self.write_line("error:20")
            elif letter in "XYZ":
                axes[letter] = value * (1.0 if self.mm else 25.4)
            elif letter == "P" and dwell is not None:
                dwell = value
            elif letter == "F":
                pass
            else:
                return self.write_line("error:20")
        if dwell is not None:
            self._dwell_until = now + dwell
            return
        if axes:
            if motion is None:
                motion = 0
            self._queue_move(axes, now)
        self.write_line("ok")

    def _queue_move(self, axes: dict[str, float], now: float) -> None:
        start = self._plan[-1].end.copy() if self._plan else self.mpos.copy()
        end = start.copy()
        for i, a in enumerate("XYZ"):
            if a in axes:
                end[i] = axes[a] + self.wco[i] if self.absolute else start[i] + axes[a]
        t0 = max(now, self._plan[-1].t1 if self._plan else now)
        dur = float(np.linalg.norm(end - start)) / self.rate_mm_s
        self._moves += 1
        self._plan.append(_Segment(start, end, t0, t0 + dur, self._moves, t0 + dur / 2))
        self.state = "Run"

    # ------------------------------------------------------------- report
    def _position(self, now: float) -> np.ndarray:
        for seg in self._plan:
            if now < seg.t1:
                if now <= seg.t0:
                    return seg.start.copy()
                f = (now - seg.t0) / (seg.t1 - seg.t0)
                return seg.start + f * (seg.end - seg.start)
        return self._plan[-1].end.copy() if self._plan else self.mpos.copy()

    def _report(self, now: float) -> None:
        if self.state == "Home" or self.critical:
            return  # documented: no report during homing or after a critical alarm
        self.tick(now)
        pos = self._position(now)
        feed = self.rate_mm_s * 60.0 if self.state == "Run" else 0.0
        if self.settings[10]:
            fields = ["MPos:" + ",".join(f"{v:.3f}" for v in pos)]
        else:
            fields = ["WPos:" + ",".join(f"{v:.3f}" for v in pos - self.wco)]
        fields.append(f"FS:{feed:.0f},0")
        if self._reports % 10 == 0:
            fields.append("WCO:" + ",".join(f"{v:.3f}" for v in self.wco))
        self._reports += 1
        self.write_line("<" + "|".join([self.state] + fields) + ">")

    # --------------------------------------------------------------- time
    def tick(self, now: float) -> None:
        if self._homing_until is not None and now >= self._homing_until:
            self._homing_until = None
            self.mpos = self.home_mpos.copy()
            self.state = "Idle"
            self.write_line("ok")
        if self._dwell_until is not None and now >= self._dwell_until and not self._plan:
            self._dwell_until = None
            self.write_line("ok")
        for seg in list(self._plan):
            if now >= seg.fault_time:
                for fault in self.faults.take_mover(seg.move_no):
                    self._fire(fault, now)
                    if self._master < 0 or self._silent:
                        return
            if now >= seg.t1 and self._plan and self._plan[0] is seg:
                self.mpos = seg.end.copy()
                self._plan.pop(0)
        if not self._plan and self.state == "Run":
            self.state = "Idle"
        self._drain(now)

    def _set_alarm(self, code: int, now: float, *, reset_after: bool = False) -> None:
        if self._plan:
            self.mpos = self._position(now)
            self._plan.clear()
        self._homing_until = None
        self.state = "Alarm"
        self.write_line(f"ALARM:{code}")
        if code == 1:
            self.critical = True
            self.write_line("[MSG:Reset to continue]")

    def _fire(self, fault: Fault, now: float) -> None:
        if fault.kind == "silence":
            self.go_silent()
        elif fault.kind == "disconnect":
            self.disconnect()
        elif fault.kind == "alarm":
            self._set_alarm(fault.code or 1, now)
        elif fault.kind == "garbage":
            noise = bytes(self.rng.choice([*range(0x80, 0x100), *b"#%&*@^"]) for _ in range(24))
            self.write(noise + b"\r\n")
        elif fault.kind == "reset":
            self._plan.clear()
            self.state = "Idle"
            self._boot(power_cycle=True)

    # ------------------------------------------------------------ for tests
    def inject(self, kind: str, code: int | None = None, at: tuple[int, ...] = ()) -> None:
        """Plan one more fault (thread-safe enough for tests: fires from the loop)."""
        self.faults.add(kind, code, at)

"""Homing of the Grbl emulator in phases, as Grbl 1.1h's ``limits_go_home()`` runs it.

``limits.c`` and ``motion_control.c`` ``mc_homing_cycle()``: Z, then X and Y (config.h's cycles); each a
search at ``$25`` over 1.5 x ``$13x``, a pull-off of ``$27``, a locate at ``$24`` over 5 x ``$27``, a
pull-off, each followed by the ``$26`` debounce; every phase counts its axes' steps from 0.  The switches
are physical (``start_mm`` from them at the first power-up).  ``ALARM:9``: a search that finds no switch;
``8``: a pull-off ending on a pressed one; a reset (6) or the door (7) is seen at once while moving (8 in a
pull-off still on its switch), at the next phase's start while debouncing.  ``homing_s`` scales time so
that a successful cycle lasts that long (None: Grbl's own durations).  Checked on the real firmware:
docs/hardware.md, "Checked against the real firmware (round 11)".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hardware.grbl_motion import Block

SEARCH_SCALAR, LOCATE_SCALAR = 1.5, 5.0      # limits.c HOMING_AXIS_SEARCH_SCALAR, HOMING_AXIS_LOCATE_SCALAR
CYCLES: tuple[tuple[int, ...], ...] = ((2,), (0, 1))    # config.h HOMING_CYCLE_0 (Z), HOMING_CYCLE_1 (X, Y)
#: stepper.c st_prep_buffer(): segments prepared ahead (SEGMENT_BUFFER_SIZE 6), each DT_SEGMENT (10 ms) made
#: longer by 10 ms until it covers REQ_MM_INCREMENT_SCALAR (1.25) steps; a reset that came in a debounce lets
#: the next phase's prepared segments run on through the alarm's pause
SEGMENTS, DT_SEGMENT_S, MIN_SEGMENT_STEPS = 5, 0.01, 1.25
MINIMUM_FEED_RATE = 1.0                      # planner.c: no block slower, mm/min


@dataclass
class Phase:
    """One motion of a homing cycle; times real (s), distances mm along each axis."""

    axes: tuple[int, ...]
    approach: bool
    block: Block                  # 1-D: its length and profile along every axis of the cycle
    dirs: np.ndarray              # (3,) +1/-1 on the cycle's axes, 0 elsewhere
    lock: np.ndarray              # (3,) distance at which each axis's switch presses (approach), inf if never
    p0: np.ndarray                # (3,) physical position at the start
    m0: np.ndarray                # (3,) step-count position at the start (cycle axes 0)
    start: float = 0.0            # real time of its start in the homing, s
    moving: float = 0.0           # real duration of its motion, s
    stalled: bool = False         # a planned alarm:9: the steps are counted, the axis does not get there

    def s(self, dt: float) -> float:
        return self.block.at(min(max(dt, 0.0), self.moving))[0]

    def mpos(self, dt: float) -> np.ndarray:
        return self.m0 + self.dirs * self.s(dt)

    def phys(self, dt: float) -> np.ndarray:
        s = 0.0 if self.stalled else self.s(dt)
        return self.p0 + self.dirs * (np.minimum(s, self.lock) if self.approach else s)


@dataclass
class HomingRun:
    """A ``$H`` in progress: its phases, the time scale and the outcome (None: success, 8, 9)."""

    t0: float
    scale: float                  # emulator s per real s
    phases: list[Phase]
    debounce: float
    final: np.ndarray             # (3,) step-count position once it succeeds
    outcome: int | None
    abort: tuple[float, int, np.ndarray, np.ndarray] | None = None   # (real time, code, mpos, phys)
    stuck: str = ""               # the switch a planned alarm:8 leaves pressed

    def real(self, now: float) -> float:
        """Real time into the homing at emulator time ``now`` (``homing_s=0``: over at once), s."""
        return (now - self.t0) / self.scale if self.scale > 0 else math.inf

    @property
    def end(self) -> float:
        return _end(self.phases, self.outcome, self.debounce)


class EmulatorHoming:
    """``$H`` for the emulator (see the module docstring)."""

    settings: dict[int, float]
    state: str
    mpos: np.ndarray
    gc_pos: np.ndarray
    homed: bool
    forced_pins: str
    homing_s: float | None
    homing_cycles: int
    faults: Any
    write_line: Any
    _homing: HomingRun | None
    _offset: np.ndarray
    switches_neg: int
    _report_pending: bool
    _door_stuck: bool
    _pending_ok: bool

    if TYPE_CHECKING:
        def _steps(self, v: np.ndarray) -> np.ndarray: ...
        def _alarm(self, code: int, now: float, then: Callable[[float], None] | None = None) -> None: ...
        def _reboot(self, now: float) -> None: ...
        def _report(self, now: float) -> None: ...
        def run_startup(self, now: float, first: int = 0, then_ok: bool = False) -> None: ...

    # ------------------------------------------------------------- the plan
    def _phys(self) -> np.ndarray:
        """(3,) physical position, mm (the frame in which the switches sit: machine 0 once homed)."""
        return self.mpos + self._offset

    def _invert_directions(self, mask: int) -> None:
        """``$3`` (direction invert) flips the direction pins of the axes in ``mask``: each then moves the other
        way for the same count, as if its switch sat at the other end of Grbl's frame, as far from the light
        (the physical frame mirrored: switches at 0 and ``-$13x`` swap).  On the host build ``$3=3`` with the
        switches at the positive end is ALARM:9, with ``$23=3`` as well it homes to MPos -299,-499 (round 13,
        /work/grblsim/r13/invert.out, invdir.out; round 14)."""
        for i in range(3):
            if mask >> i & 1:
                self._offset[i] = -(self._offset[i] + 2.0 * self.mpos[i]) - self.settings[130 + i]
                self.switches_neg ^= 1 << i

    def _pressed(self, phys: np.ndarray) -> np.ndarray:
        """(3,) bool: each axis's homing switch pressed at the physical position ``phys`` (3,) mm."""
        mask = self.switches_neg
        return np.array([phys[i] <= -self.settings[130 + i] + 1e-9 if mask >> i & 1 else phys[i] >= -1e-9
                         for i in range(3)])

    def _phase(self, axes: tuple[int, ...], kind: str, p0: np.ndarray, m0: np.ndarray,
               missing: bool) -> Phase:
        st, pull = self.settings, self.settings[27]
        search = SEARCH_SCALAR * max(st[130 + i] for i in axes)
        length = {"search": search, "locate": LOCATE_SCALAR * pull}.get(kind, pull)
        rate = st[24] if kind == "locate" else st[25]
        speed = max(min(rate, *(st[110 + i] for i in axes)), MINIMUM_FEED_RATE) / 60.0
        accel = max(min(st[120 + i] for i in axes), 1e-3)
        towards = np.array([(-1.0 if int(st[23]) >> i & 1 else 1.0) if i in axes else 0.0 for i in range(3)])
        approach = kind != "pulloff"
        dirs = towards if approach else -towards
        m0 = m0.copy()
        m0[list(axes)] = 0.0
        lock = np.full(3, math.inf)
        if approach and not missing:
            for i in axes:                 # a $23 that searches away from the switch never finds it (r13)
                neg = bool(self.switches_neg >> i & 1)
                if neg != (towards[i] < 0):
                    continue
                edge = -st[130 + i] if neg else 0.0
                spm = st[100 + i]
                lock[i] = math.ceil(max(0.0, (edge - p0[i]) * towards[i]) * spm - 1e-6) / spm
        ph = Phase(axes, approach, Block(np.zeros(3), np.array([length, 0.0, 0.0]), speed, accel), dirs, lock,
                   p0.copy(), m0, stalled=missing)
        reach = max(lock[i] for i in axes)
        ph.moving = ph.block.duration if reach > length else _time_to(ph.block, reach)
        return ph

    def _plan(self, fail: int | None) -> tuple[list[Phase], np.ndarray, int | None]:
        """The phases of a ``$H`` from here (real times); the step counts at success; the outcome
        (``fail``: a planned alarm:8 or alarm:9)."""
        p, m, t = self._phys(), self.mpos.copy(), 0.0
        debounce = self.settings[26] / 1000.0
        phases: list[Phase] = []
        for axes in CYCLES:
            for kind in ("search", "pulloff", "locate", "pulloff"):
                ph = self._phase(axes, kind, p, m, missing=fail == 9 and kind == "search")
                ph.start = t
                phases.append(ph)
                p, m = ph.phys(ph.moving), ph.mpos(ph.moving)
                if ph.approach and any(ph.lock[i] > ph.block.length for i in axes):
                    return phases, m, 9
                if not ph.approach and (fail == 8 or self._pressed(p)[list(axes)].any()):
                    return phases, m, 8
                t += ph.moving + debounce
            for i in axes:                     # limits.c: lround(-$27 * $10x), or ($13x + $27) for $23 axes
                m[i] = -self.settings[130 + i] + self.settings[27] if int(self.settings[23]) >> i & 1 \
                    else -self.settings[27]
        return phases, m, None

    def _start_homing(self, now: float) -> None:
        self.homing_cycles += 1
        fail = [f.code for f in self.faults.take_homing(self.homing_cycles)]
        self.forced_pins = ""                # a stuck switch (alarm:8) was freed since
        self.state = "Home"
        phases, final, outcome = self._plan(fail[0] if fail else None)
        run = HomingRun(now, 1.0, phases, self.settings[26] / 1000.0, final, outcome)
        if self.homing_s is not None:        # a successful cycle from here lasts homing_s
            ok = (phases, outcome) if outcome is None or not fail else self._plan(None)[::2]
            run.scale = self.homing_s / max(_end(ok[0], ok[1], run.debounce), 1e-9)
        if outcome == 8 and fail:
            run.stuck = "XYZ"[phases[-1].axes[0]]
        self._homing = run

    # ------------------------------------------------------------- running
    def _at(self, run: HomingRun, r: float) -> tuple[int, float]:
        """The phase running (or debouncing after it) at real time ``r`` and the time into it."""
        i = max(0, sum(1 for ph in run.phases if ph.start <= r) - 1)
        return i, r - run.phases[i].start

    def _homing_now(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """(step-count position, physical position) (3,) mm at ``now``."""
        run = self._homing
        assert run is not None
        if run.abort is not None:
            return run.abort[2], run.abort[3]
        r = run.real(now)
        if r >= run.end and run.outcome is None:
            return run.final.copy(), run.phases[-1].phys(run.phases[-1].moving)
        i, dt = self._at(run, r)
        return run.phases[i].mpos(dt), run.phases[i].phys(dt)

    def _homing_pos(self, now: float) -> np.ndarray:
        return self._homing_now(now)[0]

    def _end_homing(self, now: float) -> None:
        """Leave the cycle where it is (an alarm or a reset): step counts and the physical position kept."""
        m, p = self._homing_now(now)
        self.mpos = self._steps(m)
        self._offset = p - self.mpos
        self._homing = None

    def _homing_stop(self, code: int, now: float) -> None:
        """A reset (6) or the door (7) during ``$H``: seen by the phase's loop (see the module docstring)."""
        run = self._homing
        assert run is not None
        if run.abort is not None:
            return
        r = run.real(now)
        i, dt = self._at(run, r)
        ph = run.phases[i]
        if run.outcome is not None and r >= run.end:
            return                           # its own ALARM:8/9 is due: the reset finds the alarm's pause
        if dt < ph.moving:                   # moving: seen at once
            p = ph.phys(dt)
            run.abort = (r, 8 if not ph.approach and self._pressed(p)[list(ph.axes)].any() else code,
                         ph.mpos(dt), p)
        elif i + 1 < len(run.phases):        # debouncing: seen at the next phase's start
            nx = run.phases[i + 1]
            hit = not nx.approach and self._pressed(nx.p0)[list(nx.axes)].any()
            spm = max(self.settings[100 + i] for i in nx.axes)
            run_on = prepared_s(nx.block, spm) if code == 6 else 0.0   # a door's mc_reset() stops at once
            run.abort = (nx.start, 8 if hit else code, nx.mpos(run_on), nx.phys(run_on))
        elif code == 6:                      # the last debounce: mc_reset() set ALARM:6, reported at its end
            run.abort = (run.end, 6, run.final.copy(), ph.phys(ph.moving))
        else:
            run.abort = (run.end, 0, run.final.copy(), ph.phys(ph.moving))   # the door: Door:2 for good

    def _tick_homing(self, now: float) -> None:
        run = self._homing
        assert run is not None
        r = run.real(now)
        if run.abort is not None and r >= run.abort[0]:
            if run.abort[1] == 0:
                return self._homing_door_stuck(now)
            self.homed = False
            self._alarm(run.abort[1], now, then=self._reboot)
        elif run.abort is None and run.outcome is not None and r >= run.end:
            self.homed = False
            self.forced_pins = run.stuck
            self._alarm(run.outcome, now, then=self._reboot)
        elif run.abort is None and r >= run.end:
            self._end_homing(now)
            self.gc_pos = self.mpos.copy()
            self.homed = True
            if self._report_pending:         # asked during the cycle: answered now, still Home
                self._report(now)
            self.state = "Idle"
            self.run_startup(now, then_ok=True)      # system.c: startup lines after a successful $H, then ok

    def _homing_door_stuck(self, now: float) -> None:
        """The door in the last debounce: mc_homing_cycle()'s protocol_execute_realtime() suspends in a
        door whose hold never completes (``Door:2``); ``$H`` is answered only by the next reset."""
        self._end_homing(now)
        self.gc_pos, self.homed = self.mpos.copy(), True
        self.write_line("[MSG:Check Door]")
        self.state, self._door_stuck, self._pending_ok = "Door", True, True


def prepared_s(block: Block, steps_per_mm: float) -> float:
    """How long the segments ``st_prep_buffer()`` prepares for ``block`` from rest last, s (``steps_per_mm``:
    the block's, its step events per mm)."""
    t, need = 0.0, MIN_SEGMENT_STEPS / max(steps_per_mm, 1e-9)
    for _ in range(SEGMENTS):
        s0, end = block.at(t)[0], t + DT_SEGMENT_S
        while block.at(end)[0] - s0 < need and end < block.duration:
            end += DT_SEGMENT_S
        t = min(end, block.duration)
    return t


def _end(phases: list[Phase], outcome: int | None, debounce: float) -> float:
    """Real time at which a homing of these phases ends (its alarm, or the last debounce), s."""
    last = phases[-1]
    return last.start + last.moving + (0.0 if outcome else debounce)


def _time_to(block: Block, s: float) -> float:
    """Time at which ``block`` has covered ``s`` mm (s <= its length), s."""
    lo, hi = 0.0, block.duration
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if block.at(mid)[0] < s else (lo, mid)
    return hi

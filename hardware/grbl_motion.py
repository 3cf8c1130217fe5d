"""Motion model of the Grbl emulator: straight blocks with trapezoidal speed profiles, joined as Grbl's planner does.

Each block accelerates at the block's acceleration from its entry speed to its cruise speed, cruises, and
decelerates to its exit speed (the next block's entry; the last one's exit is 0).  The entry speeds are
Grbl's look-ahead (:mod:`hardware.grbl_planner`: the junction deviation ``$11``, backward and forward
passes), re-planned at each new block, the running one from where it is.  The cruise speed and the
acceleration of a block obey Grbl's per-axis limits: the rate ``F`` (or the rapid rate for ``G0``) is cut so
that no axis exceeds its ``$11x`` max rate, and the acceleration so that no axis exceeds its ``$12x``
(``limit = min_i(axis_limit_i / |u_i|)`` over the axes the unit direction ``u`` uses).  The stepper's
prepared segments lead the motion (:meth:`Planner.lead`): a feed hold brakes after them, to rest along the
path (over as many blocks as it takes; the rest waits for a resume), ``FS:`` is their speed, a block they
cover is out of the planner.  docs/hardware.md, "Checked against the real firmware (round 12)".
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hardware.grbl_planner import axis_limited as axis_limited  # re-exported: the emulator reads it here
from hardware.grbl_planner import entry_speeds_sq

#: stepper.c: the segments prepared ahead of the motion (SEGMENT_BUFFER_SIZE 6: the running one, half done on
#: average, and 4 more), of ACCELERATION_TICKS_PER_SECOND 100 (10 ms) each
PREPARED_SEGMENTS, SEGMENT_S = 4.5, 0.01


class Block:
    """One straight move, mm and s.

    Parameters
    ----------
    start, end : (3,) machine positions, mm.
    speed : requested cruise speed, mm/s (already axis-limited and overridden: the nominal speed).
    accel : acceleration, mm/s^2 (already axis-limited).
    v0 : entry speed, mm/s.
    v1 : exit speed, mm/s (the next block's entry).
    kind : the state the controller reports while it runs (``Run`` or ``Jog``).
    """

    def __init__(self, start: np.ndarray, end: np.ndarray, speed: float, accel: float,
                 v0: float = 0.0, kind: str = "Run", v1: float = 0.0):
        self.start, self.end, self.kind = np.array(start, float), np.array(end, float), kind
        d = self.end - self.start
        self.length = float(np.linalg.norm(d))
        self.u = d / self.length if self.length > 0 else np.zeros(3)
        self.nominal = float(speed)
        self.junction_sq = self.max_entry_sq = 0.0    # the corner's limit, and the entry's cap, mm^2/s^2
        self.accel = self.accel_limit = float(accel)
        self.v0, self.v1, self.t0 = float(v0), float(v1), math.nan
        self.rate: tuple[float, float, str] | None = None   # (programmed, axis limit mm/s, override kind)
        self.move_no: int | None = None
        self.serial = 0                               # the planner's block it is (a piece of)
        self._profile()

    def _profile(self) -> None:
        """The phases: t1 from v0 to the cruise speed vc (a1 > 0 speeding up, < 0 slowing after an override),
        t2 at vc, t3 from vc down to v1; a block too short to brake from v0 to v1 brakes harder, over L."""
        L, a, v0, v1 = self.length, self.accel, self.v0, self.v1
        self.a1 = a
        if L <= 0:
            self.vc = self.t1 = self.t2 = self.t3 = 0.0
        elif v0 * v0 - v1 * v1 >= 2 * a * L * (1 - 1e-9):
            self.accel = a = max((v0 * v0 - v1 * v1) / (2 * L), 1e-12)
            self.vc, self.t1, self.t2, self.t3 = v0, 0.0, 0.0, (v0 - v1) / a
        else:
            v1 = self.v1 = min(v1, math.sqrt(v0 * v0 + 2 * a * L))
            vc = min(self.nominal, math.sqrt(a * L + (v0 * v0 + v1 * v1) / 2))
            vc = max(vc, v1)
            self.a1 = a if vc >= v0 else -a
            d1, d3 = abs(vc * vc - v0 * v0) / (2 * a), (vc * vc - v1 * v1) / (2 * a)
            self.vc, self.t1, self.t3 = vc, abs(vc - v0) / a, (vc - v1) / a
            self.t2 = max(0.0, L - d1 - d3) / vc if vc > 0 else 0.0
        self.duration = self.t1 + self.t2 + self.t3

    def at(self, dt: float) -> tuple[float, float]:
        """(distance travelled mm, speed mm/s) ``dt`` s after the block started."""
        a, a1, v0, vc = self.accel, self.a1, self.v0, self.vc
        if dt <= 0:
            return 0.0, v0
        if dt < self.t1:
            return v0 * dt + a1 * dt * dt / 2, v0 + a1 * dt
        s1 = v0 * self.t1 + a1 * self.t1 ** 2 / 2
        if dt < self.t1 + self.t2:
            return s1 + vc * (dt - self.t1), vc
        if dt < self.duration:
            tau = dt - self.t1 - self.t2
            return min(self.length, s1 + vc * self.t2 + vc * tau - a * tau * tau / 2), vc - a * tau
        return self.length, self.v1

    def point(self, s: float) -> np.ndarray:
        return self.start + self.u * s

    def again(self, start: np.ndarray, v0: float, v1: float, nominal: float | None = None,
              end: np.ndarray | None = None) -> Block:
        """This block (its direction, rate, junction) from ``start`` to ``end`` at new entry/exit speeds."""
        nb = Block(start, self.end if end is None else end, self.nominal if nominal is None else nominal,
                   self.accel_limit, v0=v0, kind=self.kind, v1=v1)
        nb.rate, nb.move_no, nb.max_entry_sq, nb.junction_sq = self.rate, self.move_no, self.max_entry_sq, \
            self.junction_sq
        nb.serial = self.serial
        nb.accel_limit = self.accel_limit
        return nb


class Planner:
    """Blocks queued for execution; the first one runs (``t0`` set) unless held.

    ``junction(prev_u, u)``: the squared junction speed between two unit directions, mm^2/s^2
    (:func:`hardware.grbl_planner.junction_speed_sq` at the present settings; None: every block from rest)."""

    def __init__(self) -> None:
        self.blocks: list[Block] = []
        self.holding = False          # a feed hold is in effect
        self._rest: list[Block] = []  # what a resume restarts
        self.junction: Callable[[np.ndarray, np.ndarray], float] | None = None
        self._prev_u, self._prev_nominal = np.zeros(3), 0.0     # planner.c pl: kept until a reset
        self._serial = 0
        self._now = 0.0                               # the time of the last update or add, s

    @property
    def count(self) -> int:
        """Blocks in the planner as of the last update: those the stepper has not prepared to their end (Grbl
        discards a block once its last segment is prepared, :meth:`lead` before it has run); the pieces a hold
        cuts a block into count once."""
        prepared = self._now + self.lead(self._now)
        t = self.blocks[0].t0 if self.blocks else 0.0
        live = {x.serial for x in self._rest}
        for x in self.blocks:
            t += x.duration
            if t > prepared + 1e-12:
                live.add(x.serial)
        return len(live)

    @property
    def empty(self) -> bool:
        return not self.blocks and not self._rest

    def add(self, block: Block, now: float) -> None:
        """plan_buffer_line(): the block's junction with the previous one (none when the planner is empty),
        then the passes again."""
        empty = self.empty or self.junction is None
        block.junction_sq = 0.0 if empty or self.junction is None else self.junction(self._prev_u, block.u)
        block.max_entry_sq = min(block.junction_sq, block.nominal ** 2, self._prev_nominal ** 2)
        self._prev_u, self._prev_nominal = block.u.copy(), block.nominal
        self._serial += 1
        block.serial, self._now = self._serial, now
        if self.holding:
            self._rest.append(block)
            return
        if not self.blocks:
            block.t0 = now
        self.blocks.append(block)
        self._replan(now)

    def _replan(self, now: float) -> None:
        """planner_recalculate() and st_update_plan_block_parameters(): new entry and exit speeds; the running
        block goes on from where it is at its present speed."""
        if self.holding or not self.blocks:
            return
        b = self.blocks[0]
        s, v = b.at(now - b.t0) if not math.isnan(b.t0) else (0.0, b.v0)
        lengths = [b.length - s] + [x.length for x in self.blocks[1:]]
        entry = entry_speeds_sq(v * v, [x.max_entry_sq for x in self.blocks], lengths,
                                [x.accel_limit for x in self.blocks])
        speeds = [math.sqrt(max(e, 0.0)) for e in entry] + [0.0]
        first = b.again(b.point(s), v, speeds[1])
        first.t0 = now if not math.isnan(b.t0) else b.t0
        self.blocks = [first] + [x.again(x.start, speeds[i], speeds[i + 1]) for i, x in enumerate(self.blocks)
                                 if i > 0]

    def update(self, now: float) -> tuple[np.ndarray, float] | None:
        """Retire finished blocks; start the next one.

        Returns (end position mm, end time s) of the last block retired, or None.
        """
        done, self._now = None, now
        while self.blocks and now >= self.blocks[0].t0 + self.blocks[0].duration:
            b = self.blocks.pop(0)
            done = (b.end, b.t0 + b.duration)
            if self.blocks:
                self.blocks[0].t0 = b.t0 + b.duration
        return done

    def state(self, now: float, rest: np.ndarray) -> tuple[np.ndarray, float]:
        """(position mm, speed mm/s) at ``now``; ``rest`` if nothing runs."""
        if not self.blocks:
            return rest.copy(), 0.0
        b = self.blocks[0]
        s, v = b.at(now - b.t0)
        return b.point(s), v

    def lead(self, now: float) -> float:
        """How long the motion runs on as planned before a hold brakes it, s: the stepper's segments already
        prepared (stepper.c: the one running, half done on average, and 4 more; 10 ms each, cut at a block's
        end)."""
        left, t, out = PREPARED_SEGMENTS, now, 0.0
        t_end = self.blocks[0].t0 if self.blocks else now
        for b in self.blocks:
            t_end += b.duration
            while left > 0 and t < t_end - 1e-12:
                seg = min(SEGMENT_S, t_end - t) * min(1.0, left)
                out, t, left = out + seg, t + seg, left - 1.0
        return out

    def prepared_speed(self, now: float) -> float:
        """The speed of the last segment prepared, mm/s (stepper.c st_get_realtime_rate(), the report's ``FS:``):
        the planned speed :meth:`lead` ahead of the motion; 0 once the last block is prepared to its end."""
        at = now + self.lead(now)
        t = self.blocks[0].t0 if self.blocks else now
        for b in self.blocks:
            if at < t + b.duration:
                return b.at(at - t)[1]
            t += b.duration
        return 0.0

    def hold(self, now: float, rest: np.ndarray) -> None:
        """Feed hold: after :meth:`lead`, brake to rest along the path at each block's acceleration, over as
        many blocks as it takes; keep the remainder for :meth:`resume`."""
        if self.holding:
            return
        self.holding = True
        if not self.blocks:
            return
        at, k, t = now + self.lead(now), 0, self.blocks[0].t0
        while k < len(self.blocks) and t + self.blocks[k].duration <= at:
            t, k = t + self.blocks[k].duration, k + 1
        if k == len(self.blocks):            # all of it prepared already: it ends as planned
            return
        b = self.blocks[k]
        s, v = b.at(at - t)
        ahead = self.blocks[:k] + [b.again(b.start, b.v0, v, end=b.point(s))]   # run as planned meanwhile
        ahead[0].t0 = self.blocks[0].t0
        pieces = [(b, b.point(s))] + [(x, x.start) for x in self.blocks[k + 1:]]
        braking: list[Block] = []
        self._rest = []
        for k, (x, start) in enumerate(pieces):
            left = float(np.linalg.norm(x.end - start))
            if v <= 1e-9:
                self._rest = [x.again(start, 0.0, 0.0)] + [y for y, _ in pieces[k + 1:]]
                break
            reach = v * v / (2 * x.accel_limit)
            if reach < left - 1e-9:
                stop = start + x.u * reach
                braking.append(x.again(start, v, 0.0, nominal=v, end=stop))
                self._rest = [x.again(stop, 0.0, 0.0)] + [y for y, _ in pieces[k + 1:]]
                break
            v1 = math.sqrt(max(0.0, v * v - 2 * x.accel_limit * left)) if k < len(pieces) - 1 else 0.0
            braking.append(x.again(start, v, v1, nominal=v))
            v = v1
        self.blocks = [x for x in ahead + braking if x.length > 1e-9]
        if self.blocks:
            self.blocks[0].t0 = ahead[0].t0 if ahead[0].length > 1e-9 else at

    def resume(self, now: float) -> None:
        """Cycle start after a hold: run the remaining blocks from rest (plan_cycle_reinitialize())."""
        if not self.holding:
            return
        self.holding = False
        braking, rest, self._rest = self.blocks, self._rest, []
        self.blocks = self._plan_from_rest(rest)
        if braking:                          # still braking: the rest follows the braking blocks, from rest
            self.blocks = braking + self.blocks
        elif self.blocks:
            self.blocks[0].t0 = now

    def _plan_from_rest(self, blocks: list[Block]) -> list[Block]:
        """``blocks`` planned from rest (the passes, the first entry 0)."""
        if not blocks:
            return []
        entry = entry_speeds_sq(0.0, [x.max_entry_sq for x in blocks], [x.length for x in blocks],
                                [x.accel_limit for x in blocks])
        speeds = [math.sqrt(max(e, 0.0)) for e in entry] + [0.0]
        return [x.again(x.start, speeds[i], speeds[i + 1]) for i, x in enumerate(blocks)]

    def retime(self, now: float, speed_of: Callable[[Block], float]) -> None:
        """New nominal speeds (an override changed, planner.c plan_update_velocity_profile_parameters()): the
        junctions' caps again, then the passes; the running block goes on from where it is."""
        prev = math.inf
        for x in self._rest + self.blocks:
            x.nominal = speed_of(x)
            x.max_entry_sq = min(x.junction_sq, x.nominal ** 2, prev ** 2)
            prev = x.nominal
        self._rest = [x.again(x.start, x.v0, x.v1) for x in self._rest]
        self._replan(now)

    def drop_rest(self) -> None:
        """Forget what a resume would restart (a jog cancelled by the door)."""
        self._rest = []

    def clear(self) -> None:
        """plan_reset(): no blocks, no hold; the previous direction and speed forgotten."""
        self.blocks.clear()
        self._rest.clear()
        self.holding = False
        self._prev_u, self._prev_nominal = np.zeros(3), 0.0

    def end(self, rest: np.ndarray) -> np.ndarray:
        """Where the planned motion ends."""
        last = (self._rest or self.blocks)
        return last[-1].end.copy() if last else rest.copy()

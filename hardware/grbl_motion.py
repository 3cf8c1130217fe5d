"""Motion model of the Grbl emulator: straight blocks with trapezoidal speed profiles.

Each block accelerates at the block's acceleration from its entry speed to
its cruise speed, cruises, and decelerates to rest at its end (no junction
blending: the driver sends one move at a time).  The cruise speed and the
acceleration of a block obey Grbl's per-axis limits: the rate ``F`` (or the
rapid rate for ``G0``) is cut so that no axis exceeds its ``$11x`` max rate,
and the acceleration so that no axis exceeds its ``$12x``
(``limit = min_i(axis_limit_i / |u_i|)`` over the axes the unit direction
``u`` uses).  A feed hold decelerates the running block to rest; the rest of
the block waits for a resume.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def axis_limited(direction: np.ndarray, per_axis: np.ndarray) -> float:
    """``min_i(per_axis_i / |u_i|)`` over the axes that move; inf if none moves."""
    u = np.abs(direction)
    used = u > 1e-12
    return float(np.min(per_axis[used] / u[used])) if used.any() else math.inf


class Block:
    """One straight move, mm and s.

    Parameters
    ----------
    start, end : (3,) machine positions, mm.
    speed : requested cruise speed, mm/s (already axis-limited).
    accel : acceleration, mm/s^2 (already axis-limited).
    v0 : entry speed, mm/s (non-zero for the deceleration of a feed hold).
    kind : the state the controller reports while it runs (``Run`` or ``Jog``).
    """

    def __init__(self, start: np.ndarray, end: np.ndarray, speed: float, accel: float,
                 v0: float = 0.0, kind: str = "Run"):
        self.start, self.end, self.kind = np.array(start, float), np.array(end, float), kind
        d = self.end - self.start
        self.length = float(np.linalg.norm(d))
        self.u = d / self.length if self.length > 0 else np.zeros(3)
        self.accel, self.v0, self.t0 = float(accel), float(v0), math.nan
        self.a1 = self.accel                   # the first phase's acceleration, mm/s^2 (< 0: slowing down)
        self.rate: tuple[float, float, str] | None = None   # (programmed, axis limit mm/s, override kind)
        L, a = self.length, self.accel
        if L <= 0:
            self.vc = self.t1 = self.t2 = self.t3 = 0.0
        elif v0 * v0 / (2 * a) >= L:            # can only brake: brake exactly over L
            self.accel = a = v0 * v0 / (2 * L)
            self.vc, self.t1, self.t2, self.t3 = v0, 0.0, 0.0, v0 / a
        else:                                  # to the cruise speed (down to it, after an override), cruise, brake
            vc = min(speed, math.sqrt(a * L + v0 * v0 / 2))
            self.a1 = a if vc >= v0 else -a
            d1, d3 = abs(vc * vc - v0 * v0) / (2 * a), vc * vc / (2 * a)
            self.vc, self.t1, self.t3 = vc, abs(vc - v0) / a, vc / a
            self.t2 = max(0.0, L - d1 - d3) / vc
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
        return self.length, 0.0

    def point(self, s: float) -> np.ndarray:
        return self.start + self.u * s


class Planner:
    """Blocks queued for execution; the first one runs (``t0`` set) unless held."""

    def __init__(self) -> None:
        self.blocks: list[Block] = []
        self.holding = False          # a feed hold is in effect
        self._rest: list[Block] = []  # what a resume restarts

    @property
    def count(self) -> int:
        """Blocks in the planner, the running one included (a hold's braking block counts for the one it cut)."""
        return len(self._rest) + len(self.blocks) - (1 if self.holding and self.blocks and self._rest else 0)

    @property
    def empty(self) -> bool:
        return not self.blocks and not self._rest

    def add(self, block: Block, now: float) -> None:
        if self.holding:
            self._rest.append(block)
            return
        if not self.blocks:
            block.t0 = now
        self.blocks.append(block)

    def update(self, now: float) -> tuple[np.ndarray, float] | None:
        """Retire finished blocks; start the next one.

        Returns (end position mm, end time s) of the last block retired, or None.
        """
        done = None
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

    def hold(self, now: float, rest: np.ndarray) -> None:
        """Feed hold: brake the running block to rest; keep the remainder for :meth:`resume`."""
        if self.holding:
            return
        self.holding = True
        if not self.blocks:
            return
        b = self.blocks[0]
        s, v = b.at(now - b.t0)
        here = b.point(s)
        brake = min(b.length - s, v * v / (2 * b.accel)) if v > 0 else 0.0
        stop = b.point(s + brake)
        self._rest = ([Block(stop, b.end, b.vc, b.accel, kind=b.kind)] if b.length - s - brake > 1e-9 else [])
        self._rest += self.blocks[1:]
        self.blocks = [Block(here, stop, v, b.accel, v0=v, kind=b.kind)] if brake > 1e-9 else []
        if self.blocks:
            self.blocks[0].t0 = now

    def resume(self, now: float) -> None:
        """Cycle start after a hold: run the remaining blocks from rest."""
        if not self.holding:
            return
        self.holding = False
        if self.blocks:  # still braking: the rest follows the braking block
            self.blocks += self._rest
        else:
            self.blocks = self._rest
            if self.blocks:
                self.blocks[0].t0 = now
        self._rest = []

    def retime(self, now: float, speed_of: Callable[[Block], float]) -> None:
        """New cruise speeds (an override changed, planner.c plan_update_velocity_profile_parameters()):
        the running block goes on from where it is at its present speed; the others start as planned."""
        def again(b: Block, start: np.ndarray, v0: float = 0.0) -> Block:
            nb = Block(start, b.end, speed_of(b), b.accel, v0=v0, kind=b.kind)
            nb.rate, nb.move_no = b.rate, getattr(b, "move_no", None)  # type: ignore[attr-defined]
            return nb
        self._rest = [again(b, b.start) for b in self._rest]
        if self.holding or not self.blocks:
            return
        b = self.blocks[0]
        s, v = b.at(now - b.t0)
        first = again(b, b.point(s), v)
        first.t0 = now
        self.blocks = [first] + [again(b, b.start) for b in self.blocks[1:]]

    def drop_rest(self) -> None:
        """Forget what a resume would restart (a jog cancelled by the door)."""
        self._rest = []

    def clear(self) -> None:
        self.blocks.clear()
        self._rest.clear()
        self.holding = False

    def end(self, rest: np.ndarray) -> np.ndarray:
        """Where the planned motion ends."""
        last = (self._rest or self.blocks)
        return last[-1].end.copy() if last else rest.copy()

"""Watching a GRBL move while its ``G4P0`` waits: progress, holds, stalls (used by :class:`hardware.grbl.GrblMover`).

While the driver waits for the ``ok`` of ``G4P0`` (the arrival), or of a line that a hold at rest
holds back, it polls ``?``.  The wait's
timeout starts again while the reports say the controller holds the move (``Hold``, ``Door``:
it goes on at cycle start) and while they show it moving: a long move at the controller's own
rates (``$110``/``$111``, an operator's rapid override) takes as long as it takes; only a
controller that stops moving or answering times out.
docs/hardware.md, "Operations".
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from hardware.errors import DeviceError, DeviceTimeout
from hardware.status import Status

log = logging.getLogger("hardware.grbl")
#: report states in which the controller holds the motion until cycle start (interface.md, "Status Reports")
HOLD_STATES = ("Hold", "Door")
#: report states in which the controller is moving on its own
MOVING_STATES = ("Run", "Jog", "Home")


class Watchdog:
    """Notices status polls that stay unanswered for longer than a timeout."""

    def __init__(self, seq: int):
        self.seq = seq
        self.since: float | None = None

    def stalled(self, seq: int, timeout: float) -> bool:
        now = time.monotonic()
        if seq != self.seq:
            self.seq, self.since = seq, now
            return False
        if self.since is None:
            self.since = now
        return now - self.since > timeout


class HoldWatch:
    """The ``poll`` of a line that may wait behind a hold (``!`` at rest is ``Hold:0``: Grbl runs no line
    until cycle start): True, the wait starting again, while the reports say ``Hold`` or ``Door``."""

    def __init__(self, mover: Any, what: str = "the move"):
        self.mover, self.what = mover, what
        self.seen = mover._report_seq
        self.seen_at = -math.inf      # time.monotonic() of the newest report seen (no_reply: a fresh one?)
        self.held = False

    def __call__(self) -> bool:
        r, seq = self.mover._report, self.mover._report_seq
        self.mover._write(b"?")
        if r is None or seq == self.seen:
            return False
        self.seen, self.seen_at = seq, time.monotonic()
        return self._held(r)

    def _held(self, r: Any) -> bool:
        if r.state not in HOLD_STATES:
            self.held = False
            return False
        if not self.held:
            log.warning("%s: the controller holds %s (%s%s): it goes on at cycle start "
                        "(the controller's button, or ~)", self.mover.name, self.what, r.state,
                        "" if r.substate is None else f":{r.substate}")
        self.held = True
        return True


class MoveWatch(HoldWatch):
    """The ``poll`` of :meth:`hardware.grbl_link.GrblLink._command` during a move.

    Called every ``poll_s``: asks for the next report, updates the status's progress and
    returns True (the wait's timeout starts again) while the controller holds the move or
    the reports show it closer to ``target`` than before.
    """

    def __init__(self, mover: Any, st: Status, target: np.ndarray, start: np.ndarray):
        super().__init__(mover)
        self.st, self.target = st, target
        self.total = float(np.linalg.norm(target - start)) or 1.0
        self.watch = Watchdog(mover._report_seq)
        self.best = float("inf")

    def __call__(self) -> bool:
        m = self.mover
        if self.watch.stalled(m._report_seq, m.reply_timeout):
            raise DeviceTimeout(m.name, f"no status report within {m.reply_timeout:g} s "
                                "(the controller stopped answering)")
        r, seq = m._report, m._report_seq
        m._write(b"?")
        if r is None or seq == self.seen:
            return False
        self.seen, self.seen_at = seq, time.monotonic()
        left = float(np.linalg.norm(self.target - m._work_pos(r)[:2]))
        self.st.update_progress(1.0 - left / self.total)
        if self._held(r):
            return True
        closer = left < self.best - 1e-4
        self.best = min(self.best, left)
        return r.state in MOVING_STATES and closer


class HomingDoor:
    """The ``poll`` of ``$H``: ``[MSG:Check Door]`` while homing means the door came in its last debounce.

    ``mc_homing_cycle()`` then suspends in a door hold that never completes (``Door:2``, seen on Grbl
    1.1h): the ``$H`` is never answered.  Reset the controller (its ``ok`` and banner follow) and fail
    the homing, instead of waiting out the homing timeout with the mover stuck.
    """

    def __init__(self, mover: Any):
        self.mover = mover
        self.before = mover._door         # a door state from before: Grbl refuses the $H itself (error:8/13)

    def __call__(self) -> bool:
        if self.before or not self.mover._door:
            return False
        self.mover._soft_reset()
        with self.mover._cv:
            self.mover._set_lost("the safety door opened at the end of homing")
        raise DeviceError(self.mover.name, "the safety door opened as homing ended: Grbl holds then for good "
                          "(Door:2) and was reset", "close the safety door and home again")

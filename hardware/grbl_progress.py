"""Watching a GRBL move while its ``G4P0`` waits: progress, holds, stalls (used by :class:`hardware.grbl.GrblMover`).

While the driver waits for the ``ok`` of ``G4P0`` (the arrival) it polls ``?``.  The wait's
timeout starts again while the reports say the controller holds the move (``Hold``, ``Door``:
it goes on at cycle start) and while they show it moving: a long move at the controller's own
rates (``$110``/``$111``, an operator's rapid override) takes as long as it takes; only a
controller that stops moving or answering times out.
docs/hardware.md, "Operations".
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from hardware.errors import DeviceTimeout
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


class MoveWatch:
    """The ``poll`` of :meth:`hardware.grbl_link.GrblLink._command` during a move.

    Called every ``poll_s``: asks for the next report, updates the status's progress and
    returns True (the wait's timeout starts again) while the controller holds the move or
    the reports show it closer to ``target`` than before.
    """

    def __init__(self, mover: Any, st: Status, target: np.ndarray, start: np.ndarray):
        self.mover, self.st, self.target = mover, st, target
        self.total = float(np.linalg.norm(target - start)) or 1.0
        self.watch = Watchdog(mover._report_seq)
        self.held = False
        self.seen = mover._report_seq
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
        self.seen = seq
        left = float(np.linalg.norm(self.target - m._work_pos(r)[:2]))
        self.st.update_progress(1.0 - left / self.total)
        if r.state in HOLD_STATES:
            if not self.held:
                log.warning("%s: the controller holds the move (%s%s): it goes on at cycle start "
                            "(the controller's button, or ~)", m.name, r.state,
                            "" if r.substate is None else f":{r.substate}")
            self.held = True
            return True
        self.held = False
        closer = left < self.best - 1e-4
        self.best = min(self.best, left)
        return r.state in MOVING_STATES and closer

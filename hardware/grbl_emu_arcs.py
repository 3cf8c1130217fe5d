"""Arcs, probing and G28/G30 of the Grbl emulator (``gcode.c`` step 20, ``motion_control.c``).

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`.  An arc (G2/G3) is mc_arc()'s chords
(:mod:`hardware.grbl_arcs`), each planned as a G1 (soft limits checked per chord, an ``ALARM:2`` mid-arc
keeps what ran); when the planner is full the line waits, its ``ok`` once the last chord is planned.
G93: with chords each runs at ``F x chords`` mm/min (mc_arc() multiplies the inverse-time feed and
drops the mode).  Probing (G38.2-G38.5, mc_probe_cycle()): the planner is emptied first; the rig has no
probe: its pin, pulled up, reads triggered only with ``$6=1`` (``Pn:P``) or, probing away (G38.4/.5),
with ``$6=0``: then ``ALARM:4`` and nothing moves.  Else the move runs at F without the feed override
and never touches: G38.2/G38.4 end in ``ALARM:5``, ``[PRB:<last probe>:0]``; G38.3/G38.5 store the end as
the probe position, ``[PRB:<end>:0]``; then ``ok``.  Neither alarm resets (the light stays on).  In check
mode a probe sets the parser's position to its target, untested.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from hardware import grbl_gcode as gc
from hardware.grbl_arcs import arc_segments
from hardware.grbl_planner import PLANNER_BLOCKS, junction_speed_sq


class EmulatorArcs:
    """G2/G3, G38.x, G28/G30 for the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    settings: dict[int, float]
    state: str
    modal: gc.Modal
    coords: list[np.ndarray]
    gc_pos: np.ndarray
    mpos: np.ndarray
    planner: Any
    write_line: Any
    alarm_delay_s: float
    _full: gc.Block | None
    _sync: gc.Block | None
    _stuck_moves: int
    _busy_until: float | None
    _after_busy: Callable[[float], None] | None
    _arc_rest: list[np.ndarray] | None
    _arc_feed: float                 # the chords' feed, mm/min (G93 with no chords: 1/min)
    _arc_inverse: bool
    _arc_target: np.ndarray
    _probe_run: np.ndarray | None
    _probe_away: bool
    probe_report: tuple[np.ndarray, bool]
    _report_pending: bool

    if TYPE_CHECKING:   # GrblEmulator's own methods, called from here
        def _target(self, b: gc.Block, modal: gc.Modal | None = None, nonmodal: str | None = None) -> np.ndarray: ...
        def _outside_travel(self, target: np.ndarray) -> bool: ...
        def _soft_limit(self, now: float) -> None: ...
        def _queue(self, target: np.ndarray, motion: int, feed: float, now: float, kind: str, *,
                   inverse_time: bool = False, override: bool = True) -> None: ...
        def _block_done(self, b: gc.Block, now: float) -> None: ...
        def coord_text(self, v: Any) -> str: ...
        def _report(self, now: float) -> None: ...

    def _where(self, b: gc.Block) -> tuple[np.ndarray, np.ndarray]:
        """gcode.c's position and the block's target, (3,) machine mm, for the arc and probe checks."""
        return self.gc_pos.astype(np.float32), self._target(b).astype(np.float32)

    def _junction(self, prev_u: np.ndarray, u: np.ndarray) -> float:
        """The planner's junction speed limit at the present ``$11`` and ``$120``-``$122``, mm^2/s^2."""
        accels = np.array([self.settings[120 + i] for i in range(3)])
        return junction_speed_sq(prev_u, u, accels, self.settings[11])

    def _room(self, n: int = 1) -> bool:
        return self.state == "Check" or self.planner.count + self._stuck_moves + n <= PLANNER_BLOCKS

    def _arc(self, b: gc.Block, target: np.ndarray, now: float) -> bool:
        """mc_arc(): plan the chords (continued here while the line waits for room); False until all are."""
        assert b.arc is not None
        if self._arc_rest is None:
            self._arc_rest, n = arc_segments(self.gc_pos, target, b.arc, self.settings[12])
            self._arc_inverse = b.modal.inverse_time and not n
            self._arc_feed = gc.f32(b.modal.feed * (n if b.modal.inverse_time and n else 1))
            self._arc_target = target.astype(np.float32).astype(np.float64)
        target = self._arc_target            # a retry (the planner was full) recomputes it from a later position
        while self._arc_rest:
            point = self._arc_rest[0].astype(np.float64)
            if self._outside_travel(point):
                self._arc_rest = None
                self._soft_limit(now)
                return False
            if not self._room():
                self._full = b               # mc_line(): no ok while the planner is full (tick retries)
                return False
            self._arc_rest.pop(0)
            if self.state == "Check":
                self.gc_pos = point
            else:
                self._queue(point, 1, self._arc_feed, now, "Run", inverse_time=self._arc_inverse)
        self._arc_rest = None
        self.gc_pos = target.copy()
        return True

    def _probe_pin(self) -> bool:
        """probe_get_state(): the unconnected pin reads high, so triggered with ``$6=1``, or, while a probe away
        (G38.4/.5) has the mask inverted, with ``$6=0``."""
        return bool(int(self.settings[6]) & 1) != self._probe_away

    def _probe(self, b: gc.Block, target: np.ndarray, now: float) -> bool:
        """mc_probe_cycle() (after protocol_buffer_synchronize(): the line waited for the planner); False when
        the ``ok`` comes later (the move running, an alarm's pause)."""
        away, no_error = b.modal.motion in (142, 143), b.modal.motion in (141, 143)
        if self.state == "Check":
            self.gc_pos = target.copy()
            return True
        if self._probe_run is None:
            self._probe_away = away          # probe_configure_invert_mask(is_probe_away)
            if self._probe_pin():
                return self._probe_alarm(4, now, None)
            if self._outside_travel(target):
                self._probe_away = False
                self._soft_limit(now)
                return False
            self._queue(target, 1, b.modal.feed, now, "Run", inverse_time=b.modal.inverse_time, override=False)
            self._probe_run, self._sync = target.copy(), b       # the line waits for the move's end
            return False
        self._probe_run, self._probe_away = None, False
        if no_error:
            self.probe_report = (self.mpos.copy(), False)
            self.write_line(f"[PRB:{self.coord_text(self.probe_report[0])}:0]")
            return True
        return self._probe_alarm(5, now, f"[PRB:{self.coord_text(self.probe_report[0])}:0]")

    def _probe_alarm(self, code: int, now: float, then: str | None) -> bool:
        """``ALARM:4``/``5`` (no reset: the outputs stay), the alarm's pause, then ``then`` and the ``ok``."""
        self.state = "Alarm"
        self.write_line(f"ALARM:{code}")

        def after(now: float) -> None:
            if self._report_pending:
                self._report(now)            # protocol_exec_rt_system(): a '?' of the pause, after the alarm
            self._probe_away = False         # ... and then the mask restored
            if then is not None:
                self.write_line(then)
            self.write_line("ok")
        self._busy_until, self._after_busy = now + self.alarm_delay_s, after
        return False

    def _go_predefined(self, b: gc.Block, now: float) -> bool:
        """G28/G30 (gcode.c): a rapid to the intermediate point (the block's axis words, work frame, G90/G91),
        then to the stored position (``$#`` G28/G30, machine mm) on those axes only, or on all without words;
        each target checked against the soft limits as mc_line() does."""
        stored = self.coords[6 if b.nonmodal == "28" else 7]
        via = self._target(b)
        home = np.array([stored[i] if not b.axes or i in b.axes else via[i] for i in range(3)])
        targets = [via, home] if b.axes else [home]
        if not self._room(len(targets)):
            self._full = b                   # mc_line(): no ok while the planner is full (tick retries)
            return False
        for target in targets:
            if self._outside_travel(target):
                self._soft_limit(now)
                return False
            if self.state == "Check":
                self.gc_pos = target.copy()
            else:
                self._queue(target, 0, b.modal.feed, now, "Run")
        return True

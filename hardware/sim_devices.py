"""In-process simulated devices: the application's default scanner and light mover.

They satisfy :class:`hardware.protocols.Scanner` and
:class:`hardware.protocols.LightMover` without any serial line: the scanner
streams the columns of a *column source* (the simulator) in a thread, the
mover interpolates its position in time.  Delays, random generator and
injected faults (:mod:`hardware.faults`) are arguments, and each fault ends
the operation with the same error the serial driver would raise.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import Cancelled
from core.session import Rig
from hardware.errors import DeviceAlarm, DeviceError, DeviceTimeout, Disconnected, NeedsHoming, ProtocolError
from hardware.faults import Fault, FaultPlan
from hardware.grbl_codes import GRBL_ALARMS, GRBL_ALARMS_KEEP_POSITION
from hardware.protocols import ColumnCallback, ScannerInfo
from hardware.status import Status


def make_column_source(obj: str, size: tuple[int, int] = (128, 64), *, seed: int = 0, noise: float = 0.0,
                       rig: Rig | None = None) -> Any:
    """The simulator looking at catalogue object ``obj`` at ``size`` = (W, H): a column source.

    ``rig`` (default: the default rig) is the head it simulates, e.g. the one a
    session recorded when an acquisition is resumed.
    """
    from core.sim import SimOptions, make_simulator

    return make_simulator(obj, size, SimOptions(seed=seed, noise=noise), rig)


class _Worker:
    """One operation at a time, each in its own short-lived thread."""

    def __init__(self, name: str):
        self.name = name
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self._busy = ""                     # what the running operation does
        self._status: Status | None = None  # its status
        self.dead: Disconnected | None = None

    def run(self, what: str, fn: Callable[[Status, threading.Event], Any]) -> Status:
        st = Status(self.name, what)
        if self.dead is not None:
            st.set_exception(self.dead)
            return st
        # busy while the last operation's status is open, not while its thread lingers after finishing it: a
        # caller that waited for the status and went on at once was refused "busy with light off" (a loaded machine)
        if self._status is not None and not self._status.done:
            st.set_exception(DeviceError(self.name, f"busy with {self._busy}", "wait for it or stop it"))
            return st
        self._cancel = cancel = threading.Event()
        self._busy, self._status = what, st

        def body() -> None:
            try:
                result = fn(st, cancel)
            except BaseException as e:
                if isinstance(e, Disconnected):
                    self.dead = e
                st.try_set_exception(e)
            else:
                if not st.done:
                    st.set_finished(result)

        self._thread = threading.Thread(target=body, name=f"reflectscan-sim-{what.split()[0]}", daemon=True)
        self._thread.start()
        return st

    def cancel(self) -> None:
        self._cancel.set()

    def close(self) -> None:
        self._cancel.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)


class SimScanner:
    """A simulated head.

    Parameters
    ----------
    source : column source (``width``, ``height``, ``rig``, ``range_image()``, ``texture(light)``).
    column_period_s : time per column, s (0: as fast as possible).
    homing_s : HOME duration, s.
    column_timeout : s a silenced head is waited for before DeviceTimeout.
    faults : fault plan (``@R.C``: revolution R, column C).
    rng : random generator (reserved for noise-type faults; the source owns sensor noise).
    """

    def __init__(self, source: Any, *, column_period_s: float = 0.0, homing_s: float = 0.0,
                 column_timeout: float = 2.0, faults: str | list[Fault] | None = None,
                 rng: np.random.Generator | None = None, name: str = "simulated scanner"):
        self.source = source
        self.name = name
        self.column_period_s = column_period_s
        self.homing_s = homing_s
        self.column_timeout = column_timeout
        self.faults = faults if isinstance(faults, FaultPlan) else FaultPlan(faults)
        self.rng = rng or np.random.default_rng(0)
        self.revolutions = 0
        self.homed = False
        self._w = _Worker(name)

    def identify(self) -> ScannerInfo:
        if self._w.dead is not None:
            raise self._w.dead
        s = self.source
        return ScannerInfo("ReflectScan simulator", "SIM", "1.0", int(s.width), int(s.height), s.rig.n_lights)

    def home(self) -> Status:
        def job(st: Status, cancel: threading.Event) -> None:
            if cancel.wait(self.homing_s):
                raise Cancelled(f"{self.name}: homing stopped")
            self.homed = True
        return self._w.run("homing", job)

    def range_revolution(self, on_column: ColumnCallback | None = None) -> Status:
        return self._revolution("range revolution", self.source.range_image, on_column)

    def texture_revolution(self, light_index: int, on_column: ColumnCallback | None = None) -> Status:
        self.source.rig.check_light(light_index)
        return self._revolution(f"texture revolution of light {light_index}",
                                lambda: self.source.texture(light_index), on_column)

    def _revolution(self, what: str, compute: Callable[[], np.ndarray], on_column: ColumnCallback | None) -> Status:
        def job(st: Status, cancel: threading.Event) -> np.ndarray:
            if not self.homed:
                raise NeedsHoming(self.name, "not homed")
            self.revolutions += 1
            rev = self.revolutions
            full = np.ascontiguousarray(compute(), dtype=np.float32)
            h, w, _ = full.shape
            out = np.full_like(full, np.nan)
            t0 = time.monotonic()
            for k in range(w):
                for f in self.faults.take_scanner(rev, k, w):
                    self._fault(f, what, k, w, cancel)
                wait = t0 + (k + 1) * self.column_period_s - time.monotonic()
                if cancel.wait(max(0.0, wait)) if wait > 0 else cancel.is_set():
                    raise Cancelled(f"{self.name}: {what} aborted by the operator; completed revolutions are kept")
                out[:, k] = full[:, k]
                if on_column is not None:
                    on_column(k, out[:, k].copy())
                st.update_progress((k + 1) / w)
            return out
        return self._w.run(what, job)

    def _fault(self, f: Fault, what: str, k: int, w: int, cancel: threading.Event) -> None:
        if f.kind == "silence":
            if cancel.wait(self.column_timeout):
                raise Cancelled(f"{self.name}: {what} aborted by the operator")
            raise DeviceTimeout(self.name, f"no column for {self.column_timeout:g} s during the {what} "
                                f"(got {k} of {w})")
        if f.kind == "disconnect":
            raise Disconnected(self.name, f"the line was lost at column {k} of the {what}")
        if f.kind == "corrupt":
            raise ProtocolError(self.name, f"column {k} failed its CRC-32 check during the {what}")
        if f.kind == "alarm":
            raise DeviceError(self.name, f"head stopped at column {k}: hardware fault {f.code}")

    def abort(self) -> None:
        self._w.cancel()

    def close(self) -> None:
        self._w.close()


class SimMover:
    """A simulated XY light mover (GRBL-like behaviour: homing, alarms, resets).

    Parameters
    ----------
    rig : rig with the ``mover_xy_mm`` table.
    rate_mm_s : travel speed, mm/s (``inf``: moves are instant).
    homing_s : homing duration, s.
    faults : fault plan (``@N``: during move N).
    reply_timeout : s a silenced mover is waited for before DeviceTimeout.
    rng : random generator for the position jitter (``jitter_mm``, default 0).
    """

    def __init__(self, rig: Rig, *, rate_mm_s: float = float("inf"), homing_s: float = 0.0,
                 faults: str | list[Fault] | None = None, reply_timeout: float = 2.0,
                 rng: np.random.Generator | None = None, jitter_mm: float = 0.0,
                 name: str = "simulated light mover"):
        self.rig = rig
        self.name = name
        self.rate_mm_s = rate_mm_s
        self.homing_s = homing_s
        self.reply_timeout = reply_timeout
        self.faults = faults if isinstance(faults, FaultPlan) else FaultPlan(faults)
        self.rng = rng or np.random.default_rng(0)
        self.jitter_mm = jitter_mm
        self.homed = False
        self.unreachable: frozenset[int] = frozenset()    # the simulated gantry reaches every candidate
        self.light = False
        self.light_breaks = 0       # times the light went off by itself (a stop, an alarm, a reset), as on GRBL
        self.moves = 0
        self.homing_cycles = 0
        self._pos = np.zeros(2)
        self._lost = "it has not been homed"
        self._w = _Worker(name)

    def home(self) -> Status:
        def job(st: Status, cancel: threading.Event) -> None:
            if cancel.wait(self.homing_s):
                raise Cancelled(f"{self.name}: homing stopped")
            self.homing_cycles += 1
            for f in self.faults.take_homing(self.homing_cycles):   # alarm:8 / alarm:9, as on GRBL
                code = 9 if f.code is None else f.code
                self.homed = False
                self._lost = f"ALARM:{code} ({GRBL_ALARMS[code]})"
                raise DeviceAlarm(self.name, code, f"ALARM:{code}: {GRBL_ALARMS[code]}",
                                  "check the limit switches and their wiring, then home again")
            self._pos[:] = 0.0
            self.homed = True
        return self._w.run("homing", job)

    def move_to_candidate(self, index: int) -> Status:
        try:
            x, y = self.rig.mover_xy(index)
        except Exception as e:
            st = Status(self.name, f"move to candidate {index}")
            st.set_exception(e)
            return st
        return self.move_to_xy(x, y)

    def move_to_xy(self, x: float, y: float) -> Status:
        target = np.array([x, y], dtype=np.float64)

        def job(st: Status, cancel: threading.Event) -> tuple[float, float]:
            if not self.homed:
                raise NeedsHoming(self.name, f"cannot move: {self._lost}")
            self.moves += 1
            start = self._pos.copy()
            dist = float(np.linalg.norm(target - start))
            dur = dist / self.rate_mm_s if np.isfinite(self.rate_mm_s) else 0.0
            faults = self.faults.take_mover(self.moves)
            steps = max(1, int(dur / 0.01))
            for i in range(1, steps + 1):
                if cancel.wait(dur / steps) if dur > 0 else cancel.is_set():
                    self.homed = False
                    self._lost = "a stop (soft reset) interrupted a move"
                    raise Cancelled(f"{self.name}: stopped; re-home before the next move")
                self._pos = start + (target - start) * (i / steps)
                st.update_progress(i / steps)
                if i >= steps / 2 and faults:
                    self._fault(faults.pop(0), cancel)
            if self.jitter_mm:
                self._pos = self._pos + self.rng.normal(0.0, self.jitter_mm, 2)
            return float(self._pos[0]), float(self._pos[1])
        return self._w.run(f"move to ({x:g}, {y:g}) mm", job)

    def _fault(self, f: Fault, cancel: threading.Event) -> None:
        if f.kind == "silence":
            cancel.wait(self.reply_timeout)
            raise DeviceTimeout(self.name, f"no status report within {self.reply_timeout:g} s "
                                "(the controller stopped answering)")
        if f.kind == "disconnect":
            raise Disconnected(self.name, "the serial line failed (simulated)")
        if f.kind in ("alarm", "reset"):    # GRBL's mc_reset() stops the coolant (the light) at once
            self.light_breaks += self.light
            self.light = False
        if f.kind == "alarm":
            code = f.code or 1
            keeps = code in GRBL_ALARMS_KEEP_POSITION
            if not keeps:
                self.homed = False
                self._lost = f"ALARM:{code} ({GRBL_ALARMS.get(code, 'unknown alarm')})"
            raise DeviceAlarm(self.name, code, f"ALARM:{code}: {GRBL_ALARMS.get(code, 'unknown alarm')}",
                              position_lost=not keeps)
        if f.kind == "reset":
            self.homed = False
            self._lost = "the controller reset itself (welcome banner mid-session)"
            raise DeviceError(self.name, "the controller reset itself (welcome banner mid-session): its position "
                              "is lost", "check its power supply, re-home the mover and resume")

    def position(self) -> tuple[float, float]:
        return float(self._pos[0]), float(self._pos[1])

    def light_on(self) -> Status:
        return self._light(True)

    def light_off(self) -> Status:
        return self._light(False)

    def light_interruptions(self) -> int:
        return self.light_breaks

    def _light(self, on: bool) -> Status:
        def job(st: Status, cancel: threading.Event) -> None:
            self.light = on
        return self._w.run("light on" if on else "light off", job)

    def stop(self) -> None:
        """Stop at once; like GRBL's soft reset, this also switches the light off."""
        self._w.cancel()
        self.light_breaks += self.light
        self.light = False

    def close(self) -> None:
        self._w.close()

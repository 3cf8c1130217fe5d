"""The acquisition procedure, used by the GUI and the CLI (no Qt).

range revolution -> light selection -> for each selected light: move, wait,
light on, texture revolution, write ``textures/light_NN.exr`` (atomically) and
record it in the manifest at once, light off.

Crash safety: every file is written atomically (temporary name, then
rename) and the manifest is rewritten atomically after each texture, so a
process stopped at any instant -- an error, a cancel, SIGKILL -- leaves a
valid session holding every completed revolution.  :func:`acquire` with
``resume=True`` captures only what is missing.
"""

from __future__ import annotations

import contextlib
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.errors import InvalidInput
from core.progress import Progress, only_progress, relay
from core.session import MANIFEST, Rig, Session
from hardware.protocols import LightMover, Scanner, ScannerInfo
from hardware.status import Status

#: seconds between two progress yields while a device works
POLL_S = 0.05


def _wait(st: Status, stage: str, total: int, timeout: float) -> Generator[Progress, None, Any]:
    """Yield progress while ``st`` runs; return its result (or raise its error)."""
    waited = 0.0
    while not st.done:
        yield Progress(stage, int(round(st.fraction * total)), total)
        with contextlib.suppress(Exception):
            st.wait(POLL_S)
        waited += POLL_S
        if waited > timeout and not st.done:
            st.wait(0.0)  # raises DeviceTimeout naming the device and the operation
    return st.result


def _open_for_resume(out: Path) -> Session | None:
    """The session in ``out`` if it holds a range scan, else None (start afresh)."""
    if not (out / MANIFEST).is_file():
        return None
    try:
        import json
        manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        if not (out / manifest.get("range", "range.exr")).is_file():
            return None  # stopped before the range revolution ended: nothing to keep
    except (OSError, ValueError):
        return None
    return Session.open(out)


def acquire(out: str | Path, scanner: Scanner, mover: LightMover, rig: Rig, *,
            lights: str | Sequence[int] = "auto", resume: bool = False,
            object_info: dict[str, Any] | None = None, op_timeout: float = 600.0,
            ) -> Generator[Progress, None, Session]:
    """Job: acquire a session into ``out``.

    Parameters
    ----------
    scanner, mover : any devices satisfying the Protocols.
    rig : the head (``rig.width`` = the scanner's columns).
    lights : ``"auto"`` (run the selection, or reuse ``selection.json`` on
        resume) or candidate indices.
    resume : keep what ``out`` already holds and capture only what is missing.
    op_timeout : s allowed for any single device operation.

    Returns
    -------
    The session.

    Raises
    ------
    DeviceError from the devices (the session keeps every completed
    revolution; rerun with ``resume=True``); InvalidInput for a mismatched
    folder.  When the job is closed (cancel), the scanner is aborted and the
    mover stopped.
    """
    out = Path(out)
    info = scanner.identify()
    session = _resumed_session(out if resume else None, info, rig)
    run = _InFlight()
    try:
        homing = [scanner.home(), mover.home()]
        run.ops = homing
        for st, name in zip(homing, ("scanner", "light mover"), strict=True):
            yield from _wait(st, f"homing {name}", 1, op_timeout)
        if session is None:
            session = Session.create(out, rig, info.width, info.height,
                                     object_info or {"name": "object", "source": f"scanner {info.model}"})
            st = run.start(scanner.range_revolution())
            points = yield from _wait(st, "range revolution", info.width, op_timeout)
            session.write_range(points)
        chosen = yield from _choose(session, lights)
        todo = [light for light in chosen if light not in session.lights]
        for i, light in enumerate(todo):
            yield Progress("lights", i, len(todo))
            yield from _capture(session, scanner, mover, light, info.width, op_timeout, run)
        yield Progress("lights", len(todo), len(todo))
        run.ops = []
        return session
    finally:
        if any(not st.done for st in run.ops):
            scanner.abort()
            mover.stop()
        elif run.light_on:  # a revolution failed with the light on: a stop (soft reset) switches it off
            with contextlib.suppress(Exception):
                mover.stop()


@dataclass
class _InFlight:
    """The device operations in flight and whether the light is on: what a stop must undo."""

    ops: list[Status] = field(default_factory=list)
    light_on: bool = False

    def start(self, st: Status) -> Status:
        self.ops = [st]
        return st


def _resumed_session(out: Path | None, info: ScannerInfo, rig: Rig) -> Session | None:
    """The session to resume in ``out`` (None: start afresh), after checking it and the rig fit the scanner."""
    if info.width != rig.width:
        raise InvalidInput(f"scanner delivers {info.width} columns but the rig has {rig.width}")
    session = _open_for_resume(out) if out is not None else None
    if session is not None and (session.width, session.height) != (info.width, info.height):
        raise InvalidInput(f"{out}: session is {session.width} x {session.height} but the scanner delivers "
                           f"{info.width} x {info.height}; use another session folder")
    return session


def _capture(session: Session, scanner: Scanner, mover: LightMover, light: int, width: int, timeout: float,
             run: _InFlight) -> Generator[Progress, None, None]:
    """Move to candidate ``light``, switch it on, record its texture revolution into ``session``, switch it off."""
    st = run.start(mover.move_to_candidate(light))
    yield from _wait(st, f"moving to light {light}", 100, timeout)
    st = run.start(mover.light_on())
    run.light_on = True
    yield from _wait(st, f"light {light} on", 1, timeout)
    st = run.start(scanner.texture_revolution(light))
    image = yield from _wait(st, f"texture of light {light}", width, timeout)
    session.add_texture(light, image)
    st = run.start(mover.light_off())
    yield from _wait(st, f"light {light} off", 1, timeout)
    run.light_on = False


def _choose(session: Session, lights: str | Sequence[int]) -> Generator[Progress, None, list[int]]:
    n = session.rig.n_lights
    if not isinstance(lights, str) or lights.strip().lower() != "auto":
        from core.sim import parse_lights
        return parse_lights(lights, n) if isinstance(lights, str) else parse_lights(list(lights), n)
    previous = session.selection()
    if previous is not None and previous.get("lights"):
        return [int(x) for x in previous["lights"]]
    from core.selection import select_session

    result = yield from relay(select_session(session), only_progress)
    session.write_selection(result.to_json())
    result.mesh.close()
    return list(result.selection.lights)

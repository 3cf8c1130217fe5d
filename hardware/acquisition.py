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
import os
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput
from core.progress import Progress, only_progress, relay
from core.session import MANIFEST, Rig, Session, jsonio
from core.session.lock import SessionLock, clean_stale
from hardware.errors import DeviceError, OutsideTravel
from hardware.polling import status_job
from hardware.protocols import LightMover, Scanner, ScannerInfo
from hardware.status import Status


def open_for_resume(out: str | Path) -> Session | None:
    """The session in ``out`` if it holds a range scan, else None (start afresh).

    Raises InvalidSession when the folder holds a manifest that cannot be read:
    it is never overwritten.
    """
    out = Path(out)
    if not os.path.lexists(out / MANIFEST):
        return None
    manifest = jsonio.load(out / MANIFEST, "manifest")
    rng = manifest.get("range", "range.exr") if isinstance(manifest, dict) else None
    if isinstance(rng, str) and not manifest.get("textures") and not os.path.lexists(out / rng):
        return None  # stopped before the range revolution ended: nothing to keep
    return Session.open(out)


def same_geometry(a: Rig, b: Rig) -> bool:
    """True when two rigs have the same columns, camera and candidate lights (to 1e-6)."""
    return (a.width == b.width and a.n_lights == b.n_lights
            and np.allclose(a.column_angles_deg, b.column_angles_deg, rtol=0, atol=1e-6)
            and np.allclose(a.camera_head, b.camera_head, rtol=0, atol=1e-6)
            and np.allclose(a.lights_head, b.lights_head, rtol=0, atol=1e-6))


def check_same_acquisition(session: Session, info: ScannerInfo, rig: Rig, object_info: dict[str, Any] | None) -> None:
    """Refuse to resume ``session`` with other devices, another object or another rig."""
    where = session.root / MANIFEST
    if (session.width, session.height) != (info.width, info.height):
        raise InvalidInput(f"{session.root}: session is {session.width} x {session.height} but the scanner delivers "
                           f"{info.width} x {info.height}; use another session folder")
    rec = session.manifest.get("scanner")
    if rec is not None and not isinstance(rec, dict):    # [1] or "x" resumed with any scanner at all
        raise InvalidInput(f"{where}: 'scanner' must be a JSON object with the model and serial the session was "
                           f"taken with, got {str(rec)[:40]!r}; cannot tell whether this scanner took it")
    if isinstance(rec, dict) and (rec.get("model"), rec.get("serial")) != (info.model, info.serial):
        raise InvalidInput(f"{where}: taken with scanner {rec.get('model')} {rec.get('serial')}, not with this "
                           f"{info.model} {info.serial}; resume with the same scanner or use another session folder")
    obj = session.manifest.get("object")
    if isinstance(obj, dict) and isinstance(object_info, dict):
        a, b = obj.get("source", ""), object_info.get("source", "")
        same_kind = str(a).startswith("simulator") == str(b).startswith("simulator")
        if obj.get("name") != object_info.get("name") or not same_kind:
            raise InvalidInput(f"{where}: the session is of {obj.get('name')!r} ({a}), the scanner now looks at "
                               f"{object_info.get('name')!r} ({b}); resume the same object or use another "
                               f"session folder")
    if not same_geometry(session.rig, rig):
        raise InvalidInput(f"{where}: the session was taken with another rig (columns, camera or candidate lights "
                           f"differ); resume with the same rig or use another session folder")


def check_new_folder(out: Path) -> None:
    """Refuse a folder in which a new acquisition would write over what it did not write.

    A manifest is another session, unless it holds neither a range nor a texture (an acquisition stopped
    during its range revolution: nothing to keep, :func:`open_for_resume`); a ``range.exr`` or
    ``selection.json`` beside no such manifest is the user's (another scan, an edited selection).
    A texture takes a free name (``Session.add_texture``): none is written over.

    Raises
    ------
    InvalidInput naming the file (InvalidSession for a manifest that does not read: never overwritten).
    """
    if os.path.lexists(out / MANIFEST) and open_for_resume(out) is not None:
        raise InvalidInput(f"{out / MANIFEST}: holds a session: a new acquisition would replace it; resume it or "
                           f"choose a new or empty folder")
    for name in ("range.exr", "selection.json"):
        if os.path.lexists(out / name):
            raise InvalidInput(f"{out / name}: is in the way: a new acquisition would write over it; "
                               f"choose a new or empty folder")


def acquire(out: str | Path, scanner: Scanner, mover: LightMover, rig: Rig, *,
            lights: str | Sequence[int] = "auto", resume: bool = False,
            object_info: dict[str, Any] | None = None, op_timeout: float = 600.0, lock: bool = True,
            origin_here: bool = False) -> Generator[Progress, None, Session]:
    """Job: acquire a session into ``out``.

    Parameters
    ----------
    scanner, mover : any devices satisfying the Protocols.
    rig : the head (``rig.width`` = the scanner's columns).
    lights : ``"auto"`` (run the selection, or reuse ``selection.json`` on
        resume) or candidate indices.
    resume : keep what ``out`` already holds and capture only what is missing;
        the session must be of the same object, scanner and rig.
    lock : take the session's writer lock (:mod:`core.session.lock`) for the whole job; False when the caller holds it.
    origin_here : the mover's origin set here (Grbl ``$22=0``, the light put at it by hand): :func:`_homing`.
    op_timeout : s allowed for any single device operation.

    Returns the session.  Raises DeviceError from the devices (the session
    keeps every completed revolution; rerun with ``resume=True``), InvalidInput
    for a mismatched folder.  When the job is closed (cancel), the scanner is
    aborted and the mover stopped.
    """
    out = Path(out)
    info = scanner.identify()
    if info.width != rig.width:
        raise InvalidInput(f"scanner delivers {info.width} columns but the rig has {rig.width}")
    held = SessionLock(out, "acquisition").acquire() if lock else None
    run = _InFlight()
    try:
        session = _resumed_session(out if resume else None, info, rig, object_info)
        if session is None:
            check_new_folder(out)
        refuse_unreachable(mover, _named_lights(session, lights, rig.n_lights))
        homing = _homing(scanner, mover, origin_here)
        run.ops = [st for st, _ in homing]
        for st, name in homing:
            yield from status_job(st, name, 1, op_timeout)
        if session is None:
            session = Session.create(out, rig, info.width, info.height,
                                     object_info or {"name": "object", "source": f"scanner {info.model}"},
                                     scanner={"model": info.model, "serial": info.serial, "firmware": info.firmware})
            st = run.start(scanner.range_revolution())
            points = yield from status_job(st, "range revolution", info.width, op_timeout)
            session.write_range(points)
        _ = session.valid     # the range read back through every check of the reader, before a light moves
        chosen = yield from _choose(session, lights, mover)
        todo = [light for light in chosen if light not in session.lights]
        for i, light in enumerate(todo):
            yield Progress("lights", i, len(todo))
            yield from _capture(session, scanner, mover, light, info.width, op_timeout, run)
        yield Progress("lights", len(todo), len(todo))
        run.ops = []
        return session
    finally:
        try:
            _undo(run, scanner, mover)
        finally:
            if held is not None:
                held.release()


def _homing(scanner: Scanner, mover: LightMover, origin_here: bool) -> list[tuple[Status, str]]:
    """The scanner's homing and the mover's, or its origin set here (``origin_here``); none for a mover whose
    origin was set by hand on this connection, its position still trusted.  Each (Status, what it does)."""
    homing = [(scanner.home(), "homing scanner")]
    if origin_here:
        homing.append((mover.set_origin_here(), "light mover: origin here"))  # type: ignore[attr-defined]
    elif not (getattr(mover, "origin_by_hand", False) and getattr(mover, "homed", False)):
        homing.append((mover.home(), "homing light mover"))
    return homing


def _undo(run: _InFlight, scanner: Scanner, mover: LightMover) -> None:
    """After a failure or a cancel: abort what is still running, or switch the light off."""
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


def _resumed_session(out: Path | None, info: ScannerInfo, rig: Rig,
                     object_info: dict[str, Any] | None) -> Session | None:
    """The session to resume in ``out`` (None: start afresh), checked to continue the same acquisition."""
    if out is None:
        return None
    clean_stale(out)
    session = open_for_resume(out)
    if session is not None:
        check_same_acquisition(session, info, rig, object_info)
    return session


def _capture(session: Session, scanner: Scanner, mover: LightMover, light: int, width: int, timeout: float,
             run: _InFlight) -> Generator[Progress, None, None]:
    """Move to candidate ``light``, switch it on, record its texture revolution into ``session``, switch it off."""
    st = run.start(mover.move_to_candidate(light))
    yield from status_job(st, f"moving to light {light}", 100, timeout)
    breaks = mover.light_interruptions()       # before M8 (not counted): an interruption just after it counts too
    st = run.start(mover.light_on())
    run.light_on = True
    yield from status_job(st, f"light {light} on", 1, timeout)
    st = run.start(scanner.texture_revolution(light))
    image = yield from status_job(st, f"texture of light {light}", width, timeout)
    if mover.light_interruptions() != breaks:
        raise DeviceError(mover.name, f"the light went out during the texture revolution of light {light} "
                          "(the controller's safety door, an alarm or a reset switched it off): that texture "
                          "was not kept", "close the door or clear the alarm, then resume the scan")
    session.add_texture(light, image)
    st = run.start(mover.light_off())
    yield from status_job(st, f"light {light} off", 1, timeout)
    run.light_on = False


def _named_lights(session: Session | None, lights: str | Sequence[int], n: int) -> list[int]:
    """The lights a capture names before any selection runs: ``lights`` itself, or on ``"auto"`` the session's
    earlier selection (none yet: [])."""
    if not isinstance(lights, str) or lights.strip().lower() != "auto":
        from core.sim import parse_lights
        return parse_lights(lights, n) if isinstance(lights, str) else parse_lights(list(lights), n)
    previous = session.selection() if session is not None else None
    return [int(x) for x in previous["lights"]] if previous is not None and previous.get("lights") else []


def refuse_unreachable(mover: LightMover, lights: Sequence[int]) -> None:
    """A capture naming a candidate the mover cannot reach is refused (OutsideTravel) before anything moves
    (round 14); the window asks before it starts the job (``app.rig_controller``)."""
    bad = [light for light in lights if light in mover.unreachable]
    if bad:
        raise OutsideTravel(mover.name, f"light {bad[0]} (of lights {', '.join(map(str, bad))} to capture) is "
                            "outside the controller's travel (left out at connect, see the mover's warnings): the "
                            "capture was not started, nothing moved",
                            "capture the others, or give the controller the travel the warning names and reconnect")


def _choose(session: Session, lights: str | Sequence[int], mover: LightMover) -> Generator[Progress, None, list[int]]:
    """The lights to capture: those named, or the selection's, which leaves out what the mover cannot reach."""
    named = _named_lights(session, lights, session.rig.n_lights)
    if named or not isinstance(lights, str) or lights.strip().lower() != "auto":
        refuse_unreachable(mover, named)    # again: homing may have changed the travel (grbl_frame.set_travel)
        return named
    from core.selection import select_session

    result = yield from relay(select_session(session, exclude=mover.unreachable), only_progress)
    result.mesh.close()
    if not result.selection.lights:
        raise InvalidInput(f"{session.root / 'range.exr'}: no candidate light shows any surface pixel; "
                           f"nothing to capture (name the lights to capture some anyway)")
    session.write_selection(result.to_json())
    return list(result.selection.lights)

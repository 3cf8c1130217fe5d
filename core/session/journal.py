"""Files of a session written as one change by a record of their renames, which the next writer replays.

``compare`` wrote ``NAME.exr``, then ``NAME.png``: a stop between them waits (``swap.stops_deferred``), but a
SIGKILL there left the new difference map beside the previous preview (``--replace``), or the map alone, which
the rerun then refused without ``--replace``.  They are two files of the user's naming, in any folder of the
session, not a folder to stage and swap.  Now each is written whole under a hidden ``.tmp-pair-PID-I`` name beside
its target; :data:`RECORD` in the session lists the renames, which then run, and goes.  A kill before the record
leaves only hidden temporaries (the old files whole); a kill after it is completed by the next writer
(:func:`replay`, from :func:`core.session.lock.clean_stale`).  The temporaries at the top of the session go with
``clean_stale``'s; those in a folder of the user's (``figs/``) go with the next write into it
(:func:`clean_stale_pairs`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path, PurePosixPath

from core.errors import ReflectScanError
from core.session import atomic, jsonio
from core.session.stages import running
from core.session.swap import stops_deferred

#: the record of renames to run, at the top of the session (a hidden name no reader reads and no clean-up removes)
RECORD = ".pending-renames.json"
STAGE = ".tmp-pair-"


def publish_files(root: Path, writes: Sequence[tuple[Path, Callable[[Path], None]]]) -> None:
    """Write each ``(target, write)`` of ``writes`` (``write(path)`` writes the file, atomically, at ``path``) as
    one change: a reader, an error, a stop or a kill sees the old files or, once the next writer replayed the
    record, the new ones.  Targets lie inside the session ``root`` (call with its lock held); a replaced file keeps
    its mode; a full disk names the target, not its hidden stage."""
    stages: list[Path] = []
    try:
        for i, (target, write) in enumerate(writes):
            stage = target.with_name(f"{STAGE}{os.getpid()}-{i}{target.suffix}")
            stages.append(stage)
            try:
                write(stage)
                os.chmod(stage, atomic.file_mode(target))
            except OSError as e:
                if e.filename and Path(str(e.filename)) == stage:
                    raise OSError(e.errno, e.strerror, str(target)) from None
                raise
        renames = [[_rel(root, s), _rel(root, t)] for s, (t, _) in zip(stages, writes, strict=True)]
        with stops_deferred():
            atomic.write_json(root / RECORD, {"renames": renames})
            _run(root, renames)
    finally:
        for stage in stages:
            with contextlib.suppress(OSError):
                stage.unlink()


def clean_stale_pairs(folder: Path, keep: Sequence[Path] = ()) -> list[Path]:
    """Remove the stages :func:`publish_files` of a killed writer left in ``folder`` (call with the session's lock
    held, after :func:`replay`); returns them.  Only a plain file of our naming (``.tmp-pair-PID-I.EXT``) whose
    writer no longer runs on this host goes; ``keep`` (what the manifest lists) and any other file stay."""
    name = re.compile(rf"{re.escape(STAGE)}(\d+)-\d+(\.[A-Za-z0-9]+)?")
    kept = {p.resolve() for p in keep}
    removed = []
    with contextlib.suppress(OSError):
        for p in sorted(folder.iterdir()):
            m = name.fullmatch(p.name)
            if (m is None or int(m.group(1)) == os.getpid() or running(int(m.group(1))) or p.is_symlink()
                    or not p.is_file() or p.resolve() in kept):
                continue
            with contextlib.suppress(OSError):
                p.unlink()
                removed.append(p)
    return removed


def replay(root: Path, listed: Sequence[Path] = ()) -> list[Path]:
    """Complete the renames a kill stopped after :data:`RECORD` was written (call with the lock held); returns
    the files put in place.  A rename whose stage is gone was done; one that names anything but a stage beside its
    target inside ``root``, or a target among ``listed`` (the range and textures), is not run."""
    path = root / RECORD
    if not path.is_file() or path.is_symlink():
        return []
    try:
        renames = jsonio.load(path, "record of renames").get("renames", [])
        pairs = [(str(s), str(t)) for s, t in renames]
    except (ReflectScanError, OSError, AttributeError, TypeError, ValueError):
        pairs = []
    own = {p.resolve() for p in listed}
    safe = [[s, t] for s, t in pairs if _is_stage_of(root, s, t) and (root / t).resolve() not in own]
    done = []
    for s, t in safe:
        try:
            done += _run(root, [[s, t]])
        except OSError as e:     # a folder put where the file goes, meanwhile: it stays, the new file goes
            logging.getLogger("reflectscan").warning(f"warning: {root / t}: the new file a stopped writer left "
                                                     f"for it could not be put in place ({e.strerror or e}); "
                                                     f"it is dropped")
    with contextlib.suppress(OSError):
        path.unlink()
    return done


def _run(root: Path, renames: Sequence[Sequence[str]]) -> list[Path]:
    done = []
    for s, t in renames:
        stage = root / s
        if stage.is_file() and not stage.is_symlink():
            os.replace(stage, root / t)
            done.append(root / t)
    if not (root / RECORD).is_symlink():
        with contextlib.suppress(OSError):
            (root / RECORD).unlink()
    return done


def _rel(root: Path, p: Path) -> str:
    return p.relative_to(root).as_posix()


def _is_stage_of(root: Path, stage: str, target: str) -> bool:
    """True when ``stage`` is a hidden stage of :func:`publish_files` beside ``target``, both inside ``root``."""
    s, t = PurePosixPath(stage), PurePosixPath(target)
    if s.is_absolute() or t.is_absolute() or ".." in s.parts or ".." in t.parts or s.parent != t.parent:
        return False
    if not s.name.startswith(STAGE) or t.name.startswith(".") or not t.name:
        return False
    try:
        return (root / t).resolve().is_relative_to(root.resolve())
    except (RuntimeError, OSError):
        return False

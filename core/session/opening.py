"""Jobs that open or copy a session folder, for a viewer that must not wait on the reading.

:func:`open_job` reads and validates what opening needs (the manifest, the range image) and
returns the session with its points; :func:`copy_job` copies a folder file by file (a
*save as*).  Both yield :class:`core.progress.Progress`, so a caller can show progress and
stop them between steps.  docs/gui.md, "Threads".
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Generator
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.progress import Progress
from core.session import atomic
from core.session.folder import Session
from core.session.stages import clean_stale_stages, make_stage


def open_job(folder: str | Path) -> Generator[Progress, None, tuple[Session, np.ndarray | None]]:
    """Job: open and validate ``folder`` and read its range image.

    Returns
    -------
    session, points : the session and a (H, W, 3) float32 copy of its range image (mm; None when
        the manifest names no range file), a copy a viewer may fill and change.

    Raises
    ------
    InvalidSession naming the file and what is wrong (as :meth:`Session.open` and :attr:`Session.valid`).
    """
    yield Progress("opening", 0, 2)
    session = Session.open(folder)
    yield Progress("opening", 1, 2)
    _ = session.valid                       # reads and checks the range image
    points = None
    if (session.root / session.manifest.get("range", "range.exr")).is_file():
        points = np.array(session.points, dtype=np.float32)
    yield Progress("opening", 2, 2)
    return session, points


def copy_job(src: str | Path, dest: str | Path) -> Generator[Progress, None, Path]:
    """Job: copy the folder ``src`` to ``dest`` (missing or an empty folder), one file per step; returns ``dest``.

    The files go into a hidden ``.tmp-saveas-*`` folder beside ``dest``, renamed to ``dest`` at the end:
    a cancelled or failed copy (a full disk) leaves no half session there, and what a killed one left
    goes first (:mod:`core.session.stages`).

    Raises
    ------
    InvalidInput if ``dest`` is a file or a folder that is not empty.
    """
    src, dest = Path(src), Path(dest)
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise InvalidInput(f"{dest}: {'folder exists and is not empty' if dest.is_dir() else 'is a file'}; "
                           "choose an empty or new folder")
    if dest.is_dir() and atomic.is_mount(dest):     # an empty USB stick: copied beside it, then "Device busy"
        raise InvalidInput(f"{dest}: is a mount point (a disk of its own); the copy is renamed into place as a "
                           f"whole, which a mount point refuses: choose a new folder inside it")
    files = sorted(p for p in src.rglob("*") if p.is_file())
    dest.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_stages(dest.parent, "saveas")
    stage = make_stage("saveas", dest.parent, dest)
    done = False
    try:
        for d in sorted({p.parent for p in files} | {src}):
            (stage / d.relative_to(src)).mkdir(parents=True, exist_ok=True)
        for i, p in enumerate(files):
            yield Progress("copying", i, len(files))
            shutil.copy2(p, stage / p.relative_to(src))
        os.replace(stage, dest)             # onto a missing or empty folder: one rename
        done = True
    finally:
        if not done:
            shutil.rmtree(stage, ignore_errors=True)
    yield Progress("copying", len(files), len(files))
    return dest

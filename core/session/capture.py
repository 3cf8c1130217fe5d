"""A texture and its manifest entry as one change, which the next writer completes after a kill.

``Session.add_texture`` renames the texture into place, then rewrites ``session.json``; a stop between them waits
(``core.session.swap.stops_deferred``), but a SIGKILL there left the texture unlisted, and ``scan --resume``
captured the light again as ``light_NN-1.exr`` beside it.  Now the pair is announced first: ``textures/`` holds
:data:`PENDING` (``{"light", "file"}``) from before the texture's write until its entry is saved.  The file it names
did not exist when it was written (:meth:`Session._texture_file` picks a free name, under the writer's lock), so a
file found there afterwards is that capture, renamed whole: the next writer lists it
(:func:`core.session.adopt.adopt_pending`, from :func:`core.session.lock.clean_stale`), or, when it does not read,
keeps it unlisted and says so in one line.
Another lab's unlisted file is named by no such record and is never taken for a capture.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from core.session import atomic

#: the record of a texture being written, in ``textures/`` (a hidden name no reader lists and no clean-up removes)
PENDING = ".pending-texture.json"


@contextlib.contextmanager
def announced(root: Path, light: int, rel: str) -> Iterator[None]:
    """Run the body (the texture's write, then the manifest's) with :data:`PENDING` naming ``rel`` as light
    ``light``'s capture.  An error in the body removes the record unless the texture is already in place (a full
    disk refused the manifest: the next writer lists it); only a kill leaves it otherwise."""
    mark = root / "textures" / PENDING
    mark.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_json(mark, {"light": int(light), "file": rel})
    try:
        yield
    except BaseException:
        if not os.path.lexists(root / rel):
            _drop(mark)
        raise
    _drop(mark)


def forget(root: Path) -> None:
    """Drop the record of ``root`` (a new manifest replaces the session it belonged to; its file stays, unlisted)."""
    _drop(root / "textures" / PENDING)


def _drop(mark: Path) -> None:
    with contextlib.suppress(OSError):
        mark.unlink()

"""A texture and its manifest entry as one change, which the next writer completes after a kill.

``Session.add_texture`` renames the texture into place, then rewrites ``session.json``; a SIGKILL between them left
the texture unlisted, and ``scan --resume`` captured the light again beside it.  Now ``textures/`` holds
:data:`PENDING` (``{"light", "file"}``) from before the texture's write until its entry is saved, with the file's
``"sha256"`` once its temporary is whole, before the rename.  The file it names did not exist when it was written
(a new texture takes a free name, under the writer's lock), so a file found there with that digest is that capture:
the next writer lists it (:func:`core.session.adopt.adopt_pending`, from :func:`core.session.lock.clean_stale`); one
with another digest (put there since) or that does not read is kept unlisted, in one line.  Another lab's unlisted
file is named by no such record and is never taken for a capture.  ``docs/session_format.md``, fuzz14 and fuzz16.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from core.session import atomic

#: the record of a texture being written, in ``textures/`` (a hidden name no reader lists and no clean-up removes)
PENDING = ".pending-texture.json"


@contextlib.contextmanager
def announced(root: Path, light: int, rel: str) -> Iterator[Callable[[Path], None]]:
    """Run the body (the texture's write, then the manifest's) with :data:`PENDING` naming ``rel`` as light
    ``light``'s capture.  The body calls what is yielded with the texture's temporary, whole, before its rename: the
    record then holds its digest.  An error in the body removes the record unless the texture is already in place
    (a full disk refused the manifest: the next writer lists it); only a kill leaves it otherwise."""
    mark = root / "textures" / PENDING
    mark.parent.mkdir(parents=True, exist_ok=True)
    record = {"light": int(light), "file": rel}
    atomic.write_json(mark, record)

    def seal(tmp: Path) -> None:
        atomic.write_json(mark, {**record, "sha256": digest(tmp)})

    try:
        yield seal
    except BaseException:
        if not os.path.lexists(root / rel):
            _drop(mark)
        raise
    _drop(mark)


def digest(path: Path) -> str:
    """SHA-256 (hex) of the bytes of ``path`` (OSError when it does not read)."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def forget(root: Path) -> None:
    """Drop the record of ``root`` (a new manifest replaces the session it belonged to; its file stays, unlisted)."""
    _drop(root / "textures" / PENDING)


def _drop(mark: Path) -> None:
    with contextlib.suppress(OSError):
        mark.unlink()

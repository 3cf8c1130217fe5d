"""A texture and its manifest entry as one change, which the next writer completes after a kill.

``Session.add_texture`` renames the texture into place, then rewrites ``session.json``; a stop between them waits
(``core.session.swap.stops_deferred``), but a SIGKILL there left the texture unlisted, and ``scan --resume``
captured the light again as ``light_NN-1.exr`` beside it.  Now the pair is announced first: ``textures/`` holds
:data:`PENDING` (``{"light", "file"}``) from before the texture's write until its entry is saved.  The file it names
did not exist when it was written (:meth:`Session._texture_file` picks a free name, under the writer's lock), so a
file found there afterwards is that capture, renamed whole: the next writer lists it (:func:`adopt_pending`, from
:func:`core.session.lock.clean_stale`), or, when it does not read, keeps it unlisted and says so in one line.
Another lab's unlisted file is named by no such record and is never taken for a capture.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from pathlib import Path

from core.errors import InvalidSession, ReflectScanError
from core.session import atomic, jsonio

#: the record of a texture being written, in ``textures/`` (a hidden name no reader lists and no clean-up removes)
PENDING = ".pending-texture.json"
log = logging.getLogger("reflectscan")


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


def adopt_pending(root: Path) -> Path | None:
    """List the texture a killed writer renamed into place before its manifest entry (call with the lock held).

    Returns the texture listed, or None: no record; the record's file is missing (the kill came before its
    rename) or already listed; or it does not read (a ``warning:`` line names it; the file is kept, unlisted,
    and the light is captured again).  A session that does not open keeps the record for a later writer.
    """
    from core.session.folder import Session

    mark = root / "textures" / PENDING
    if not mark.is_file() or mark.is_symlink():
        return None
    try:
        record = jsonio.load(mark, "record of a texture being written")
        light, rel = int(record["light"]), str(record["file"])
    except (ReflectScanError, OSError, KeyError, TypeError, ValueError):
        _drop(mark)         # ours, and damaged: it proves nothing
        return None
    try:
        session = Session.open(root)
        path = session.path_of(rel)
    except InvalidSession:
        return None
    entries = session.manifest["textures"]
    if not os.path.lexists(path) or any(session.path_of(e["file"]) == path for e in entries):
        _drop(mark)
        return None
    old = list(entries)
    session.manifest["textures"] = sorted([e for e in entries if int(e["light"]) != light]
                                          + [{"light": light, "file": rel}], key=lambda e: int(e["light"]))
    try:
        session._validate_entries()
        session.texture(light)
    except InvalidSession as e:
        session.manifest["textures"] = old
        log.warning(f"warning: {e.path}: light {light}'s texture, which a stopped scan wrote before listing it, "
                    f"does not read ({e.problem}); it is kept, unlisted (a resumed scan captures the light again)")
        _drop(mark)
        return None
    session.save_manifest()
    _drop(mark)
    log.warning(f"note: {path}: light {light}'s texture, which a stopped scan wrote before listing it, "
                f"is now listed in {root / 'session.json'}")
    return path


def forget(root: Path) -> None:
    """Drop the record of ``root`` (a new manifest replaces the session it belonged to; its file stays, unlisted)."""
    _drop(root / "textures" / PENDING)


def _drop(mark: Path) -> None:
    with contextlib.suppress(OSError):
        mark.unlink()

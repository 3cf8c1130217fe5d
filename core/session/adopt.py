"""Listing a texture a killed writer left unlisted, by the record :mod:`core.session.capture` writes."""

from __future__ import annotations

import logging
import os
import stat
from pathlib import Path

from core.errors import InvalidSession, ReflectScanError
from core.session import capture, jsonio
from core.session.capture import PENDING
from core.session.folder import Session

log = logging.getLogger("reflectscan")


def adopt_pending(root: Path) -> Path | None:
    """List the texture a killed writer renamed into place before its manifest entry (call with the lock held).

    Returns the texture listed, or None: no record; the record's file is missing (the kill came before its
    rename) or already listed; or it is not the capture (its SHA-256 is not the record's: replaced since, or a
    record without one) or does not read (a ``warning:`` line names it; the file is kept, unlisted, and the light
    is captured again).  A session that does not open keeps the record for a later writer.
    """
    mark = root / "textures" / PENDING
    if not mark.is_file() or mark.is_symlink():
        return None
    try:
        record = jsonio.load(mark, "record of a texture being written")
        light, rel, sha = int(record["light"]), str(record["file"]), record.get("sha256")
    except (ReflectScanError, OSError, KeyError, TypeError, ValueError):
        capture.forget(root)         # ours, and damaged: it proves nothing
        return None
    try:
        session = Session.open(root)
        path = session.path_of(rel)
    except InvalidSession:
        return None
    entries = session.manifest["textures"]
    if not os.path.lexists(path) or any(session.path_of(e["file"]) == path for e in entries):
        capture.forget(root)
        return None
    if (problem := _not_the_capture(path, sha)) is not None:
        log.warning(f"warning: {path}: light {light}'s texture, which a stopped scan was writing, {problem}; it is "
                    f"kept, unlisted (a resumed scan captures the light again)")
        capture.forget(root)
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
        capture.forget(root)
        return None
    session.save_manifest()
    capture.forget(root)
    log.warning(f"note: {path}: light {light}'s texture, which a stopped scan wrote before listing it, "
                f"is now listed in {root / 'session.json'}")
    return path


def _not_the_capture(path: Path, sha: object) -> str | None:
    """Why the file at ``path`` is not the capture whose digest the record holds (None when it is)."""
    if not isinstance(sha, str):
        return "is named by a record without its digest (an older version's): it cannot be told from another file"
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return "is not a regular file"
        if capture.digest(path) != sha:
            return "is not the file it wrote (its SHA-256 differs: replaced since)"
    except OSError as e:
        return f"cannot be read ({e.strerror or e})"
    return None

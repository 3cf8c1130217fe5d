"""Listing a texture a killed writer left unlisted, by the record :mod:`core.session.capture` writes."""

from __future__ import annotations

import logging
import os
from pathlib import Path

from core.errors import InvalidSession, ReflectScanError
from core.session import capture, jsonio
from core.session.capture import PENDING
from core.session.folder import Session

log = logging.getLogger("reflectscan")


def adopt_pending(root: Path) -> Path | None:
    """List the texture a killed writer renamed into place before its manifest entry (call with the lock held).

    Returns the texture listed, or None: no record; the record's file is missing (the kill came before its
    rename) or already listed; or it does not read (a ``warning:`` line names it; the file is kept, unlisted,
    and the light is captured again).  A session that does not open keeps the record for a later writer.
    """
    mark = root / "textures" / PENDING
    if not mark.is_file() or mark.is_symlink():
        return None
    try:
        record = jsonio.load(mark, "record of a texture being written")
        light, rel = int(record["light"]), str(record["file"])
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

"""A manifest another program changed while a writer of ours held the session: refused, not written over.

Writers hold the session's lock, so no other ReflectScan writer changes ``session.json`` meanwhile; an editor, a
sync tool or another lab's script does not take it.  A ``scan --resume`` then rewrote the manifest from what it had
read hours before at its next texture: the user's edit (an object's name, a key of theirs, an entry) was gone
without a word (fuzz16).  A session now keeps the manifest as it last read or wrote it and compares the file with
it before each rewrite; a change stops the writer with one line (what it wrote is kept: the texture being listed
is completed by the next writer, :mod:`core.session.capture`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from core.errors import InvalidInput, ReflectScanError
from core.session import atomic, jsonio


def canonical(manifest: Any) -> str:
    """The manifest's content as one string: sorted keys, no spaces (a rewrite in another layout is no change)."""
    return json.dumps(manifest, sort_keys=True, separators=(",", ":"), allow_nan=False)


def snapshot(mpath: Path) -> str | None:
    """:func:`canonical` of the manifest at ``mpath`` now (None when it does not read)."""
    try:
        return canonical(jsonio.load(mpath, "manifest"))
    except (ReflectScanError, ValueError):
        return None


def save(mpath: Path, manifest: dict[str, Any], saved: str | None) -> str | None:
    """Write ``manifest`` to ``mpath`` atomically and return its :func:`snapshot`; first InvalidInput naming
    ``mpath`` when its content is no longer ``saved`` (what this writer read or wrote last; None: nothing to
    compare, a new session).  A manifest gone is written again."""
    if saved is not None and mpath.exists() and snapshot(mpath) != saved:
        raise InvalidInput(f"{mpath}: another program changed it since ReflectScan read it (an editor, a sync "
                           f"tool, another lab's script); it is not written over, so its change is kept: let that "
                           f"program finish, then run the command again")
    atomic.write_json(mpath, manifest)
    return snapshot(mpath)

"""Whether the open session's folder is still where the window opened it.

A folder removed or renamed outside the window while open was written again: a capture re-created it with a new
range scan and one texture, a selection's end wrote ``selection.json`` into a new folder of the old name, each
without a word.  The controllers ask :func:`gone` first and say it once instead.
"""

from __future__ import annotations

from typing import Any

from core.errors import InvalidSession
from core.session import MANIFEST


def gone(session: Any, doing: str) -> InvalidSession | None:
    """The error to report when ``session``'s folder (its ``session.json``) is no longer there, else None.

    ``doing`` : what is not done, for the message ("the capture is not started").
    """
    if (session.root / MANIFEST).is_file():
        return None
    return InvalidSession(session.root, f"the session folder is gone (removed or moved outside the window): "
                                        f"{doing}; open the session where it is now (Session > Open)")

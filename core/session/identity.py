"""One file under two manifest names: a texture that is another light's, through a link or a second name.

A manifest lists each file once (``textures/./a.exr`` and ``textures/a.exr`` are one name), but a symbolic link
(``light_05.exr -> light_00.exr``) or a hard link (``ln``, a backup tool's de-duplication) gave two lights one
capture, which ``info``, ``select`` and ``estimate`` took, exit 0 (fuzz16).  Files are told apart here by what the
system says they are: device and inode.
"""

from __future__ import annotations

import os
from pathlib import Path


def identity(path: Path) -> tuple[object, ...]:
    """What tells the file at ``path`` from others: (device, inode), following links; the path when it does not
    stat (a missing file: its own check names it)."""
    try:
        st = os.stat(path)
    except OSError:
        return ("path", str(path))
    return ("inode", st.st_dev, st.st_ino)


def listed_twice(rel: str, light: int, other: tuple[int, str]) -> str:
    """The refusal of ``rel`` (light ``light``'s texture) that is the file ``other`` = (light, name) lists."""
    if os.path.normpath(rel) == os.path.normpath(other[1]):
        return f"file {rel!r} is listed for more than one light"
    return (f"light {light}'s texture {rel!r} is the same file as light {other[0]}'s {other[1]!r} (a link, or "
            f"another name of it): one capture cannot be the texture of two lights")

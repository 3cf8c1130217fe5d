"""Staging folders of multi-file writes (an export, a *save as*) that a killed writer may leave behind.

A write of several files goes into ``.tmp-KIND-PID@HOST-XXXXXXXX`` beside its target and is moved into
place at the end; a failure or a stop removes it.  Only SIGKILL or a power cut leaves one: the next
write of the same kind into that folder removes the stages of this host's writers that no longer run
(:func:`clean_stale_stages`).  Another host's, a running writer's and any other file stay.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
from pathlib import Path

from core.session.atomic import TMP_PREFIX, make_temp_dir


def make_stage(kind: str, folder: Path, target: Path) -> Path:
    """A new staging folder for a ``kind`` write (``export``, ``saveas``) of ``target`` in ``folder``, named by
    this process.  An OSError names ``target``: the hidden stage (``/proc/.tmp-export-...: No such file or
    directory``) is a file the user never sees."""
    try:
        return make_temp_dir(f"{TMP_PREFIX}{kind}-{os.getpid()}@{socket.gethostname()}-", folder)
    except OSError as e:
        raise OSError(e.errno, e.strerror or str(e), str(target)) from None


def running(pid: int) -> bool:
    """True when process ``pid`` of this host runs (or may: another user's, which we may not ask about)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:          # another user's process, or a pid we may not ask about: leave its folder
        return True
    return True


def clean_stale_stages(folder: str | Path, kind: str = "export") -> list[Path]:
    """Remove the ``kind`` staging folders that writers killed on this host left in ``folder``; returns them."""
    stage = re.compile(rf"{re.escape(TMP_PREFIX + kind)}-(\d+)@(.+)-[A-Za-z0-9_]{{8}}")   # mkdtemp's 8 characters
    host, removed = socket.gethostname(), []
    with contextlib.suppress(OSError):
        for p in Path(folder).iterdir():
            m = stage.fullmatch(p.name)
            if (m and m.group(2) == host and int(m.group(1)) != os.getpid() and not running(int(m.group(1)))
                    and p.is_dir() and not p.is_symlink()):
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed

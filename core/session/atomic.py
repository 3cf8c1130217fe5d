"""Atomic file writes: a temporary file beside the target, then a rename.

A reader (or a crash, or SIGKILL) never sees a half-written file: either the
old content or the new one.  Temporary names start with ``.tmp-`` so a
crashed write leaves at most an ignorable hidden file.

Files get the mode an ordinary ``open(path, "w")`` would give: an existing
target keeps its mode, a new one gets ``0o666 & ~umask`` (``mkstemp`` alone
would give 0600).  A full disk is reported naming the target, not the
temporary file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from core.errors import InvalidInput
from core.session import jsonio

TMP_PREFIX = ".tmp-"


def umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux)."""
    with contextlib.suppress(OSError, ValueError), open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    old = os.umask(0o022)
    os.umask(old)
    return old


def file_mode(target: Path) -> int:
    """Mode an ordinary write of ``target`` gives: its current mode, or 0o666 & ~umask."""
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        return 0o666 & ~umask()


#: the longest file name (bytes) of the usual file systems (ext4, xfs, btrfs, tmpfs)
NAME_MAX = 255


def temp_prefix(name: str, room: int) -> str:
    """``.tmp-NAME.``, ``NAME`` shortened so that the prefix and ``room`` more bytes fit in :data:`NAME_MAX`
    (a target of a legal 250-byte name could not be written: its temporary's name was too long)."""
    keep = name
    while keep and len(f"{TMP_PREFIX}{keep}.".encode("utf-8", "surrogateescape")) + room > NAME_MAX:
        keep = keep[:-1]
    return f"{TMP_PREFIX}{keep}."


def make_temp_dir(prefix: str, folder: Path) -> Path:
    """``tempfile.mkdtemp`` with the mode an ordinary ``mkdir`` gives (0o777 & ~umask)."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=folder))
    os.chmod(tmp, 0o777 & ~umask())
    return tmp


def _no_space(e: OSError, target: Path) -> OSError:
    """``e`` naming ``target``: a full disk says so; an error of the temporary or of no file (``write``
    gives none: a file-size limit said only "File too large") names the target instead."""
    if e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        return OSError(e.errno, f"cannot write: {os.strerror(e.errno)}", str(target))
    if not e.filename or Path(str(e.filename)).name.startswith(TMP_PREFIX):
        return OSError(e.errno, e.strerror or str(e), str(target))
    return e


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path with the target's suffix; rename it over the target on success.

    The temporary file is removed if the body raises.  The data is flushed to
    disk before the rename, and the folder entry after it.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    mode = file_mode(target)
    try:
        suffix = target.suffix if len(target.suffix.encode("utf-8", "surrogateescape")) <= 16 else ""
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(target.name, 8 + len(suffix.encode("utf-8", "surrogateescape"))),
                                   suffix=suffix, dir=target.parent)
    except OSError as e:
        raise _no_space(e, target) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
            with open(tmp_path, "rb+") as f:
                os.fsync(f.fileno())
            os.chmod(tmp_path, mode)
            os.replace(tmp_path, target)
        except OSError as e:
            raise _no_space(e, target) from None
        _fsync_dir(target.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def mount_problem(folder: Path, what: str) -> str | None:
    """Why ``folder`` cannot be replaced as a whole, as ``what`` (``"new results"``) are, by a rename: it is a mount
    point (a bind mount, another disk), and the rename fails with "Device or resource busy", after the work."""
    if folder.is_symlink() or not is_mount(folder):
        return None
    return (f"is a mount point; {what} replace the folder as a whole (a rename), which a mount point refuses: "
            f"unmount it, or mount the folder above it instead")


#: the kernel's table of this process's mounts (field 5: the mount point, with space, tab, newline, \\ octal-escaped)
MOUNTINFO = "/proc/self/mountinfo"


def is_mount(folder: Path) -> bool:
    """True when ``folder`` is a mount point: :func:`os.path.ismount`, or listed in ``/proc/self/mountinfo`` (a
    bind mount of a folder of the same disk, which ``ismount`` cannot tell: the same device, another inode)."""
    if os.path.ismount(folder):
        return True
    try:
        real = os.path.realpath(folder)
        with open(MOUNTINFO, encoding="utf-8", errors="surrogateescape") as f:
            points = [line.split(" ")[4] for line in f if line.count(" ") >= 4]
    except OSError:
        return False
    return any(re.sub(r"\\([0-7]{3})", lambda m: chr(int(m[1], 8)), p) == real for p in points)


def refuse_special(target: Path) -> None:
    """InvalidInput when ``target`` (links followed) is a FIFO, socket or device: the rename would put a file
    in its place (``render --out /dev/null --replace``, run as root, replaced the device with a PNG).

    For the user's outputs (:func:`check_output_file`, exports); our own disposable files (a FIFO put in place
    of the form-factor cache) are simply replaced.
    """
    if is_special(target):
        raise InvalidInput(f"{target}: {SPECIAL}: choose another name")


#: why a FIFO, socket or device is not written over
SPECIAL = "is not a regular file (a FIFO, socket or device) and is never replaced by a file"


def is_special(path: Path) -> bool:
    """True when ``path`` (links followed) exists and is neither a regular file nor a folder."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return False     # nothing there (or a dangling link, replaced as a link is)
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_bytes(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_json(target: str | Path, obj: Any, *, undefined_as_null: bool = False) -> None:
    """Write ``obj`` as indented strict UTF-8 JSON to ``target`` atomically (never NaN or Infinity).

    ``undefined_as_null`` writes a non-finite float as ``null`` (a summary
    statistic over no pixel); otherwise it is a ValueError.
    """
    if undefined_as_null:
        obj = jsonio.finite_or_none(obj)
    # names from the command line keep their bytes (a locale of another encoding escapes UTF-8's non-ASCII ones)
    write_bytes(target, (jsonio.dumps(obj, indent=2, ensure_ascii=False) + "\n").encode("utf-8", "surrogateescape"))


#: characters no Windows file name holds (with the controls 0-31), and its reserved device names
NOT_PORTABLE = set('<>:"\\|?*')
WINDOWS_DEVICES = {"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(1, 10)), *(f"LPT{i}" for i in range(1, 10))}


def portable_problem(name: str) -> str | None:
    """Why a name we create inside a session (a results folder, a compare stem) is no name on every system a
    session is copied to (Windows refuses these characters, a trailing space or dot, ``NUL`` or ``com1.png``;
    a tab or line break breaks scripts), or None."""
    bad = sorted({c for c in name if c in NOT_PORTABLE or ord(c) < 32 or ord(c) == 127})
    if bad:
        return f"holds {', '.join(repr(c) for c in bad)}, which Windows file names cannot hold"
    if name.endswith((" ", ".")):
        return "ends in a space or a dot, which Windows drops from file names"
    if name.split(".")[0].upper().rstrip() in WINDOWS_DEVICES:
        return f"is {name.split('.')[0]!r}, a device name on Windows"
    return None


def path_kind(path: str | Path) -> str:
    """What is at ``path``, for an error line: ``"a folder"``, ``"a file"``, ``"a broken symbolic link"`` (a loop
    or a missing target), ``"a FIFO, socket or device"``, or ``"nothing"``; links followed."""
    p = Path(path)
    if p.is_dir():
        return "a folder"
    if p.is_file():
        return "a file"
    if p.is_symlink() and not p.exists():
        return "a broken symbolic link"
    return "a FIFO, socket or device" if os.path.lexists(p) else "nothing"


def parent_problem(path: str | Path) -> str | None:
    """Why nothing can be made at ``path`` because of a folder above it: the nearest existing one is a file
    (or a broken link) -- ``"afile is a file, not a folder"``; None when it is a folder.

    ``mkdir`` or ``open`` said only "File exists: 'afile'" or "Not a directory".
    """
    for up in Path(path).parents:
        if os.path.lexists(up):
            if up.is_dir():
                return None
            return f"{up} is {path_kind(up)}, not a folder"
    return None


def write_problem(path: str | Path, *, folder: bool = False) -> str | None:
    """Why ``path`` cannot be written, known before any work (None when nothing is known against it): a file
    above it in the way (:func:`parent_problem`), a folder (a FIFO, ...) where a file goes, a file where a
    folder (``folder``: one to write files in) goes, or the folder that would hold it not writable."""
    p = Path(path)
    problem = parent_problem(p)
    if problem is not None:
        return problem
    if os.path.lexists(p):
        if folder and not p.is_dir():
            return f"is {path_kind(p)}, not a folder"
        if not folder and p.is_dir():
            return "is a folder, not a file"
        if not folder and is_special(p):
            return SPECIAL
    up = p if folder and p.is_dir() else next((q for q in p.parents if q.is_dir()), None)
    if up is not None and not os.access(up, os.W_OK | os.X_OK):
        return f"the folder {up} is not writable"
    return None


def check_output_file(path: str | Path, option: str = "--out", *, replace: bool = False,
                      create_folder: bool = False) -> Path:
    """An output file the user named with ``option``: below a folder (made if ``create_folder``), not a folder
    itself, and, unless ``replace``, not existing; otherwise :class:`InvalidInput` naming the option and path."""
    p = Path(path)
    problem = parent_problem(p)
    if problem is None and not create_folder and not p.parent.is_dir():
        problem = f"the output folder {p.parent} does not exist"
    if problem is None and p.is_dir():
        problem = "is a folder, not a file"
    if problem is None and is_special(p):
        problem = SPECIAL
    if problem is None and not replace and os.path.lexists(p):
        problem = ("already exists; files are never replaced silently: add --replace to write over it, "
                   "or choose another name")
    if problem is not None:
        raise InvalidInput(f"{option} {p}: {problem}")
    return p

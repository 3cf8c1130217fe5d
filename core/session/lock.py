"""One writer at a time per session folder: an advisory lock file.

Acquisition, simulation, selection, estimation, residuals and compare take
``DIR/.reflectscan.lock`` with ``fcntl.flock`` before they write.  The file
holds who took it (pid, host, command, time), so that a second writer is
refused with a message naming the first.  The kernel releases the lock when
its holder ends, even after SIGKILL, so a stale file never blocks: the next
writer takes the lock and rewrites the file.  Readers do not lock.

While it holds the lock, a writer also clears what an earlier crashed writer
left behind: hidden ``.tmp-*`` files and results folders, and ``.old-*``
results folders (put back in place when the results folder itself is missing).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import socket
import stat
import time
from pathlib import Path

from core.errors import InvalidInput, ReflectScanError
from core.session import jsonio
from core.session.adopt import adopt_pending
from core.session.atomic import parent_problem
from core.session.journal import replay
from core.session.swap import finish_pending

LOCK_FILE = ".reflectscan.lock"
#: what a crashed writer leaves (:func:`clean_stale` removes it): hidden temporaries and replaced results folders
STALE_PREFIXES = (".tmp-", ".old-")


class SessionLock:
    """Exclusive advisory lock of a session folder (a context manager).

    Parameters
    ----------
    folder : the session folder (created if missing, with the usual mode).
    command : what holds it, shown to a refused writer (e.g. ``"reflectscan scan"``).
    """

    def __init__(self, folder: str | Path, command: str):
        self.folder = Path(folder)
        self.command = command
        self.path = self.folder / LOCK_FILE
        self._fd: int | None = None
        #: the folder did not exist before :meth:`acquire`
        self.created = False

    def acquire(self) -> SessionLock:
        """Take the lock or raise InvalidInput naming its holder."""
        problem = parent_problem(self.folder / LOCK_FILE)
        if problem:
            raise InvalidInput(f"{self.folder}: cannot create the session folder: {problem}")
        try:
            self.created = not self.folder.exists()
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InvalidInput(f"{self.folder}: cannot create the session folder ({e.strerror or e})") from None
        for _ in range(20):
            _reclaim_foreign(self.path, self.folder)
            existed = os.path.lexists(self.path)
            fd = _open_lock(self.path, os.O_RDWR | os.O_CREAT)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                raise InvalidInput(f"{self.folder} is in use by another writer ({holder}); "
                                   f"wait for it to finish") from None
            except OSError as e:        # a file system that takes no lock (NFS without its lock daemon: ENOLCK)
                os.close(fd)
                self._undo(made=not existed)
                raise InvalidInput(f"{self.path}: cannot lock the session folder ({e.strerror or e}): its file "
                                   f"system takes no lock, and another writer could not be kept out; copy the "
                                   f"session to a local disk") from None
            try:
                same = os.fstat(fd).st_ino == os.lstat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:   # not a file its previous holder unlinked meanwhile
                self._fd = fd
                self._write_holder()
                return self
            os.close(fd)
        raise InvalidInput(f"{self.path}: cannot lock the session folder (it keeps changing)")

    def _undo(self, *, made: bool) -> None:
        """Remove the lock file this writer ``made``, and the folder it made, when the lock was not taken."""
        with contextlib.suppress(OSError):
            if made:
                self.path.unlink()
            if self.created:
                self.folder.rmdir()

    def _write_holder(self) -> None:
        text = (f"pid {os.getpid()} on {socket.gethostname()}, {self.command}, "
                f"since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        assert self._fd is not None
        with contextlib.suppress(OSError):   # a full disk: the lock holds all the same (the name is a courtesy)
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, text.encode("utf-8", "replace"), 0)

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent); remove the folder if it made it and it is empty."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None
        if self.created:      # a folder this writer made and left empty (a refusal, a failure) goes
            with contextlib.suppress(OSError):
                self.folder.rmdir()

    def __enter__(self) -> SessionLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _reclaim_foreign(path: Path, folder: Path) -> None:
    """Remove a lock file this user may not write (another user's: a crash left it, and its mode kept every
    other user out for good, "Permission denied") when no one holds its lock; InvalidInput naming the holder
    when one does.  It is removed holding a shared lock on it: a writer that opened it meanwhile is refused."""
    if not os.path.isfile(path) or os.path.islink(path) or os.access(path, os.W_OK):
        return
    fd = _open_lock(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        with contextlib.suppress(FileNotFoundError, PermissionError):   # a sticky folder: the open says so
            path.unlink()
    except BlockingIOError:
        raise InvalidInput(f"{folder} is in use by another writer ({_read_holder(fd)}); wait for it to "
                           f"finish") from None
    except OSError:      # no lock on that file system: the writer's own open and lock say so
        pass
    finally:
        os.close(fd)


def _open_lock(path: Path, flags: int) -> int:
    """Open the lock file: never through a symbolic link (the holder's line was written into the file it
    pointed to: a session from elsewhere could hold ``.reflectscan.lock -> ~/notes.txt``), and only a regular
    file (a FIFO gave "Invalid argument" naming nothing, and a reader's open of one blocked)."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK, 0o666)
    except OSError as e:
        what = "a symbolic link" if os.path.islink(path) else "a folder" if e.errno == errno.EISDIR else ""
        if what:
            raise InvalidInput(f"{path}: cannot lock the session folder: the lock file is {what}; "
                               f"remove it (only a plain file there is a lock)") from None
        hint = ": copy the session to a writable place" if e.errno == errno.EROFS else ""
        raise InvalidInput(f"{path}: cannot lock the session folder ({e.strerror or e}){hint}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise InvalidInput(f"{path}: cannot lock the session folder: the lock file is not a regular file "
                           f"(a folder, FIFO, socket or device); remove it (only a plain file there is a lock)")
    return fd


def check_unlocked(folder: str | Path) -> None:
    """InvalidInput naming the holder when a writer holds ``folder``'s lock (nothing is created)."""
    path = Path(folder) / LOCK_FILE
    if not os.path.lexists(path):
        return
    fd = _open_lock(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise InvalidInput(f"{folder} is in use by another writer ({_read_holder(fd)}); wait for it to "
                           f"finish") from None
    except OSError:      # no lock on that file system: the writer's own lock says so, naming it
        pass
    finally:
        os.close(fd)


def _read_holder(fd: int) -> str:
    try:
        text = os.pread(fd, 400, 0).decode("utf-8", "replace").strip()
    except OSError:
        text = ""
    return text or "a process that has not written its name yet"


def _listed(folder: Path) -> list[Path]:
    """The range and texture files ``folder``'s manifest lists (as written there, below ``folder``), if it reads."""
    try:
        m = jsonio.load(folder / "session.json", "manifest")
    except (ReflectScanError, OSError):      # none, or unreadable: the writer refuses such a session anyway
        return []
    entries = [m.get("range"), *(e.get("file") for e in m.get("textures", []) if isinstance(e, dict))] \
        if isinstance(m, dict) and isinstance(m.get("textures", []), list) else []
    return [folder / os.path.normpath(e) for e in entries if isinstance(e, str) and e]


def clean_stale(folder: str | Path) -> list[Path]:
    """Remove what crashed writers left in ``folder`` (call with the lock held).

    ``.old-NAME-PID`` folders go back to ``NAME`` when ``NAME`` is missing
    (the crash came between the two renames that publish results), else are
    deleted; ``.tmp-*`` files and folders are deleted.  In a results folder (a plain folder of ``folder``) the
    same is done for ``residuals/``'s (``.old-residuals-PID``, ``.tmp-residuals-*``: a SIGKILL among its renames
    left the maps aside for good).  A texture a kill left unlisted is listed (:func:`adopt_pending`), files a kill
    stopped among their renames are put in place (:func:`replay`).  Returns what was removed.  What the manifest
    lists (another lab's ``textures/.tmp-light_05.exr``) is kept, and so is a folder that holds it.
    """
    folder = Path(folder)
    removed: list[Path] = finish_pending(folder)
    adopt_pending(folder)      # a texture a kill left unlisted (core.session.capture)
    listed = _listed(folder)
    replay(folder, listed)     # compare's pair a kill stopped among its renames (core.session.journal)
    # not through a link: textures/ or cache/ linked to a user's folder lost its .tmp-* files to the clean-up
    subdirs = [(folder, STALE_PREFIXES)] + [(p, STALE_PREFIXES) for p in (folder / "textures", folder / "cache")
                                            if p.is_dir() and not p.is_symlink()]
    subdirs += [(p, RESIDUALS_STALE) for p in sorted(folder.iterdir()) if p.name not in ("textures", "cache")
                and not p.name.startswith(".") and p.is_dir() and not p.is_symlink()]
    for d, prefixes in subdirs:
        for p in sorted(d.iterdir()):
            if not p.name.startswith(prefixes) or any(f == p or f.is_relative_to(p) for f in listed):
                continue
            if _clean_one(p, restore=d == folder or prefixes is RESIDUALS_STALE):
                removed.append(p)
    return removed


#: what a killed ``residuals`` leaves in a results folder (``core.session.swap.publish_pair``)
RESIDUALS_STALE = (".tmp-residuals-", ".old-residuals-")


def _clean_one(p: Path, *, restore: bool) -> bool:
    """Remove the crashed writer's ``p`` (an ``.old-NAME-PID`` folder goes back to ``NAME`` with ``restore``
    when ``NAME`` is missing); False when it is left (a link, a FIFO, a folder it could not put back)."""
    if p.name.startswith(".old-") and p.is_dir() and not p.is_symlink():
        name = p.name[len(".old-"):].rpartition("-")[0]
        if restore and name and not name.startswith(".") and not (p.parent / name).exists():
            with contextlib.suppress(OSError):
                os.replace(p, p.parent / name)
                return False        # put back, not removed
        shutil.rmtree(p, ignore_errors=True)
    elif p.name.startswith(".tmp-") and not p.is_symlink():
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        elif p.is_file():
            with contextlib.suppress(OSError):
                p.unlink()
        else:
            return False
    else:
        return False
    return True

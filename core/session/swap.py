"""Publishing what spans several names as one change: a light selection, a results folder, an export.

``select`` wrote ``selection.json``, then its six pictures one by one: a stop or a full disk between them left
the new selection beside the old pictures.  Now both are staged in a hidden ``.tmp-selection-*`` folder (the
JSON as :data:`PENDING`) and published by three renames (``selection/`` aside, the stage in its place, the
JSON out of it), with Ctrl-C, SIGTERM and SIGHUP held back until they are done (:func:`stops_deferred`).
Only a SIGKILL can stop them midway; the next writer then completes them, or puts the old pair back when the
kill came before the new folder was in place (:func:`finish_pending`, from :func:`core.session.lock.clean_stale`).
``residuals`` publishes its maps and ``residuals.json`` the same way (:data:`PAIRS`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from core.errors import InvalidInput, InvalidSession
from core.session import atomic
from core.session.values import NOT_A_WINDOW, is_normal_window

#: the pictures ``select`` writes in ``selection/`` (docs/selection.md)
PICTURES = ("diffuse_coverage.png", "specular_coverage.png", "diffuse_coverage_all.png",
            "specular_coverage_all.png", "diffuse_curve.png", "specular_curve.png")
#: the staged ``selection.json``, inside the staged (then published) ``selection/`` until its rename
PENDING = ".pending-selection.json"
#: what :func:`publish_pair` publishes, by folder: the pending JSON staged in it, and the JSON beside it it becomes
#: (``selection/`` in the session, ``residuals/`` in a results folder: ``core.relight.residuals``)
PAIRS = {"selection": (PENDING, "selection.json"), "residuals": (".pending-residuals.json", "residuals.json")}
#: the signals that end a run, and are held back while a publication's renames run
STOPS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def stops_deferred() -> Iterator[None]:
    """Run the body with Ctrl-C, SIGTERM and SIGHUP held back: a signal that comes meanwhile is handled
    (its handler called: ``KeyboardInterrupt``, ``Terminated``) once the body is done.  Outside the main
    thread, where no signal handler runs, the body simply runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []
    previous = {sig: signal.getsignal(sig) for sig in STOPS}
    held = [sig for sig, h in previous.items() if callable(h)]      # an ignored or default action stays so
    for sig in held:
        signal.signal(sig, lambda signum, frame: came.append(signum))
    try:
        yield
    finally:
        for sig in held:
            signal.signal(sig, previous[sig])
        if came:
            handler = previous[signal.Signals(came[0])]
            if callable(handler):
                handler(came[0], None)


def check_selection(path: Path, d: Any, n_lights: int) -> dict[str, Any]:
    """``d``, the JSON of ``path`` (``selection.json``), or InvalidSession: an object whose ``lights`` (and
    ``excluded``) are candidates of a rig of ``n_lights``, each once, and whose ``normal_window`` is a window at all
    (odd, from 3: :func:`core.session.values.is_normal_window`; whether estimate fits with it is estimate's)."""
    if not isinstance(d, dict) or not isinstance(d.get("lights"), list):
        raise InvalidSession(path, "must be an object with a 'lights' list")
    excluded = d.get("excluded", [])
    if not isinstance(excluded, list):
        raise InvalidSession(path, "'excluded' must be a list of candidate lights")
    for light in d["lights"] + excluded:
        if not isinstance(light, int) or isinstance(light, bool) or not 0 <= light < n_lights:
            raise InvalidSession(path, f"names light {light!r}, not a candidate of this rig")
    for key in ("lights", "excluded"):      # estimate merged [0, 0, 5] into two lights without a word
        twice = sorted({x for x in d.get(key, []) if d[key].count(x) > 1})
        if twice:
            raise InvalidSession(path, f"'{key}' lists light {twice[0]} more than once")
    w = d.get("normal_window", 5)      # another tool's 17 reads (info refused it); estimate says it fits up to 15
    if not is_normal_window(w, recorded=True):
        raise InvalidSession(path, NOT_A_WINDOW.format(w))
    return d


def publish_selection(root: Path, selection: dict[str, Any],
                      draw: Callable[[Path], None] | None = None) -> None:
    """Write ``selection`` as ``root/selection.json`` and, with ``draw`` (it writes the pictures into the folder
    it is given), ``root/selection/`` beside it, as one change: a reader, an error or a stop sees the old
    selection and its pictures or the new ones.  Without ``draw`` (the window's selection) an old
    ``selection/`` that holds only our pictures goes too; one holding anything else is left alone."""
    folder = root / "selection"
    if draw is not None:
        check_pictures_folder(folder)
    elif not _only_pictures(folder):       # the window's, beside a folder of the user's: the JSON alone
        atomic.write_json(root / "selection.json", selection)
        return
    publish_pair(folder, root / "selection.json", selection, draw or (lambda stage: None), PENDING)
    if draw is None:
        with contextlib.suppress(OSError):
            folder.rmdir()          # the window draws no pictures: no empty folder of them


def publish_pair(folder: Path, target: Path, data: Any, draw: Callable[[Path], None], pending: str, *,
                 undefined_as_null: bool = False) -> None:
    """``draw(stage)`` writes a new ``folder`` into a hidden stage beside it; the stage then replaces ``folder``
    and ``data`` (JSON, staged in it as ``pending``) becomes ``target``, by the three renames of the module
    docstring: a reader, an error or a stop sees the old pair or the new one."""
    try:
        stage = atomic.make_temp_dir(f".tmp-{folder.name}-", folder.parent)
    except OSError as e:       # a read-only disk: name what was to be written, not the hidden stage
        raise InvalidInput(f"{folder}: cannot write it ({e.strerror or e})") from None
    try:
        try:
            draw(stage)
            atomic.write_json(stage / pending, data, undefined_as_null=undefined_as_null)
        except OSError as e:        # a full disk names the file asked for, not the hidden stage's
            raise _named_outside(e, stage, folder, {pending: target}) from None
        with stops_deferred():
            try:
                _swap(stage, folder, target, pending)
            except OSError as e:    # named the hidden '.old-' path it was to go to
                problem = atomic.mount_problem(folder, f"a new {folder.name}/") or e.strerror or str(e)
                raise InvalidInput(f"{folder}: cannot put the new {folder.name}/ in place ({problem})") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _named_outside(e: OSError, stage: Path, folder: Path, renamed: dict[str, Path]) -> OSError:
    """``e`` naming, for a file of ``stage``, the file of ``folder`` it was to become (``renamed`` by name: the
    pending JSON becomes its target); ``e`` itself for any other file."""
    if not e.filename or not Path(str(e.filename)).is_relative_to(stage):
        return e
    inside = Path(str(e.filename)).relative_to(stage)
    return OSError(e.errno, e.strerror, str(renamed.get(str(inside), folder / inside)))


def check_pictures_folder(folder: Path) -> None:
    """InvalidInput when a new selection cannot replace ``folder`` (``selection/``) as a whole: a link (the
    pictures would not go where it points), or anything in it but :data:`PICTURES` (a user's file, never deleted)."""
    if folder.is_symlink() or (os.path.lexists(folder) and not folder.is_dir()):
        raise InvalidInput(f"{folder}: is {'a symbolic link' if folder.is_symlink() else atomic.path_kind(folder)}; "
                           f"a new selection replaces the folder of its pictures as a whole: remove it")
    if problem := atomic.mount_problem(folder, "a new selection's pictures"):
        raise InvalidInput(f"{folder}: {problem}")
    if not _only_pictures(folder):
        other = sorted(p.name for p in folder.iterdir() if not _ours(p.name))
        raise InvalidInput(f"{folder / other[0]}: is not a picture of 'reflectscan select', and a new selection "
                           f"replaces {folder.name}/ as a whole: move it out of the folder")


def _only_pictures(folder: Path) -> bool:
    """True when ``folder`` is missing, or a real folder holding only what a selection writes there."""
    if not os.path.lexists(folder):
        return True
    return folder.is_dir() and not folder.is_symlink() and all(_ours(p.name) for p in folder.iterdir())


def _ours(name: str) -> bool:
    """A name a selection writes in ``selection/``: a picture, the pending JSON, a crashed write's ``.tmp-``."""
    return name in PICTURES or name == PENDING or name.startswith(atomic.TMP_PREFIX)


def _swap(stage: Path, folder: Path, target: Path, pending: str) -> None:
    """The three renames (module docstring); an error puts the old folder back and leaves the old JSON."""
    old = folder.with_name(f".old-{folder.name}-{os.getpid()}")
    moved = False
    try:
        if os.path.lexists(folder):
            os.replace(folder, old)
            moved = True
        os.replace(stage, folder)
    except OSError:
        if moved and not os.path.lexists(folder):
            os.replace(old, folder)
        raise
    os.replace(folder / pending, target)
    if moved:
        shutil.rmtree(old, ignore_errors=True)


def finish_pending(root: Path) -> list[Path]:
    """Complete the publications a SIGKILL stopped after their second rename: ``selection/``'s :data:`PENDING`
    becomes ``selection.json``, and in each results folder (a plain folder of ``root``) ``residuals/``'s
    ``.pending-residuals.json`` becomes ``residuals.json`` (a kill there left new maps beside the old summary, for
    good).  Returns the files completed (call with the lock held; the old folder aside, ``.old-NAME-PID``, and a
    stage the kill left are :func:`core.session.lock.clean_stale`'s)."""
    folders = [root, *(p for p in sorted(root.iterdir()) if not p.name.startswith(".") and p.is_dir()
                       and not p.is_symlink())]
    done = []
    for folder in folders:
        for name, (pending, target) in PAIRS.items():
            path = folder / name / pending
            if (folder == root) == (name == "selection") and not (folder / name).is_symlink() and path.is_file() \
                    and not path.is_symlink():
                os.replace(path, folder / target)
                done.append(path)
    return done

"""Results folders: one estimation's maps, written as a whole and put in place atomically.

Everything goes into a hidden sibling folder (``.tmp-NAME-*``) that is renamed
into place at the end, so an error or Ctrl-C never leaves partial files and an
older folder of the same name is replaced only by a complete one.
Layout: ``docs/session_format.md``.
"""

from __future__ import annotations

import os
import shutil
import unicodedata
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput, InvalidSession
from core.session import atomic, images, jsonio, swap
from core.session.folder import RGB
from core.session.lock import clean_stale
from core.session.pngcodes import read_png_codes

#: longest results folder name (UTF-8 bytes): its hidden siblings add up to 22 bytes, file names take 255
MAX_NAME_BYTES = 200
#: folder names a results folder may not take
RESERVED = {"textures", "ground_truth", "cache", "selection"}
#: file names the session format gives files of its own: a results folder of such a name took the place of the
#: file for good (``estimate --results selection.json`` before any selection: select and info refused the session)
SESSION_FILES = {"session.json", "selection.json", "range.exr"}
PREVIEWS = ("albedo.png", "specular.png", "roughness.png", "status.png")
#: preview colours of the specular status codes 0-4 (RGB, 8 bit)
STATUS_COLOURS = np.array([[0, 0, 0], [40, 200, 60], [240, 200, 40], [240, 120, 30], [200, 30, 30]], np.uint8)


def check_results_name(name: str) -> str:
    """A results folder name: one plain path component, not a reserved folder."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name or name.startswith(".")
            or name in RESERVED | SESSION_FILES):
        raise InvalidInput(f"results folder name {name!r} is not allowed: give one plain folder name "
                           f"(not starting with '.', not one of {', '.join(sorted(RESERVED | SESSION_FILES))})",
                           param="results")
    size = len(name.encode("utf-8", "surrogateescape"))
    if size > MAX_NAME_BYTES:   # .tmp-NAME-XXXXXXXX and .old-NAME-PID must fit in a file name too
        raise InvalidInput(f"results folder name {name[:40]!r}... is too long ({size} bytes): give at most "
                           f"{MAX_NAME_BYTES}", param="results")
    return name


def check_results_target(root: Path, name: str, keep: Sequence[Path] = ()) -> Path:
    """The results folder ``root / name``, checked before any work: a valid name, no file in the way, and
    none of ``keep`` (the session's range and textures: manifest paths may lead into any folder) inside it,
    and no file an estimation did not write (a user's notes, an export), since publishing replaces the folder
    as a whole."""
    target = root / check_results_name(name)
    problem = atomic.portable_problem(name) or _case_twin(root, name)
    if problem:
        raise InvalidInput(f"results folder name {name!r} {problem}: the session is a folder labs copy between "
                           f"systems; choose another name", param="results")
    if target.is_symlink():     # published over, the link went hidden as .old-NAME-PID, for good
        raise InvalidInput(f"{target}: is a symbolic link; new results replace the folder as a whole, so they "
                           f"would not go where it points: remove the link, or choose another results folder "
                           f"(--results NAME)", param="results")
    if problem := atomic.mount_problem(target, "new results"):    # they were refused at the rename, hours in
        raise InvalidInput(f"{target}: {problem}", param="results")
    if target.exists() and not target.is_dir():
        raise InvalidInput(f"{target}: cannot write the results folder: a file of that name is in the way "
                           f"(move it, or choose another results folder name)")
    inside = [p for p in keep if target.is_dir() and p.resolve().is_relative_to(target.resolve())]
    if inside:
        raise InvalidInput(f"{target}: holds {inside[0]}, an image the session's manifest lists; results written "
                           f"there would replace it: choose another results folder (--results NAME)")
    _refuse_foreign(target)
    return target


def _case_twin(root: Path, name: str) -> str | None:
    """Why ``name`` clashes with a folder of ``root`` that differs from it only in letter case or Unicode form
    (one folder on Windows and macOS: ``Results`` beside ``results``), or None."""
    def same(a: str) -> str:
        return unicodedata.normalize("NFC", a).casefold()

    twins = sorted(p.name for p in root.iterdir() if p.name != name and same(p.name) == same(name)) \
        if root.is_dir() else []
    return f"differs from {twins[0]!r} only in letter case or Unicode form (one folder on Windows and macOS)" \
        if twins else None


#: what :func:`write_results` writes into a results folder (``preview/`` holds :data:`PREVIEWS`), and
#: the ``residuals`` command beside them (``core.relight.residuals``: ``residuals/``, ``residuals.json``)
WRITTEN = {"albedo.exr", "specular.exr", "roughness.exr", "specular_status.png", "completed_geometry.png",
           "estimation.json", "preview", "residuals", "residuals.json"}


def _refuse_foreign(target: Path) -> None:
    """InvalidInput naming the first file in ``target`` (or its ``preview/``) that an estimation did not write:
    publishing replaces the folder as a whole, and deleted a user's notes or an export put there."""
    if not target.is_dir():
        return
    for folder, allowed in ((target, WRITTEN), (target / "preview", set(PREVIEWS))):
        if not folder.is_dir() or folder.is_symlink():
            continue
        foreign = sorted(p.name for p in folder.iterdir() if p.name not in allowed and not p.name.startswith("."))
        if foreign:
            raise InvalidInput(f"{folder / foreign[0]}: is not a file of the estimation, and new results replace "
                               f"{target.name}/ as a whole; move it, or choose another results folder "
                               f"(--results NAME)", param="results")


def make_temp(root: Path, name: str) -> Path:
    """The hidden sibling folder results are written into (checks the session is writable).

    Call it holding the session's writer lock: it first clears what crashed
    writers left (:func:`core.session.lock.clean_stale`).
    """
    try:
        clean_stale(root)
        return atomic.make_temp_dir(f".tmp-{name}-", root)
    except OSError as e:
        raise InvalidInput(f"{root}: cannot write the results folder here ({e.strerror or e})") from None


def publish(tmp: Path, final: Path) -> Path:
    """Rename ``tmp`` to ``final``, replacing an older results folder; a Ctrl-C, SIGTERM or SIGHUP between the
    two renames waits for them (it left no ``final`` and the old results hidden as ``.old-NAME-PID``)."""
    old = None
    with swap.stops_deferred():
        try:
            if final.exists():
                old = final.with_name(f".old-{final.name}-{os.getpid()}")
                os.replace(final, old)
            os.replace(tmp, final)
        except OSError as e:
            if old is not None and not final.exists():
                os.replace(old, final)
            raise InvalidInput(f"{final}: cannot put the results in place ({e.strerror or e})") from None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return final


def preview(img: np.ndarray, valid: np.ndarray, scale: float) -> np.ndarray:
    """8-bit preview (gamma 1/2.2) of a linear map divided by ``scale``; black off the surface."""
    a = np.nan_to_num(np.asarray(img, np.float64) / scale)
    a = np.clip(a, 0.0, 1.0) ** (1 / 2.2)
    out = np.round(255 * a).astype(np.uint8)
    out[~valid] = 0
    return out


#: codes of ``completed_geometry.png``
GEOMETRY_NONE, GEOMETRY_SCANNED, GEOMETRY_COMPLETED = 0, 1, 2
#: the code maps of a results folder and how many codes each has (0 .. n - 1)
CODE_MAPS = {"specular_status.png": len(STATUS_COLOURS), "completed_geometry.png": GEOMETRY_COMPLETED + 1}


def read_codes(path: Path, width: int, height: int) -> np.ndarray | None:
    """(H, W) uint8 codes of a results folder's code map (:data:`CODE_MAPS`); None when there is no file.

    Raises
    ------
    InvalidSession naming a file that is not one 8-bit channel of ``width`` x ``height`` codes
    0 .. n - 1 (``docs/session_format.md``, "What is in the folder"), in any lossless PNG form of one
    channel (1, 2 or 4 bits, a palette whose indices are the codes: :func:`core.session.pngcodes.read_png_codes`).
    """
    if not os.path.lexists(path):
        return None
    spec = images.image_header(path)
    if (spec.width, spec.height) != (width, height):
        raise InvalidSession(path, f"is {spec.width} x {spec.height}, the session {width} x {height}")
    codes = read_png_codes(path, images.read_uint8(path))
    n = CODE_MAPS.get(path.name, 256)
    if codes.max(initial=0) >= n:
        bad = int(np.count_nonzero(codes >= n))
        raise InvalidSession(path, f"holds code {int(codes.max())} at {bad} pixel(s); its codes are 0 to {n - 1}")
    return codes


def read_summary(folder: Path) -> dict[str, Any] | None:
    """A results folder's ``estimation.json`` as a dict, or None when it has none.

    Read as strictly as the manifest (:mod:`core.session.jsonio`: no NaN, no duplicate keys, no
    absurd numbers or nesting, no FIFO); the keys the product reads back (``method``, ``lights``,
    ``thresholds``, ``normal_window``, ``inputs``: :mod:`core.session.provenance`) must have their types.

    Raises
    ------
    InvalidSession naming the file.
    """
    p = Path(folder) / "estimation.json"
    if not os.path.lexists(p):
        return None
    d = jsonio.load(p, "estimation summary")
    if not isinstance(d, dict):
        raise InvalidSession(p, "must hold a JSON object")
    kinds = {"method": (str, "a string"), "lights": (list, "a list of candidate lights"),
             "thresholds": (dict, "an object"), "normal_window": (int, "an integer"), "inputs": (dict, "an object")}
    for key, (kind, what) in kinds.items():
        v = d.get(key)
        if v is not None and (not isinstance(v, kind) or isinstance(v, bool)):
            raise InvalidSession(p, f"'{key}' must be {what}, got {v!r}")
    return d


def write_results(folder: Path, albedo: np.ndarray, ks: np.ndarray, sigma: np.ndarray, status: np.ndarray,
               summary: dict[str, Any], valid: np.ndarray, completed: np.ndarray | None = None) -> None:
    """Write the maps, ``estimation.json`` and previews into the (new, empty) ``folder``.

    albedo, ks : (H, W, 3); sigma : (H, W) radians; status : (H, W) codes 0-4; valid : (H, W) bool;
    completed : optional (H, W) bool, pixels whose albedo relied on completed geometry
    (``completed_geometry.png``: 0 no surface, 1 scanned geometry only, 2 relied on completed).
    An OSError (a full disk) names the file in the results folder ``folder`` becomes, not in ``folder``.
    """
    try:
        _write_results(folder, albedo, ks, sigma, status, summary, valid, completed)
    except OSError as e:
        name = folder.name[len(atomic.TMP_PREFIX):].rpartition("-")[0]
        if not (e.filename and folder.name.startswith(atomic.TMP_PREFIX) and name):
            raise
        inside = Path(str(e.filename)).relative_to(folder) if Path(str(e.filename)).is_relative_to(folder) else None
        if inside is None:
            raise
        raise OSError(e.errno, e.strerror, str(folder.parent / name / inside)) from None


def _write_results(folder: Path, albedo: np.ndarray, ks: np.ndarray, sigma: np.ndarray, status: np.ndarray,
                   summary: dict[str, Any], valid: np.ndarray, completed: np.ndarray | None) -> None:
    images.write_exr(folder / "albedo.exr", albedo, RGB)
    images.write_exr(folder / "specular.exr", ks, RGB)
    images.write_exr(folder / "roughness.exr", sigma, ("Y",))
    images.write_png(folder / "specular_status.png", status.astype(np.uint8))
    geo = np.where(valid, GEOMETRY_SCANNED, GEOMETRY_NONE).astype(np.uint8)
    if completed is not None:
        geo[completed & valid] = GEOMETRY_COMPLETED
    images.write_png(folder / "completed_geometry.png", geo)
    atomic.write_json(folder / "estimation.json", summary, undefined_as_null=True)
    prev = folder / "preview"
    prev.mkdir()
    images.write_png(prev / "albedo.png", preview(albedo, valid, 1.0))
    ks_scale = float(np.nanpercentile(ks, 99)) if np.isfinite(ks).any() else 1.0
    images.write_png(prev / "specular.png", preview(ks, valid, ks_scale if ks_scale > 0 else 1.0))
    images.write_png(prev / "roughness.png", preview(sigma, valid, 0.5))
    images.write_png(prev / "status.png", STATUS_COLOURS[np.clip(status, 0, 4)])


def absent_map(folder: str | Path, name: str = "albedo.exr") -> str:
    """Why the map ``name`` of a results ``folder`` did not read as a file, for a message naming ``folder``:
    ``no albedo.exr`` (also when the folder is missing), or that the folder is a file or a link to nothing,
    or the map a link to nothing or not a regular file."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        return "is a file, not a results folder"
    if not folder.exists():
        if folder.is_symlink():
            return "is a link that leads nowhere"
        other = jsonio.near_miss(folder)      # typed in one Unicode form, copied from macOS in the other
        return f"no {name}" if other is None else jsonio.missing("the folder", folder, "give its name as it is")
    return images.not_a_file(folder / name) or f"no {name}"


def read_together(maps: Any) -> Any:
    """``maps`` (a :class:`core.session.folder.Maps`) with its three maps read from one and the same folder.

    Readers hold no lock: an ``estimate`` that publishes new results (a rename of a whole folder) between two
    of the reads made ``render`` shade with one estimation's albedo and another's lobe.  InvalidInput naming the
    folder when it was replaced meanwhile."""
    before = _identity(maps.folder)
    _ = maps.albedo, maps.specular, maps.roughness
    if _identity(maps.folder) != before:
        raise InvalidInput(f"{maps.folder}: was replaced while it was read (an estimation finished meanwhile): "
                           f"its maps could be a mix of two estimations; run again")
    return maps


def _identity(folder: Path) -> tuple[int, int] | None:
    """(device, inode) of ``folder``, None when it is missing: publishing results renames a new folder in."""
    try:
        st = os.stat(folder)
    except OSError:
        return None
    return st.st_dev, st.st_ino

"""What a results folder rests on: digests of the range, the textures and the rig it was estimated from.

The estimation records them in ``estimation.json`` (``inputs``, :func:`inputs_record`); every reader
of results checks them against the session as it is now (:func:`check_inputs`, :func:`require_inputs`):
another range or rig means the maps are of other geometry (refused), another set of textures that they
are stale (said, not refused), no record that they are not checked.  Digests are SHA-256 of the files'
bytes, cached by file identity (device, inode, size, mtime_ns, ctime_ns), so a viewer re-checks for nothing.
An estimation also checks that its inputs did not change while it read them (:func:`input_stamps`).
``docs/session_format.md``, "estimation.json".
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput, InvalidSession, ResultsMismatch
from core.session import images
from core.session.folder import Session
from core.session.results import read_summary

#: the key of ``estimation.json`` that holds the record
KEY = "inputs"
#: files' digests by (real path, device, inode, size, mtime_ns, ctime_ns); cleared past :data:`CACHE_SIZE`.  The
#: ctime: a file rewritten in place with its size and mtime kept (``cp -p``, a tool setting mtimes, a clock set
#: back) kept its old digest for good in a long-lived window; the kernel sets ctime on every write, and no tool can
_cache: dict[tuple[str, int, int, int, int, int], str] = {}
_cache_lock = threading.Lock()
CACHE_SIZE = 4096


def file_digest(path: str | Path) -> str:
    """SHA-256 (hex) of the bytes of the regular file ``path``, cached by its identity and mtime_ns.

    Raises
    ------
    InvalidSession naming ``path`` when it is missing, unreadable or not a regular file (a FIFO is not opened).
    """
    path = Path(path)
    try:
        real = os.path.realpath(path)
        st = os.stat(real)
        if not stat.S_ISREG(st.st_mode):
            raise InvalidSession(path, "is not a regular file")
        key = (real, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
        with _cache_lock:
            hit = _cache.get(key)
        if hit is not None:
            return hit
        with open(real, "rb") as f:
            digest = hashlib.file_digest(f, "sha256").hexdigest()
            after = os.fstat(f.fileno())
    except OSError as e:
        raise InvalidSession(path, f"cannot be read ({e.strerror or e})") from None
    if _stamp(after) == _stamp(st):   # not written to while read
        with _cache_lock:
            if len(_cache) >= CACHE_SIZE:
                _cache.clear()
            _cache[key] = digest
    return digest


def _stamp(st: os.stat_result) -> tuple[int, int, int, int, int]:
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def input_stamps(session: Session, lights: list[int]) -> dict[Path, tuple[int, int, int, int, int] | None]:
    """The identity (device, inode, size, mtime_ns, ctime_ns; None when it does not stat) of the range and the
    textures of ``lights``, taken before an estimation digests and reads them (:func:`check_unchanged`)."""
    files = [session.path_of(session.manifest["range"])] + [f for x in lights if (f := _texture_file(session, x))]
    stamps: dict[Path, tuple[int, int, int, int, int] | None] = {}
    for f in files:
        try:
            stamps[f] = _stamp(os.stat(f))
        except OSError:
            stamps[f] = None
    return stamps


def check_unchanged(stamps: dict[Path, tuple[int, int, int, int, int] | None], what: str = "the estimation") -> None:
    """InvalidInput naming the first file of ``stamps`` (:func:`input_stamps`) that changed since: another program
    wrote it while ``what`` read it (the digests recorded would not be of the pixels used)."""
    for f, before in stamps.items():
        try:
            now: tuple[int, int, int, int, int] | None = _stamp(os.stat(f))
        except OSError:
            now = None
        if now != before and not _same_bytes(f, before, now):
            raise InvalidInput(f"{f}: changed while {what} read it (another program wrote or replaced it "
                               f"meanwhile); nothing was written: run it again")


def _same_bytes(f: Path, before: tuple[int, int, int, int, int] | None,
                now: tuple[int, int, int, int, int] | None) -> bool:
    """Whether ``f``, whose stamp changed in its ctime alone (a hard link made or removed, a backup tool's
    ``chmod`` or extended attribute: the kernel sets ctime for each), still holds the bytes digested under
    ``before`` (:func:`inputs_record` digests each input right after its stamp).  A new inode, size or mtime, or
    a digest not taken at ``before``, is a change."""
    if before is None or now is None or before[:4] != now[:4]:
        return False
    with _cache_lock:
        then = _cache.get((os.path.realpath(f), *before))
    try:
        return then is not None and file_digest(f) == then
    except InvalidSession:
        return False


def rig_values(session: Session) -> dict[str, Any]:
    """What of the rig the estimation reads, resolved: every column's head angle (degrees), the camera, the
    candidates (mm), the light intensity and the sensor's full scale, with the image's width and height."""
    rig = session.rig
    return {"column_angles_deg": [round(float(a) % 360.0, 9) for a in rig.column_angles_deg],   # read modulo 360
            "camera_head_mm": [float(x) for x in rig.camera_head],
            "lights_head_mm": [[float(x) for x in p] for p in rig.lights_head],
            "light_intensity": float(rig.light_intensity), "sensor_full_scale": float(rig.full_scale),
            "width": int(session.width), "height": int(session.height)}


def rig_digest(session: Session) -> str:
    """SHA-256 (hex) of the canonical JSON (sorted keys, no spaces) of :func:`rig_values`.

    So a manifest rewritten (another order, spacing, ``0`` written ``0.0``, the column angles as a list
    instead of ``{start, step}``, the rig renamed, a key the estimation does not read) is the same rig.
    """
    text = json.dumps(rig_values(session), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _texture_file(session: Session, light: int) -> Path | None:
    entry = next((e for e in session.manifest.get("textures", []) if int(e["light"]) == int(light)), None)
    return None if entry is None else session.path_of(entry["file"])


def inputs_record(session: Session, lights: list[int]) -> dict[str, Any]:
    """The ``inputs`` object of ``estimation.json`` for an estimation of ``session`` from ``lights``.

    ``range_sha256``, ``rig_sha256`` and ``textures`` ([{light, sha256}], each light used) are SHA-256
    hex digests (:func:`file_digest`, :func:`rig_digest`); ``captured`` the session's lights then.  Two textures of
    the same bytes (one copied for another light) are refused naming the second, unless uniform (all dark or all
    saturated, as two lights may give alike).
    """
    textures: list[dict[str, Any]] = []
    by_digest: dict[str, tuple[int, Path]] = {}
    for light in sorted(int(x) for x in lights):
        path = _texture_file(session, light)
        if path is None:
            raise InvalidSession(session.root / "session.json", f"light {light} has no captured texture")
        textures.append({"light": light, "sha256": (digest := file_digest(path))})
        if (twin := by_digest.setdefault(digest, (light, path))) != (light, path) and not _uniform(path):
            raise InvalidSession(path, f"holds the bytes of {twin[1]} (light {twin[0]}'s texture) exactly: a copy of "
                                       f"it, not a capture of light {light}")
    return {"range_sha256": file_digest(session.path_of(session.manifest["range"])),
            "rig_sha256": rig_digest(session), "textures": textures, "captured": list(session.lights)}


def _uniform(path: Path) -> bool:
    """Whether the texture at ``path`` holds one value on every valid pixel (all dark, all saturated: two lights
    may give such a picture alike, which the estimate's own checks name); read only for a pair of equal digests."""
    pixels = images.read_channels(path, ("R", "G", "B"))
    finite = pixels[np.isfinite(pixels)]
    return finite.size == 0 or bool(finite.min() == finite.max())


@dataclass(frozen=True)
class InputsCheck:
    """How a results folder's recorded inputs compare with its session now.

    file : the folder's ``estimation.json``; recorded : it holds a record (else nothing is checked).
    differs : what of the geometry differs (``range.exr``, ``the rig``): the maps are of other geometry.
    recaptured, removed, added : lights whose texture differs, is gone, or was captured since.
    """

    file: Path
    recorded: bool
    differs: tuple[str, ...] = ()
    recaptured: tuple[int, ...] = ()
    removed: tuple[int, ...] = ()
    added: tuple[int, ...] = ()

    @property
    def other_geometry(self) -> bool:
        return bool(self.differs)

    @property
    def stale(self) -> bool:
        return not self.differs and bool(self.recaptured or self.removed or self.added)

    @property
    def state(self) -> str:
        """``not checked``, ``other geometry``, ``stale`` or ``current``."""
        if not self.recorded:
            return "not checked"
        return "other geometry" if self.differs else "stale" if self.stale else "current"

    def message(self) -> str:
        """One sentence naming :attr:`file`: what differs and what to do ("" when current)."""
        problem = self.problem()
        return f"{self.file}: {problem}" if problem else ""

    def problem(self) -> str:
        """:meth:`message` without the file's name."""
        folder = self.file.parent
        again = f"estimate again ('reflectscan estimate {folder.parent}"
        again += "')" if folder.name == "results" else f" --results {folder.name}')"
        if self.differs:
            what = " and ".join(self.differs)
            return (f"these maps are of other geometry: {what} "
                    f"{'differ' if len(self.differs) > 1 else 'differs'} from the one they were estimated on "
                    f"(results copied from another session, or made before a new scan); they are not used: {again}")
        if self.stale:
            parts = [f"{_lights(v)} {w}" for v, w in ((self.recaptured, "re-captured"), (self.removed, "removed"),
                                                      (self.added, "captured")) if v]
            return (f"these maps are stale: {', '.join(parts)} since they were estimated; they still "
                    f"fit the geometry; to use the textures as they are now, {again}")
        if not self.recorded:
            return "not checked (it records no inputs: an older version or another tool wrote it)"
        return ""


def _lights(v: tuple[int, ...]) -> str:
    return f"light{'s' if len(v) > 1 else ''} {', '.join(map(str, v))}"


def _record(d: dict[str, Any], path: Path) -> dict[str, Any] | None:
    """The ``inputs`` record of a summary, its types checked; None without one."""
    rec = d.get(KEY)
    if rec is None:
        return None

    def hexdigest(v: Any) -> bool:
        return isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)

    def light(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0

    ok = (isinstance(rec, dict) and hexdigest(rec.get("range_sha256")) and hexdigest(rec.get("rig_sha256"))
          and isinstance(rec.get("textures"), list)
          and all(isinstance(t, dict) and light(t.get("light")) and hexdigest(t.get("sha256")) for t in rec["textures"])
          and isinstance(rec.get("captured", []), list) and all(light(x) for x in rec.get("captured", [])))
    if not ok:
        raise InvalidSession(path, f"'{KEY}' must be an object with range_sha256 and rig_sha256 (SHA-256 hex "
                                   f"digests), textures ([{{\"light\": int, \"sha256\": hex}}]) and captured (lights)")
    return rec


def check_inputs(session: Session, results: str = "results") -> InputsCheck:
    """Compare the inputs ``results/estimation.json`` records with ``session``'s files now.

    Reads (and hashes, :func:`file_digest`) the range, then the textures the record names, unless the
    geometry already differs.  Call it off a window's GUI thread.

    Raises
    ------
    InvalidSession naming ``estimation.json`` (not strict JSON, a bad record) or a file that cannot be read.
    """
    folder = session.root / results
    path = folder / "estimation.json"
    d = read_summary(folder) if folder.is_dir() else None
    rec = None if d is None else _record(d, path)
    if rec is None:
        return InputsCheck(path, False)
    differs = []
    if rec["range_sha256"] != file_digest(session.path_of(session.manifest["range"])):
        differs.append(Path(session.manifest["range"]).name)
    if rec["rig_sha256"] != rig_digest(session):
        differs.append("the rig (session.json)")
    if differs:
        return InputsCheck(path, True, tuple(differs))
    recaptured, removed = [], []
    for t in rec["textures"]:
        file = _texture_file(session, t["light"])
        if file is None:
            removed.append(t["light"])
        elif file_digest(file) != t["sha256"]:
            recaptured.append(t["light"])
    captured = set(rec.get("captured", [t["light"] for t in rec["textures"]]))
    added = sorted(set(session.lights) - captured - {t["light"] for t in rec["textures"]})
    return InputsCheck(path, True, (), tuple(sorted(recaptured)), tuple(sorted(removed)), tuple(added))


def require_inputs(session: Session, results: str = "results") -> InputsCheck:
    """:func:`check_inputs`, refusing maps of other geometry: what every reader of maps calls first.

    Returns the check (stale maps are the caller's to say); raises :class:`ResultsMismatch` (an
    InvalidSession naming ``estimation.json``, :meth:`InputsCheck.message`) when the range or the rig differs,
    but first the InvalidSession of a range that does not read (it, not the maps, is then what to mend).
    """
    check = check_inputs(session, results)
    if check.other_geometry:
        _ = session.valid
        raise ResultsMismatch(check.file, check.problem())
    return check

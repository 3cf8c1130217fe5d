"""Scan session folders, version 1: reading, validating and writing.

The folder layout is a public contract (``docs/session_format.md``).  Reading checks the manifest and the image
headers at once and the pixel data when it is loaded; every problem is an :class:`InvalidSession` naming the file.
Every write is atomic, and rewriting the manifest keeps unknown keys (and another program's change, refused).
"""

from __future__ import annotations

import itertools
import os
import posixpath
from functools import cached_property
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from core.errors import InvalidRig, InvalidSession
from core.session import capture, edits, identity, images, jsonio, swap
from core.session.consistency import check_lights_outside, check_range_in_view
from core.session.rig import Rig
from core.session.values import check_estimated, check_map, check_radiance

FORMAT = "reflectscan.session"
VERSION = 1
MANIFEST = "session.json"
RANGE_CHANNELS = ("X", "Y", "Z")
RGB = ("R", "G", "B")
#: largest image side and pixel count a manifest may declare (the CLI makes at most 8192 x 8192)
MAX_SIDE = 65536
MAX_PIXELS = 8192 * 8192
#: range coordinates farther than this from the origin (mm) are refused: no scanner reaches 100 m
MAX_COORD_MM = 1e5
#: a range whose points span less than this (mm) is no object a scanner head can measure
MIN_EXTENT_MM = 2.0
RESULT_MAPS = {"albedo": ("albedo.exr", RGB), "specular": ("specular.exr", RGB),
               "roughness": ("roughness.exr", ("Y",))}
MAP_FILES = {f for f, _ in RESULT_MAPS.values()}   # a texture entry naming one of a results folder's is refused


def texture_name(light: int) -> str:
    """Manifest path of the texture taken under candidate ``light``."""
    return f"textures/light_{int(light):02d}.exr"


class Session:
    """One scan session folder.

    Attributes
    ----------
    root : the folder.
    manifest : the parsed ``session.json`` (unknown keys included).
    width, height : image size W, H in pixels.
    rig : the head this session was taken with.
    """

    def __init__(self, root: Path, manifest: dict[str, Any], rig: Rig):
        self.root = root
        self.manifest = manifest
        self.width = int(manifest["width"])
        self.height = int(manifest["height"])
        self.rig = rig
        self._textures: dict[int, np.ndarray] = {}
        self._saved: str | None = None        # the manifest on disk, as last read or written (core.session.edits)

    # ------------------------------------------------------------ creation
    @classmethod
    def create(cls, root: str | Path, rig: Rig, width: int, height: int,
               object_info: dict[str, Any] | None = None, **extra: Any) -> Session:
        """Start a new session folder (manifest without range or textures yet); ``rig`` must have ``width``
        columns.  Existing files in ``root`` are left alone; an existing manifest is replaced."""
        if rig.width != width:
            raise InvalidRig(f"rig has {rig.width} columns but the session is {width} wide")
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        manifest: dict[str, Any] = {
            "format": FORMAT, "version": VERSION, "units": "mm",
            "width": int(width), "height": int(height), "rig": rig.to_dict(),
            "range": "range.exr", "textures": [],
        }
        if object_info is not None:
            manifest["object"] = object_info
        manifest.update(extra)
        s = cls(root, manifest, rig)
        capture.forget(root)        # a record of the session replaced: its texture is no capture of this one
        s.save_manifest()
        return s

    def save_manifest(self) -> None:
        """Rewrite ``session.json`` atomically, keeping every unknown key, unless another program changed it."""
        self.manifest["rig"] = {**self.manifest.get("rig", {}), **self.rig.to_dict()}
        self._saved = edits.save(self.root / MANIFEST, self.manifest, self._saved)

    def write_range(self, points: np.ndarray) -> None:
        """Write ``range.exr``: (H, W, 3) float mm, NaN where invalid."""
        self._check_shape(points, 3, "range")
        images.write_exr(self.root / self.manifest.get("range", "range.exr"), points, RANGE_CHANNELS)
        self.__dict__.pop("points", None)
        self.__dict__.pop("valid", None)

    def add_texture(self, light: int, image: np.ndarray) -> Path:
        """Write the texture of candidate ``light`` and record it in the manifest at once.

        Parameters
        ----------
        image : (H, W, 3) float, linear RGB, NaN where invalid.

        Returns
        -------
        The written file.
        """
        self.rig.check_light(light)
        self._check_shape(image, 3, f"texture of light {light}")
        rel = self._texture_file(int(light))
        # a stop between the two writes waits; a kill there is completed by the next writer (core.session.capture)
        with swap.stops_deferred(), capture.announced(self.root, int(light), rel) as seal:
            images.write_exr(self.root / rel, image, RGB, before_rename=seal)
            entries = [e for e in self.manifest["textures"] if int(e["light"]) != int(light)]
            entries.append({"light": int(light), "file": rel})
            entries.sort(key=lambda e: int(e["light"]))
            self.manifest["textures"] = entries
            self.save_manifest()
        self._textures.pop(int(light), None)
        return self.root / rel

    def _texture_file(self, light: int) -> str:
        """Where a new texture of ``light`` goes: ``textures/light_NN.exr``, else ``light_NN-1.exr``, ``-2``, ...:
        the first that is the file listed for ``light`` itself, or that no other light lists and no unlisted
        file holds (manifest names are free: another lab's light 32 may be ``textures/light_08.exr``)."""
        own = {posixpath.normpath(e["file"]) for e in self.manifest["textures"] if int(e["light"]) == light}
        others = {posixpath.normpath(e["file"]) for e in self.manifest["textures"] if int(e["light"]) != light}
        stem = texture_name(light)[:-len(".exr")]
        for i in itertools.count():
            rel = f"{stem}-{i}.exr" if i else f"{stem}.exr"
            if rel in own or (rel not in others and not os.path.lexists(self.root / rel)):
                return rel
        raise AssertionError("unreachable")

    def _check_shape(self, a: np.ndarray, c: int, what: str) -> None:
        if a.shape != (self.height, self.width, c):
            raise ValueError(f"{what} must be {(self.height, self.width, c)}, got {a.shape}")

    # ------------------------------------------------------------- reading
    @classmethod
    def open(cls, root: str | Path) -> Session:
        """Open and validate a session folder (manifest and image headers).

        Raises InvalidSession naming the file and what is wrong.
        """
        root = Path(root)
        if "\x00" in str(root):
            raise InvalidSession(repr(str(root)), "folder path holds a NUL character")
        if not root.is_dir():
            gone = "does not exist" if jsonio.near_miss(root) is None else \
                jsonio.missing("the folder", root, "give its name as it is", gone="does not exist")
            raise InvalidSession(root, gone if not root.exists() and not root.is_symlink() else
                                 "is a file, not a session folder" if root.is_file() else "is not a folder")
        mpath = root / MANIFEST
        if not mpath.exists():
            other = "manifest is missing: this is not a scan session folder" if jsonio.near_miss(mpath) is None \
                else jsonio.missing("manifest", mpath, f"rename it {MANIFEST}")
            raise InvalidSession(mpath, "is a link that leads nowhere (a loop, a missing target)" if mpath.is_symlink()
                                 else other)
        manifest = jsonio.load(mpath, "manifest")
        _check_manifest(mpath, manifest)
        try:
            rig = Rig.from_dict(manifest.get("rig"), manifest["width"], source="rig")
        except InvalidRig as e:
            raise InvalidSession(mpath, str(e)) from None
        s = cls(root, manifest, rig)
        s._saved = edits.canonical(manifest)
        s._validate_entries()
        return s

    def _validate_entries(self) -> None:
        mpath = self.root / MANIFEST
        rng = self.manifest.get("range")
        if not isinstance(rng, str):
            raise InvalidSession(mpath, "'range' must name the range image")
        if not os.path.lexists(self.path_of(rng)) and not self.manifest.get("textures"):
            raise InvalidSession(self.path_of(rng), "range image is missing: the acquisition stopped before the "
                                                    "range revolution ended (complete it with 'reflectscan "
                                                    "scan --resume')")
        images.check_header(self.path_of(rng), RANGE_CHANNELS, self.width, self.height)
        textures = self.manifest.get("textures", [])
        if not isinstance(textures, list):
            raise InvalidSession(mpath, "'textures' must be a list")
        seen: set[int] = set()
        files: dict[tuple[object, ...], tuple[int, str]] = {}   # by device and inode: a link is the same file
        for i, e in enumerate(textures):
            if (not isinstance(e, dict) or not isinstance(e.get("light"), int) or isinstance(e["light"], bool)
                    or not isinstance(e.get("file"), str)):
                raise InvalidSession(mpath, f"textures[{i}] must be {{\"light\": int, \"file\": str}}")
            light = e["light"]
            if not 0 <= light < self.rig.n_lights:
                raise InvalidSession(mpath, f"textures[{i}] names light {light}, "
                                            f"outside the rig's candidates 0..{self.rig.n_lights - 1}")
            if light in seen:
                raise InvalidSession(mpath, f"light {light} has more than one texture entry")
            path = self.path_of(e["file"])          # normalised: "./a.exr" and "a.exr" are one file
            if (twice := files.get(key := identity.identity(path))) is not None:
                raise InvalidSession(mpath, identity.listed_twice(e["file"], light, twice))
            seen.add(light)
            files[key] = (light, e["file"])
            if path.name in MAP_FILES and path.parent.parent == self.root and path.parent.name in self.result_folders():
                raise InvalidSession(mpath, f"textures[{i}] names {e['file']!r}, a parameter map of the results "
                                            f"folder {path.parent.name}/, not a captured texture")
            images.check_header(path, RGB, self.width, self.height)

    def path_of(self, rel: str) -> Path:
        """Resolve a manifest path, refusing absolute paths and any that leave the folder."""
        mpath = self.root / MANIFEST
        if "\x00" in rel:
            raise InvalidSession(mpath, f"path {rel!r} holds a NUL character")
        norm = posixpath.normpath(rel.replace("\\", "/"))
        p = PurePosixPath(norm)
        if p.is_absolute() or rel.startswith(("/", "\\")) or (len(rel) > 1 and rel[1] == ":"):
            raise InvalidSession(mpath, f"path {rel!r} is absolute; manifest paths must be relative to the "
                                        f"session folder")
        if not rel.strip() or norm in (".", "") or p.parts[0] == "..":
            raise InvalidSession(mpath, f"path {rel!r} leaves the session folder" if norm.startswith("..")
                                 else f"path {rel!r} names no file")
        try:
            full = (self.root / Path(*p.parts)).resolve()
        except (RuntimeError, OSError):     # a symbolic link loop (RuntimeError before Python 3.13)
            raise InvalidSession(self.root / Path(*p.parts), "is a symbolic link that loops back on itself") from None
        if not full.is_relative_to(self.root.resolve()):
            raise InvalidSession(mpath, f"path {rel!r} leads outside the session folder")
        if problem := jsonio.link_dotdot(self.root, rel, full):
            raise InvalidSession(mpath, problem)
        return self.root / Path(*p.parts)

    @cached_property
    def points(self) -> np.ndarray:
        """(H, W, 3) float32, mm, world frame; NaN where no surface was measured."""
        path = self.path_of(self.manifest["range"])
        pts = images.read_channels(path, RANGE_CHANNELS, (self.width, self.height))
        nan = np.isnan(pts)
        if np.any(nan.any(-1) != nan.all(-1)):
            raise InvalidSession(path, "some pixels have NaN in only some of X, Y, Z" + images.lossy_hint(path))
        if np.any(np.isinf(pts)):
            raise InvalidSession(path, "holds infinite coordinates")
        ok = ~nan[..., 0]
        if not ok.any():
            raise InvalidSession(path, "holds no valid range pixel (every pixel is NaN: no surface was measured)")
        if np.abs(pts[ok]).max() > MAX_COORD_MM:
            raise InvalidSession(path, f"holds coordinates beyond {MAX_COORD_MM:g} mm: not millimetres of a scan")
        extent = float(np.ptp(pts[ok], axis=0).max())
        if extent <= 1e-6 * max(1.0, float(np.abs(pts[ok]).max())):
            raise InvalidSession(path, "every measured point is at the same place (an all-zero or constant range)")
        if extent < MIN_EXTENT_MM:
            raise InvalidSession(path, f"the measured points span only {extent:.3g} mm: not a scan in millimetres")
        check_range_in_view(path, pts, ok, self.rig)
        check_lights_outside(self.root / MANIFEST, pts, ok, self.rig, self.lights)
        return pts

    @cached_property
    def valid(self) -> np.ndarray:
        """(H, W) bool: pixels with a measured surface point."""
        return ~np.isnan(self.points[..., 0])

    @property
    def lights(self) -> list[int]:
        """Candidate indices with a captured texture, ascending."""
        return sorted(int(e["light"]) for e in self.manifest.get("textures", []))

    def texture(self, light: int) -> np.ndarray:
        """(H, W, 3) float32 linear RGB of candidate ``light``; NaN where invalid.

        Raises
        ------
        InvalidSession if not captured or if its NaN pattern disagrees with the range.
        """
        light = int(light)
        if light not in self._textures:
            entry = next((e for e in self.manifest["textures"] if int(e["light"]) == light), None)
            if entry is None:
                raise InvalidSession(self.root / MANIFEST, f"light {light} has no captured texture")
            path = self.path_of(entry["file"])
            img = images.read_channels(path, RGB, (self.width, self.height))
            nan = np.isnan(img)
            if np.any(nan.any(-1) != nan.all(-1)):
                raise InvalidSession(path, "some pixels have NaN in only some of R, G, B" + images.lossy_hint(path))
            check_radiance(path, img, nan, self.rig.full_scale)
            if np.any(nan[..., 0] == self.valid):
                n_bad = int(np.count_nonzero(nan[..., 0] == self.valid))
                raise InvalidSession(path, f"NaN pattern disagrees with range.exr at {n_bad} pixel(s) "
                                           "(invalid pixels must be NaN in every image, and only those)"
                                           + images.lossy_hint(path))
            self._textures[light] = img
        return self._textures[light]

    def validate_pixels(self) -> None:
        """Load every image once, so that every pixel-level problem is raised now (one texture held at a time:
        all of them were, 48 GB for 60 lights of 8192 x 8192)."""
        _ = self.valid
        for light in self.lights:
            self.texture(light)
            self._textures.pop(light, None)

    # ------------------------------------------------------------- results
    def selection(self) -> dict[str, Any] | None:
        """The parsed ``selection.json``, or None when no selection was made."""
        p = self.root / "selection.json"
        if not os.path.lexists(p):
            return None
        return swap.check_selection(p, jsonio.load(p, "selection file"), self.rig.n_lights)

    def write_selection(self, selection: dict[str, Any], draw: Any = None) -> None:
        swap.publish_selection(self.root, selection, draw)

    def maps(self, folder: str = "results") -> Maps:
        """Lazily loaded parameter maps in ``folder`` (``results``, ``ground_truth``, ...)."""
        return Maps(self, folder)

    def result_folders(self) -> list[str]:
        """Sub-folders holding at least one parameter map (hidden ones, a writer's temporaries, left out)."""
        return sorted(p.name for p in self.root.iterdir()
                      if p.is_dir() and not p.name.startswith(".")
                      and any((p / f).is_file() for f, _ in RESULT_MAPS.values()))


class Maps:
    """Parameter maps of one folder, each read on first use.

    ``albedo`` and ``specular`` are (H, W, 3) float32, ``roughness`` (H, W) float32 radians; None when the file is
    absent (and InvalidSession naming the folder when it is there but no file: a FIFO, a link to nothing).
    """

    def __init__(self, session: Session, folder: str):
        self.session = session
        self.folder = session.root / folder
        self._cache: dict[str, np.ndarray | None] = {}

    def exists(self) -> bool:
        return any((self.folder / f).is_file() for f, _ in RESULT_MAPS.values())

    def _get(self, key: str) -> np.ndarray | None:
        if key not in self._cache:
            fname, channels = RESULT_MAPS[key]
            p = self.folder / fname
            if not p.is_file():
                if problem := images.not_a_file(p):   # a FIFO or a dead link as specular.exr rendered matte
                    raise InvalidSession(self.folder, problem)
                self._cache[key] = None
            else:
                images.check_header(p, channels, self.session.width, self.session.height)
                a = images.read_channels(p, channels, (self.session.width, self.session.height))
                check_map(p, key, a)
                if key == "albedo":
                    check_estimated(p, a, self.session.valid)
                self._cache[key] = a[..., 0] if len(channels) == 1 else a
        return self._cache[key]

    @property
    def albedo(self) -> np.ndarray | None:
        return self._get("albedo")

    @property
    def specular(self) -> np.ndarray | None:
        return self._get("specular")

    @property
    def roughness(self) -> np.ndarray | None:
        return self._get("roughness")

    def write(self, albedo: np.ndarray | None = None, specular: np.ndarray | None = None,
              roughness: np.ndarray | None = None) -> None:
        """Write the given maps atomically (shapes as the attributes)."""
        for key, arr in (("albedo", albedo), ("specular", specular), ("roughness", roughness)):
            if arr is None:
                continue
            fname, channels = RESULT_MAPS[key]
            images.write_exr(self.folder / fname, arr, channels)
            self._cache.pop(key, None)


def _check_manifest(mpath: Path, manifest: Any) -> None:
    """The manifest's top-level keys: format, version, units and a sane image size."""
    if not isinstance(manifest, dict):
        raise InvalidSession(mpath, "must hold a JSON object")
    if manifest.get("format") != FORMAT:
        raise InvalidSession(mpath, f"format is {manifest.get('format')!r}, expected {FORMAT!r}")
    version = manifest.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
        raise InvalidSession(mpath, f"version {version!r} is not supported (this reader reads {VERSION})")
    if manifest.get("units", "mm") != "mm":
        raise InvalidSession(mpath, f"units {manifest.get('units')!r} are not supported (only 'mm')")
    for key in ("width", "height"):
        v = manifest.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise InvalidSession(mpath, f"'{key}' must be a positive integer, got {v!r}")
        if v > MAX_SIDE:
            raise InvalidSession(mpath, f"'{key}' {v} is larger than {MAX_SIDE} pixels")
    if manifest["width"] * manifest["height"] > MAX_PIXELS:
        raise InvalidSession(mpath, f"{manifest['width']} x {manifest['height']} pixels: more than the 8192 x 8192 "
                                    f"({MAX_PIXELS} pixels) a session may have (every command holds several)")
    if "object" in manifest and not isinstance(manifest["object"], (dict, str)):
        raise InvalidSession(mpath, "'object' must be a JSON object")

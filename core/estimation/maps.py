"""The maps a viewer shows for a results folder, read from its files, with their display ranges.

Every map is an (H, W) float or (H, W, 3) RGB array in the cylindrical image grid (row 0 the
highest, column ``k`` the head at ``phi_k``), NaN where it has no value.  :func:`result_maps` reads
``albedo`` and ``Ks`` (RGB, ``albedo.exr``, ``specular.exr``), ``sigma`` (radians,
``roughness.exr``), ``status`` (codes 0-4, ``specular_status.png``) and the :func:`residual_maps`:
``residual light NN`` (mean over RGB of captured - predicted, signed, value units, from
``residuals/light_NN.exr``), ``residual RMS`` (over lights and channels) and ``completed geometry``
(1 scanned geometry only, 2 relied on completed geometry, ``completed_geometry.png``).
:func:`albedo_difference`: ``sum_RGB |A - B|`` (the paper's Fig. 11).
docs/gui.md, "Estimation, parameter maps and the pixel inspector".
"""

from __future__ import annotations

import re
from collections.abc import Generator, Mapping
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.progress import Progress
from core.session import RGB, Session, images
from core.session.provenance import InputsCheck, check_inputs, require_inputs
from core.session.results import STATUS_COLOURS, absent_map, read_codes

#: names of the maps :func:`result_maps` reads from the contract's files
BASE_MAPS = ("albedo", "Ks", "sigma", "status")
#: the estimation's ``Progress.partial`` keys and the map names they show as
PARTIAL_NAMES = {"albedo": "albedo", "specular": "Ks", "roughness": "sigma", "status": "status"}
#: the map of ``completed_geometry.png``: 1 the albedo rests on scanned geometry only, 2 it relied on
#: completed geometry (NaN: no surface)
COMPLETED_MAP = "completed geometry"
#: the specular status codes 0-4 and their preview colours (RGB, 8 bit)
STATUS_NAMES = ("no surface", "estimated", "window", "row scan", "not estimated")
__all__ = ["BASE_MAPS", "COMPLETED_MAP", "PARTIAL_NAMES", "STATUS_COLOURS", "STATUS_NAMES", "albedo_difference",
           "checked_maps_job", "display_range", "maps_job", "partial_maps", "residual_files", "residual_maps",
           "result_maps", "value_at"]
RESIDUAL_FILE = re.compile(r"light_(\d+)\.exr$")


def result_maps(session: Session, results: str = "results") -> dict[str, np.ndarray]:
    """Every map of ``session / results`` that is on disk (see the module doc); {} when none is.

    Raises
    ------
    InvalidSession naming a file of the wrong size, channels or content; ResultsMismatch when the maps are of
    other geometry (:func:`core.session.provenance.require_inputs`).
    """
    require_inputs(session, results)
    m = session.maps(results)
    out: dict[str, np.ndarray] = {}
    for name, arr in (("albedo", m.albedo), ("Ks", m.specular), ("sigma", m.roughness)):
        if arr is not None:
            out[name] = np.asarray(arr, np.float32)
    status = _codes(session, m.folder / "specular_status.png")
    if status is not None:
        out["status"] = status.astype(np.float32)
    geometry = _codes(session, m.folder / "completed_geometry.png")
    if geometry is not None:
        out[COMPLETED_MAP] = np.where(geometry == 0, np.nan, geometry).astype(np.float32)
    out.update(residual_maps(session, results))
    return out


def maps_job(session: Session, results: str = "results",
             difference: tuple[str, str] | None = None) -> Generator[Progress, None, dict[str, np.ndarray]]:
    """Job: :func:`result_maps` of ``results``, with the albedo difference of the folders ``difference``
    (named ``difference A - B``) when given.  Raises as they do."""
    yield Progress("reading maps", 0, 2)
    maps = result_maps(session, results)
    yield Progress("reading maps", 1, 2)
    if difference is not None:
        a, b = difference
        maps[f"difference {a} - {b}"] = albedo_difference(session, a, b)
    yield Progress("reading maps", 2, 2)
    return maps


def checked_maps_job(session: Session, results: str = "results", difference: tuple[str, str] | None = None
                     ) -> Generator[Progress, None, tuple[dict[str, np.ndarray], InputsCheck]]:
    """Job: :func:`maps_job` (which refuses maps of other geometry) and how the maps' recorded inputs compare
    with the session now (:func:`core.session.provenance.check_inputs`: are they stale?)."""
    maps = yield from maps_job(session, results, difference)
    return maps, check_inputs(session, results)


def _codes(session: Session, path: Path) -> np.ndarray | None:
    """(H, W) uint8 codes of a code map of the session (:func:`core.session.results.read_codes`), None when
    there is no such file; InvalidSession naming a file with other channels, depth, size or codes."""
    return read_codes(path, session.width, session.height)


def residual_files(session: Session, results: str = "results") -> dict[int, Path]:
    """{light: ``residuals/light_NN.exr``} of a results folder, by light."""
    folder = session.root / results / "residuals"
    if not folder.is_dir():
        return {}
    found = {int(mt.group(1)): p for p in folder.iterdir() if (mt := RESIDUAL_FILE.match(p.name))}
    return dict(sorted(found.items()))


def residual_maps(session: Session, results: str = "results") -> dict[str, np.ndarray]:
    """``residual light NN`` (mean over RGB, signed) for each residual file and ``residual RMS``."""
    files = residual_files(session, results)
    if not files:
        return {}
    out: dict[str, np.ndarray] = {}
    sq = np.zeros((session.height, session.width))
    n = np.zeros((session.height, session.width))
    for light, p in files.items():
        images.check_header(p, RGB, session.width, session.height)
        r = images.read_channels(p, RGB).astype(np.float64)
        out[f"residual light {light:02d}"] = r.mean(-1).astype(np.float32)
        ok = np.isfinite(r).all(-1)
        sq[ok] += np.square(r[ok]).mean(-1)
        n[ok] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        out["residual RMS"] = np.where(n > 0, np.sqrt(sq / n), np.nan).astype(np.float32)
    return out


def albedo_difference(session: Session, a: str, b: str) -> np.ndarray:
    """(H, W) float32 ``sum_RGB |albedo_a - albedo_b|`` (Fig. 11); NaN where either has no estimate.

    Raises
    ------
    InvalidInput naming the folder without an ``albedo.exr``; ResultsMismatch for maps of other geometry.
    """
    maps = []
    for name in (a, b):
        require_inputs(session, name)
        alb = session.maps(name).albedo
        if alb is None:
            raise InvalidInput(f"{session.root / name}: {absent_map(session.root / name)} (run the estimation first)")
        maps.append(np.asarray(alb, np.float64))
    return np.abs(maps[0] - maps[1]).sum(axis=-1).astype(np.float32)


def partial_maps(partial: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The estimation's ``Progress.partial`` maps under the names of :func:`result_maps` (float32)."""
    return {PARTIAL_NAMES[k]: np.asarray(v, np.float32) for k, v in partial.items() if k in PARTIAL_NAMES}


def display_range(name: str, img: np.ndarray) -> tuple[float, float]:
    """Default colour-bar range of a map: fixed for status, 0 .. 1 for albedo, else the 1st-99th percentile.

    Signed maps (residuals) get a range symmetric about 0.
    """
    if name == "status":
        return 0.0, 4.0
    if name == COMPLETED_MAP:
        return 1.0, 2.0
    v = np.asarray(img, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 0.0, 1.0
    if name == "albedo":
        return 0.0, max(1.0, float(np.percentile(v, 99.5)))
    if name.startswith("residual light"):
        m = float(np.percentile(np.abs(v), 99)) or 1.0
        return -m, m
    lo, hi = float(np.percentile(v, 1)), float(np.percentile(v, 99))
    if name in ("Ks", "sigma", "residual RMS") or name.startswith(("diffuse", "specular", "difference")):
        lo = 0.0
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def value_at(img: np.ndarray, h: int, k: int) -> tuple[float, ...]:
    """The value (one per channel) of a map at row ``h``, column ``k``."""
    v = np.asarray(img)[int(h), int(k)]
    return tuple(float(x) for x in np.atleast_1d(v))

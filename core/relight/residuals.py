"""Re-render residuals: every captured texture predicted from the maps, and what is left.

Texture ``l``'s column ``k`` was lit from ``R(phi_k) p_l`` and seen from ``R(phi_k) c``; the
prediction (:func:`predict_texture`) uses the relighting model under exactly those positions: the
direct term per pixel with its own column's light, camera and cast shadows, and the interreflected
``G`` solved at ``angle_samples`` head angles and interpolated periodically in angle (``>= W``:
one solve per column).  Residual = captured - predicted, (H, W, 3) per light; ``rmse`` and
``relative = rmse / sqrt(mean(captured^2))`` over surface pixels with an estimate, and again over
*interior* pixels (four patches share the pixel: no silhouettes or board ends).
docs/relighting_export.md, "Residuals".
"""

from __future__ import annotations

import re
from collections.abc import Generator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput
from core.progress import Progress
from core.relight.relighter import Relighter
from core.session import RGB, Rig, Session, atomic, images, rotation_y, swap
from core.session.lock import SessionLock, clean_stale

#: head angles at which the interreflection is solved by default (at most W)
DEFAULT_ANGLE_SAMPLES = 32
#: sub-folder of the results folder holding the residual maps
FOLDER = "residuals"


def _vertex_columns(relighter: Relighter) -> np.ndarray:
    return relighter.mesh.pixel_of_vertex % relighter.mesh.shape[1]


def indirect_per_column(relighter: Relighter, rig: Rig, light: int, angle_samples: int | None = None,
                        *, tol: float = 1e-4) -> np.ndarray:
    """Interreflected irradiance G at every vertex, the light where it was for the vertex's column.

    Parameters
    ----------
    angle_samples : head angles solved (evenly over the turn, starting at the
        first column); None for :data:`DEFAULT_ANGLE_SAMPLES`, capped at W.
        With W or more, the columns' own angles are used.

    Returns
    -------
    (V, 3) float64, contract irradiance units.
    """
    w = rig.width
    a = min(int(angle_samples or DEFAULT_ANGLE_SAMPLES), w)
    col = _vertex_columns(relighter)
    p_head = rig.lights_head[int(light)]
    if a >= w:
        pos = rig.light_world(light)                                       # (W, 3)
        h = np.stack([relighter.irradiance(p) for p in pos], axis=1)       # (V, W)
        g = relighter.indirect(h, tol=tol, sides=_side_irradiance(relighter, pos))   # (V, W, 3)
        return g[np.arange(col.shape[0]), col]
    a0 = float(rig.column_angles_deg[0])
    angles = a0 + np.arange(a) * 360.0 / a
    pos = rotation_y(np.deg2rad(angles)) @ p_head                          # (A, 3)
    h = np.stack([relighter.irradiance(p) for p in pos], axis=1)           # (V, A)
    g = relighter.indirect(h, tol=tol, sides=_side_irradiance(relighter, pos))   # (V, A, 3)
    t = ((rig.column_angles_deg[col] - a0) % 360.0) / (360.0 / a)
    i0 = np.floor(t).astype(np.int64) % a
    i1 = (i0 + 1) % a
    f = (t - np.floor(t))[:, None]
    v = np.arange(col.shape[0])
    return (1.0 - f) * g[v, i0] + f * g[v, i1]


def _side_irradiance(relighter: Relighter, pos: np.ndarray) -> np.ndarray:
    """(C, A): the completed back sides' direct irradiance from each of the light positions (A, 3)."""
    return np.stack([relighter.side_irradiance(p) for p in pos], axis=1)


def predict_texture(relighter: Relighter, rig: Rig, light: int, *, interreflection: bool = True,
                    angle_samples: int | None = None) -> np.ndarray:
    """The texture of candidate ``light`` as the maps predict it.

    Returns
    -------
    (H, W, 3) float64 linear values; NaN where there is no range vertex.
    """
    col = _vertex_columns(relighter)
    lpos = rig.light_world(light)[col]
    eye = rig.camera_world()[col]
    val = relighter.shade(lpos, eye, interreflection=False)
    if interreflection:
        g = indirect_per_column(relighter, rig, light, angle_samples)
        val = val + relighter.rho / np.pi * g
    h, w = relighter.mesh.shape
    out = np.full((h * w, 3), np.nan)
    out[relighter.mesh.pixel_of_vertex] = val
    return out.reshape(h, w, 3)


@dataclass
class LightResidual:
    """Residual of one captured texture.

    Attributes
    ----------
    light : candidate index.
    residual : (H, W, 3) float32 captured - predicted; NaN where not compared.
    rmse, relative : see the module docstring.
    mean_abs : mean |residual| over compared pixels and channels.
    pixels : number of compared pixels.
    interior_rmse, interior_relative, interior_pixels : the same over the
        compared pixels with a full range-mesh neighbourhood (NaN, 0 when not given).
    """

    light: int
    residual: np.ndarray
    rmse: float
    relative: float
    mean_abs: float
    pixels: int
    interior_rmse: float = float("nan")
    interior_relative: float = float("nan")
    interior_pixels: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"light": self.light, "rmse": self.rmse, "relative_rmse": self.relative,
                "mean_abs": self.mean_abs, "pixels": self.pixels,
                "interior_rmse": self.interior_rmse, "interior_relative_rmse": self.interior_relative,
                "interior_pixels": self.interior_pixels,
                "file": f"{FOLDER}/light_{self.light:02d}.exr"}


def _rmse(captured: np.ndarray, r: np.ndarray) -> tuple[float, float]:
    """RMSE of residuals ``r`` (n, 3) and its ratio to the RMS of ``captured`` (n, 3)."""
    if r.size == 0:
        return float("nan"), float("nan")
    rmse = float(np.sqrt(np.mean(r ** 2)))
    ref = float(np.sqrt(np.mean(captured.astype(np.float64) ** 2)))
    return rmse, rmse / ref if ref > 0 else float("inf")


def compare(captured: np.ndarray, predicted: np.ndarray, estimated: np.ndarray, light: int,
            interior: np.ndarray | None = None) -> LightResidual:
    """Residual of one texture over the ``estimated`` (H, W) pixels where both images are finite.

    ``interior`` : optional (H, W) bool, pixels with a full range-mesh neighbourhood.
    """
    ok = estimated & np.isfinite(captured).all(-1) & np.isfinite(predicted).all(-1)
    res = np.full(captured.shape, np.nan, np.float32)
    r = captured[ok].astype(np.float64) - predicted[ok]
    res[ok] = r
    n = int(ok.sum())
    if n == 0:
        return LightResidual(int(light), res, float("nan"), float("nan"), float("nan"), 0)
    rmse, rel = _rmse(captured[ok], r)
    out = LightResidual(int(light), res, rmse, rel, float(np.mean(np.abs(r))), n)
    if interior is not None:
        m = ok & interior
        out.interior_rmse, out.interior_relative = _rmse(captured[m], captured[m].astype(np.float64) - predicted[m])
        out.interior_pixels = int(m.sum())
    return out


@dataclass
class Residuals:
    """Residuals of every captured texture of a session."""

    results: str
    lights: list[LightResidual] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        rel = [x.relative for x in self.lights if x.pixels]
        inner = [x.interior_relative for x in self.lights if x.interior_pixels]
        return {"results": self.results, "model": "torrance-sparrow direct + diffuse radiosity interreflection",
                "lights": [x.to_json() for x in self.lights],
                "median_relative_rmse": float(np.median(rel)) if rel else None,
                "median_interior_relative_rmse": float(np.median(inner)) if inner else None}


def estimated_pixels(session: Session, results: str) -> np.ndarray:
    """(H, W) bool: surface pixels whose albedo is estimated (finite)."""
    alb = session.maps(results).albedo
    if alb is None:
        return np.zeros((session.height, session.width), bool)
    return session.valid & np.isfinite(alb).all(-1)


def session_residuals(session: Session, results: str = "results", lights: Sequence[int] | None = None, *,
                      relighter: Relighter | None = None, interreflection: bool = True,
                      angle_samples: int | None = None) -> Generator[Progress, None, Residuals]:
    """Job: predict and compare every captured texture (or ``lights``).

    Yields
    ------
    Progress("residuals", done, total).
    """
    lights = list(session.lights if lights is None else lights)
    residual_targets(session, results, lights)      # before the predictions: a refusal after them lost the work
    rl = relighter or Relighter.from_session(session, results)
    est = estimated_pixels(session, results)
    interior = _interior(rl)
    out = Residuals(results)
    yield Progress("residuals", 0, len(lights))
    for i, light in enumerate(lights):
        pred = predict_texture(rl, session.rig, light, interreflection=interreflection,
                               angle_samples=angle_samples)
        out.lights.append(compare(session.texture(light), pred, est, light, interior))
        yield Progress("residuals", i + 1, len(lights))
    return out


def _interior(relighter: Relighter) -> np.ndarray | None:
    """(H, W) bool: pixels shared by four patches of the range mesh (None if unknown)."""
    count = getattr(relighter.geometry, "pixel_patch_count", None)
    if count is None:
        mesh = relighter.mesh
        flat = np.zeros(mesh.shape[0] * mesh.shape[1], np.int64)
        np.add.at(flat, mesh.quad_pixels.ravel(), 1)
        count = flat.reshape(mesh.shape)
    return np.asarray(count) == 4


def residual_targets(session: Session, results: str, lights: Sequence[int]) -> list[Path]:
    """The files :func:`write_residuals` writes for ``lights`` (the maps, then ``residuals.json``), checked.

    Raises
    ------
    InvalidInput, before anything is predicted or written, when one of them is an image the manifest lists (its
    paths may lead anywhere inside the folder), ``residuals/`` leads out of the results folder (a symbolic link),
    or one cannot be written (a file where a folder goes, a folder where a file goes, a folder not writable).
    """
    folder = session.root / results
    out = folder / FOLDER
    if not _resolved(out).is_relative_to(folder.resolve()):   # a link to a user's folder: its light_NN.exr replaced
        raise InvalidInput(f"{out}: is a symbolic link out of {folder} (to {out.resolve()}); residuals are written "
                           f"only inside their results folder: remove the link")
    if problem := atomic.mount_problem(out, "new residuals"):
        raise InvalidInput(f"{out}: {problem}")
    other = sorted(p.name for p in out.iterdir() if not re.fullmatch(r"light_\d{2,}\.exr|\..*", p.name)) \
        if out.is_dir() and not out.is_symlink() else []
    if other:          # new maps replace the folder as a whole
        raise InvalidInput(f"{out / other[0]}: is not a residual map, and new residuals replace {FOLDER}/ as a "
                           f"whole: move it out of the folder")
    targets = [out / f"light_{int(x):02d}.exr" for x in lights]
    own = {session.path_of(rel).resolve() for rel in [session.manifest["range"]]
           + [e["file"] for e in session.manifest.get("textures", [])]}
    clash = next((p for p in targets if _resolved(p) in own), None) or next(   # the folder is replaced as a whole
        (p for p in sorted(own) if p.is_relative_to(_resolved(out))), None)
    if clash is not None:
        raise InvalidInput(f"{clash}: is an image the session's manifest lists; the residuals would be written "
                           f"over it: move it, or estimate into another results folder (--results NAME)")
    for path, is_folder in [(folder, True), (out, True), *((p, False) for p in targets),
                            (folder / "residuals.json", False)]:
        problem = atomic.write_problem(path, folder=is_folder)
        if problem is not None:
            raise InvalidInput(f"{path}: cannot write the residuals: {problem}")
    return targets + [folder / "residuals.json"]


def write_residuals(session: Session, res: Residuals) -> list[Path]:
    """Write ``<results>/residuals/light_NN.exr`` (R, G, B) and ``<results>/residuals.json``; InvalidInput before
    writing anything when one cannot be (:func:`residual_targets`)."""
    *targets, summary = residual_targets(session, res.results, [x.light for x in res.lights])

    def draw(stage: Path) -> None:
        for x, p in zip(res.lights, targets, strict=True):
            images.write_exr(stage / p.name, x.residual, RGB)

    # the maps and residuals.json change together (they were written one by one: a stop among them left new
    # maps beside old ones and the old summary)
    swap.publish_pair(targets[0].parent if targets else summary.parent / FOLDER, summary, res.to_json(), draw,
                      swap.PAIRS[FOLDER][0], undefined_as_null=True)
    return targets + [summary]


def residuals_job(session: Session, results: str, holder: str = "the window's residuals"
                  ) -> Generator[Progress, None, list[Path]]:
    """Job: :func:`session_residuals` and :func:`write_residuals` under the session's writer lock, held as
    ``holder`` (the window's took none, beside a running ``estimate`` of the folder); returns the files written."""
    with SessionLock(session.root, holder):
        clean_stale(session.root)         # a residuals run a SIGKILL stopped among its renames is completed
        res = yield from session_residuals(session, results)
        return write_residuals(session, res)


def _resolved(path: Path) -> Path:
    """``path`` with its links followed, or InvalidInput naming it when a link loops (``residuals/`` a link to
    itself raised RuntimeError, a traceback, after every light was predicted)."""
    try:
        return path.resolve()
    except (RuntimeError, OSError):      # a symbolic link loop (RuntimeError before Python 3.13)
        raise InvalidInput(f"{path}: is a symbolic link that loops back on itself; remove it") from None

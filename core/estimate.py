"""The whole reflectance estimation of a session, as one job.

Stages (each yields :class:`core.progress.Progress` and is timed):

1. ``classification``: P_diff / P_spec / P_none of every captured pixel (:mod:`core.classify`).
2. ``form factors``: patch-to-patch, cached in the session folder
   (:class:`core.geometry.SessionGeometry`); skipped by ``conventional``.
3. ``diffuse``: per-pixel albedo (:mod:`core.diffuse`).
4. ``specular residuals``: for P_spec observations, ``S = value - diffuse``
   with the diffuse prediction ``(I / d^2)(rho / pi) cos theta_i`` plus
   ``(rho / pi) G``, G the irradiance gathered from the rest of the object
   under that texture's light (a radiosity solve with the estimated albedo,
   every patch lit from its own columns' light position).
5. ``specular fit``: Ks and sigma per pixel (:func:`core.specular.fit_specular`).
6. ``interpolation``: window, then row scan (:func:`core.interpolation.fill_specular`).
   Then, ``specular_passes`` times (default 1, beyond the paper): the
   specular lobe that Ks and sigma predict is subtracted from every P_diff
   observation and stages 3-6 run again.  "Diffuse only" (theta > th1 = 20
   degrees) is not free of specular light for a broad lobe (sigma = 0.25
   rad = 14 degrees leaves exp(-(20/14)^2 / 2) = 38 % of the peak at 20
   degrees); the albedo then comes out ~2 % high on glossy pixels, and the
   specular residual, a small difference of two large numbers, ~10 % low.
7. ``writing``: ``results/`` as a whole, atomically (a hidden sibling folder renamed into place at
   the end: an error or Ctrl-C never leaves partial files), under the session's writer lock.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from collections.abc import Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core import atomic, imageio, radiosity
from core.classify import Classification, classify
from core.diffuse import (COMBINES, METHODS, SRC_CONVENTIONAL, SRC_PATCH, DiffuseResult, estimate_diffuse,
                          light_geometry)
from core.errors import InvalidInput
from core.geometry import SessionGeometry
from core.interpolation import fill_specular
from core.measurability import TH1_DEG, TH2_DEG
from core.progress import Progress
from core.selection import check_normal_window
from core.session import RGB, Session
from core.specular import fit_specular
from core.writelock import SessionLock, clean_stale

#: folder names a results folder may not take
RESERVED = {"textures", "ground_truth", "cache", "selection"}
PREVIEWS = ("albedo.png", "specular.png", "roughness.png", "status.png")


@dataclass
class Estimation:
    """What :func:`estimate_job` computed and wrote.

    Attributes
    ----------
    folder : the written results folder.
    albedo, specular : (H, W, 3) float64; roughness (H, W) float64 radians.
    status : (H, W) uint8 specular status codes of the contract.
    summary : the content of ``estimation.json``.
    diffuse : the diffuse stage's full result.
    """

    folder: Path
    albedo: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    status: np.ndarray
    summary: dict[str, Any]
    diffuse: DiffuseResult | None = field(default=None, repr=False)


def check_results_name(name: str) -> str:
    """A results folder name: one plain path component, not a reserved folder."""
    if (not name or name in (".", "..") or "/" in name or "\\" in name or name.startswith(".")
            or name in RESERVED):
        raise InvalidInput(f"results folder name (--results) {name!r} is not allowed: give one plain folder name "
                           f"(not starting with '.', not one of {', '.join(sorted(RESERVED))})")
    return name


def session_lights(session: Session) -> list[int]:
    """Lights to use: the selection's (each must be captured), else every captured texture."""
    sel = session.selection()
    captured = session.lights
    if sel is None:
        lights = captured
    else:
        lights = sorted({int(x) for x in sel["lights"]})
        missing = [x for x in lights if x not in captured]
        if missing:
            raise InvalidInput(f"{session.root / 'selection.json'}: light(s) {missing} selected but not captured "
                               f"(captured: {captured or 'none'}); capture them or edit the selection")
    if not lights:
        raise InvalidInput(f"{session.root}: no captured texture to estimate from")
    return lights


def selection_normal_window(session: Session) -> int:
    """The normal window the session's light selection used (``selection.json``), else METHOD.md's 5."""
    sel = session.selection()
    w = 5 if sel is None else sel.get("normal_window", 5)
    if not isinstance(w, int) or isinstance(w, bool):
        raise InvalidInput(f"{session.root / 'selection.json'}: normal_window must be an odd integer, got {w!r}")
    return w


class _Timer:
    def __init__(self) -> None:
        self.times: dict[str, float] = {}

    @contextlib.contextmanager
    def stage(self, name: str):
        t = time.perf_counter()
        try:
            yield
        finally:
            self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - t


def estimate_job(session: Session, method: str = "radiosity", results: str = "results", *,
                 th1_deg: float = TH1_DEG, th2_deg: float = TH2_DEG, combine: str = "brightest",
                 rays_per_patch: int | None = None, seed: int = 0, use_cache: bool = True, w: int = 5,
                 specular_passes: int = 1, fit_below_deg: float | None = None,
                 normal_window: int | None = None,
                 geometry: SessionGeometry | None = None) -> Generator[Progress, None, Estimation]:
    """Job: estimate albedo, Ks and sigma of a session and write ``results``.

    Parameters
    ----------
    session : an opened session.
    method : ``radiosity`` (the paper), ``conventional`` (no interreflection) or ``refined``.
    results : name of the results folder inside the session.
    th1_deg, th2_deg : classification thresholds.
    combine : which diffuse observation a patch uses (:mod:`core.diffuse`).
    rays_per_patch, seed, use_cache : form factors (:class:`SessionGeometry`).
    w : interpolation window (pixels).
    specular_passes : re-estimations of the albedo with the fitted specular lobe
        removed from the diffuse observations (0: the paper's single pass).
    fit_below_deg : the Torrance-Sparrow fit of a pixel that has at least two
        strong-specular observations (theta < th2) also uses its other
        observations with theta below this angle (default th1: every one that
        is not diffuse-only), which pins sigma down far better than two
        nearby highlights; ``th2_deg`` gives the paper's fit.
    normal_window : window of the quadratic normal fit (pixels, odd); default
        the one the light selection used (``selection.json``'s
        ``normal_window``), else 5, so that the captured pixels are
        classified with the normals their lights were chosen by.
    geometry : reuse an existing :class:`SessionGeometry` (its settings win).

    Raises
    ------
    InvalidInput / InvalidSession for bad input, before anything is written.
    """
    if method not in METHODS:
        raise InvalidInput(f"unknown method {method!r}: use one of {', '.join(METHODS)}")
    if combine not in COMBINES:
        raise InvalidInput(f"unknown combine {combine!r}: use one of {', '.join(COMBINES)}")
    if fit_below_deg is not None and not (th2_deg <= fit_below_deg <= th1_deg):
        raise InvalidInput(f"fit_below_deg (--fit-below) {fit_below_deg:g} must lie between th2 ({th2_deg:g}) and th1 ({th1_deg:g})")
    check_results_name(results)
    target = session.root / results
    if target.exists() and not target.is_dir():
        raise InvalidInput(f"{target}: cannot write the results folder: a file of that name is in the way "
                           f"(move it, or pick another name with --results)")
    t_start = time.perf_counter()
    timer = _Timer()
    lights = session_lights(session)
    kw = {} if rays_per_patch is None else {"rays_per_patch": rays_per_patch}
    if normal_window is None:
        normal_window = selection_normal_window(session)
    check_normal_window(normal_window, auto=False)
    geom = geometry or SessionGeometry(session, seed=seed, use_cache=use_cache, normal_window=normal_window, **kw)
    lock, tmp = _make_temp(session.root, results)
    try:
        with timer.stage("classification"):
            textures = np.stack([session.texture(light) for light in lights])
            cls = yield from classify(geom, lights, textures, th1_deg, th2_deg)
            fit_mask = cls.fit_observations(th1_deg if fit_below_deg is None else fit_below_deg)
            n_strong = cls.specular.reshape(len(lights), -1)[:, np.flatnonzero(geom.valid)].sum(axis=0)
        F = None
        if method != "conventional":
            with timer.stage("form factors"):
                F = yield from geom.form_factors_job()
        diffuse_tex = textures
        reuse: dict = {}   # per-light geometry and shadow rays, shared by the passes
        for p in range(int(specular_passes) + 1):
            with timer.stage("diffuse"):
                diff = yield from estimate_diffuse(geom, cls, diffuse_tex, F, method, combine=combine, reuse=reuse)
            with timer.stage("specular residuals"):
                S, theta, d, cos_r, usable = _residuals(geom, cls, textures, diff, F, reuse.get("lg"), fit_mask)
                yield Progress("specular residuals", 1, 1)
            with timer.stage("specular fit"):
                ks_n, sig_n, ok_n = fit_specular(S, theta, d, cos_r, usable, geom.rig.light_intensity)
                ok_n &= n_strong >= 2          # status 1: seen strongly specular at least twice
                yield Progress("specular fit", 1, 1)
            with timer.stage("interpolation"):
                h, wd = geom.shape
                ks_img = np.full((h * wd, 3), np.nan)
                sig_img = np.full(h * wd, np.nan)
                est = np.zeros(h * wd, bool)
                idx = np.flatnonzero(geom.valid)
                ks_img[idx], sig_img[idx], est[idx] = ks_n, sig_n, ok_n
                ks, sigma, status = fill_specular(ks_img.reshape(h, wd, 3), sig_img.reshape(h, wd),
                                                  est.reshape(h, wd), geom.valid, w)
                yield Progress("interpolation", 1, 1)
            if p < specular_passes:
                with timer.stage("specular removal"):
                    diffuse_tex = textures - specular_prediction(geom, cls, ks, sigma)
        with timer.stage("writing"):
            albedo = diff.albedo
            summary = _summary(session, method, combine, lights, cls, diff, status, geom, F, timer,
                               th1_deg, th2_deg, w)
            summary["timings_s"]["total"] = round(time.perf_counter() - t_start, 4)
            summary["specular_fit_below_deg"] = float(th1_deg if fit_below_deg is None else fit_below_deg)
            if not np.isfinite(albedo[geom.valid]).any():
                raise InvalidInput(f"{session.root}: no pixel got an albedo from light(s) {lights}; nothing written")
            _write_folder(tmp, albedo, ks, sigma, status, summary, geom.valid)
            yield Progress("writing", 1, 2)
            final = _publish(tmp, session.root / results)
            tmp = None
            yield Progress("writing", 2, 2)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        lock.release()
        if geometry is None:
            geom.close()
    summary["timings_s"]["writing"] = round(timer.times["writing"], 4)
    summary.update(specular_passes=int(specular_passes), normal_window=int(geom.normal_window))
    return Estimation(final, albedo, ks, sigma, status, summary, diff)


def _make_temp(root: Path, results: str) -> tuple[SessionLock, Path]:
    """Lock the session, clear what crashed writers left, make the hidden folder the results go into."""
    lock = SessionLock(root, "estimation").acquire()
    try:
        clean_stale(root)
        return lock, atomic.make_temp_dir(f".tmp-{results}-", root)
    except OSError as e:
        lock.release()
        raise InvalidInput(f"{root}: cannot write the results folder here ({e.strerror or e})") from None


def _publish(tmp: Path, final: Path) -> Path:
    """Rename ``tmp`` to ``final``, replacing an older results folder."""
    old = None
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


def _residuals(geom: SessionGeometry, cls: Classification, textures: np.ndarray, diff: DiffuseResult, F,
               lgs: list | None = None, fit_mask: np.ndarray | None = None):
    """Specular residuals of every light for every surface pixel: S (k, n, 3), theta, d, cos_r, usable (k, n).

    ``fit_mask``: (k, H, W) observations to compute S for (default: P_spec).
    ``lgs``: the k lights' :class:`core.diffuse.LightGeometry` if already computed.  The
    interreflected part G of every light with a P_spec pixel comes from one radiosity
    solve with all those lights as right-hand sides, (P, k', 3).
    """
    idx = np.flatnonzero(geom.valid)
    k = textures.shape[0]
    n = idx.shape[0]
    rho_px = np.nan_to_num(diff.albedo.reshape(-1, 3)[idx])
    rho_patch = np.clip(np.nan_to_num(diff.patch_albedo), 0.0, 1.0)
    view = geom.rig.view_vectors(geom.points).reshape(-1, 3)[idx]
    nrm = geom.normals.reshape(-1, 3)[idx]
    cos_r = np.einsum("ij,ij->i", nrm, view)
    S = np.zeros((k, n, 3))
    theta = np.deg2rad(cls.theta_deg.reshape(k, -1)[:, idx].astype(np.float64))
    d = np.empty((k, n))
    usable = (cls.specular if fit_mask is None else fit_mask).reshape(k, -1)[:, idx]
    if lgs is None:
        lgs = [light_geometry(geom, light, cls.shadowed[i]) for i, light in enumerate(cls.lights)]
    spec = [i for i in range(k) if usable[i].any()]
    G = {}
    if F is not None and spec:
        h_patch = np.stack([geom.to_patches(lgs[i].h) for i in spec], axis=1)       # (P, k')
        B = radiosity.solve(F, rho_patch, irradiance=np.repeat(h_patch[..., None], 3, axis=2), tol=1e-4)
        gathered = radiosity.gather_irradiance(F, B)                                  # (P, k', 3)
        for c, i in enumerate(spec):
            G[i] = np.nan_to_num(geom.to_pixels(gathered[:, c])).reshape(-1, 3)[idx]
    for i in range(k):
        d[i] = lgs[i].d.ravel()[idx]
        if not usable[i].any():
            continue
        pred = rho_px / np.pi * lgs[i].h.ravel()[idx, None]
        if i in G:
            pred = pred + rho_px / np.pi * G[i]
        S[i] = textures[i].reshape(-1, 3)[idx] - pred
    return S, theta, d, np.repeat(cos_r[None], k, axis=0), usable


def specular_prediction(geom: SessionGeometry, cls: Classification, ks: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """The specular part of every P_diff observation that Ks and sigma predict.

    Parameters
    ----------
    ks : (H, W, 3) Ks; sigma : (H, W) radians (NaN: no prediction, 0 is used).

    Returns
    -------
    (k, H, W, 3) float64 ``(I / d^2) Ks / cos(theta_r) exp(-theta^2 / (2 sigma^2))`` on the
    P_diff pixels of each texture, 0 elsewhere.
    """
    k = len(cls.lights)
    out = np.zeros((k,) + geom.shape + (3,))
    view = geom.rig.view_vectors(geom.points)
    cos_r = np.einsum("hwi,hwi->hw", geom.normals, view)
    good = np.isfinite(ks).all(-1) & np.isfinite(sigma) & (sigma > 0) & (cos_r > 0)
    for i, light in enumerate(cls.lights):
        m = cls.diffuse[i] & good
        if not m.any():
            continue
        _, d = geom.rig.light_vectors(geom.points, light)
        th = np.deg2rad(cls.theta_deg[i][m].astype(np.float64))
        lobe = geom.rig.light_intensity / np.square(d[m]) / cos_r[m] * np.exp(-np.square(th) / (2.0 * np.square(sigma[m])))
        out[i][m] = ks[m] * lobe[:, None]
    return out


def _ratio(a: int, n: int) -> float:
    return round(a / n, 6) if n else 0.0


def _summary(session, method, combine, lights, cls, diff, status, geom, F, timer, th1, th2, w) -> dict[str, Any]:
    n = int(geom.valid.sum())
    src = diff.source[geom.valid]
    counts = {s: int(np.count_nonzero(status == code)) for s, code in
              (("estimated", 1), ("window", 2), ("row_scan", 3), ("not_estimated", 4))}
    out: dict[str, Any] = {
        "method": method,
        "combine": combine,
        "lights": lights,
        "thresholds": {"th1_deg": th1, "th2_deg": th2},
        "interpolation_window": w,
        "pixels": n,
        "coverage": {
            "diffuse_ratio": _ratio(int(np.count_nonzero(src != 0)), n),
            "albedo_from_patches_ratio": _ratio(int(np.count_nonzero(src == SRC_PATCH)), n),
            "albedo_conventional_fallback_ratio": _ratio(int(np.count_nonzero(src == SRC_CONVENTIONAL)), n),
            "specular_ratio": _ratio(counts["estimated"], n),
            "specular_filled_ratio": _ratio(counts["estimated"] + counts["window"] + counts["row_scan"], n),
        },
        "counts": {**cls.counts(), "specular_status": counts,
                   "albedo_not_estimated": int(np.count_nonzero(src == 0))},
        "timings_s": {k: round(v, 4) for k, v in timer.times.items()},
    }
    if F is not None:
        out["form_factors"] = {"patches": int(F.shape[0]), "entries": int(F.nnz),
                               "rays_per_patch": geom.rays_per_patch, "source": geom.form_factor_source,
                               "converted_entries": diff.entries}
    if method == "refined":
        out["refined_iterations"] = diff.iterations
    return out


def _preview(img: np.ndarray, valid: np.ndarray, scale: float) -> np.ndarray:
    """8-bit sRGB-like preview (gamma 1/2.2) of a linear map divided by ``scale``; black off the surface."""
    a = np.nan_to_num(np.asarray(img, np.float64) / scale)
    a = np.clip(a, 0.0, 1.0) ** (1 / 2.2)
    out = np.round(255 * a).astype(np.uint8)
    out[~valid] = 0
    return out


STATUS_COLOURS = np.array([[0, 0, 0], [40, 200, 60], [240, 200, 40], [240, 120, 30], [200, 30, 30]], np.uint8)


def _write_folder(folder: Path, albedo, ks, sigma, status, summary, valid) -> None:
    imageio.write_exr(folder / "albedo.exr", albedo, RGB)
    imageio.write_exr(folder / "specular.exr", ks, RGB)
    imageio.write_exr(folder / "roughness.exr", sigma, ("Y",))
    imageio.write_png(folder / "specular_status.png", status.astype(np.uint8))
    atomic.write_json(folder / "estimation.json", summary, undefined_as_null=True)
    prev = folder / "preview"
    prev.mkdir()
    imageio.write_png(prev / "albedo.png", _preview(albedo, valid, 1.0))
    ks_scale = float(np.nanpercentile(ks, 99)) if np.isfinite(ks).any() else 1.0
    imageio.write_png(prev / "specular.png", _preview(ks, valid, ks_scale if ks_scale > 0 else 1.0))
    imageio.write_png(prev / "roughness.png", _preview(sigma, valid, 0.5))
    imageio.write_png(prev / "status.png", STATUS_COLOURS[np.clip(status, 0, 4)])

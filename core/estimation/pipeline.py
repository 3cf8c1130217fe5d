"""The whole reflectance estimation of a session, as one job (:func:`estimate_job`).

Stages, each yielding :class:`core.progress.Progress` and timed: classification, form factors
(cached by :class:`core.scene.SessionGeometry`; skipped by ``conventional``), diffuse, specular
residuals and fit, interpolation; then ``specular_passes`` times (beyond the paper) the fitted
lobe is removed from the diffuse-only observations and those stages run again, each such pass
settling albedo and lobe together (:mod:`core.estimation.lobe_settle`); the results
folder is written as a whole (:mod:`core.session.results`).  The last progress of the diffuse
and interpolation stages carries the maps so far (``Progress.partial``).
docs/estimation.md.
"""

from __future__ import annotations

import contextlib
import shutil
import time
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput, InvalidSession
from core.estimation.classify import Classification, classify
from core.estimation.diffuse import (
    COMBINES,
    DEFAULT_METHOD,
    METHODS,
    DiffuseResult,
    estimate_diffuse,
)
from core.estimation.interpolation import fill_specular
from core.estimation.lobe_settle import Removed, settle_pass
from core.estimation.noise import texture_noise
from core.estimation.observations import Observed, observe
from core.estimation.prediction import specular_prediction, specular_residuals
from core.estimation.specular import fit_specular, lobe_consistent, lobe_significant, significance_share
from core.estimation.summary import run_summary
from core.progress import Ahead, Progress
from core.scene import SessionGeometry, choose_window
from core.selection import TH1_DEG, TH2_DEG, check_angles, check_normal_window
from core.session import Session, check_results_target, inputs_record, is_periodic, make_temp, publish, write_results
from core.session.lock import SessionLock
from core.session.provenance import check_unchanged, input_stamps
from core.textlist import names

#: the most specular passes an estimate runs (each costs about a quarter of the estimate's time)
MAX_SPECULAR_PASSES = 5


@dataclass(frozen=True)
class EstimateSettings:
    """Every setting of one estimation (the CLI's options; recorded in ``estimation.json``).

    method : ``refined`` (default: eq. 6 iterated with the neighbours' direct part re-predicted),
        ``radiosity`` (the paper's eq. 6 and 7) or ``conventional`` (no interreflection).
    th1_deg, th2_deg : classification thresholds, degrees.
    combine : which diffuse observation a patch uses (:mod:`core.estimation.diffuse`).
    rays_per_patch, seed, use_cache : form factors (:class:`SessionGeometry`).
    interpolation_window : window of the specular interpolation, pixels.
    specular_passes : re-estimations of the albedo with the fitted lobe removed (0: the paper).
    fit_below_deg : a pixel seen strongly specular twice is fitted with all its
        observations with theta below this angle (default th1; th2 gives the paper's fit).
    normal_window : window of the quadratic normal fit (odd pixels), or ``"auto"``
        (chosen from the scan's range noise, as the selection does); default the
        light selection's (``selection.json``), else 5.
    """

    method: str = DEFAULT_METHOD
    th1_deg: float = TH1_DEG
    th2_deg: float = TH2_DEG
    combine: str = "brightest"
    rays_per_patch: int | None = None
    seed: int = 0
    use_cache: bool = True
    interpolation_window: int = 5
    specular_passes: int = 1
    fit_below_deg: float | None = None
    normal_window: int | str | None = None

    def check(self) -> None:
        """Raise InvalidInput naming the first bad setting (the thresholds' range: :func:`check_angles`)."""
        check_angles(self.th1_deg, self.th2_deg)
        if self.method not in METHODS:
            raise InvalidInput(f"unknown method {self.method!r}: use one of {', '.join(METHODS)}")
        if self.combine not in COMBINES:
            raise InvalidInput(f"unknown combine {self.combine!r}: use one of {', '.join(COMBINES)}")
        sp = self.specular_passes
        if not (isinstance(sp, int) and not isinstance(sp, bool) and 0 <= sp <= MAX_SPECULAR_PASSES):
            raise InvalidInput(f"specular_passes must be an integer from 0 to {MAX_SPECULAR_PASSES}, got {sp!r}",
                               param="specular_passes")
        fb = self.fit_below_deg
        if fb is not None and not (self.th2_deg <= fb <= self.th1_deg):
            raise InvalidInput(f"fit_below_deg {fb:g} must lie between th2 ({self.th2_deg:g}) "
                               f"and th1 ({self.th1_deg:g})", param="fit_below_deg")

    @property
    def fit_below(self) -> float:
        return self.th1_deg if self.fit_below_deg is None else self.fit_below_deg


@dataclass
class Estimation:
    """What :func:`estimate_job` computed and wrote.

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
            raise InvalidInput(f"{session.root / 'selection.json'}: light(s) {names(missing)} selected but not "
                               f"captured (captured: {names(captured)}); capture them or edit the selection")
        if not lights and captured:
            raise InvalidInput(f"{session.root / 'selection.json'}: selects no light (captured: {names(captured)}); "
                               f"run 'reflectscan select' or remove the file to use every captured light")
    if not lights:
        raise InvalidInput(f"{session.root}: no captured texture to estimate from")
    return lights


def selection_normal_window(session: Session) -> int:
    """The normal window the session's light selection used (``selection.json``), else docs/method.md's 5."""
    sel = session.selection()
    w = 5 if sel is None else sel.get("normal_window", 5)      # a window at all (Session.selection checks it)
    try:
        check_normal_window(w, auto=False)
    except InvalidInput:      # another tool's wider window: name the file, and the option that overrides it
        raise InvalidSession(session.root / "selection.json",
                             f"records normal_window {w!r}, wider than the normal fit takes (odd, 3 to 15 pixels): "
                             f"give --normal-window N") from None
    return int(w)


def _normal_window(session: Session, setting: int | str | None) -> int:
    """The normal window to classify with: the setting, ``auto`` from the range noise, else the selection's."""
    if setting is None:
        setting = selection_normal_window(session)
    check_normal_window(setting)
    if setting == "auto":
        return choose_window(session.points, wrap=is_periodic(session.rig)).w
    return int(setting)


class _Timer:
    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self.start = time.perf_counter()

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t = time.perf_counter()
        try:
            yield
        finally:
            self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - t


@dataclass
class _Specular:
    """The specular stage's maps: ks (H, W, 3), sigma (H, W) radians, status (H, W) codes; the textures'
    relative noise that set the lobes' significance."""

    ks: np.ndarray
    sigma: np.ndarray
    status: np.ndarray
    noise: float


def estimate_job(session: Session, method: str = DEFAULT_METHOD, results: str = "results", *,
                 geometry: SessionGeometry | None = None,
                 **settings: Any) -> Generator[Progress, None, Estimation]:
    """Job: estimate albedo, Ks and sigma of a session and write ``results``.

    ``settings`` are the fields of :class:`EstimateSettings`; ``geometry``
    reuses an existing :class:`SessionGeometry` (its settings win).
    Raises InvalidInput / InvalidSession for bad input, before anything is written.
    """
    cfg = EstimateSettings(method=method, **settings)
    cfg.check()
    own = [session.path_of(session.manifest["range"])] + [session.path_of(e["file"])
                                                          for e in session.manifest.get("textures", [])]
    target = check_results_target(session.root, results, own)
    stamps = input_stamps(session, lights := session_lights(session))   # before the digests: a change is seen
    inputs = inputs_record(session, lights)   # what the maps rest on; not timed
    timer = _Timer()
    normal_window = _normal_window(session, cfg.normal_window)
    kw: dict[str, Any] = {} if cfg.rays_per_patch is None else {"rays_per_patch": cfg.rays_per_patch}
    geom = geometry or SessionGeometry(session, seed=cfg.seed, use_cache=cfg.use_cache,
                                       normal_window=normal_window, **kw)
    lock = SessionLock(session.root, "estimation").acquire()
    try:
        work = make_temp(session.root, results)
    except BaseException:
        lock.release()
        raise
    tmp: Path | None = work
    try:
        textures, cls, first, F = yield from _inputs(session, geom, lights, cfg, timer)
        diff, spec = yield from _passes(geom, cls, textures, F, cfg, timer, first)
        check_unchanged(stamps)     # a texture rewritten meanwhile: maps of pixels the digests are not of
        with timer.stage("writing"):
            summary = {**run_summary(session, cfg, lights, cls, diff, spec.status, geom, F, timer.times, timer.start),
                       "inputs": inputs}
            summary["texture_noise"] = {"relative": round(spec.noise, 6),
                                        "lobe_share": round(significance_share(spec.noise), 6)}
            if not np.isfinite(diff.albedo[geom.valid]).any():
                raise InvalidInput(f"{session.root}: no pixel got an albedo from light(s) {names(lights)}; "
                                   f"nothing written")
            write_results(work, diff.albedo, spec.ks, spec.sigma, spec.status, summary, geom.valid, diff.completed)
            yield Progress("writing", 1, 2)
            final = publish(work, target)
            tmp = None
            yield Progress("writing", 2, 2)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        lock.release()
        if geometry is None:
            geom.close()
    summary["timings_s"]["writing"] = round(timer.times["writing"], 4)
    return Estimation(final, diff.albedo, spec.ks, spec.sigma, spec.status, summary, diff)


def _inputs(session: Session, geom: SessionGeometry, lights: list[int], cfg: EstimateSettings, timer: _Timer
            ) -> Generator[Progress, None, tuple[np.ndarray, Classification, Observed, Any]]:
    """The textures (k, H, W, 3), their classification and observations, and the form factors (None for
    ``conventional``), cast on a thread of their own meanwhile (they need the mesh only)."""
    ahead: Ahead | None = None
    try:
        with timer.stage("classification"):
            textures = np.stack([session.texture(light) for light in lights])
            if cfg.method != "conventional":
                _ = geom.scene          # what both threads read, made first
                ahead = Ahead(geom.form_factors_job(), "form-factors")
            cls = yield from classify(geom, lights, textures, cfg.th1_deg, cfg.th2_deg)
        with timer.stage("diffuse"):
            first = observe(geom, cls, textures, cfg.combine, patches=cfg.method != "conventional")
        F = None
        if ahead is not None:
            with timer.stage("form factors"):
                F = yield from ahead.join()
        return textures, cls, first, F
    finally:                            # an error or a cancel: the form factors stop too
        if ahead is not None:
            ahead.stop()


def _passes(geom: SessionGeometry, cls: Classification, textures: np.ndarray, F, cfg: EstimateSettings,
            timer: _Timer, first: Observed) -> Generator[Progress, None, tuple[DiffuseResult, _Specular]]:
    """The diffuse and specular stages, once plus ``specular_passes`` times with the lobe removed
    (``first``: the textures' observations, :func:`core.estimation.observations.observe`)."""
    fit_mask = cls.fit_observations(cfg.fit_below)
    n_strong = cls.specular.reshape(len(cls.lights), -1)[:, np.flatnonzero(geom.valid)].sum(axis=0)
    diffuse_tex = textures
    reuse: dict = {}   # per-light geometry and shadow rays, shared by the passes
    noise = texture_noise(textures, geom.valid)
    removed: Removed | None = None
    for p in range(int(cfg.specular_passes) + 1):
        with timer.stage("diffuse"):
            diff = yield from estimate_diffuse(geom, cls, diffuse_tex, F, cfg.method, combine=cfg.combine,
                                               reuse=reuse, observed=first if p == 0 else None)
        if p == 0:
            rho0 = diff.albedo
        yield Progress("diffuse", 1, 1, partial={"albedo": diff.albedo})
        spec = yield from _specular(geom, cls, textures, diff, F, reuse, fit_mask, n_strong, cfg, timer, noise,
                                    removed)
        yield Progress("interpolation", 1, 1, partial={"albedo": diff.albedo, "specular": spec.ks,
                                                       "roughness": spec.sigma, "status": spec.status})
        if p < cfg.specular_passes:
            with timer.stage("specular removal"):
                # the lobes fitted at the pixel itself and those of the window around it (the duck's window
                # pixels read +1.9 % without); not the row scan's, which carry a lobe far (docs/estimation.md,
                # "Spurious lobes")
                local = np.isin(spec.status, (1, 2))[..., None]
                lobe = specular_prediction(geom, cls, np.where(local, spec.ks, np.nan), spec.sigma)
                # never more than the observation holds: a lobe fitted where a cast shadow the range mesh
                # misses darkened the diffuse observations (the 256 x 128 duck's head: albedo -0.83)
                taken = np.minimum(lobe, np.maximum(textures, 0.0), out=lobe)
                diffuse_tex = textures - taken
                removed = Removed(rho0, taken.sum(axis=0))
                del lobe, taken           # (k, H, W, 3) each: not held through the next pass's peak
    return diff, spec


def _specular(geom: SessionGeometry, cls: Classification, textures: np.ndarray, diff: DiffuseResult, F,
              reuse: dict, fit_mask: np.ndarray, n_strong: np.ndarray, cfg: EstimateSettings,
              timer: _Timer, noise: float, removed: Removed | None = None) -> Generator[Progress, None, _Specular]:
    """Residuals, Torrance-Sparrow fit and interpolation of one pass (``reuse``: the diffuse stage's;
    ``noise``: the textures' relative noise, :func:`core.estimation.noise.texture_noise`)."""
    idx = np.flatnonzero(geom.valid)
    sel = n_strong >= 2          # status 1: seen strongly specular at least twice; only these are fitted
    px = idx[sel]
    with timer.stage("specular residuals"):
        S, theta, d, cos_r, usable = specular_residuals(geom, cls, textures, diff, F, reuse.get("lg"), fit_mask,
                                                        reuse.get("completion"), reuse, pixels=px)
        yield Progress("specular residuals", 1, 1)
    with timer.stage("specular fit"):
        ks_s, sig_s, ok_s = fit_specular(S, theta, d, cos_r, usable, geom.rig.light_intensity)
        val = textures.reshape(textures.shape[0], -1, 3)[:, px]
        if removed is not None:          # albedo and a broad lobe settled together (docs/estimation.md, "Broad lobes")
            S, ks_s, sig_s = settle_pass(geom, cls, px, diff, removed, S, val, theta, d, cos_r, usable, ks_s, sig_s,
                                         ok_s)
        # and its lobe is told from an error of the diffuse prediction (docs/estimation.md)
        strong = usable & cls.specular.reshape(len(cls.lights), -1)[:, px]
        diffuse, residual = (val - S).sum(-1), S.sum(-1)
        share = significance_share(noise)
        ok_s &= lobe_significant(diffuse, theta, d, cos_r, strong, ks_s, sig_s, geom.rig.light_intensity,
                                 min_share=share)
        ok_s &= lobe_consistent(residual, diffuse, theta, d, cos_r, usable, ks_s, sig_s, geom.rig.light_intensity,
                                min_share=share)
        # nor where the noisy range does not give the normal, so neither the diffuse prediction
        ambiguous = geom.range_fit.ambiguous.ravel()[px]
        ok_s &= ~ambiguous
        yield Progress("specular fit", 1, 1)
    with timer.stage("interpolation"):
        ks, sigma, status = _fill(geom, px, ks_s, sig_s, ok_s, cfg.interpolation_window)
        # a lobe brought from the neighbours that the pixel's own observations refute, where none of them shows
        # a lobe (a matte patch amid glossy ones): the pixel is estimated, with no lobe (docs/estimation.md,
        # "Matte amid glossy"); one that shows something elsewhere has a lobe its normal misplaces
        near_ks, near_sig = ks.reshape(-1, 3)[px], sigma.ravel()[px]
        shows = (usable & (residual > share * np.maximum(diffuse, 0.0))).any(axis=0)
        matte = ~ok_s & ~ambiguous & ~shows & ~lobe_consistent(residual, diffuse, theta, d, cos_r, usable, near_ks,
                                                               near_sig, geom.rig.light_intensity, min_share=share)
        if matte.any():
            ks_s = np.where(matte[:, None], 0.0, ks_s)
            sig_s = np.where(matte, near_sig, sig_s)
            ks, sigma, status = _fill(geom, px, ks_s, sig_s, ok_s | matte, cfg.interpolation_window)
    return _Specular(ks, sigma, status, noise)


def _fill(geom: SessionGeometry, px: np.ndarray, ks_s: np.ndarray, sig_s: np.ndarray, ok_s: np.ndarray,
          w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`fill_specular` from the lobes ``ks_s`` (n, 3), ``sig_s`` (n,) of the pixels ``px`` (n,) of the
    flattened image, taken where ``ok_s``: Ks (H, W, 3), sigma (H, W) radians, status (H, W)."""
    h, wd = geom.shape
    ks_img = np.full((h * wd, 3), np.nan)
    sig_img = np.full(h * wd, np.nan)
    est = np.zeros(h * wd, bool)
    ks_img[px], sig_img[px], est[px] = ks_s, sig_s, ok_s
    return fill_specular(ks_img.reshape(h, wd, 3), sig_img.reshape(h, wd), est.reshape(h, wd), geom.valid, w)

"""One pixel's observations, as the estimation saw them: for the window's pixel inspector.

:func:`inspection_job` classifies the session's textures once with the settings of the results
folder's ``estimation.json`` (lights, th1, th2, normal window), as the estimation did;
:meth:`Inspection.pixel` then gives, for pixel ``(h, k)`` and per light, its kind (``diffuse``
theta > th1, ``specular`` theta < th2, ``shadowed``, also in a shadow the mesh does not cast,
or ``none``) and reason, theta (degrees), the captured RGB and the reduced value ``z`` summed over RGB
(:func:`core.estimation.specular.reduced_values`, with only the *direct* diffuse part
subtracted), and the fitted curve ``Ks_sum exp(-theta^2 / (2 sigma^2))`` to plot beside them.
docs/gui.md, "Estimation, parameter maps and the pixel inspector".
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import InvalidInput, InvalidSession
from core.estimation.classify import Classification, classify
from core.estimation.observations import unpredicted_shadows
from core.estimation.pipeline import selection_normal_window, session_lights
from core.estimation.specular import reduced_values
from core.progress import Progress
from core.scene import SessionGeometry, dot
from core.selection import TH1_DEG, TH2_DEG, check_classes
from core.session import Session, read_summary
from core.session.values import NOT_A_WINDOW, is_normal_window

KINDS = ("diffuse", "specular", "shadowed", "none")
#: theta samples of the fitted curve
CURVE_SAMPLES = 91


@dataclass
class PixelObservations:
    """Everything the estimation knew about pixel ``(h, k)``.

    lights : (n,) candidate indices; kinds, reasons : n strings.
    theta_deg : (n,) degrees (NaN unless measurable); value : (n, 3) captured RGB;
    reduced : (n,) z summed over RGB (NaN unless measurable).
    albedo, ks : (3,) the results' maps at the pixel; sigma radians; status 0-4.
    curve_theta_deg, curve : (m,) the fitted z(theta); empty when Ks or sigma is not finite.
    """

    h: int
    k: int
    surface: bool
    lights: np.ndarray
    kinds: list[str]
    reasons: list[str]
    theta_deg: np.ndarray
    value: np.ndarray
    reduced: np.ndarray
    albedo: np.ndarray
    ks: np.ndarray
    sigma: float
    status: int
    curve_theta_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    curve: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def count(self, kind: str) -> int:
        """How many lights saw the pixel as ``kind``."""
        return sum(1 for x in self.kinds if x == kind)


def fitted_curve(ks: np.ndarray, sigma: float, theta_max_deg: float,
                 samples: int = CURVE_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """``(theta_deg, Ks_sum exp(-theta^2 / (2 sigma^2)))`` on ``samples`` angles from 0 to ``theta_max_deg``."""
    if not (np.isfinite(ks).all() and np.isfinite(sigma) and sigma > 0):
        return np.zeros(0), np.zeros(0)
    t = np.linspace(0.0, float(theta_max_deg), int(samples))
    return t, float(np.sum(ks)) * np.exp(-np.square(np.deg2rad(t)) / (2.0 * sigma ** 2))


class Inspection:
    """A results folder's classification and maps, ready for :meth:`pixel` questions (cheap per call).

    Attributes
    ----------
    session, results : the session and the results folder's name.
    lights, th1_deg, th2_deg, normal_window : the settings the results were estimated with.
    classification : the textures' :class:`Classification`.
    diffuse_count, specular_count : (H, W) float32, how many lights saw each pixel
        P_diff / P_spec (NaN off the surface): the coverage counts.
    """

    def __init__(self, session: Session, results: str, cls: Classification, points: np.ndarray,
                 normals: np.ndarray, normal_window: int, maps: dict[str, np.ndarray]):
        self.session, self.results = session, results
        self.classification = cls
        self.lights = list(cls.lights)
        self.th1_deg, self.th2_deg = cls.th1_deg, cls.th2_deg
        self.normal_window = int(normal_window)
        self._points, self._normals, self._maps = points, normals, maps
        valid = session.valid
        self.diffuse_count = np.where(valid, cls.diffuse.sum(0), np.nan).astype(np.float32)
        self.specular_count = np.where(valid, cls.specular.sum(0), np.nan).astype(np.float32)

    def pixel(self, h: int, k: int) -> PixelObservations:
        """The observations of pixel (row ``h``, column ``k``); IndexError outside the image."""
        h, k = int(h), int(k)
        height, width = self.session.height, self.session.width
        if not (0 <= h < height and 0 <= k < width):
            raise IndexError(f"pixel ({h}, {k}) is outside the {width} x {height} image")
        rig, cls = self.session.rig, self.classification
        n = len(self.lights)
        x, nrm = self._points[h, k], self._normals[h, k]
        m = self._maps
        albedo = _at(m.get("albedo"), h, k, 3)
        ks = _at(m.get("Ks"), h, k, 3)
        sigma = float(_at(m.get("sigma"), h, k, 1)[0])
        status = int(np.nan_to_num(_at(m.get("status"), h, k, 1)[0]))
        value = np.stack([self.session.texture(light)[h, k] for light in self.lights]).astype(np.float64) \
            if n else np.zeros((0, 3))
        theta = cls.theta_deg[:, h, k].astype(np.float64)
        kinds, reasons = _kinds(cls, h, k)
        reduced = np.full(n, np.nan)
        if np.isfinite(x).all() and np.isfinite(nrm).all():
            view = rig.camera_world()[k] - x
            view /= np.linalg.norm(view)
            lv = np.stack([rig.light_world(light)[k] for light in self.lights]) - x if n else np.zeros((0, 3))
            d = np.linalg.norm(lv, axis=1)
            cos_i = dot(lv / d[:, None], nrm[None])
            cos_r = np.full(n, float(dot(nrm, view)))
            _mark_unseen_shadows(kinds, reasons, value, rig.light_intensity * np.maximum(cos_i, 0.0) / d ** 2,
                                 cls.shadowed[:, h, k])
            diffuse = np.nan_to_num(albedo)[None] / np.pi * (rig.light_intensity * cos_i / d ** 2)[:, None]
            z = reduced_values((value - diffuse)[:, None], d[:, None], cos_r[:, None], rig.light_intensity)[:, 0]
            reduced = np.where(np.isfinite(theta), z.sum(-1), np.nan)
        finite = theta[np.isfinite(theta)]
        top = max(float(finite.max()) if finite.size else 0.0, 3.0 * np.degrees(sigma) if np.isfinite(sigma) else 0.0,
                  self.th1_deg)
        ct, cv = fitted_curve(ks, sigma, top)
        return PixelObservations(h, k, bool(self.session.valid[h, k]), np.asarray(self.lights, np.int64), kinds,
                                 reasons, theta, value, reduced, albedo, ks, sigma, status, ct, cv)


def _mark_unseen_shadows(kinds: list[str], reasons: list[str], value: np.ndarray, h: np.ndarray,
                         shadowed: np.ndarray) -> None:
    """Mark as ``shadowed`` the diffuse observations the estimation left out as in an unpredicted shadow.

    ``value`` (n, 3) captured RGB, ``h`` (n,) direct irradiance without shadows, ``shadowed`` (n,)
    bool the mesh's cast shadows; the rule of :func:`core.estimation.observations.unpredicted_shadows`.
    """
    hh = np.where(shadowed, 0.0, np.nan_to_num(h))
    use = np.array([kd == "diffuse" for kd in kinds], bool) & (hh > 0)
    out = unpredicted_shadows(np.pi * value[:, None, :], hh[:, None], use[:, None])[:, 0]
    for i in np.nonzero(out)[0]:
        kinds[i] = "shadowed"
        reasons[i] = "dark beside the other lights: a surface the scan never saw shadows it; left out"


def _at(img: np.ndarray | None, h: int, k: int, c: int) -> np.ndarray:
    if img is None:
        return np.full(c, np.nan)
    return np.atleast_1d(np.asarray(img[h, k], np.float64))


def _kinds(cls: Classification, h: int, k: int) -> tuple[list[str], list[str]]:
    kinds, reasons = [], []
    for i in range(len(cls.lights)):
        t = float(cls.theta_deg[i, h, k])
        if cls.specular[i, h, k]:
            kinds.append("specular")
            reasons.append(f"theta {t:.1f} < th2")
        elif cls.diffuse[i, h, k]:
            kinds.append("diffuse")
            reasons.append(f"theta {t:.1f} > th1")
        elif cls.shadowed[i, h, k]:
            kinds.append("shadowed")
            reasons.append("the object blocks the light")
        else:
            kinds.append("none")
            if cls.saturated[i, h, k]:
                reasons.append("saturated")
            elif cls.measurable[i, h, k]:
                reasons.append(f"theta {t:.1f} between th2 and th1")
            else:
                reasons.append("faces away from the light or camera")
    return kinds, reasons


def estimation_settings(session: Session, results: str) -> dict[str, Any]:
    """lights, th1_deg, th2_deg, normal_window of a results folder (its ``estimation.json``, else defaults).

    Raises
    ------
    InvalidSession naming ``estimation.json`` when it is not strict JSON, its thresholds do not classify
    (:func:`check_summary`) or its normal window is wider than our normal fit takes (it fits with it again).
    """
    d = check_summary(session, results)
    th = d.get("thresholds") or {}
    lights = d.get("lights")
    if not (lights and len(set(lights)) == len(lights)
            and all(isinstance(x, int) and not isinstance(x, bool) and x in session.lights for x in lights)):
        try:
            lights = session_lights(session)
        except InvalidInput:            # maps made elsewhere: the lights the selection names are not all here
            lights = session.lights
    if not lights:
        raise InvalidInput(f"{session.root}: no captured texture to inspect")
    th1, th2 = th.get("th1_deg", TH1_DEG), th.get("th2_deg", TH2_DEG)
    w = d.get("normal_window")
    if w is None:
        w = selection_normal_window(session)
    elif not is_normal_window(w):      # another tool's wider window: info reads it, the inspector cannot fit it
        raise InvalidSession(session.root / results / "estimation.json",
                             f"records normal_window {w!r}: the pixel inspector fits normals again with odd windows "
                             f"of 3 to 15 pixels only")
    return {"lights": [int(x) for x in lights], "th1_deg": float(th1), "th2_deg": float(th2), "normal_window": int(w)}


def check_summary(session: Session, results: str) -> dict[str, Any]:
    """The ``estimation.json`` of a results folder (``{}`` without one), its thresholds and normal window
    checked as values a file may record: thresholds that classify (``0 <= th2 < th1 < 90`` deg,
    :func:`core.selection.measurability.check_classes`; another lab's th2 of 0.2 deg was refused as outside the
    options' 0.5 .. 89.5) and an odd window of at least 3: what ``info`` and the pixel inspector refuse alike.

    Raises
    ------
    InvalidSession naming ``estimation.json``.
    """
    p = session.root / results / "estimation.json"
    d = read_summary(p.parent) or {}
    th = d.get("thresholds") or {}
    th1, th2 = th.get("th1_deg", TH1_DEG), th.get("th2_deg", TH2_DEG)
    w = d.get("normal_window")
    try:
        if not all(isinstance(t, (int, float)) and not isinstance(t, bool) for t in (th1, th2)):
            raise InvalidInput(f"thresholds must be numbers of degrees, got {th1!r} and {th2!r}")
        check_classes(float(th1), float(th2))
        if w is not None and not is_normal_window(w, recorded=True):
            raise InvalidInput(NOT_A_WINDOW.format(w))
    except InvalidInput as e:       # a threshold it does not record is our default: say so (th2 25 alone)
        unsaid = [f"{k} not recorded: {v:g}, the default" for k, v in (("th1_deg", TH1_DEG), ("th2_deg", TH2_DEG))
                  if k not in th]
        raise InvalidSession(p, str(e) + (f" ({'; '.join(unsaid)})" if unsaid else "")) from None
    return d


def inspection_job(session: Session, results: str = "results",
                   maps: dict[str, np.ndarray] | None = None) -> Generator[Progress, None, Inspection]:
    """Job: classify the textures as the estimation of ``results`` did; returns an :class:`Inspection`.

    ``maps``: the results' maps by name (:func:`core.estimation.maps.result_maps`), read when None.
    Yields Progress("classification", lights done, k).
    """
    from core.estimation.maps import result_maps

    cfg = estimation_settings(session, results)
    if maps is None:
        maps = result_maps(session, results)
    geom = SessionGeometry(session, normal_window=cfg["normal_window"], use_cache=False)
    try:
        textures = np.stack([session.texture(light) for light in cfg["lights"]])
        cls = yield from classify(geom, cfg["lights"], textures, cfg["th1_deg"], cfg["th2_deg"])
        return Inspection(session, results, cls, geom.points, geom.normals, geom.normal_window, dict(maps))
    finally:
        geom.close()

"""What each light shows of the object: per-pixel light geometry, patch observations, the conventional albedo."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.errors import InvalidSession
from core.estimation.classify import Classification
from core.indexing import take_rows
from core.parallel import ordered_map
from core.scene import SessionGeometry
from core.scene.rangemesh import bent_quads


@dataclass
class LightGeometry:
    """Per-pixel geometry of one light in its own column positions.

    Attributes
    ----------
    cos_i : (H, W) float64, N.L (NaN where no normal).
    d : (H, W) float64 mm, distance to the light.
    h : (H, W) float64, direct irradiance ``I max(0, N.L) / d^2``, 0 where shadowed.
    """

    cos_i: np.ndarray
    d: np.ndarray
    h: np.ndarray


def light_geometry(geom: SessionGeometry, light: int, shadowed: np.ndarray) -> LightGeometry:
    """Direct irradiance of every pixel from ``light`` at its column's position.

    Parameters
    ----------
    shadowed : (H, W) bool, the cast shadows (from the classification).
    """
    lvec, d = geom.rig.light_vectors(geom.points, light)
    cos = np.einsum("hwi,hwi->hw", geom.normals, lvec)
    with np.errstate(invalid="ignore"):
        h = np.where((cos > 0) & ~shadowed, geom.rig.light_intensity * cos / np.square(d), 0.0)
    return LightGeometry(cos, d, np.nan_to_num(h))


def combine_over_lights(values: np.ndarray, score: np.ndarray, combine: str) -> np.ndarray:
    """Combine (k, n, 3) estimates (NaN: unusable) over the first axis.

    ``least-specular`` takes the one with the highest ``score`` (k, n);
    ``median`` the per-channel median of the usable ones.
    """
    ok = np.isfinite(values).all(-1)
    if values.shape[0] == 0:
        return np.full(values.shape[1:], np.nan)
    if combine == "median":
        out = np.full(values.shape[1:], np.nan)
        any_ok = ok.any(0)
        with np.errstate(invalid="ignore"):
            out[any_ok] = np.nanmedian(np.where(ok[..., None], values, np.nan)[:, any_ok], axis=0)
        return out
    s = np.where(ok, score, -np.inf)
    best = np.argmax(s, axis=0)
    out = np.take_along_axis(values, best[None, :, None], axis=0)[0]
    out[~ok.any(0)] = np.nan
    return out


def pixel_use(textures: np.ndarray, lg: list[LightGeometry], cls: Classification) -> tuple[np.ndarray, int]:
    """(k, H*W) bool: the pixels' usable observations, P_diff and lit, not in an unpredicted shadow;
    and how many P_diff, lit observations are left out as in such a shadow.

    ``textures`` (k, H, W, 3); the shadows: :func:`unpredicted_shadows` per pixel.
    """
    k = textures.shape[0]
    if k == 0:
        return np.zeros((0, int(np.prod(cls.diffuse.shape[1:]))), bool), 0
    hk = np.stack([g.h.ravel() for g in lg])
    use = cls.diffuse.reshape(k, -1) & (hk > 0)
    dark = unpredicted_shadows(np.pi * textures.reshape(k, -1, 3), hk, use)
    return use & ~dark, int(np.count_nonzero(dark & use))


def conventional(textures: np.ndarray, lg: list[LightGeometry], cls: Classification,
                 combine: str = "brightest", use: np.ndarray | None = None) -> np.ndarray:
    """Conventional albedo ``pi v / (I cos theta_i / d^2)`` from P_diff observations.

    Parameters
    ----------
    textures : (k, H, W, 3) float pixel values.
    lg : k per-light geometries.
    use : (k, H*W) bool, :func:`pixel_use` (computed when not given).

    Returns
    -------
    (H, W, 3) float64; NaN where no P_diff observation exists.
    """
    k = textures.shape[0]
    h, w = cls.diffuse.shape[1:]
    est = np.full((k, h * w, 3), np.nan)
    hk = np.stack([g.h.ravel() for g in lg]) if k else np.zeros((0, h * w))
    use = pixel_use(textures, lg, cls)[0] if use is None else use
    for i in range(k):
        ok = use[i]
        est[i, ok] = np.pi * textures[i].reshape(-1, 3)[ok] / hk[i, ok, None]
    if combine == "least-specular":
        score = np.nan_to_num(cls.theta_deg.reshape(k, -1), nan=-1.0)
    else:
        score = hk
    return combine_over_lights(est, score, combine).reshape(h, w, 3)


def edge_corners(pp: np.ndarray, n_pixels: int) -> np.ndarray:
    """(P, 4) bool: corners on the mesh's open boundary (in fewer than 4 patches) of patches with inside corners.

    The last sample before the mesh ends (a free edge, a silhouette, a board's
    rim) often lies on the edge itself: a 1 mm rim seen at grazing incidence,
    lit face-on, 3.5 times as bright as the face it ends, and its normal
    estimated as the face's.  Its value is not the radiosity of the patch
    joining it to the face (on the Mitsuba board that patch is 16 mm wide,
    and the inner faces gathered the rims' light: -2.2 to -2.7 % albedo
    20-100 mm from the crease, -1.0 to -1.6 % without), so a patch's B and
    H^obs come from its inside corners when it has both kinds.

    Parameters
    ----------
    pp : (P, 4) int flat pixel indices of each patch's corners.
    n_pixels : H * W.
    """
    edge = np.bincount(pp.ravel(), minlength=n_pixels)[pp] < 4
    return edge & ~edge.all(axis=1, keepdims=True)


def patch_observations(geom: SessionGeometry, textures: np.ndarray, lg: list[LightGeometry],
                        cls: Classification, combine: str, use: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per light and patch: observed B (k, P, 3), H^obs (k, P), usable (k, P), score (k, P), trusted (k, P).

    ``usable``: the four corners are P_diff, lit and not in an unpredicted shadow (``use``,
    :func:`pixel_use`).  ``trusted``: no corner
    is P_spec or saturated (its value is diffuse radiosity) and the patch does
    not straddle a crease (its plane within 30 degrees of every corner's
    normal; beyond the paper: the refinement predicts such a neighbour's
    radiosity instead, docs/estimation.md).  ``score``
    ranks usable observations: the smallest corner theta for
    ``least-specular``, the smallest corner direct irradiance otherwise.
    B and H^obs of a patch with corners on the mesh's open boundary and inside
    it come from the inside corners (:func:`edge_corners`).
    """
    k = textures.shape[0]
    pp = geom.patch_pixels
    P = geom.n_patches
    b_obs = np.empty((k, P, 3))
    h_obs = np.empty((k, P))
    usable = np.empty((k, P), bool)
    trusted = np.empty((k, P), bool)
    score = np.empty((k, P))
    # a patch across a crease (its plane far from a corner's normal) has no radiosity of its own plane
    bent = bent_quads(geom.points.reshape(-1, 3)[pp], geom.normals.reshape(-1, 3)[pp])
    w = ~edge_corners(pp, geom.shape[0] * geom.shape[1])
    w = w / w.sum(axis=1, keepdims=True)                               # (P, 4) corner weights
    use = pixel_use(textures, lg, cls)[0] if use is None else use

    def one(i: int) -> None:
        h = lg[i].h.ravel()[pp]
        # (P, 4, 3) corner values, float64 first: einsum is several times slower on mixed types
        corners = take_rows(textures[i].reshape(-1, 3), pp).astype(np.float64)
        b_obs[i] = np.pi * np.einsum("pc,pcj->pj", w, corners)
        h_obs[i] = np.einsum("pc,pc->p", w, h)
        usable[i] = use[i][pp].all(axis=1)
        trusted[i] = ~(cls.specular[i] | cls.saturated[i]).ravel()[pp].any(axis=1) & ~bent
        if combine == "least-specular":
            score[i] = np.nan_to_num(cls.theta_deg[i].ravel()[pp], nan=-1.0).min(axis=1)
        else:
            score[i] = h.min(axis=1)

    for _ in ordered_map(one, range(k)):      # each light fills its own rows
        pass
    return np.nan_to_num(b_obs), h_obs, usable, score, trusted


#: an observation darker than this share of a comparably lit usable one of its pixel was shadowed
SHADOW_SHARE = 0.25
#: ... comparably lit: by at least this share of its own direct irradiance
SHADOW_LIT_SHARE = 0.5


def unpredicted_shadows(b_obs: np.ndarray, h_obs: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """(k, n) bool: usable observations of n points (pixels) in a shadow the range mesh does not cast.

    An occluder the scanner never saw (the side of a cylinder beyond its silhouette from the
    axis) shadows a point the mesh calls lit: its value is then interreflection alone, and
    ``B / H`` (the conventional albedo, which interreflection only raises) falls far below
    the point's other lights'.  Such an observation reads below :data:`SHADOW_SHARE` of the
    ``B / H`` of another usable light of the point whose ``H`` is at least
    :data:`SHADOW_LIT_SHARE` of its own (a light grazing the point, with a far larger share
    of interreflection and an ``H`` at the mercy of the normal, cannot condemn it).
    ``b_obs`` (k, n, 3) radiosity ``pi v``, ``h_obs`` (k, n) direct irradiance, ``usable`` (k, n).
    """
    ok = usable & (h_obs > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(ok, b_obs.sum(axis=2) / np.where(ok, h_obs, 1.0), np.nan)
    out = np.zeros_like(ok)
    with np.errstate(invalid="ignore"):
        top = np.max(np.where(ok, c, -np.inf), axis=0, initial=-np.inf)
        cols = np.nonzero((c < SHADOW_SHARE * top).any(axis=0))[0]     # only these can hold one
    cc, hc, okc = c[:, cols], h_obs[:, cols], ok[:, cols]
    sub = np.zeros_like(okc)
    for m in range(len(c)):             # light m as the witness of every other light
        witness = okc[m] & (hc[m] >= SHADOW_LIT_SHARE * hc)
        with np.errstate(invalid="ignore"):
            sub |= witness & (cc < SHADOW_SHARE * cc[m])
    out[:, cols] = sub
    return out


#: the median conventional albedo of a scan lies in this range, whatever the object (a white object's
#: interreflection adds a few tens of per cent; black velvet is about 0.01)
PLAUSIBLE_MEDIAN_ALBEDO = (1e-4, 10.0)


def check_calibration(geom: SessionGeometry, conv: np.ndarray) -> None:
    """Refuse textures that the manifest's ``light_intensity`` cannot explain (``conv`` (H, W, 3)).

    Raises InvalidSession naming session.json: the median albedo it implies is outside
    :data:`PLAUSIBLE_MEDIAN_ALBEDO` (textures in other units, or a wrong calibration).
    """
    v = conv[np.isfinite(conv).all(-1)]
    if v.size == 0:
        return
    med = float(np.median(v))
    lo, hi = PLAUSIBLE_MEDIAN_ALBEDO
    if not lo <= med <= hi:
        rig = geom.session.rig
        raise InvalidSession(geom.session.root / "session.json",
                             f"light_intensity {rig.light_intensity:g} does not fit the textures: the median "
                             f"albedo would be {med:.3g} (a surface reflects 0 to 1; check the calibration "
                             "and the textures' units)")


@dataclass
class Observed:
    """What a set of textures tells before any form factor (:func:`observe`).

    lg : the k lights' :class:`LightGeometry`; unseen : the observations :func:`pixel_use` left out as
    in an unpredicted shadow; conv : (H, W, 3) the conventional albedo; patches :
    :func:`patch_observations` (None when not asked).
    """

    lg: list[LightGeometry]
    unseen: int
    conv: np.ndarray
    patches: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None


def observe(geom: SessionGeometry, cls: Classification, textures: np.ndarray, combine: str = "brightest",
            lg: list[LightGeometry] | None = None, *, patches: bool = True) -> Observed:
    """The observations of ``textures`` (k, H, W, 3) under the classified lights (``lg`` if made already).

    Raises InvalidSession when the manifest's light intensity cannot explain them (:func:`check_calibration`).
    """
    if lg is None:
        lg = [light_geometry(geom, light, cls.shadowed[i]) for i, light in enumerate(cls.lights)]
    use, unseen = pixel_use(textures, lg, cls)
    conv = conventional(textures, lg, cls, combine, use)
    check_calibration(geom, conv)
    obs = patch_observations(geom, textures, lg, cls, combine, use) if patches else None
    return Observed(lg, unseen, conv, obs)

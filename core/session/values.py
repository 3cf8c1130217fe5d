"""Pixel values the contract allows in textures and parameter maps (``docs/session_format.md``).

Headers (size, channels, pixel type) are checked by :mod:`core.session.images`;
these checks run on the pixels once they are read.  Every refusal is an
:class:`InvalidSession` naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.errors import InvalidSession

#: texture values below -NEGATIVE_FRACTION * sensor full scale are refused (sensor noise is far smaller)
NEGATIVE_FRACTION = 0.25
#: ... and a texture is refused when more than MAX_BAD_SHARE of its values are below -NOISE_FRACTION * full scale
#: (a negated texture: its estimate's albedo was negative, refused afterwards by every reader of the results)
NOISE_FRACTION = 0.05
#: texture values above MAX_OVER_SCALE * sensor full scale are refused: no sensor reads 1000 times its saturation
#: (1e30 was taken as saturated and the light silently left out of the estimate)
MAX_OVER_SCALE = 1000.0
#: albedo and Ks values below this are wrong: reflectance is >= 0, an estimate's noise is far smaller
MIN_REFLECTANCE = -0.25
#: albedo, Ks and sigma values above these are not the quantity (a map in percent, sigma in degrees; our estimate
#: keeps sigma <= 1 rad and the lobe's albedo 2 pi sigma^2 Ks <= 1, so Ks may be large where sigma is small)
MAX_VALUE = {"albedo": 10.0, "specular": 1e6, "roughness": float(np.pi / 2)}
#: ... and a map is refused when more than this share of its values are (a negated map, another quantity);
#: an estimate's odd pixel is not (the 256 x 128 duck's estimate has 11 of 24670 at -0.83)
MAX_BAD_SHARE = 0.01
#: ... but a single albedo or Ks value beyond MAX_OVER_SCALE times its bound, either sign, is a damaged value: one
#: pixel of 1e30 made every light's re-rendering residual 1e30 and the relighting's radiosity with it
DAMAGED_SCALE = MAX_OVER_SCALE


#: the normal windows an estimation takes: odd sizes in pixels, from the smallest quadratic fit to the largest
NORMAL_WINDOW_RANGE = (3, 15)
#: the windows a file may record (another lab's tool may fit wider ones): odd, from 3 (a window of 1 fits no
#: surface) to the widest image (core.session.folder's 65536 pixels)
RECORDED_WINDOW_RANGE = (3, 65535)


#: what a file is told when its window is none (:data:`RECORDED_WINDOW_RANGE`)
NOT_A_WINDOW = "normal_window: the normal window must be an odd number of pixels from 3 to 65535, got {!r}"


def is_normal_window(w: object, *, recorded: bool = False) -> bool:
    """True for an odd integer in :data:`NORMAL_WINDOW_RANGE` (not a bool): the one rule of the CLI, the window
    and what fits normals with it; with ``recorded``, in :data:`RECORDED_WINDOW_RANGE`: what a ``selection.json``
    or ``estimation.json`` may hold and still read (``info`` refused another lab's window of 17)."""
    lo, hi = RECORDED_WINDOW_RANGE if recorded else NORMAL_WINDOW_RANGE
    return bool(not isinstance(w, bool) and isinstance(w, (int, np.integer)) and lo <= w <= hi and w % 2 == 1)


def check_radiance(path: Path, img: np.ndarray, nan: np.ndarray, full_scale: float) -> None:
    """Texture values (H, W, 3) must be finite and not negative beyond sensor noise (``nan``: (H, W, 3) bool)."""
    if np.any(np.isinf(img)):
        raise InvalidSession(path, "holds infinite values")
    ok = ~nan
    if ok.any():
        high = float(img[ok].max())
        if high > MAX_OVER_SCALE * full_scale:
            raise InvalidSession(path, f"holds radiance up to {high:.4g}, over {MAX_OVER_SCALE:g} x the sensor's full "
                                       f"scale {full_scale:g}: not radiance in the session's units")
        low = float(img[ok].min())
        if low < -NEGATIVE_FRACTION * full_scale:
            raise InvalidSession(path, f"holds negative radiance down to {low:.4g}, far below sensor noise "
                                       f"(values under {-NEGATIVE_FRACTION * full_scale:g} are refused)")
        floor = -NOISE_FRACTION * full_scale
        bad = int(np.count_nonzero(img[ok] < floor))
        if bad > MAX_BAD_SHARE * int(ok.sum()):
            raise InvalidSession(path, f"holds negative radiance (under {floor:g}, beyond sensor noise) in "
                                       f"{100 * bad / ok.sum():.3g} % of its values: radiance is not negative "
                                       f"(a negated texture?)")


def check_estimated(path: Path, a: np.ndarray, valid: np.ndarray) -> None:
    """An albedo map (H, W, 3) must hold a value on some surface pixel (``valid`` (H, W) bool): an
    estimate that gave none is not written, so such a map is damaged or another session's."""
    if valid.any() and not np.isfinite(a[valid]).all(axis=-1).any():
        raise InvalidSession(path, "holds no estimated pixel: NaN on every surface pixel of the range image "
                                   "(an estimate that gives none writes nothing)")


def check_map(path: Path, key: str, a: np.ndarray) -> None:
    """A parameter map's values: finite or NaN (in every channel of a pixel or none); albedo and Ks not negative,
    roughness sigma >= 0 radians (0 is a lab's "no lobe" beside Ks = 0; the relighting takes at least 1e-4),
    none above :data:`MAX_VALUE`, in all but :data:`MAX_BAD_SHARE` of the values (or pixels); no albedo or Ks
    beyond :data:`DAMAGED_SCALE` times its bound in magnitude, in any pixel.

    Parameters
    ----------
    key : ``albedo``, ``specular`` or ``roughness``.
    a : (H, W, C) float, the map as read (NaN where not estimated).
    """
    if np.any(np.isinf(a)):
        raise InvalidSession(path, "holds infinite values (a parameter map is finite, or NaN where not estimated)")
    nan = np.isnan(a.reshape(a.shape[0], a.shape[1], -1))
    part = int(np.count_nonzero(nan.any(axis=2) & ~nan.all(axis=2)))
    if part > MAX_BAD_SHARE * max(int(np.count_nonzero(~nan.all(axis=2))), 1):
        raise InvalidSession(path, f"{part} pixel(s) have NaN in only some channels (a map is NaN in every channel "
                                   f"where not estimated)")
    v = a[~np.isnan(a)]
    if v.size == 0:
        return
    floor = 0.0 if key == "roughness" else MIN_REFLECTANCE
    bad = int(np.count_nonzero(v < floor))
    if bad > MAX_BAD_SHARE * v.size:
        what = "sigma is not negative (radians; NaN where not estimated)" if key == "roughness" else \
            f"reflectance is not negative (values under {MIN_REFLECTANCE:g})"
        raise InvalidSession(path, f"holds {key} down to {float(v.min()):.4g} in {100 * bad / v.size:.3g} % of its "
                                   f"values: {what}")
    top = MAX_VALUE.get(key, np.inf)
    bad = int(np.count_nonzero(v > top))
    if bad > MAX_BAD_SHARE * v.size:
        unit = "radians, not degrees" if key == "roughness" else "a fraction, not percent"
        raise InvalidSession(path, f"holds {key} up to {float(v.max()):.4g} in {100 * bad / v.size:.3g} % of its "
                                   f"values: above {top:.4g} ({unit}?)")
    if key != "roughness":
        worst = float(np.abs(v).max())
        if worst > DAMAGED_SCALE * top:
            raise InvalidSession(path, f"holds {key} {float(v[np.argmax(np.abs(v))]):.4g}, beyond "
                                       f"{DAMAGED_SCALE * top:.4g} in magnitude: a damaged value (no estimate has it)")

"""Pixel operations on maps in the cylindrical grid: hole filling, the estimate mask, sRGB and integers."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from core.errors import InvalidInput

#: mask values: no surface here, a surface whose maps were filled, estimated
MASK_NO_SURFACE, MASK_FILLED, MASK_ESTIMATED = 0, 128, 255


def fill_nearest(values: np.ndarray, known: np.ndarray, *, what: str = "map") -> np.ndarray:
    """Replace every pixel outside ``known`` by the nearest known pixel's value.

    Parameters
    ----------
    values : (H, W) or (H, W, C) float.
    known : (H, W) bool, pixels holding a value (must be finite there).
    what : name used in the error message.

    Returns
    -------
    Array shaped like ``values``, float32, finite everywhere.

    Raises
    ------
    InvalidInput when no pixel is known.
    """
    v = np.asarray(values, dtype=np.float32)
    k = np.asarray(known, dtype=bool)
    if k.shape != v.shape[:2]:
        raise ValueError(f"known must be {v.shape[:2]}, got {k.shape}")
    if not k.any():
        raise InvalidInput(f"the {what} holds no estimated pixel: nothing to fill the texture from")
    if k.all():
        return v.copy()
    _, (ri, ci) = ndimage.distance_transform_edt(~k, return_indices=True)
    return v[ri, ci]


def known_pixels(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W) bool: surface pixels whose value is finite in every channel."""
    v = np.asarray(values)
    fin = np.isfinite(v) if v.ndim == 2 else np.isfinite(v).all(axis=-1)
    return fin & np.asarray(valid, dtype=bool)


def estimate_mask(valid: np.ndarray, *known: np.ndarray) -> np.ndarray:
    """(H, W) uint8 mask: 255 every map estimated, 128 surface with a filled map, 0 no surface."""
    out = np.where(valid, MASK_ESTIMATED, MASK_NO_SURFACE).astype(np.uint8)
    filled = np.zeros(valid.shape, bool)
    for k in known:
        filled |= ~k
    out[valid & filled] = MASK_FILLED
    return out


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function of linear values clipped to [0, 1] (float, same shape)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """Inverse of :func:`srgb_encode` for values in [0, 1]."""
    x = np.asarray(encoded, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def to_uint8(x: np.ndarray) -> np.ndarray:
    """[0, 1] floats to uint8 (rounded, clipped)."""
    return np.round(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


def to_uint16(x: np.ndarray) -> np.ndarray:
    """[0, 1] floats to uint16 (rounded, clipped)."""
    return np.round(np.clip(x, 0.0, 1.0) * 65535.0).astype(np.uint16)

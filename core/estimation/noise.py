"""How much the textures scatter: the relative noise of one observation, read from the images alone.

Two lights' textures of a pixel differ by the ratio of their irradiances, which varies smoothly
over the image: the albedo cancels, the noise of each image does not.  With independent relative
noise ``n`` in each image's channel sum, ``r = ln(T_a / T_b)`` minus the mean of its four
neighbours has the standard deviation ``n sqrt(2 * 1.25)``; its median absolute deviation (robust
to the few shadow edges and highlights) gives ``n``.  The median over consecutive pairs of lights
is returned.  The specular fit holds a lobe to ``NOISE_SIGMAS`` times it
(:func:`core.estimation.specular.significance_share`; docs/estimation.md, "Noisy textures").
"""

from __future__ import annotations

import numpy as np

#: a pair of lights needs this many pixels with four neighbours to give a reading
MIN_PIXELS = 100
#: ratio of the standard deviation of a normal variable to its median absolute deviation
_MAD_TO_STD = 1.4826


def texture_noise(textures: np.ndarray, valid: np.ndarray) -> float:
    """Relative noise (one standard deviation) of one texture pixel's channel sum; 0.0 when not measurable.

    textures : (k, H, W, 3) linear values of the k captured lights; valid : (H, W) bool, surface pixels.
    Fewer than two lights, or no pair with :data:`MIN_PIXELS` lit pixels inside the surface, gives 0.0.
    """
    sums = np.asarray(textures, dtype=np.float64).sum(axis=-1)
    readings = [r for a, b in zip(sums[:-1], sums[1:], strict=True)
                if (r := _pair_noise(a, b, np.asarray(valid, bool))) is not None]
    return float(np.median(readings)) if readings else 0.0


def _pair_noise(a: np.ndarray, b: np.ndarray, valid: np.ndarray) -> float | None:
    """The noise of one pair of (H, W) channel sums, None with too few pixels."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(valid & (a > 0) & (b > 0), np.log(a / b), np.nan)
    r = np.pad(r, 1, constant_values=np.nan)
    e = r[1:-1, 1:-1] - (r[:-2, 1:-1] + r[2:, 1:-1] + r[1:-1, :-2] + r[1:-1, 2:]) / 4.0
    e = e[np.isfinite(e)]
    if e.size < MIN_PIXELS:
        return None
    return float(_MAD_TO_STD * np.median(np.abs(e - np.median(e))) / np.sqrt(2.5))

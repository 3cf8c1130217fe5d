"""Stratified samples of the unit square and tangent frames, for cosine-weighted ray directions.

docs/formfactors.md, "The estimator".
"""

from __future__ import annotations

import numpy as np


def stratified_unit_square(n_rays: int, n_points: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Jittered stratified samples, a fresh random rotation of the strata per point.

    Returns
    -------
    u1, u2 : (n_points, n_rays) float64 in [0, 1).
    """
    k = int(np.floor(np.sqrt(n_rays)))
    m = k * k
    i, j = np.divmod(np.arange(m), k)
    u1 = (i[None, :] + rng.random((n_points, m))) / k
    u2 = (j[None, :] + rng.random((n_points, m))) / k
    if m < n_rays:  # top up with plain random samples
        u1 = np.concatenate([u1, rng.random((n_points, n_rays - m))], axis=1)
        u2 = np.concatenate([u2, rng.random((n_points, n_rays - m))], axis=1)
    # Cranley-Patterson rotation of u2 decorrelates neighbouring points
    u2 = (u2 + rng.random((n_points, 1))) % 1.0
    return u1, u2


def stratified_grid(n_rays: int, n_points: int, rng: np.random.Generator,
                    dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Jittered samples on a k1 x k2 grid of strata with k1 k2 = n_rays exactly.

    k1 (strata of u1, i.e. of sin^2 of the polar angle) is the largest divisor
    of ``n_rays`` not above its square root; k2 = n_rays / k1 strata of the
    azimuth u2, rotated at random per point.  Unlike
    :func:`stratified_unit_square` no ray is left unstratified (128 = 8 x 16).

    Returns
    -------
    u1, u2 : (n_points, n_rays) ``dtype`` (float64 or float32) in [0, 1).
    """
    k1 = max(d for d in range(1, int(np.sqrt(n_rays)) + 1) if n_rays % d == 0)
    k2 = n_rays // k1
    i, j = np.divmod(np.arange(n_rays), k2)
    i, j = i.astype(dtype), j.astype(dtype)
    u1 = (i[None, :] + rng.random((n_points, n_rays), dtype=dtype)) * dtype(1.0 / k1)
    u2 = (j[None, :] + rng.random((n_points, n_rays), dtype=dtype)) * dtype(1.0 / k2)
    u2 += rng.random((n_points, 1), dtype=dtype)
    u2 -= u2 >= 1                                       # mod 1, without fmod's cost
    return u1, u2


def tangent_frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents (t, b) with (t, b, n) right-handed (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    bt = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, bt

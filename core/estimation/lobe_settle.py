"""The albedo and lobe of a pixel settled together, where a broad lobe reaches its diffuse-only observations.

A lobe reaching the diffuse-only observations (sigma 0.25 rad is 38 % of its peak at th1 = 20 deg) raises the
albedo, which lowers the specular residual and so the fitted Ks; each specular pass removes the fitted lobe
and estimates again, taking away about a third of the bias.  The passes measure how the pixel's albedo answers
a lobe removed: ``rho_last = rho_0 - J L_removed``.  With ``J L`` taken as proportional to the lobe summed over
the pixel's diffuse-only observations (so ``J L = (rho_0 - rho_last) L / L_removed``) and the residual of a
strong observation moving with the own albedo as its diffuse prediction does (``S = S_last - (rho - rho_last)
E``, ``E`` the prediction per unit albedo), the fixed point of "albedo from the lobe, lobe from the albedo" is
found per pixel without another radiosity solve.  docs/estimation.md, "Broad lobes".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.estimation.classify import Classification
from core.estimation.prediction import diffuse_lobe_terms
from core.estimation.specular import fit_specular

#: iterations of the fixed point at most, and the albedo change (absolute) below which it has settled
ITERATIONS = 30
TOLERANCE = 1e-5
#: the lobe in the diffuse-only observations is taken as at most this multiple of the one the pass removed: the
#: fixed point amplifies the fits' noise by 1 / (1 - q); at 4 the noisy duck's sigma erred by 11.9 % against
#: 8.1 % before; 2.5 is best or near it on the Mitsuba broad lobes (docs/estimation.md, "Broad lobes")
MAX_RATIO = 2.5


@dataclass
class Removed:
    """What the specular passes measured: the first pass's albedo and the lobe the last removal took.

    Attributes
    ----------
    albedo : (H, W, 3) the albedo of the first pass (no lobe removed).
    lobe : (H, W, 3) the lobe the last removal took, summed over each pixel's diffuse-only observations.
    """

    albedo: np.ndarray
    lobe: np.ndarray


@dataclass
class Settled:
    """The settled pixels' albedo (n, 3), residuals (k, n, 3), Ks (n, 3), sigma (n,) and which settled (n,)."""

    albedo: np.ndarray
    S: np.ndarray
    ks: np.ndarray
    sigma: np.ndarray
    settled: np.ndarray


def settle_pass(geom, cls: Classification, px: np.ndarray, diff, removed: Removed, S: np.ndarray, val: np.ndarray,
                theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray, usable: np.ndarray, ks: np.ndarray,
                sigma: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`settle` for the fitted pixels ``px`` (n,) of a pass after the first: the residuals S, Ks and sigma
    settled (as given where not settled); ``diff.albedo`` becomes a new (H, W, 3) array with the settled albedo,
    ``diff.info["lobes_settled"]`` the number of pixels whose albedo it moved."""
    g, th2 = diffuse_lobe_terms(geom, cls, px)
    st = settle(S, val, theta, d, cos_r, usable, geom.rig.light_intensity, removed.albedo.reshape(-1, 3)[px],
                diff.albedo.reshape(-1, 3)[px], removed.lobe.reshape(-1, 3)[px], g, th2, ks, sigma, ok)
    albedo = diff.albedo.copy()              # the first pass's may be shown meanwhile (Progress.partial)
    albedo.reshape(-1, 3)[px[st.settled]] = st.albedo[st.settled]
    moved = st.settled & (np.abs(st.albedo - diff.albedo.reshape(-1, 3)[px]).max(-1) >= TOLERANCE)
    diff.albedo = albedo
    diff.info["lobes_settled"] = int(np.count_nonzero(moved))
    return st.S, st.ks, st.sigma


def settle(S: np.ndarray, val: np.ndarray, theta: np.ndarray, d: np.ndarray, cos_r: np.ndarray, usable: np.ndarray,
           intensity: float, rho0: np.ndarray, rho: np.ndarray, removed: np.ndarray, g: np.ndarray, th2: np.ndarray,
           ks: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> Settled:
    """Iterate albedo and lobe of ``n`` pixels to their common fixed point (the module's note).

    Parameters
    ----------
    S, val : (k, n, 3) the last pass's residuals and the observed values of the fitted observations.
    theta, d, cos_r, usable : (k, n) as in :func:`fit_specular`; ``intensity`` the rig's.
    rho0, rho : (n, 3) the first and the last pass's albedo; removed : (n, 3) the lobe the last removal took,
        summed over the diffuse-only observations; g, th2 : (k, n) :func:`diffuse_lobe_terms`.
    ks, sigma, ok : the last pass's fit (n, 3), (n,), (n,).

    Returns
    -------
    :class:`Settled`; where ``settled`` is False the inputs are returned unchanged.

    The albedo ``x`` solves ``f(x) = x``, ``f`` the albedo that the lobe fitted at ``x`` implies; a secant step
    per channel (``f`` is near linear, slope ``q`` in (0, 1)), a plain one where the secant is not safe.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        E = (val - S) / rho[None]                                  # the diffuse prediction per unit own albedo
    dr = rho0 - rho
    live = (ok & np.isfinite(E).all(axis=(0, 2)) & (removed > 0).all(-1) & np.isfinite(dr).all(-1)
            & (rho > 0).all(-1))
    out = Settled(rho.copy(), S.copy(), ks.copy(), sigma.copy(), np.zeros(len(ok), bool))
    a = np.flatnonzero(live)                                        # the pixels still iterating
    x, prev = rho[a], None                                          # prev: the last (x, f(x) - x)
    for _ in range(ITERATIONS):
        if a.size == 0:
            break
        s_a = S[:, a] - (x - rho[a])[None] * E[:, a]
        k_a, sg_a, ok_a = fit_specular(s_a, theta[:, a], d[:, a], cos_r[:, a], usable[:, a], intensity)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            lobe = k_a * (g[:, a] * np.exp(-th2[:, a] / (2.0 * np.square(sg_a)))).sum(0)[:, None]
            step = rho0[a] - dr[a] * np.clip(lobe / removed[a], 0.0, MAX_RATIO) - x
        ok_a &= np.isfinite(step).all(-1)
        done = ok_a & (np.abs(step).max(-1) < TOLERANCE)
        keep = a[done]
        out.albedo[keep], out.S[:, keep], out.ks[keep], out.sigma[keep] = x[done], s_a[:, done], k_a[done], sg_a[done]
        out.settled[keep] = True
        go = ok_a & ~done                                           # a failed fit leaves the pixel as it was
        nxt = x + step
        if prev is not None:
            px, pstep = prev
            with np.errstate(invalid="ignore", divide="ignore"):
                slope = (step - pstep) / (x - px)                   # of f(x) - x: q - 1
                secant = x - step / slope
            safe = np.isfinite(secant) & (slope > -1.0) & (slope < -0.05)
            nxt = np.where(safe, secant, nxt)
        a, x, prev = a[go], nxt[go], (x[go], step[go])
    return out

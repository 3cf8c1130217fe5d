"""The neighbours' interreflected irradiance moved to the receiving patch's light position (beyond the paper).

``refined`` brings neighbour j's observed radiosity to patch i's light position p_i by moving its
direct part, ``B_j^obs + rho_j (H_j(p_i) - H_j^obs)``, and so keeps the irradiance j itself
gathered as it was observed.  Across a concavity the two faces are seen from head angles far
apart, and what j gathers changes with the light as much as its direct part (the Mitsuba board
read -1.1 to -1.8 % beyond 20 mm of the crease).  :func:`indirect_shift` predicts the change,
``G_j(p_i) - G_j(p_j^obs)`` per form-factor entry, from radiosity solves of every light at
sampled head angles (columns), interpolated in column.
docs/estimation.md, "What a neighbour gathers, moved to p_i".
"""

from __future__ import annotations

from collections.abc import Generator, Sequence

import numpy as np
import scipy.sparse as sp

from core.indexing import take_pairs
from core.parallel import ordered_map
from core.progress import Progress
from core.scene import SessionGeometry, radiosity

#: head angles (sampled columns) at which each light's interreflection is solved, at most W
DEFAULT_SAMPLES = 16
#: an entry (i, j) is shifted when the form-factor row sums of i and j multiply to at least this:
#: both gather (a concavity); elsewhere what j gathers is too little for its change to matter
MIN_GATHER_PRODUCT = 0.005
#: ... and when what j gathered carries at least this share of row i's H + G to it (the shift moves
#: a part of that: the entries left out move the duck's albedo by well under 0.1 %)
MIN_ENTRY_SHARE = 2e-4
#: relative tolerance of the sampled radiosity solves (the shift is a correction of G)
SOLVE_TOL = 1e-3


def sample_columns(width: int, wrap: bool, samples: int) -> np.ndarray:
    """(A,) int64 sorted columns to solve at: evenly spread, the last column too without ``wrap``."""
    a = max(2, min(int(samples), width))
    if wrap:
        return np.unique(np.round(np.arange(a) * width / a).astype(np.int64) % width)
    return np.unique(np.round(np.linspace(0, width - 1, a)).astype(np.int64))


def column_weights(x: np.ndarray, cols: np.ndarray, width: int, wrap: bool
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation of column coordinates ``x`` (n,) between sampled ``cols`` (A,).

    Returns indices ``i0``, ``i1`` (n,) into ``cols`` and the weight ``f`` (n,) of ``i1``;
    periodic with ``wrap``, clamped to the sampled range without.
    """
    c = cols.astype(np.float64)
    if wrap:
        c = np.append(c, c[0] + width)
        x = np.mod(x - c[0], width) + c[0]
    else:
        x = np.clip(x, c[0], c[-1])
    i0 = np.clip(np.searchsorted(c, x, side="right") - 1, 0, len(c) - 2)
    f = (x - c[i0]) / (c[i0 + 1] - c[i0])
    i1 = i0 + 1
    if wrap:
        i1 = i1 % len(cols)
    return i0, i1, f


def patch_columns(geom: SessionGeometry) -> np.ndarray:
    """(P,) float64: each patch's column coordinate, between its two columns (as its light position)."""
    return (geom.patch_pixels[:, 0] % geom.shape[1]).astype(np.float64) + 0.5


def _system(F: sp.csr_matrix, gathers: np.ndarray) -> tuple:
    """The patches the ``gathers`` (P,) bool ones depend on, their form factors, and the rows'.

    Only the gathering patches gather in the solve (the others' radiosity is their direct part:
    third order).  Returns ``need`` (N,) ids, ``F`` among them (N, N) with non-gathering rows
    empty, and the gathering rows onto ``need`` (R, N) float32, with ``rows`` (R,) ids.
    """
    rows = np.nonzero(gathers)[0]
    mark = gathers.copy()
    mark[F[rows].indices] = True
    need = np.nonzero(mark)[0]
    f_rows = F[rows][:, need]
    keep = sp.diags(gathers[need].astype(np.float64))
    return (need, (keep @ F[need][:, need]).tocsr(), f_rows.astype(np.float32)), rows


def sampled_indirect(geom: SessionGeometry, system: tuple, light: int, rho: np.ndarray,
                     cols: np.ndarray) -> np.ndarray:
    """(R, A, 3) irradiance ``G = F B`` that the rows of ``system`` gather under ``light`` at columns ``cols``.

    ``system``: patches ``need`` (N,) that the rows depend on, ``F`` among them (N, N) and the rows'
    ``F`` onto them (R, N).  ``B = rho (H + F B)`` on ``need`` for the A light positions at once
    (float32 sweeps), H with shadows.  ``rho`` (P, 3).
    """
    need, f_need, f_rows = system
    pos = geom.light_positions(light)[cols]                                  # (A, 3)
    H = geom.irradiance_from(geom.patch_centroids[need], geom.patch_normals[need], pos)    # (N, A)
    B = radiosity.solve(f_need, rho[need], irradiance=np.repeat(H[..., None], 3, axis=2), tol=SOLVE_TOL,
                        dtype=np.float32)
    return np.asarray(f_rows @ B.reshape(B.shape[0], -1)).reshape(f_rows.shape[0], len(cols), 3)


def indirect_shift(geom: SessionGeometry, F: sp.csr_matrix, lights: Sequence[int], terms: list, rho: np.ndarray,
                   trusted: np.ndarray, samples: int = DEFAULT_SAMPLES
                   ) -> Generator[Progress, None, list[np.ndarray]]:
    """Job (yields Progress("interreflection shift", done, k)): per entry of each term, (nnz, 3) ``dG``.

    For entry (i, j) of :class:`core.estimation.gather.LightTerms` ``t``: ``G_j(p_i) - G_j(p_j^src)``,
    j's gathered irradiance under ``t``'s light at i's column minus that under the light of j's
    observation (``t.src``) at j's own column; ``G_j(p_i)`` alone where that observation is not
    ``trusted`` (k, P) (the refinement then predicts j's whole radiosity).  ``rho`` (P, 3) filled albedo.
    """
    k = len(lights)
    w = geom.shape[1]
    cols = sample_columns(w, geom.wrap, samples)
    xc = patch_columns(geom)
    fsum = np.asarray(F.sum(axis=1)).ravel()
    carried, den = _second_bounce(F, terms, rho)
    ents = []
    for t in terms:
        r = np.repeat(t.rows, np.diff(t.f_sub.indptr))
        j = t.f_sub.indices
        share = t.f_sub.data[:, None] * carried[j] >= MIN_ENTRY_SHARE * den[r]        # (nnz, 3)
        on = (fsum[r] * fsum[j] >= MIN_GATHER_PRODUCT) & share.any(axis=1)
        ents.append((r, j, on))
    seen = np.zeros(geom.n_patches, bool)
    for _, j, on in ents:
        seen[j[on]] = True
    if not seen.any():                      # nothing gathers enough for its change to matter
        yield Progress("interreflection shift", k, k)
        return [np.zeros((j.shape[0], 3)) for _, j, _ in ents]
    system, rows = _system(F, seen)
    slot = np.full(geom.n_patches, -1, np.int64)
    slot[rows] = np.arange(rows.shape[0])
    new = [np.zeros((j.shape[0], 3)) for _, j, _ in ents]
    old = [np.zeros((j.shape[0], 3)) for _, j, _ in ents]
    yield Progress("interreflection shift", 0, k)
    used = [([n for n, t in enumerate(terms) if t.light_index == li and ents[n][2].any()],
             [n for n, t in enumerate(terms) if np.any(ents[n][2] & (t.src == li))]) for li in range(k)]
    solved = [li for li in range(k) if used[li][0] or used[li][1]]
    # each light's solves are independent: two at once keep both cores busy between the products
    Gs = ordered_map(lambda li: sampled_indirect(geom, system, lights[li], rho, cols), solved)
    for li in range(k):
        if li in solved:
            G = next(Gs)                                                     # (R, A, 3)
            for n in used[li][0]:
                r, j, on = ents[n]
                new[n][on] = _interpolate(G, slot[j[on]], xc[r[on]], cols, w, geom.wrap)
            for n in used[li][1]:
                r, j, on = ents[n]
                m = on & (terms[n].src == li)
                old[n][m] = _interpolate(G, slot[j[m]], xc[j[m]], cols, w, geom.wrap)
        yield Progress("interreflection shift", li + 1, k)
    out = []
    for n, t in enumerate(terms):
        _, j, _ = ents[n]
        ok = take_pairs(trusted, t.src, j)
        out.append(np.where(ok[:, None], new[n] - old[n], new[n]))
    return out


def _second_bounce(F: sp.csr_matrix, terms: list, rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per patch (P, 3), each channel: ``rho_j G_j``, the part of its radiosity it gathered, and ``H + G``.

    ``G_j = F_j B`` and ``H_j + G_j = B_j / rho_j`` from the observed radiosity B brought to each
    patch's own light position (0 for patches no term refers to): the shift of entry (i, j)
    moves a part of ``F_ij rho_j G_j``, against row i's ``H_i + G_i``.  Every channel: a red
    patch's green gathers 1/300 of its red's (albedo 0.9 against 0.05), and gating on one channel
    left the red unshifted.
    """
    b = np.zeros((F.shape[0], 3))
    for t in terms:
        b[t.rows] = np.maximum(b[t.rows], np.nan_to_num(t.b_self))
    with np.errstate(invalid="ignore", divide="ignore"):
        den = np.where(rho > 0, b / rho, 0.0)
    return rho * (F @ b), np.nan_to_num(den)


def _interpolate(G: np.ndarray, at: np.ndarray, x: np.ndarray, cols: np.ndarray, width: int,
                 wrap: bool) -> np.ndarray:
    """(n, 3): ``G`` (R, A, 3) of rows ``at`` (n,) interpolated to column coordinates ``x`` (n,)."""
    i0, i1, f = column_weights(x, cols, width, wrap)
    return (1.0 - f)[:, None] * take_pairs(G, at, i0) + f[:, None] * take_pairs(G, at, i1)

"""Radiosity solves shared by the estimation, the simulator and relighting.

:func:`solve` iterates ``B = E + rho F B`` (``B``: radiosity, pi times the Lambertian radiance,
W/mm^2 in the contract's units), or ``B = rho (H + F B)`` for a point light with direct irradiance
``H``, with many right-hand sides at once (e.g. one per light position, one sparse product per
sweep).  With ``q = max_i rho_i sum_j F_ij < 1`` a sweep is a contraction and the error left after
a change ``delta`` is at most ``q / (1 - q) * delta``, which the convergence test bounds.
docs/formfactors.md, "Radiosity solves".
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve_triangular

from core.errors import InvalidInput, ReflectScanError
from core.parallel import thread_count


class NotConverged(ReflectScanError):
    """The radiosity iteration did not reach its tolerance within ``max_iter`` sweeps."""


#: below this many multiply-adds a product runs on the calling thread
_PARALLEL_MIN_FLOPS = 2_000_000


class _Product:
    """``F @ X`` split by row blocks over threads (scipy's sparse product releases the GIL)."""

    def __init__(self, F: sp.csr_matrix, pool: ThreadPoolExecutor | None, workers: int):
        self.F = F
        self.pool = pool
        n = F.shape[0]
        cuts = np.searchsorted(F.indptr, np.linspace(0, F.nnz, workers + 1)).clip(0, n)
        cuts[0], cuts[-1] = 0, n
        self.bounds = [(int(a), int(b)) for a, b in itertools.pairwise(cuts) if b > a]
        self.blocks = [F[a:b] for a, b in self.bounds]

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        if self.pool is None or len(self.blocks) < 2 or self.F.nnz * X.shape[1] < _PARALLEL_MIN_FLOPS:
            return self.F @ X
        out = np.empty((self.F.shape[0], X.shape[1]), dtype=np.result_type(self.F.dtype, X.dtype))

        def work(i: int) -> None:
            a, b = self.bounds[i]
            out[a:b] = self.blocks[i] @ X

        for f in [self.pool.submit(work, i) for i in range(len(self.blocks))]:
            f.result()
        return out


def _as_columns(x: np.ndarray, n: int, name: str, dtype=np.float64) -> tuple[np.ndarray, tuple[int, ...]]:
    a = np.asarray(x, dtype=dtype)
    if a.ndim < 1 or a.shape[0] != n:
        raise InvalidInput(f"{name} must have one row per patch ({n}); got shape {a.shape}")
    return a.reshape(n, int(np.prod(a.shape[1:], dtype=np.int64))), a.shape


def _reflectance_columns(reflectance: np.ndarray, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """Broadcast (n,), (n, c) reflectance against a right-hand side of ``shape`` (n, ..., c)."""
    r = np.asarray(reflectance, dtype=dtype)
    n = shape[0]
    if r.shape[0] != n:
        raise InvalidInput(f"reflectance must have one row per patch ({n}); got shape {r.shape}")
    try:
        if r.ndim == 1:          # one value per patch for every column
            r = r.reshape((n,) + (1,) * (len(shape) - 1))
        else:                    # (n, c) against (n, k, c): insert the middle axes
            r = r.reshape((n,) + (1,) * (len(shape) - r.ndim) + r.shape[1:])
        r = np.broadcast_to(r, shape)
    except ValueError:
        raise InvalidInput(f"reflectance of shape {np.shape(reflectance)} does not fit a right-hand "
                           f"side of shape {shape}") from None
    return np.ascontiguousarray(r).reshape(n, int(np.prod(shape[1:], dtype=np.int64)))


def _check_matrix(F, n: int | None = None) -> sp.csr_matrix:
    if not sp.issparse(F):
        F = sp.csr_matrix(np.asarray(F, dtype=np.float64))
    if F.format != "csr" or F.dtype != np.float64:
        F = sp.csr_matrix(F, dtype=np.float64)
    if F.shape[0] != F.shape[1] or (n is not None and F.shape[0] != n):
        raise InvalidInput(f"form factors must be square (n, n) with n = {n}; got {F.shape}")
    return F


def solve(F, reflectance: np.ndarray, emission: np.ndarray | None = None, *,
          irradiance: np.ndarray | None = None, tol: float = 1e-6, max_iter: int = 1000,
          method: str = "jacobi", B0: np.ndarray | None = None, dtype=np.float64) -> np.ndarray:
    """Radiosity ``B = E + rho F B`` by iteration.

    Parameters
    ----------
    F : (n, n) sparse (csr), form factors; row i gathers onto patch i.
    reflectance : (n,) or (n, c) diffuse albedo rho per patch (and channel).
    emission : (n, ..., c) or (n,) E, radiosity leaving each patch before any
        interreflection (W/mm^2).  Extra middle axes are independent
        right-hand sides, e.g. (n, k, 3) for k light positions.
    irradiance : instead of ``emission``, the direct irradiance H (same
        shapes): then ``E = rho * H`` and ``B = rho (H + F B)``.
    tol : stop when the bound on the remaining error, relative to max |B|,
        falls below ``tol`` (see the module docstring).
    max_iter : at most this many sweeps.
    method : ``"jacobi"`` (``B <- E + rho F B``) or ``"gauss-seidel"`` (the
        lower triangle of F uses the values of the current sweep: one
        triangular solve per sweep; fewer sweeps, each dearer).
    B0 : optional start (same shape as E); E by default.
    dtype : float type of the sweeps (``np.float32`` halves the memory traffic
        when there are many right-hand sides; the result has that type).

    Returns
    -------
    B : same shape as ``emission`` (or ``irradiance``), W/mm^2.

    Raises
    ------
    NotConverged when ``max_iter`` sweeps do not reach ``tol``.
    InvalidInput on shapes that do not fit.
    """
    F, E, rho, shape = _system(F, reflectance, emission, irradiance, dtype)
    B = E.copy() if B0 is None else _as_columns(B0, F.shape[0], "B0")[0].astype(dtype)
    if B.shape != E.shape:
        raise InvalidInput(f"B0 must have the shape of the right-hand side {shape}")
    rowsum = np.asarray(F.sum(axis=1)).ravel()
    q = float(np.max(rowsum[:, None] * rho, initial=0.0))
    if method not in ("jacobi", "gauss-seidel"):
        raise InvalidInput(f"unknown radiosity method {method!r}: use 'jacobi' or 'gauss-seidel'")
    return _iterate(F, rho, E, B, method, q, tol, max_iter).reshape(shape)


def _system(F, reflectance: np.ndarray, emission: np.ndarray | None, irradiance: np.ndarray | None,
            dtype) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray, tuple[int, ...]]:
    """The checked system of :func:`solve`: F (n, n), E and rho (n, m) in ``dtype``, and the shape of E."""
    src = emission if emission is not None else irradiance
    if src is None or (emission is not None and irradiance is not None):
        raise InvalidInput("give exactly one of emission and irradiance")
    F = _check_matrix(F)
    n = F.shape[0]
    # many right-hand sides in float32: the sweeps are memory-bound, and so is building them
    E, shape = _as_columns(src, n, "emission" if emission is not None else "irradiance", dtype)
    rho = _reflectance_columns(reflectance, shape, dtype)
    if irradiance is not None:
        E = rho * E
    if dtype != np.float64:
        F = F.astype(dtype)
    return F, E, rho, shape


def _iterate(F: sp.csr_matrix, rho: np.ndarray, E: np.ndarray, B: np.ndarray, method: str, q: float,
             tol: float, max_iter: int) -> np.ndarray:
    """Sweeps of ``method`` from ``B`` (n, m) until the error bound for contraction ``q`` is below ``tol``."""
    bound = q / (1.0 - q) if q < 1.0 else np.inf
    with ThreadPoolExecutor(thread_count()) as pool:
        if method == "jacobi":
            P = _Product(F, pool, thread_count())

            def sweep(B: np.ndarray) -> np.ndarray:
                out = np.asarray(P @ B)
                np.multiply(rho, out, out=out)
                out += E
                return out
        else:
            lower = sp.tril(F, k=-1, format="csr")
            U = _Product(sp.triu(F, k=0, format="csr"), pool, thread_count())

            def sweep(B: np.ndarray) -> np.ndarray:
                # (I - rho L) B_new = E + rho U B_old
                return _lower_solve(lower, rho, E + rho * (U @ B))

        for _ in range(max_iter):
            new = sweep(B)
            np.subtract(new, B, out=B)                  # the old B is not needed again
            delta = _max_abs(B)
            B = new
            scale = _max_abs(B)
            # without a contraction (q >= 1) only the step itself can be tested
            if delta * (bound if np.isfinite(bound) else 1.0) <= tol * scale or scale == 0.0:
                return B
    raise NotConverged(f"radiosity did not converge in {max_iter} sweeps (contraction factor {q:.4f}; "
                       "reflectance times form-factor row sums must stay below 1)")


def _max_abs(x: np.ndarray) -> float:
    """max |x| (0 for an empty array) without an array of absolute values."""
    return float(max(np.max(x, initial=0.0), -np.min(x, initial=0.0)))


def _lower_solve(lower: sp.csr_matrix, rho: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve (I - diag(rho) L) x = rhs for strictly lower L; rho and rhs (n, m).

    Columns that share a reflectance column share one triangular solve.
    """
    uniq, inverse = np.unique(rho.T, axis=0, return_inverse=True)
    out = np.empty_like(rhs)
    for g in range(uniq.shape[0]):
        cols = np.nonzero(inverse.ravel() == g)[0]
        M = (sp.diags(-uniq[g]) @ lower).tocsr()
        out[:, cols] = spsolve_triangular(M, rhs[:, cols], lower=True, unit_diagonal=True)
    return out


def gather_irradiance(F, B: np.ndarray) -> np.ndarray:
    """Irradiance each patch receives from the others: ``sum_j F_ij B_j``.

    Parameters
    ----------
    F : (n, n) sparse form factors.
    B : (n, ...) radiosity, W/mm^2 (any trailing axes).

    Returns
    -------
    (n, ...) irradiance, W/mm^2, shaped like ``B``.
    """
    b = np.asarray(B, dtype=np.float64)
    F = _check_matrix(F, b.shape[0])
    X = b.reshape(b.shape[0], int(np.prod(b.shape[1:], dtype=np.int64)))
    if F.nnz * X.shape[1] < _PARALLEL_MIN_FLOPS:
        return np.asarray(F @ X).reshape(b.shape)
    with ThreadPoolExecutor(thread_count()) as pool:
        return (_Product(F, pool, thread_count()) @ X).reshape(b.shape)


def total_power(areas: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Power leaving the surface: ``sum_i A_i B_i``.

    Parameters
    ----------
    areas : (n,) mm^2.
    B : (n, ...) W/mm^2.

    Returns
    -------
    (...) W, one per trailing index.
    """
    b = np.asarray(B, dtype=np.float64)
    return np.tensordot(np.asarray(areas, dtype=np.float64), b, axes=(0, 0))

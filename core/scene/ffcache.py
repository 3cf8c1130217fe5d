"""The form-factor cache file (``DIR/cache/formfactors.npz``): front and back matrices, own-ray shares, a key.

A file whose key differs (other range, rays, seed, strips or cache version) or that cannot be
read is ignored and rebuilt; it is written atomically.  docs/formfactors.md.
"""

from __future__ import annotations

import io
import os

import numpy as np
import scipy.sparse as sp

from core.session import atomic


def write(path, key: str, F: sp.csr_matrix, back: sp.csr_matrix, own: np.ndarray) -> None:
    """Write the (P, P) front and back form factors and the (P,) own-ray shares with ``key`` (float32 values)."""
    buf = io.BytesIO()
    F, back = F.tocsr(), back.tocsr()
    np.savez(buf, key=np.array(key), shape=np.array(F.shape), data=F.data.astype(np.float32),
             indices=F.indices, indptr=F.indptr, back_data=back.data.astype(np.float32),
             back_indices=back.indices, back_indptr=back.indptr, own=np.asarray(own, np.float32))
    atomic.write_bytes(path, buf.getvalue())


def _csr(z, prefix: str, n: int) -> sp.csr_matrix:
    """The (n, n) csr matrix stored as ``{prefix}data``, ``{prefix}indices``, ``{prefix}indptr``, checked in full:
    scipy trusts the index arrays, and a file whose CRC holds but whose ``indptr`` runs past its ``indices``
    (another version's file, a bad disk) made the sparse products read out of bounds (a segmentation fault).

    Raises ValueError when the arrays are not a well-formed matrix of finite, non-negative factors.
    """
    data, indices, indptr = z[f"{prefix}data"], z[f"{prefix}indices"], z[f"{prefix}indptr"]
    if not (data.dtype.kind == "f" and indices.dtype.kind == indptr.dtype.kind == "i"
            and data.ndim == indices.ndim == indptr.ndim == 1 and len(indptr) == n + 1
            and len(data) == len(indices) and indptr[0] == 0 and indptr[-1] == len(indices)):
        raise ValueError(f"{prefix}matrix: arrays of the wrong type or length")
    if np.any(np.diff(indptr) < 0) or (len(indices) and not (indices.min() >= 0 and indices.max() < n)):
        raise ValueError(f"{prefix}matrix: indices outside the matrix")
    if not np.all(np.isfinite(data)) or np.any(data < 0):
        raise ValueError(f"{prefix}matrix: factors that are not finite and non-negative")
    return sp.csr_matrix((data.astype(np.float64), indices, indptr), shape=(n, n))


def _load(z, n: int) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray]:
    """The front and back matrices and own-ray shares of an open npz, or ValueError when they are malformed."""
    own = z["own"]
    if own.dtype.kind != "f" or own.shape != (n,) or not np.all(np.isfinite(own)):
        raise ValueError("own-ray shares of the wrong type or length, or not finite")
    return _csr(z, "", n), _csr(z, "back_", n), own.astype(np.float64)


def is_readable(path) -> bool:
    """False for a damaged cache file (empty, truncated, not an npz, malformed matrices)."""
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            shape = tuple(int(x) for x in z["shape"])
            if "key" not in z.files or str(z["key"]) == "" or len(shape) != 2 or shape[0] != shape[1]:
                return False
            _load(z, shape[0])
            return True
    except Exception:  # noqa: BLE001 - whatever a damaged file raises (EOFError, BadZipFile, ...)
        return False


def read(path, key: str, n: int) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray] | None:
    """The cached front and back matrices and own-ray shares if the key matches, else None (stale, damaged,
    malformed or non-regular: ignored)."""
    if not os.path.isfile(path):
        return None
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            if str(z["key"]) != key or tuple(z["shape"]) != (n, n):
                return None
            return _load(z, n)
    except Exception:  # noqa: BLE001 - whatever a damaged file raises (a flipped zip version: NotImplementedError)
        return None

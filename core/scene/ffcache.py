"""The form-factor cache file (``DIR/cache/formfactors.npz``): front and back matrices, own-ray shares, a key.

A file whose key differs (other range, rays, seed, strips or cache version) or that cannot be
read is ignored and rebuilt; it is written atomically.  docs/formfactors.md.
"""

from __future__ import annotations

import io
import os
import zipfile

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


def is_readable(path) -> bool:
    """False for a damaged cache file (empty, truncated, not an npz)."""
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            return "key" in z.files and str(z["key"]) != ""
    except Exception:  # noqa: BLE001 - whatever a damaged file raises (EOFError, BadZipFile, ...)
        return False


def read(path, key: str, n: int) -> tuple[sp.csr_matrix, sp.csr_matrix, np.ndarray] | None:
    """The cached front and back matrices and own-ray shares if the key matches, else None (stale, damaged
    or non-regular: ignored)."""
    if not os.path.isfile(path):
        return None
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            if str(z["key"]) != key or tuple(z["shape"]) != (n, n) or z["own"].shape != (n,):
                return None
            return (sp.csr_matrix((z["data"].astype(np.float64), z["indices"], z["indptr"]), shape=(n, n)),
                    sp.csr_matrix((z["back_data"].astype(np.float64), z["back_indices"], z["back_indptr"]),
                                  shape=(n, n)),
                    z["own"].astype(np.float64))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None

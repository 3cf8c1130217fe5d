"""Row gathers that numpy's fancy indexing does several times slower.

``a[idx]`` on an (n, 3) array and ``a[i, j]`` on a (k, n, ...) one copy element by element;
``np.take`` along the first axis copies whole rows (3 to 16 times faster on the estimation's
form-factor entries, the same values).
"""

from __future__ import annotations

import numpy as np


def take_rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``a[idx]``: rows ``idx`` (any shape of ints) of ``a`` (n, ...)."""
    return np.take(a, idx, axis=0)


def take_pairs(a: np.ndarray, i: np.ndarray | int, j: np.ndarray) -> np.ndarray:
    """``a[i, j]`` for ``a`` (k, n, ...) and ints ``i`` (or one int) and ``j`` of one shape."""
    a = np.ascontiguousarray(a)
    flat = a.reshape((a.shape[0] * a.shape[1],) + a.shape[2:])
    return np.take(flat, np.asarray(i, np.int64) * a.shape[1] + j, axis=0)

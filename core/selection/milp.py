"""The exact minimum number of lights, by integer programming: a reference for the greedy."""

from __future__ import annotations

import numpy as np

from core.selection.greedy import SPECULAR_NEED, TR, TR_DIFFUSE, _Coverage
from core.selection.measurability import Measurability


def fewest_lights(meas: Measurability, tr: float = TR, *, tr_diffuse: float = TR_DIFFUSE,
                  time_limit_s: float = 60.0) -> tuple[int | None, list[int]]:
    """The smallest set of candidates meeting the stopping rule, by integer programming.

    Minimises the number of lights such that the diffuse ratio is at least
    ``tr_diffuse`` times the all-candidate diffuse ratio and the specular
    ratio ``tr`` times the all-candidate one (scipy's HiGHS MILP over the distinct coverage patterns of the
    pixels).  A reference for the greedy result: it tells whether many lights
    are needed because of the rig, not the greedy choice.

    Returns
    -------
    (number of lights or None if not solved within the time limit, the lights).
    """
    from scipy.optimize import LinearConstraint, milp
    from scipy.sparse import csr_matrix, hstack, identity

    cov = _Coverage(meas)
    n = cov.d.shape[0]
    groups = []                      # (patterns (G, n), need, pixel weights (G,), goal in pixels)
    for mat, need, share in ((cov.d, 1, tr_diffuse), (cov.s, SPECULAR_NEED, tr)):
        reach = mat.sum(0) >= need
        if np.any(reach):
            pat, weight = np.unique(mat[:, reach].T, axis=0, return_counts=True)
            groups.append((pat.astype(float), need, weight, share * reach.sum() - 1e-9))
    if not groups:
        return 0, []
    n_y = sum(len(g[0]) for g in groups)
    cons = []
    off = 0
    for pat, need, weight, goal in groups:
        g = len(pat)
        # a pattern counts (y_g = 1) only if its lights cover it `need` times; enough patterns must count
        y = hstack([csr_matrix((g, off)), -need * identity(g), csr_matrix((g, n_y - off - g))])
        cons.append(LinearConstraint(hstack([csr_matrix(pat), y]).tocsr(), 0, np.inf))
        row = np.zeros(n + n_y)
        row[n + off:n + off + g] = weight
        cons.append(LinearConstraint(row[None, :], goal, np.inf))
        off += g
    c = np.concatenate([np.ones(n), np.zeros(n_y)])
    res = milp(c, constraints=cons, integrality=np.ones(n + n_y), bounds=(0, 1),
               options={"time_limit": time_limit_s})
    if res.x is None or res.status not in (0,):
        return None, []
    lights = [int(i) for i in np.flatnonzero(res.x[:n] > 0.5)]
    return len(lights), lights

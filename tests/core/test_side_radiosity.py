"""The completed back sides' radiosity gathered by the rows (core.estimation.completion).

Against a dense linear solve written out here: ``B_c = rho_c (H_c + Ff b + Fb B_c)`` (b the scanned
patches' radiosity, observed where trusted, else ``rho H``), gathered by the rows as
``sum_c Fin_ic rho_c (H_c(p_i) + Ff_c b + Fb_c B_c)``; several lights at once against one at a time.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from core.estimation import completion as cpl
from core.scene.completion import Completion

P, C, R = 40, 12, 9     # scanned patches, completed sides, rows


def _setup(seed: int = 0):
    rng = np.random.default_rng(seed)
    sides = np.sort(rng.choice(P, C, replace=False))
    f_front = sp.random(C, P, density=0.3, random_state=rng, format="csr") * 0.1
    f_back = sp.random(C, C, density=0.4, random_state=rng, format="csr") * 0.15
    f_back.setdiag(0.0)
    f_back.eliminate_zeros()
    comp = Completion(sides, sp.random(P, C, density=0.3, random_state=rng, format="csr") * 0.1,
                      f_front, f_back.tocsr(), rng.integers(0, P, C))
    parts = []
    for _ in range(4):
        f_rows = sp.random(R, C, density=0.5, random_state=rng, format="csr") * 0.2
        parts.append(cpl._LightPart(f_rows, rng.uniform(0, 2, f_rows.nnz), rng.uniform(0, 2, C)))
    rho = rng.uniform(0.1, 0.9, (P, 3))
    b_obs = rng.uniform(0, 1, (4, P, 3))
    h_obs = rng.uniform(0, 2, (4, P))
    trusted = rng.random((4, P)) > 0.3
    return comp, parts, rho, b_obs, h_obs, trusted


def _dense(comp, part, rho, b_obs, h_obs, trusted) -> np.ndarray:
    rho_c = rho[comp.neighbour]
    b = np.where(trusted[:, None], b_obs, rho * h_obs[:, None])
    fs = comp.f_front.toarray() @ b
    fb = comp.f_back.toarray()
    out = np.zeros((R, 3))
    for ch in range(3):
        b_c = np.linalg.solve(np.eye(C) - rho_c[:, ch, None] * fb, rho_c[:, ch] * (part.h_own + fs[:, ch]))
        g_c = fs[:, ch] + fb @ b_c
        fr = part.f_rows.tocoo()
        order = np.lexsort((fr.col, fr.row))       # csr order: h_entry follows it
        r, c = fr.row[order], fr.col[order]
        np.add.at(out[:, ch], r, fr.data[order] * rho_c[c, ch] * (part.h_entry + g_c[c]))
    return out


def test_one_light_matches_the_dense_solve():
    """Eight Jacobi sweeps with these weak couplings (row sums below 0.15 x 0.9) land within 1e-6."""
    comp, parts, rho, b_obs, h_obs, trusted = _setup()
    for i in range(4):
        got = cpl.side_radiosity_gather(comp, parts[i], rho, b_obs[i], h_obs[i], trusted[i])
        want = _dense(comp, parts[i], rho, b_obs[i], h_obs[i], trusted[i])
        assert np.abs(want).max() > 0.01
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)


def test_several_lights_at_once_are_each_lights_own_bit_for_bit():
    comp, parts, rho, b_obs, h_obs, trusted = _setup(1)
    which = [3, 0, 2]
    many = cpl.side_radiosity_gather_many(comp, [parts[i] for i in which], rho, b_obs, h_obs, trusted, which)
    assert len(many) == 3
    for out, i in zip(many, which, strict=True):
        one = cpl.side_radiosity_gather(comp, parts[i], rho, b_obs[i], h_obs[i], trusted[i])
        np.testing.assert_array_equal(out, one)
    assert not np.array_equal(many[0], many[1])


def test_sides_that_see_no_scanned_patch():
    """Only other sides and the rows' light: no front column at all (the report's small spheres)."""
    comp, parts, rho, b_obs, h_obs, trusted = _setup(2)
    comp = Completion(comp.sides, comp.f_in, sp.csr_matrix((C, P)), comp.f_back, comp.neighbour)
    many = cpl.side_radiosity_gather_many(comp, parts[:2], rho, b_obs, h_obs, trusted, [0, 1])
    for out, i in zip(many, [0, 1], strict=True):
        np.testing.assert_allclose(out, _dense(comp, parts[i], rho, b_obs[i], h_obs[i], trusted[i]),
                                   rtol=1e-6, atol=1e-9)
        assert out.max() > 0.01

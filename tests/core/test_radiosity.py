"""Radiosity solves against closed forms: two patches, the integrating sphere, energy balance.

Integrating sphere (derivation).  Inside a closed sphere of area A the form
factor from any point to a patch j is A_j / A.  With B = rho (H + G), G_i =
sum_j F_ij B_j = (1/A) sum_j A_j B_j is the same for every patch, whatever H:

    G = (1/A) sum_j A_j rho (H_j + G) = rho Phi / A + rho G
    =>  G = rho Phi / (A (1 - rho)),   sum_j A_j B_j = rho Phi / (1 - rho)

with Phi = sum_j A_j H_j the direct power (4 pi I for a point light of
intensity I anywhere inside).  So an off-centre light, which gives a very
uneven direct H, still gives a uniform indirect irradiance.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from core.errors import InvalidInput
from core.scene import (
    DEFAULT_RAYS_PER_PATCH,
    NotConverged,
    RayScene,
    face_normals,
    gather_irradiance,
    patch_areas,
    patch_form_factors,
    solve,
    total_power,
)

RADIUS = 100.0        # mm
INTENSITY = 2.5e5     # the contract's light_intensity units


def icosphere(subdivisions: int, radius: float = RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """Geodesic sphere about the origin, triangles wound to face inward.

    Returns
    -------
    vertices (V, 3) mm, faces (20 * 4**subdivisions, 3).
    """
    t = (1 + 5**0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = f
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int, cache: dict[tuple[int, int], int] = cache) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return radius * np.array(verts), np.array(faces)[:, ::-1]   # outward winding reversed


def point_light_irradiance(vertices, faces, light) -> np.ndarray:
    """(F,) direct irradiance I cos / d^2 at the triangle centroids (no occlusion: convex from inside)."""
    n, _ = face_normals(vertices, faces)
    c = vertices[faces].mean(axis=1)
    to = np.asarray(light, float) - c
    d = np.linalg.norm(to, axis=1)
    return INTENSITY * np.clip(np.einsum("ij,ij->i", n, to) / d, 0, None) / d**2


LIGHTS = [(0.0, 0.0, 0.0), (30.0, 20.0, -10.0), (-60.0, 10.0, 40.0), (0.0, -80.0, 0.0)]
RHO = np.array([0.3, 0.6, 0.9])


def test_two_patches_analytic():
    f12, f21 = 0.3, 0.15
    F = sp.csr_matrix(np.array([[0.0, f12], [f21, 0.0]]))
    rho = np.array([[0.5, 0.8, 0.2], [0.9, 0.4, 0.7]])
    E = np.array([[1.0, 2.0, 0.5], [0.2, 0.0, 3.0]])
    B = solve(F, rho, E, tol=1e-12)
    r1, r2 = rho
    e1, e2 = E
    b1 = (e1 + r1 * f12 * e2) / (1 - r1 * r2 * f12 * f21)
    b2 = (e2 + r2 * f21 * e1) / (1 - r1 * r2 * f12 * f21)
    np.testing.assert_allclose(B, np.stack([b1, b2]), rtol=1e-10)
    np.testing.assert_allclose(solve(F, rho, E, tol=1e-12, method="gauss-seidel"), B, rtol=1e-10)
    # the irradiance form: B = rho (H + F B) with E = rho H
    np.testing.assert_allclose(solve(F, rho, irradiance=E / rho, tol=1e-12), B, rtol=1e-10)


def test_integrating_sphere_exact_form_factors_many_lights():
    """Exact F_ij = A_j / A on a geodesic sphere: G = rho Phi / (A (1 - rho)) to solver precision."""
    v, f = icosphere(2)
    _, area = face_normals(v, f)
    A = area.sum()
    F = sp.csr_matrix(np.tile(area / A, (len(f), 1)))
    H = np.stack([point_light_irradiance(v, f, p) for p in LIGHTS], axis=1)      # (n, k)
    H3 = np.repeat(H[:, :, None], 3, axis=2)                                       # (n, k, 3)
    rho = np.tile(RHO, (len(f), 1))
    B = solve(F, rho, irradiance=H3, tol=1e-10)
    assert B.shape == H3.shape
    G = gather_irradiance(F, B)
    phi = area @ H                                                                # (k,)
    expect = RHO[None, :] * phi[:, None] / (A * (1 - RHO[None, :]))               # (k, 3)
    np.testing.assert_allclose(G, np.broadcast_to(expect, G.shape), rtol=1e-8)
    np.testing.assert_allclose(total_power(area, B), RHO * phi[:, None] / (1 - RHO), rtol=1e-8)
    # the discrete direct power approaches 4 pi I (all light lands on the sphere; the
    # centroids where H is evaluated lie 1 % inside it at this tessellation)
    np.testing.assert_allclose(phi, 4 * np.pi * INTENSITY, rtol=0.02)


def test_integrating_sphere_with_ray_cast_form_factors():
    """Malley form factors at the default count inside a geodesic sphere; off-centre lights.

    The indirect irradiance must come out uniform and equal to the closed form:
    the mean over patches within 1 %; each patch within 5 standard errors of
    its N-ray estimate, sd_i^2 = (mean_A(B^2) - G^2) / N (the spread of B over
    the area the rays sample), and the mean squared z-score well below 1.
    """
    v, f = icosphere(3)
    scene = RayScene(v, f)
    n = len(f)
    fp = np.arange(n)
    F = patch_form_factors(scene, fp, n, DEFAULT_RAYS_PER_PATCH, np.random.default_rng(11))
    area = patch_areas(scene, fp, n)
    A = area.sum()
    np.testing.assert_allclose(np.asarray(F.sum(axis=1)).ravel(), 1.0, atol=1e-3)   # closed
    H = np.stack([point_light_irradiance(v, f, p) for p in LIGHTS], axis=1)
    rho = np.tile(RHO, (n, 1))
    B = solve(F, rho, irradiance=np.repeat(H[:, :, None], 3, axis=2), tol=1e-8)
    G = gather_irradiance(F, B)
    expect = RHO[None, :] * (area @ H)[:, None] / (A * (1 - RHO[None, :]))
    np.testing.assert_allclose(G.mean(axis=0), expect, rtol=0.01)
    sd = np.sqrt(np.clip(np.tensordot(area / A, B**2, axes=(0, 0)) - expect**2, 0, None)
                 / DEFAULT_RAYS_PER_PATCH)
    z = (G - expect) / (sd + 1e-4 * expect)     # the centred light gives uniform B: sd = 0
    assert np.abs(z).max() < 5.0
    assert np.mean(z**2) < 0.5       # stratification: about 0.19 measured, 1 if purely binomial


def bowl() -> tuple[RayScene, np.ndarray, np.ndarray]:
    """The lower half of a geodesic sphere, open at the top, facing inward."""
    v, f = icosphere(3)
    keep = v[f].mean(axis=1)[:, 1] < 0
    return RayScene(v, f[keep]), v, f[keep]


def test_open_bowl_balances_energy():
    """Emitted power = absorbed + escaped, and it is bounded by the contraction factor."""
    scene, v, f = bowl()
    n = len(f)
    fp = np.arange(n)
    F = patch_form_factors(scene, fp, n, DEFAULT_RAYS_PER_PATCH, np.random.default_rng(12))
    area = patch_areas(scene, fp, n)
    rows = np.asarray(F.sum(axis=1)).ravel()
    assert 0.3 < rows.mean() < 0.7                            # half the rays leave the bowl
    rho = np.random.default_rng(13).uniform(0.2, 0.95, (n, 3))
    H = point_light_irradiance(v, f, (0.0, -20.0, 0.0))
    E = rho * H[:, None]
    B = solve(F, rho, E, tol=1e-10)
    G = gather_irradiance(F, B)
    emitted = total_power(area, E)
    absorbed = total_power(area, (1 - rho) * G)
    escaped = total_power(area, B * (1 - rows)[:, None])
    # exact for reciprocal F; the estimate is reciprocal to sampling error
    np.testing.assert_allclose(absorbed + escaped, emitted, rtol=0.01)
    q = np.max(rho * rows[:, None])
    out = total_power(area, B)
    assert np.all(out >= emitted) and np.all(out <= emitted / (1 - q))
    # residual of the equation itself
    np.testing.assert_allclose(B, E + rho * G, rtol=1e-8, atol=0)


def test_jacobi_and_gauss_seidel_agree_and_columns_are_independent():
    scene, v, f = bowl()
    n = len(f)
    F = patch_form_factors(scene, np.arange(n), n, 64, np.random.default_rng(14))
    rho = np.random.default_rng(15).uniform(0.2, 0.95, (n, 3))
    E = np.random.default_rng(16).random((n, 5, 3))
    Bj = solve(F, rho, E, tol=1e-10, method="jacobi")
    Bg = solve(F, rho, E, tol=1e-10, method="gauss-seidel")
    np.testing.assert_allclose(Bg, Bj, rtol=1e-7)
    for k in range(5):
        np.testing.assert_allclose(solve(F, rho, E[:, k], tol=1e-10), Bj[:, k], rtol=1e-7)


def test_without_contraction_it_reports_non_convergence():
    """rho = 1 in a closed sphere: light never leaves, B grows without bound."""
    v, f = icosphere(1)
    _, area = face_normals(v, f)
    F = sp.csr_matrix(np.tile(area / area.sum(), (len(f), 1)))
    with pytest.raises(NotConverged, match="did not converge"):
        solve(F, np.ones(len(f)), irradiance=np.ones(len(f)), max_iter=50)


def test_shapes_are_checked():
    F = sp.csr_matrix(np.array([[0.0, 0.5], [0.5, 0.0]]))
    with pytest.raises(InvalidInput, match="exactly one"):
        solve(F, np.ones(2))
    with pytest.raises(InvalidInput, match="one row per patch"):
        solve(F, np.ones(2), np.ones((3, 3)))
    with pytest.raises(InvalidInput, match="does not fit"):
        solve(F, np.ones((2, 2)), np.ones((2, 3)))
    with pytest.raises(InvalidInput, match="square"):
        gather_irradiance(sp.csr_matrix(np.ones((2, 3))), np.ones(2))
    assert gather_irradiance(F, np.ones((2, 4, 3))).shape == (2, 4, 3)
    # no patches at all, and patches that exchange nothing (B = E after one sweep)
    assert solve(sp.csr_matrix((0, 0)), np.zeros((0, 3)), np.zeros((0, 3))).shape == (0, 3)
    np.testing.assert_array_equal(solve(sp.csr_matrix((3, 3)), np.full(3, 0.5), np.ones((3, 2, 3))),
                                  np.ones((3, 2, 3)))


def test_float32_sweeps_agree_with_float64():
    """The simulator's float32 sweeps reach the same solution (to float32 precision)."""
    rng = np.random.default_rng(3)
    n = 300
    F = sp.random(n, n, density=0.05, random_state=4, format="csr")
    F.setdiag(0.0)
    F = sp.csr_matrix(F.multiply(0.9 / np.maximum(np.asarray(F.sum(axis=1)), 1e-9)))
    rho = rng.uniform(0.2, 0.9, (n, 3))
    E = rng.random((n, 5, 3))
    b64 = solve(F, rho, emission=E, tol=1e-6)
    b32 = solve(F, rho, emission=E, tol=1e-6, dtype=np.float32)
    assert b32.dtype == np.float32
    np.testing.assert_allclose(b32, b64, rtol=1e-4, atol=1e-6 * b64.max())

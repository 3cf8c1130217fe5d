"""Checks of the reference renderer's radiometry against closed forms (needs Mitsuba).

Not part of the test suite (``testpaths`` is ``tests/``; Mitsuba is tooling
only): run it after ``bash scripts/mitsuba_setup.sh`` with

    .venv/bin/python -m pytest -q -p no:cacheprovider scripts/reference/test_mitsuba_radiometry.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from reference import mitsuba_render as mr  # noqa: E402
from reference.objects import Part, RefObject, fold_sheet  # noqa: E402

mi, dr = mr.mi, mr.dr
I = 250000.0


def _plate(rho, ks=(0.0, 0.0, 0.0), sigma=0.1, z=0.0) -> RefObject:
    v = np.array([[-60, -60, z], [60, -60, z], [60, 60, z], [-60, 60, z]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return RefObject("plate", [Part(v, f, None, rho, ks, sigma)], lambda p: None)


def _radiance(obj: RefObject, light, origins, dirs, spp=1, seed=0, p_glossy=0.3) -> np.ndarray:
    """(n, 3) mean path-traced radiance along the given rays."""
    scene = mr.build_scene(obj, I, p_glossy)
    params = mi.traverse(scene)
    params["light.position"] = mi.Point3f(*(float(x) for x in light))
    params.update()
    d = np.repeat(dirs, spp, axis=0).astype(np.float32)
    o = np.repeat(origins, spp, axis=0).astype(np.float32)
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(seed, len(d))
    val, _, _ = scene.integrator().sample(scene, sampler, mi.RayDifferential3f(o=mi.Point3f(*o.T), d=mi.Vector3f(*d.T)))
    return np.array(val, np.float64).reshape(3, -1, spp).mean(-1).T


def _rays_to(points, cam):
    d = points - cam
    return np.tile(cam, (len(points), 1)), d / np.linalg.norm(d, axis=1, keepdims=True)


def test_lambertian_plate_is_rho_over_pi_times_irradiance():
    pts = np.stack([np.linspace(-50, 50, 41), np.linspace(-30, 30, 41), np.zeros(41)], 1)
    cam, light = np.array([0.0, 0.0, 500.0]), np.array([-125.0, 75.0, 480.0])
    o, d = _rays_to(pts, cam)
    got = _radiance(_plate((0.8, 0.5, 0.3)), light, o, d)
    to = light - pts
    dist = np.linalg.norm(to, axis=1)
    expect = np.array([0.8, 0.5, 0.3]) / np.pi * (I * to[:, 2] / dist ** 3)[:, None]
    assert np.allclose(got, expect, rtol=1e-4)
    # the contract's example: rho = 1 facing a light 500 mm away reads I / (pi 500^2)
    one = _radiance(_plate((1.0, 1.0, 1.0)), [0.0, 0.0, 500.0], np.array([[0.0, 0.0, 500.0]]),
                    np.array([[0.0, 0.0, -1.0]]))
    assert np.allclose(one, I / (np.pi * 500 ** 2), rtol=1e-5)


def test_contract_bsdf_direct_term_is_the_contract_formula():
    rho, ks, sigma = np.array([0.6, 0.4, 0.2]), np.array([0.3, 0.3, 0.3]), 0.1
    xs = np.linspace(-55, 55, 111)
    pts = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], 1)
    cam, light = np.array([-40.0, 0.0, 500.0]), np.array([60.0, 20.0, 480.0])
    o, d = _rays_to(pts, cam)
    got = _radiance(_plate(tuple(rho), tuple(ks), sigma), light, o, d)
    n = np.array([0.0, 0.0, 1.0])
    lv = light - pts
    dist = np.linalg.norm(lv, axis=1)
    lv /= dist[:, None]
    vv = -d
    cos_i, cos_r = lv @ n, vv @ n
    mirror = 2 * cos_i[:, None] * n - lv
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", vv, mirror), -1, 1))
    expect = (I / dist ** 2)[:, None] * (rho / np.pi * cos_i[:, None]
                                         + ks * (np.exp(-theta ** 2 / (2 * sigma ** 2)) / cos_r)[:, None])
    assert np.allclose(got, expect, rtol=2e-3)
    assert np.max(expect[:, 0] / (rho[0] / np.pi * cos_i * I / dist ** 2)) > 2   # a real highlight crossed


def _fold_rays():
    pts = np.stack([np.linspace(-60, -3, 20), np.zeros(20), 25.0 + np.linspace(60, 3, 20)], 1)
    return _rays_to(pts, np.array([0.0, 0.0, 500.0]))


def _fold_with(bsdf_part: dict) -> RefObject:
    obj = fold_sheet("fold", 25.0)
    for p in obj.parts:
        for k, v in bsdf_part.items():
            setattr(p, k, v)
    return obj


def test_contract_bsdf_sampling_is_unbiased_against_mitsuba_diffuse_in_a_fold():
    """Interreflection (BSDF sampling only): contract_ts with Ks ~ 0 against Mitsuba's own diffuse."""
    o, d = _fold_rays()
    light = [-25.0, 25.0, 480.0]
    ref = _radiance(_fold_with({}), light, o, d, spp=20000, seed=1)
    got = _radiance(_fold_with({"ks": (1e-9, 1e-9, 1e-9), "sigma": 0.1}), light, o, d, spp=20000, seed=2)
    assert np.median(np.abs(got / ref - 1)) < 0.01
    assert abs(np.mean(got / ref) - 1) < 0.005


def test_contract_bsdf_glossy_interreflection_does_not_depend_on_the_sampling_mixture():
    o, d = _fold_rays()
    light = [-25.0, 25.0, 480.0]
    obj = _fold_with({"ks": (0.3, 0.3, 0.3), "sigma": 0.15, "rho": (0.5, 0.5, 0.5)})
    results = [_radiance(obj, light, o, d, spp=20000, seed=seed, p_glossy=p)
               for p, seed in ((0.2, 3), (0.8, 4))]
    ratio = results[0] / results[1]
    assert abs(np.mean(ratio) - 1) < 0.01
    assert np.median(np.abs(ratio - 1)) < 0.02

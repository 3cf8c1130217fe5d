"""Measurability predicted from the range data, checked against the simulator's textures."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InvalidInput
from core.progress import Progress, run
from core.scene import RangeMesh, direct_radiance, quadratic_normals, specular_angle
from core.selection import check_angles, predict, predict_lights
from core.session import Rig
from core.sim import SimOptions, Simulator, load_object

LIGHTS = (2, 27, 33, 57)


def predicted(sim: Simulator, rig: Rig, **kw):
    pts = sim.range_image()
    normals = quadratic_normals(pts, rig.camera_world())
    mesh = RangeMesh(pts, rig.camera_world())
    return pts, normals, mesh, run(predict(pts, normals, rig, mesh, **kw))


def lambertian(sim: Simulator, rig: Rig, light: int) -> np.ndarray:
    """(H, W) sum over RGB of the unshadowed Lambertian value from ground truth."""
    x = sim.range_scan.points
    lv, d = rig.light_vectors(x, light)
    gt = sim.ground_truth
    lam = direct_radiance(gt["normals"], rig.view_vectors(x), lv, d, gt["albedo"], gt["specular"],
                          gt["roughness"], rig.light_intensity, specular=False)
    return lam.sum(-1)


@pytest.fixture(scope="module")
def sphere():
    rig = Rig.load(width=128)
    sim = Simulator(load_object("sphere"), rig, 64)       # default options: interreflection on
    return rig, sim, predicted(sim, rig)


def test_classification_follows_the_equations(sphere):
    rig, sim, (pts, normals, _, meas) = sphere
    assert meas.measurable.shape == (rig.n_lights, 64, 128) and meas.measurable.dtype == bool
    x = pts.astype(np.float64)
    v = rig.view_vectors(x)
    for light in LIGHTS:
        lv, _ = rig.light_vectors(x, light)
        nl = np.einsum("...i,...i->...", normals, lv)
        # a sphere casts no shadow on itself: measurable is exactly N.L > 0 (N.V > 0 by orientation)
        assert not meas.shadowed[light].any()
        assert np.array_equal(meas.measurable[light], nl > 0)
        theta = np.degrees(specular_angle(normals, v, lv))
        m = meas.measurable[light]
        assert np.allclose(meas.theta_deg[light][m], theta[m], atol=1e-3)
        assert np.array_equal(meas.diffuse[light], m & (theta > 20.0))
        assert np.array_equal(meas.specular[light], m & (theta < 8.0))
    assert meas.specular.any() and meas.diffuse.any()


def test_prediction_against_simulated_textures_on_a_convex_object(sphere):
    rig, sim, (_, _, _, meas) = sphere
    n_spec = n_diff = 0
    for light in LIGHTS:
        tex = sim.texture(light).sum(-1)
        lam = lambertian(sim, rig, light)
        spec, diff = meas.specular[light], meas.diffuse[light]
        n_spec += spec.sum()
        n_diff += diff.sum()
        # strong specular: clearly above the Lambertian value
        assert np.all(tex[spec] > 1.05 * lam[spec])
        # diffuse-only: the Lambertian value within 3 %
        assert np.max(np.abs(tex[diff] / lam[diff] - 1.0)) < 0.03
    assert n_spec > 300 and n_diff > 5000


def test_predicted_cast_shadows_are_dark():
    # the squat duck's head shadows its body, its body its legs; interreflection off so that dark is exactly 0
    rig = Rig.load(width=256)
    sim = Simulator(load_object("duck-lying"), rig, 128, SimOptions(interreflection=False))
    _, _, mesh, meas = predicted(sim, rig)
    assert mesh.n_triangles > 0 and meas.shadowed.any()
    pred = dark = truly = found = 0
    for light in LIGHTS:
        tex = sim.texture(light).sum(-1)
        lam = lambertian(sim, rig, light)
        sh = meas.shadowed[light]
        is_dark = tex < 0.05 * lam
        pred += sh.sum()
        dark += (sh & is_dark).sum()
        true_shadow = is_dark & (lam > 0) & meas.measurable.any(0)
        truly += true_shadow.sum()
        found += (true_shadow & sh).sum()
    assert pred > 500
    assert dark / pred > 0.9, f"only {dark / pred:.1%} of predicted shadow pixels are dark"
    assert found / truly > 0.6, f"only {found / truly:.1%} of the dark pixels were predicted"


def test_batching_does_not_change_the_result(sphere):
    rig, sim, (pts, normals, mesh, meas) = sphere
    small = run(predict(pts, normals, rig, mesh, chunk_rays=1000))
    assert np.array_equal(small.measurable, meas.measurable)
    assert np.array_equal(small.specular, meas.specular)
    sub = predict_lights(pts, normals, rig, mesh, [27, 2])
    assert np.array_equal(sub.diffuse, meas.diffuse[[27, 2]])


def test_progress_per_light(sphere):
    rig, _, (pts, normals, mesh, _) = sphere
    job = predict(pts, normals, rig, mesh, chunk_rays=20000)
    seen = []
    try:
        while True:
            seen.append(next(job))
    except StopIteration as stop:
        assert stop.value.n_lights == rig.n_lights
    assert all(isinstance(p, Progress) and p.stage == "shadows" for p in seen)
    assert seen[-1].done == seen[-1].total == rig.n_lights
    assert [p.done for p in seen] == sorted(p.done for p in seen)


def test_thresholds_reclassify_without_new_rays(sphere):
    _, _, (_, _, _, meas) = sphere
    wide = meas.with_thresholds(30.0, 15.0)
    assert wide.specular.sum() > meas.specular.sum()
    assert wide.diffuse.sum() < meas.diffuse.sum()
    assert np.all(wide.specular >= meas.specular)


def test_without_lights_measures_nothing_for_them(sphere):
    _, _, (_, _, _, meas) = sphere
    less = meas.without({2, 27})
    assert not less.measurable[[2, 27]].any() and meas.measurable[[2, 27]].any()
    assert np.array_equal(np.delete(less.measurable, [2, 27], 0), np.delete(meas.measurable, [2, 27], 0))
    assert meas.without([]) is meas
    with pytest.raises(InvalidInput, match="candidates are 0..59"):
        meas.without([60])


@pytest.mark.parametrize("th1, th2", [(8.0, 20.0), (20.0, 20.0), (95.0, 8.0), (20.0, 0.0), (float("nan"), 8.0)])
def test_bad_angles_rejected(th1, th2):
    with pytest.raises(InvalidInput):
        check_angles(th1, th2)

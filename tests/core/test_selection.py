"""Greedy light selection: marginal gain, stopping rule, against chance and the exact optimum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from core.errors import InvalidInput
from core.progress import run
from core.scene import RangeMesh, quadratic_normals
from core.selection import (
    Measurability,
    Step,
    check_thresholds,
    coverage_curve,
    fewest_lights,
    greedy,
    predict,
    subset_ratios,
)
from core.session import Rig
from core.sim import Simulator, load_object

W, H = 128, 64


def synthetic(diffuse: np.ndarray, specular: np.ndarray) -> Measurability:
    """A Measurability whose diffuse / specular sets are the given (n, P) masks on a 1 x P image."""
    d = np.asarray(diffuse, bool)[:, None, :]
    s = np.asarray(specular, bool)[:, None, :]
    theta = np.where(s, 1.0, np.where(d, 45.0, 14.0)).astype(np.float32)
    meas = d | s | np.zeros_like(d)
    meas[:] = True
    return Measurability(np.ones(d.shape[1:], bool), meas, np.zeros_like(d), theta, 20.0, 8.0)


def drive(job):
    steps = []
    while True:
        try:
            steps.append(next(job))
        except StopIteration as stop:
            return steps, stop.value


def test_marginal_gain_not_raw_counts():
    # light 0 covers the most pixels, but light 1 and 2 together cover everything
    d = np.array([[1, 1, 1, 1, 1, 1, 0, 0, 0, 0],
                  [1, 1, 1, 1, 1, 0, 0, 0, 0, 0],
                  [0, 0, 0, 0, 0, 1, 1, 1, 1, 1],
                  [1, 1, 1, 1, 1, 1, 0, 0, 0, 0]], bool)
    s = np.zeros_like(d)
    steps, sel = drive(greedy(synthetic(d, s), tr=1.0))
    assert [st.light for st in steps] == [0, 2]      # light 3 (same as 0) adds nothing after 0
    assert [st.gain for st in steps] == [6, 4]
    assert all(st.purpose == "diffuse" for st in steps)
    assert steps[-1].diffuse_ratio == 1.0 and sel.diffuse_ratio_all == 1.0


def test_specular_needs_two_and_counts_gain_while_short():
    # specular: pixel 0..3 seen by lights 0, 1, 2 (each twice needed)
    s = np.array([[1, 1, 1, 1, 0, 0],
                  [1, 1, 0, 0, 0, 0],
                  [0, 0, 1, 1, 1, 1],
                  [0, 0, 0, 0, 1, 1]], bool)
    d = np.zeros_like(s)                  # nothing diffuse-only: the diffuse target (0) is met at once
    steps, sel = drive(greedy(synthetic(d, s), tr=1.0))
    assert sel.specular_ratio_all == 1.0
    assert all(st.purpose == "specular" for st in steps)
    # 0 (gain 4, ties with 2: lowest index); then 2 (4 pixels still short); then 1 and 3 (2 each)
    assert [st.light for st in steps] == [0, 2, 1, 3]
    assert [st.gain for st in steps] == [4, 4, 2, 2]
    assert [st.specular_ratio for st in steps] == pytest.approx([0, 2 / 6, 4 / 6, 1])
    assert steps[-1].specular_ratio == 1.0
    assert np.array_equal(steps[-1].specular_count[0], s.sum(0))


def test_stopping_rule_uses_tr_against_all_candidates():
    rng = np.random.default_rng(1)
    d = rng.random((30, 400)) < 0.15
    s = rng.random((30, 400)) < 0.05
    meas = synthetic(d, s)
    for tr in (0.5, 0.8, 1.0):
        steps, sel = drive(greedy(meas, tr=tr, tr_diffuse=tr, prune=False))
        assert steps[-1].diffuse_ratio >= tr * sel.diffuse_ratio_all - 1e-12
        assert steps[-1].specular_ratio >= tr * sel.specular_ratio_all - 1e-12
        # one step earlier the rule was not met yet
        if len(steps) > 1:
            prev = steps[-2]
            assert (prev.diffuse_ratio < tr * sel.diffuse_ratio_all
                    or prev.specular_ratio < tr * sel.specular_ratio_all)
        # ratios recomputed independently from the chosen set
        assert subset_ratios(meas, sel.lights) == pytest.approx((steps[-1].diffuse_ratio, steps[-1].specular_ratio))
        # after the diffuse target was met, no light is chosen for diffuse any more
        met = [i for i, st in enumerate(steps) if st.diffuse_ratio >= tr * sel.diffuse_ratio_all]
        assert all(st.purpose == "specular" for st in steps[met[0] + 1:])


def test_diffuse_is_completed_by_default():
    # METHOD.md stops the diffuse coverage at tr as well; by default we complete it (tr_diffuse = 1)
    rng = np.random.default_rng(1)
    d = rng.random((30, 400)) < 0.15
    s = rng.random((30, 400)) < 0.05
    meas = synthetic(d, s)
    _, sel = drive(greedy(meas, tr=0.5))
    assert sel.diffuse_ratio == sel.diffuse_ratio_all and sel.tr_diffuse == 1.0
    assert sel.specular_ratio >= 0.5 * sel.specular_ratio_all - 1e-12
    _, loose = drive(greedy(meas, tr=0.5, tr_diffuse=0.5, prune=False))
    assert loose.diffuse_ratio < sel.diffuse_ratio
    assert sel.to_json()["thresholds"]["tr_diffuse"] == 1.0
    # the paper's bracket: how many of the selected lights complete the diffuse coverage
    first = next(st.number for st in sel.steps if st.diffuse_ratio == sel.diffuse_ratio)
    assert sel.diffuse_complete_after == first and sel.to_json()["diffuse_complete_after"] == first


def test_stops_when_nothing_adds_coverage():
    d = np.zeros((5, 8), bool)
    s = np.zeros((5, 8), bool)
    steps, sel = drive(greedy(synthetic(d, s)))
    assert steps == [] and sel.lights == [] and sel.diffuse_ratio_all == 0.0


@pytest.mark.parametrize("th1, th2, tr", [(20, 8, 0.0), (20, 8, 1.2), (8, 20, 0.9), (90, 8, 0.9), (20, -1, 0.9)])
def test_bad_thresholds(th1, th2, tr):
    with pytest.raises(InvalidInput):
        check_thresholds(th1, th2, tr)


# ---------------------------------------------------------------- on sample objects
def measure(name: str) -> Measurability:
    rig = Rig.load(width=W)
    pts = Simulator(load_object(name), rig, H).range_image()
    normals = quadratic_normals(pts, rig.camera_world())
    return run(predict(pts, normals, rig, RangeMesh(pts, rig.camera_world())))


#: the sample objects of the paper's kind (upright, side-facing) and the test sphere
PAPERS_KIND = ("duck", "vfold-matte", "vase", "sphere")


@pytest.fixture(scope="module", params=list(PAPERS_KIND) + ["panel", "duck-lying"])
def sample(request):
    meas = measure(request.param)
    steps, sel = drive(greedy(meas))
    return request.param, meas, steps, sel


def test_generator_yields_each_step_with_maps(sample):
    _, meas, steps, sel = sample
    assert all(isinstance(st, Step) for st in steps)
    assert [st.number for st in steps] == list(range(1, len(steps) + 1))
    assert len(set(sel.lights)) == len(sel.lights)
    for a, b in itertools.pairwise(steps):
        assert np.all(b.diffuse_count >= a.diffuse_count) and np.all(b.specular_count >= a.specular_count)
    last = steps[-1]
    assert last.diffuse_count.shape == meas.surface.shape
    assert last.diffuse_ratio == pytest.approx(np.mean(last.diffuse_count[meas.surface] >= 1))
    assert last.specular_ratio == pytest.approx(np.mean(last.specular_count[meas.surface] >= 2))
    curve_d, curve_s = coverage_curve(meas, [st.light for st in steps])
    assert curve_d == pytest.approx([st.diffuse_ratio for st in steps])
    assert curve_s == pytest.approx([st.specular_ratio for st in steps])
    # the selection's own steps (after pruning) are the kept lights counted in their order
    curve_d, curve_s = coverage_curve(meas, sel.lights)
    assert curve_d == pytest.approx([st.diffuse_ratio for st in sel.steps])
    assert curve_s == pytest.approx([st.specular_ratio for st in sel.steps])
    order, d_all, s_all = sel.greedy_all
    assert sorted(order) == list(range(meas.n_lights))
    assert d_all[-1] == pytest.approx(sel.diffuse_ratio_all) and s_all[-1] == pytest.approx(sel.specular_ratio_all)


def test_diffuse_complete_and_specular_near_all(sample):
    name, meas, steps, sel = sample
    # every pixel that any candidate sees diffuse-only is seen so by the selection
    assert sel.diffuse_ratio == pytest.approx(sel.diffuse_ratio_all)
    assert sel.specular_ratio >= 0.98 * sel.specular_ratio_all
    fewest, best = fewest_lights(meas)
    assert fewest is not None and fewest <= len(sel.lights) <= fewest + 4
    d, s = subset_ratios(meas, best)
    assert d >= sel.diffuse_ratio_all - 1e-12 and s >= 0.98 * sel.specular_ratio_all - 1e-12
    if name in PAPERS_KIND:
        # the paper's kind of result (its Fig. 7(d)): no more than 15 lights, and every pixel some
        # candidate can measure (it has a normal and is lit) seen diffuse-only; the V-fold's
        # one-pixel silhouette strips have no normal
        assert len(sel.lights) <= 15, (name, len(sel.lights), fewest)
        measurable = meas.surface & meas.measurable.any(0)
        covered = sel.count_maps()[0] >= 1
        assert np.array_equal(covered & meas.surface, measurable), name
        assert np.mean(measurable[meas.surface]) > 0.99
    else:
        # normals turned sideways from the view plane (a flat board, the squat duck): the exact
        # optimum (integer programming) proves that no selection does it with 15 on this rig
        assert fewest > 15, (name, fewest)


def test_pruning_drops_only_lights_the_rule_does_not_need(sample):
    name, meas, steps, sel = sample
    live = [st.light for st in steps]
    assert sel.lights == [x for x in live if x not in sel.pruned]
    assert set(sel.pruned) <= set(live)
    # the diffuse coverage the greedy reached stays whole; the specular one at its target
    assert sel.diffuse_ratio == pytest.approx(steps[-1].diffuse_ratio)
    target_s = sel.tr * sel.specular_ratio_all - 1e-12
    assert sel.specular_ratio >= target_s
    # every kept light is needed: without it one of the two would fall
    for light in sel.lights:
        d, s = subset_ratios(meas, [x for x in sel.lights if x != light])
        assert d < sel.diffuse_ratio - 1e-12 or s < target_s, (name, light)
    if name in ("vase", "sphere"):
        assert sel.pruned, name          # their first picks are made redundant by later ones


def test_pruning_closed_form():
    # specular only: light 0 sees every pixel, greedy then takes 2 (gain 3, first of a tie with 3),
    # 1 and 3, after which 2 is redundant: 0, 1 and 3 give every pixel twice
    s = np.array([[1, 1, 1, 1, 1], [0, 0, 0, 1, 1], [1, 1, 0, 1, 0], [1, 1, 1, 0, 0]], bool)
    d = np.zeros_like(s)
    steps, sel = drive(greedy(synthetic(d, s), tr=1.0))
    assert [st.light for st in steps] == [0, 2, 1, 3]
    assert sel.lights == [0, 1, 3] and sel.pruned == [2]
    assert [st.gain for st in sel.steps] == [5, 2, 3]
    assert [st.number for st in sel.steps] == [1, 2, 3]
    assert [st.gain for st in steps] == [5, 3, 1, 1]
    assert sel.specular_ratio == 1.0 and [st.specular_ratio for st in sel.steps] == [0.0, 0.4, 1.0]
    assert sel.to_json()["pruned"] == [2] and sel.to_json()["lights"] == [0, 1, 3]
    _, kept_all = drive(greedy(synthetic(d, s), tr=1.0, prune=False))
    assert kept_all.lights == [0, 2, 1, 3] and kept_all.pruned == []


def test_greedy_beats_chance(sample):
    _, meas, _, sel = sample
    rng = np.random.default_rng(0)
    k = len(sel.lights)
    best = max(subset_ratios(meas, rng.choice(meas.n_lights, k, replace=False))[1] for _ in range(200))
    assert sel.specular_ratio >= best


def test_a_larger_normal_window_absorbs_range_noise(tmp_path):
    # 0.2 mm range noise scatters the w = 5 normals, so their mirror directions spread over more
    # of the panel and no selection meets the rule with 15 lights; w = 7 smooths it out again
    from core.selection import select_session
    from core.sim import simulate_session
    s = simulate_session(tmp_path / "duck", "duck", size=(256, 128), lights=[], range_noise=0.2)
    fewest = {}
    auto = run(select_session(s))                              # the default: chosen from the scan's noise
    assert auto.normal_window > 5 and len(auto.selection.lights) <= 15
    assert auto.to_json()["normal_window_auto"]["range_noise_mm"] == pytest.approx(0.2, rel=0.1)
    auto.mesh.close()
    for w in (5, 7):
        result = run(select_session(s, normal_window=w))
        fewest[w] = fewest_lights(result.measurability)[0]
        assert result.to_json()["normal_window"] == w
        if w == 7:
            assert len(result.selection.lights) <= 15 and result.selection.diffuse_ratio == 1.0
        result.mesh.close()
    assert fewest[5] > 15 >= fewest[7], fewest

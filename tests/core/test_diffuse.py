"""Diffuse albedo across a V-fold (the paper's Fig. 9), measured against the simulator's ground truth.

The catalogue V-folds stand with their crease 25 mm in front of the axis,
so that the whole inner faces are scanned (a cylindrical scanner sees a point
only along the camera ray through the axis; docs/estimation.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from core.estimation import classify, estimate_diffuse
from core.progress import run
from core.scene import SessionGeometry
from core.session import Session
from core.sim import make_simulator, simulate_session_job
from core.sim.objects import VFOLD_CREASE_Z, VFOLD_TILT_DEG, load_object

LIGHTS = [2, 30, 32, 33, 35, 56]


def _fold_session(path, kind: str) -> Session:
    obj = load_object(kind, edge_mm=2.0)
    sim = make_simulator(obj, (128, 64))
    return run(simulate_session_job(path, sim, LIGHTS))


def _crease_distance(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (mm) to the crease line and the inner-face mask, from the fold's construction."""
    tilt = np.deg2rad(VFOLD_TILT_DEG)
    rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    q = points @ rx
    inner = q[..., 2] >= VFOLD_CREASE_Z + np.abs(q[..., 0]) - 0.5
    return np.hypot(q[..., 0], q[..., 2] - VFOLD_CREASE_Z), inner


@pytest.fixture(scope="module", params=["vfold-matte", "vfold-colour"])
def fold(request, tmp_path_factory):
    s = _fold_session(tmp_path_factory.mktemp(request.param), request.param)
    geom = SessionGeometry(s, rays_per_patch=512, use_cache=False)
    tex = np.stack([s.texture(light) for light in LIGHTS])
    cls = run(classify(geom, LIGHTS, tex))
    F = geom.form_factors()
    dist, inner = _crease_distance(geom.points)
    yield request.param, s, geom, cls, tex, F, dist, inner
    geom.close()


_RESULTS: dict = {}


def _result(fold, method: str):
    """The diffuse estimate of a fold with ``method``, computed once per fold."""
    name, s, geom, cls, tex, F, dist, inner = fold
    key = (name, id(geom), method)
    if key not in _RESULTS:
        _RESULTS[key] = run(estimate_diffuse(geom, cls, tex, F, method))
    return _RESULTS[key]


def _errors(fold, method: str) -> np.ndarray:
    name, s, geom, cls, tex, F, dist, inner = fold
    res = _result(fold, method)
    gt = s.maps("ground_truth").albedo
    rel = np.abs(res.albedo - gt) / gt
    near = inner & (dist < 20.0) & np.isfinite(rel).all(-1)
    assert near.sum() > 400
    return rel[near]


def test_radiosity_flat_near_the_crease(fold):
    """Paper form: median relative error <= 2 % within 20 mm of the crease.

    Needs sharp normals at the crease (crease-aware windows) and the patches'
    own plane normals: with centred 5 x 5 windows the pixels within 5 mm of
    the crease err by 8-10 % and the median reaches 2.1 % (docs/estimation.md).
    """
    assert np.median(_errors(fold, "radiosity")) <= 0.02


def test_conventional_rises_near_the_crease(fold):
    """Without interreflections the estimate is far too high near the crease (Fig. 9)."""
    conv = np.median(_errors(fold, "conventional"))
    assert conv >= 0.2
    assert conv >= 5 * np.median(_errors(fold, "radiosity"))


def test_refined_close_to_truth(fold):
    assert np.median(_errors(fold, "refined")) <= 0.03


def test_refined_iterates_and_differs_from_the_paper(fold):
    """The refinement really re-predicts the neighbours: several sweeps, and a different albedo
    near the crease (measured: median |difference| 0.006 matte, 0.002 colour; max 0.09)."""
    name, s, geom, cls, tex, F, dist, inner = fold
    paper, refined = _result(fold, "radiosity"), _result(fold, "refined")
    assert paper.iterations == 0 and refined.iterations >= 2
    near = inner & (dist < 20.0) & np.isfinite(paper.albedo).all(-1) & np.isfinite(refined.albedo).all(-1)
    diff = np.abs(refined.albedo - paper.albedo)[near]
    assert np.median(diff) > 5e-4 and diff.max() > 0.02


def test_paper_conversion_from_the_same_texture_is_worse(fold):
    """Converting each neighbour from patch i's own texture (eq. 7 over large moves) errs more."""
    name, s, geom, cls, tex, F, dist, inner = fold
    gt = s.maps("ground_truth").albedo
    near = inner & (dist < 20.0)
    same = run(estimate_diffuse(geom, cls, tex, F, "radiosity", neighbours="same")).albedo
    nearest = _result(fold, "radiosity").albedo
    e_same = np.nanmedian((np.abs(same - gt) / gt)[near])
    e_near = np.nanmedian((np.abs(nearest - gt) / gt)[near])
    assert e_near < e_same


def test_edge_corners_are_the_open_boundary_of_patches_that_have_inside_corners():
    """A 3 x 4 grid of pixels (2 x 3 patches): the middle row's inner pixels are in four patches,
    every other pixel is on the open boundary; a patch whose corners are all on it keeps them all."""
    from core.estimation.observations import edge_corners
    w = 4
    pp = np.array([[r * w + c, r * w + c + 1, (r + 1) * w + c + 1, (r + 1) * w + c]
                   for r in range(2) for c in range(3)])
    edge = edge_corners(pp, 3 * w)
    inside = {5, 6}
    assert np.array_equal(edge, ~np.isin(pp, list(inside)))
    single = np.array([[0, 1, 5, 4]])
    assert not edge_corners(single, 8).any()

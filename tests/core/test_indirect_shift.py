"""The shift of the neighbours' gathered irradiance (core/estimation/shift.py) and the boundary's light.

The shift is checked against radiosity solved directly at the two light positions of an entry;
its effect, and the rim test's, against the Mitsuba board (tests/data/reference).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_diffuse, estimate_job
from core.estimation.pipeline import session_lights
from core.estimation.shift import column_weights, indirect_shift, patch_columns, sample_columns
from core.progress import run
from core.scene import SessionGeometry, radiosity
from core.scene.boundary_light import turning_corners
from core.session import Session
from tests.core.test_reference_estimation import classified

DATA = Path(__file__).resolve().parents[1] / "data" / "reference"


def test_column_interpolation_is_exact_for_a_linear_function_and_wraps():
    cols = sample_columns(64, True, 16)
    assert cols.tolist() == list(range(0, 64, 4))
    x = np.array([0.0, 1.5, 61.0, 63.9, 64.5, -0.5])
    i0, i1, f = column_weights(x, cols, 64, True)
    # a periodic function that is linear between samples: the "hat" of column 60 to 0
    val = np.where(cols == 0, 1.0, 0.0)
    got = (1 - f) * val[i0] + f * val[i1]
    # 61 is a quarter of the way from 60 to 64 (= 0); 64.5 is 0.5; -0.5 is 63.5
    assert np.allclose(got, [1.0, 0.625, 0.25, 0.975, 0.875, 0.875])


def test_column_interpolation_without_wrap_clamps_to_the_ends():
    cols = sample_columns(10, False, 4)
    assert cols[0] == 0 and cols[-1] == 9
    i0, i1, f = column_weights(np.array([-3.0, 9.5, 4.5]), cols, 10, False)
    x = cols.astype(float)
    assert np.allclose((1 - f) * x[i0] + f * x[i1], [0.0, 9.0, 4.5])


@pytest.fixture(scope="module")
def board():
    got = classified("fold-board-front")
    yield got
    got[1].close()


def test_shift_is_the_change_of_what_the_neighbour_gathers_between_the_two_light_positions(board):
    """With one sample per column the shift of an entry (i, j) is exactly G_j with the row's light at
    i's column minus G_j with j's observation's light at j's column, each from its own radiosity solve."""
    s, geom, lights, textures, cls, F = board
    reuse: dict = {}
    run(estimate_diffuse(geom, cls, textures, F, "refined", reuse=reuse, shift_samples=0))
    terms = [reuse[("terms", i)] for i in range(len(lights)) if ("terms", i) in reuse]
    rho = np.full((geom.n_patches, 3), 0.8)
    trusted = np.ones((len(lights), geom.n_patches), bool)
    shifts = run(indirect_shift(geom, F, lights, terms, rho, trusted, samples=geom.shape[1]))
    t, sh = max(zip(terms, shifts, strict=True), key=lambda p: np.abs(p[1]).max(initial=0.0))
    e = int(np.argmax(np.abs(sh[:, 1])))
    row = t.rows[np.searchsorted(t.f_sub.indptr, e, side="right") - 1]
    j = t.f_sub.indices[e]
    assert abs(sh[e, 1]) > 0

    def gathered(light: int, patch: int) -> float:
        """G of ``j`` with ``light`` where it was for ``patch``'s column (two columns: their mean)."""
        w = geom.shape[1]
        c0 = int(patch_columns(geom)[patch] - 0.5)
        out = 0.0
        for c in (c0, (c0 + 1) % w):
            h = geom.patch_irradiance(geom.light_positions(light)[c])
            b = radiosity.solve(F, rho[:, 1], irradiance=h, tol=1e-8)
            out += 0.5 * float(np.asarray(F[j] @ b).ravel()[0])
        return out

    want = gathered(lights[t.light_index], row) - gathered(lights[t.src[e]], j)
    assert sh[e, 1] == pytest.approx(want, rel=0.01)


def test_a_channels_shift_does_not_depend_on_the_other_channels_albedo(board):
    """A red board's red is shifted as a grey board's of the same albedo.  The gate on what a neighbour
    carries once read the green only: at green 0.05 a red fold's entries fell below it, its red went
    unshifted and read -0.65 / -1.34 / -0.74 / -0.79 % by distance from the crease (Mitsuba's
    heldout-sheet-red, albedo (0.9, 0.05, 0.05); now -0.07 / +0.10 / +0.74 / +0.28 %)."""
    s, geom, lights, textures, cls, F = board
    reuse: dict = {}
    run(estimate_diffuse(geom, cls, textures, F, "refined", reuse=reuse, shift_samples=0))
    terms = [reuse[("terms", i)] for i in range(len(lights)) if ("terms", i) in reuse]
    trusted = np.ones((len(lights), geom.n_patches), bool)

    def shifts(albedo):
        a = np.asarray(albedo)
        scaled = [replace(t, b_self=t.b_self * a / 0.8) for t in terms]     # the board's B at albedo a
        return run(indirect_shift(geom, F, lights, scaled, np.tile(a, (geom.n_patches, 1)), trusted, samples=8))
    red, grey = shifts((0.9, 0.05, 0.05)), shifts((0.9, 0.9, 0.9))
    top = max(np.abs(g[:, 0]).max(initial=0.0) for g in grey)
    assert top > 0
    for r, g in zip(red, grey, strict=True):
        assert np.count_nonzero(r[:, 0]) == np.count_nonzero(g[:, 0])
        assert np.allclose(r[:, 0], g[:, 0], rtol=1e-2, atol=1e-3 * top)


def test_rim_samples_of_the_board_turn_and_the_sheets_edge_does_not():
    """The board's faces end at their rims, lit face-on (5 times as bright as the face sample
    inside): no strip there; the sheet's last samples lie on the sheet, which goes on."""
    out = {}
    for name in ("fold-board-front", "fold-sheet-front"):
        s = Session.open(DATA / name)
        geom = SessionGeometry(s, use_cache=False)
        c = json.loads((DATA / name / "reference.json").read_text())["object"]["crease_z_mm"]
        ext, _, _ = geom.boundary_strips
        d = np.hypot(ext[:, 0], ext[:, 2] - c)
        out[name] = d.max()
        geom.close()
    assert out["fold-board-front"] < 107           # the rim at 100 mm: only the top and bottom rows' strips
    assert 90 < out["fold-sheet-front"] < 100       # last sample 84.2 mm, the next ray's crossing 101.5 mm


def test_turning_corners_on_a_plane():
    """A boundary sample twice as bright as the plane's direct light allows turns; an even one does not."""
    from core.session import Rig
    rig = Rig(np.array([0.0, 90.0, 180.0, 270.0]), np.array([0.0, 0.0, 500.0]),
              np.array([[0.0, 0.0, 480.0]]), 1.0)
    pts = np.full((1, 4, 3), np.nan)
    pts[0, 0] = (0.0, 0.0, 10.0)
    pts[0, 1] = (0.0, 0.0, 10.0)
    n = np.array([[0.0, 0.0, 1.0]])
    tex = np.ones((1, 4, 3))
    p, o = np.array([0]), np.array([1])
    assert not turning_corners(pts, p, o, n, [tex], [0], rig)[0]
    tex[0, 0] = 3.0
    # the light at column 0 faces the plane, at column 1 it is 90 degrees round: unlit, no evidence
    assert not turning_corners(pts, p, o, n, [tex], [0], rig)[0]
    pts[0, 1] = (1.0, 0.0, 10.0)
    rig0 = Rig(np.array([0.0, 0.0, 0.0, 0.0]), rig.camera_head, rig.lights_head, 1.0)
    assert turning_corners(pts, p, o, n, [tex], [0], rig0)[0]
    assert not turning_corners(pts, p, o, n, [], [], rig0)[0]


def test_board_albedo_far_from_the_crease_within_half_a_percent(tmp_path):
    """What the shift and the rims bring: 20-100 mm from the crease the board read -1.5, -1.8 and
    -1.1 % (20-40, 40-60, 60-100 mm) with the interreflected part kept as observed; the issue's
    0.5 % holds in every bin now (measured in docs/estimation.md)."""
    dst = tmp_path / "board"
    shutil.copytree(DATA / "fold-board-front", dst)
    s = Session.open(dst)
    e = run(estimate_job(s))
    err = e.albedo / s.maps("ground_truth").albedo - 1
    from core.sim.reference import fold_regions
    dist, concave, _ = fold_regions(s, json.loads((dst / "reference.json").read_text())["object"])
    ok = np.isfinite(err).all(-1)
    for lo, hi in ((20, 40), (40, 60), (60, 100)):
        m = concave & ok & (dist > lo) & (dist <= hi)
        assert m.sum() > 60
        assert abs(np.median(err[m])) <= 0.005, (lo, hi, np.median(err[m]))


def test_irradiance_from_many_lights_is_irradiance_light_by_light(board):
    """The shift's float32 batch (``SessionGeometry.irradiance_from``) against the per-light
    ``irradiance``: the same lit, unlit and shadowed patches, values to float32 precision."""
    s, geom, lights, *_ = board
    pos = geom.light_positions(lights[0])[::16]
    many = geom.irradiance_from(geom.patch_centroids, geom.patch_normals, pos)
    one = np.stack([geom.irradiance(geom.patch_centroids, geom.patch_normals, p) for p in pos], axis=1)
    assert many.shape == (geom.n_patches, len(pos)) and many.dtype == np.float32
    assert (one > 0).sum() > 1000 and (one == 0).sum() > 1000
    assert np.array_equal(many > 0, one > 0)
    assert np.allclose(many, one, rtol=1e-5, atol=1e-6 * one.max())


def test_the_shift_reports_its_progress_once_per_light(tmp_path):
    """The GUI's estimation bar and the CLI show the stage: k + 1 reports, the last k / k, once per
    estimate (the second pass, the specular lobes removed, keeps the shift)."""
    from core.progress import Progress
    dst = tmp_path / "board"
    shutil.copytree(DATA / "fold-board-front", dst)
    s = Session.open(dst)
    seen = []
    job = estimate_job(s)
    try:
        while True:
            p = next(job)
            if isinstance(p, Progress) and p.stage == "interreflection shift":
                seen.append((p.done, p.total))
    except StopIteration:
        pass
    k = len(session_lights(s))             # the lights the estimation uses
    assert k > 1 and seen == [(i, k) for i in range(k + 1)]

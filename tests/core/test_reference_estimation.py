"""The estimation, relighting and our simulator against sessions rendered by Mitsuba 3 (tests/data/reference).

The sessions come from an independent path tracer (scripts/render_reference.py,
docs/reference_renderer.md): V-folds of 90 degrees with 100 x 100 mm faces,
as sheets of zero thickness and as closed 1 mm boards, white and coloured,
crease 25 mm in front of or behind the axis or 5 mm in front of it, 256 x 96 (the
three folds in front also at 512 x 192).  Errors are medians of
the relative albedo error over the three channels on the concave side;
figures measured at this commit are in docs/estimation.md.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.relight import Relighter, predict_texture
from core.session import Session, images
from core.sim import SimOptions, Simulator, reference_object
from core.sim.reference import fold_regions

DATA = Path(__file__).resolve().parents[1] / "data" / "reference"
FRONT = ["fold-sheet-front", "fold-board-front", "fold-sheet-colour-front"]


def _reference(name: str) -> dict:
    return json.loads((DATA / name / "reference.json").read_text())["object"]


def _fold_masks(s: Session, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance to the crease (mm), concave-side pixels on the faces' plane, convex-side pixels."""
    return fold_regions(s, _reference(name))


def classified(name: str):
    """A reference session's geometry (no cache), the estimation's lights, their textures, the
    classification and the form factors: ``s, geom, lights, textures, cls, F``."""
    from core.estimation import classify
    from core.estimation.pipeline import session_lights
    from core.scene import SessionGeometry
    from core.selection import TH1_DEG, TH2_DEG
    s = Session.open(DATA / name)
    geom = SessionGeometry(s, use_cache=False)
    lights = session_lights(s)
    textures = np.stack([s.texture(light) for light in lights])
    cls = run(classify(geom, lights, textures, TH1_DEG, TH2_DEG))
    return s, geom, lights, textures, cls, run(geom.form_factors_job())


_ESTIMATES: dict = {}


def _estimate(name: str, tmp_root: Path, method: str | None = None):
    """The default estimation (``refined``) of a copy of the session, or ``method``'s (once per session)."""
    key = (name, method)
    if key not in _ESTIMATES:
        dst = tmp_root / f"{name}-{method}"
        shutil.copytree(DATA / name, dst)
        s = Session.open(dst)
        e = run(estimate_job(s) if method is None else estimate_job(s, method))
        err = e.albedo / s.maps("ground_truth").albedo - 1
        _ESTIMATES[key] = (s, e, err)
    return _ESTIMATES[key]


def _rerendered(s: Session, name: str, geom) -> list[float]:
    """Per light (every third): median relative difference of the texture re-rendered with the true
    maps from the captured one, inside the fold (5-60 mm from the crease, lit pixels)."""
    dist, concave, _ = _fold_masks(s, name)
    rl = Relighter.from_session(s, "ground_truth", geometry=geom)
    inside = concave & (dist > 5) & (dist < 60)
    out = []
    for light in s.lights[::3]:
        tex = s.texture(light)
        m = inside & (tex[..., 1] > 0.05 * np.nanmax(tex[..., 1]))
        assert m.sum() > 800
        out.append(float(np.median(predict_texture(rl, s.rig, light)[m] / tex[m] - 1)))
    return out


@pytest.fixture(scope="module")
def tmp_root(tmp_path_factory):
    return tmp_path_factory.mktemp("reference")


@pytest.mark.parametrize("name", FRONT)
def test_fully_scanned_folds_albedo_near_the_crease_within_1_percent(name, tmp_root):
    """The default method: measured sheet +0.08 %, board +0.04 %, coloured sheet +0.01 % (conventional
    +26 to +50 %)."""
    s, e, err = _estimate(name, tmp_root)
    assert e.summary["method"] == "refined"
    dist, concave, convex = _fold_masks(s, name)
    ok = np.isfinite(err).all(-1)
    near = concave & ok & (dist <= 20)
    assert near.sum() > 800
    assert abs(np.median(err[near])) <= 0.01


@pytest.mark.parametrize("name, bound", [("fold-sheet-front", 0.012), ("fold-board-front", 0.005),
                                         ("fold-sheet-colour-front", 0.008)])
def test_fully_scanned_folds_albedo_far_from_the_crease(name, bound, tmp_root):
    """Convex side (no interreflection) within 0.5 % (measured +0.00 to +0.03 %); the concave side
    40-100 mm from the crease: the board within the issue's 0.5 % (measured -0.41 / -0.31 % at 40-60 /
    60-100 mm; -1.8 / -1.1 % before the neighbours' gathered irradiance was moved to p_i and the rims
    lost their strips), the sheets +0.9 / +0.8 % (white) and +0.6 / +0.5 % (coloured): their free edge
    lies 100 mm from the crease, at 91 % of the 17 mm gap between the last scanned column and the next
    column's ray, and the strips complete the expected half of it (with the edge put where it is, below,
    the issue's bounds hold; docs/estimation.md, "Not reached")."""
    s, e, err = _estimate(name, tmp_root)
    dist, concave, convex = _fold_masks(s, name)
    ok = np.isfinite(err).all(-1)
    assert (convex & ok).sum() > 800
    assert abs(np.median(err[convex & ok])) <= 0.005
    far = concave & ok & (dist > 40)
    assert far.sum() > 200
    assert abs(np.median(err[far])) <= bound


def test_white_sheet_with_its_free_edges_where_they_are_holds_the_issues_bounds(tmp_root, monkeypatch):
    """The strips across the sheet's free edges put at the edges (91 % of the gap, not half): what is
    left of the far bins' +0.9 / +0.8 % is then the estimator's, and it is within the issue's bounds.
    Measured -0.08 / -0.15 / +0.12 / +0.20 % by distance from the crease; +0.52 % at 60-100 mm while
    a pixel one column inside the boundary took its boundary patch's G, gathered over the strip too
    (core/scene/strip_gather.py)."""
    import core.scene.rangemesh as rm
    moves, strips = rm.free_space_moves, rm.RangeMesh.boundary_strips

    def to_the_edge(mesh, p, o, qi, rays):
        out = moves(mesh, p, o, qi, rays)
        w = mesh.shape[1]
        hp, kp = np.divmod(mesh.pixel_of_vertex[p], w)
        ho, ko = np.divmod(mesh.pixel_of_vertex[o], w)
        out[(hp == ho) & (kp != ko)] *= 0.91 / rm.STRIP_SHARE     # across the columns: the faces' far edges
        return out

    monkeypatch.setattr(rm, "free_space_moves", to_the_edge)
    monkeypatch.setattr(rm.RangeMesh, "boundary_strips",
                        lambda self, normals=None, rays=None, turns=None: strips(self, normals, rm.STRIP_SHARE,
                                                                                 100.0, rays, turns))
    name = "fold-sheet-front"
    dst = tmp_root / f"{name}-true-edge"
    shutil.copytree(DATA / name, dst)
    s = Session.open(dst)
    err = run(estimate_job(s)).albedo / s.maps("ground_truth").albedo - 1
    dist, concave, _ = _fold_masks(s, name)
    ok = concave & np.isfinite(err).all(-1)
    for (lo, hi), bound in zip([(0, 20), (20, 40), (40, 60), (60, 100)], [0.01, 0.005, 0.005, 0.005], strict=True):
        m = ok & (dist > lo) & (dist <= hi)
        assert m.sum() > 100
        assert abs(np.median(err[m])) <= bound, (lo, hi)


def test_fold_near_the_axis_seen_edge_on_keeps_its_sparse_faces(tmp_root):
    """Crease 5 mm in front of the axis: each face's far half is seen only edge-on, by a column or
    two (its last samples 44 and 68 mm from the crease).  The quads out to the last column are kept
    though it has no normal of its own (its neighbours lie beyond the range-jump distance).
    Measured: 124 quads reach beyond 60 mm (20 when they were dropped as range jumps); albedo
    +0.13 / +2.28 % at 0-20 / 20-40 mm (conventional +69 / +77 %; before +0.44 / +6.25 %); the
    textures re-rendered with the true maps -1.5 to -2.0 % at 5-60 mm (before -5.9 %): the strips, capped
    at 4 median edges, end 12 mm past the last sample; the sheet ends 32 mm past it."""
    name = "fold-sheet-near"
    from core.scene import SessionGeometry
    s = Session.open(DATA / name)
    geom = SessionGeometry(s, use_cache=False)
    v = geom.mesh.vertices[geom.mesh.quad_vertices]
    reach = np.hypot(v[..., 0], v[..., 2] - _reference(name)["crease_z_mm"]).max(axis=1)
    assert (reach > 60).sum() > 100
    assert max(abs(r) for r in _rerendered(s, name, geom)) <= 0.03
    geom.close()
    s, e, err = _estimate(name, tmp_root)
    dist, concave, _ = _fold_masks(s, name)
    ok = np.isfinite(err).all(-1)
    for (lo, hi), bound in (((0, 20), 0.01), ((20, 40), 0.03)):
        m = concave & ok & (dist > lo) & (dist <= hi)
        assert m.sum() > 100
        assert abs(np.median(err[m])) <= bound


@pytest.mark.parametrize("name", ["fold-sheet-front-512", "fold-board-front-512", "fold-sheet-colour-front-512"])
def test_fully_scanned_folds_at_512_columns_within_the_issues_bounds(name, tmp_root):
    """The three fully scanned folds at the scanner's 512 columns (512 x 192): within 1 % near the
    crease, 0.5 % in every bin beyond and on the convex side, re-rendered within 1 %.  Measured
    (0-20 / 20-40 / 40-60 / 60-100 mm): sheet -0.03 / +0.14 / +0.36 / +0.495 % (at the bound),
    board +0.02 / +0.10 / +0.06 / +0.13 %, coloured sheet -0.04 / +0.09 / +0.20 / +0.28 %;
    re-rendered -0.44, -0.38, -0.25 %.  At 256 x 96 the sheets' free edges lie in gaps twice as
    wide (+0.9 % far out)."""
    s, e, err = _estimate(name, tmp_root)
    dist, concave, convex = _fold_masks(s, name)
    ok = np.isfinite(err).all(-1)
    assert abs(np.median(err[convex & ok])) <= 0.005
    for (lo, hi), bound in (((0, 20), 0.01), ((20, 40), 0.005), ((40, 60), 0.005), ((60, 100), 0.005)):
        m = concave & ok & (dist > lo) & (dist <= hi)
        assert m.sum() > 800
        assert abs(np.median(err[m])) <= bound
    from core.scene import SessionGeometry
    geom = SessionGeometry(Session.open(DATA / name), use_cache=False)
    assert max(abs(r) for r in _rerendered(Session.open(DATA / name), name, geom)) <= 0.01
    geom.close()


def test_fold_with_unseen_parts_albedo_near_the_crease_within_3_percent(tmp_root):
    """Crease 25 mm behind the axis: the inner faces are scanned within about 21 mm of the crease
    only, their outer sides beyond.  The completed back sides bring the median error within 20 mm
    from +6.5 % (before; conventional +17.6 %) to +1.65 % (measured; +2.75 % before the neighbours'
    gathered irradiance was moved to p_i); 20-40 mm +0.18 % (-4.35 % with the spurious lobe)."""
    name = "fold-sheet-behind"
    s, e, err = _estimate(name, tmp_root)
    dist, concave, _ = _fold_masks(s, name)
    ok = np.isfinite(err).all(-1)
    near = concave & ok & (dist <= 20)
    assert near.sum() > 1500
    assert abs(np.median(err[near])) <= 0.03
    border = concave & ok & (dist > 20) & (dist <= 40)
    assert border.sum() > 100
    assert abs(np.median(err[border])) <= 0.01
    # the summary and the map say which pixels relied on the completed geometry: the scanned
    # inner faces, not the convex side
    info = e.summary["completed_geometry"]
    assert info["back_sides"] > 1000 and info["pixels"] > 1000
    geo = images.read_uint8(e.folder / "completed_geometry.png")
    geo = geo[..., 0] if geo.ndim == 3 else geo
    assert info["pixels"] == int(np.count_nonzero(geo == 2))
    assert (geo[near] == 2).mean() > 0.9
    assert np.all(geo[~s.valid] == 0)


def test_the_papers_radiosity_form_over_corrects_where_refined_does_not(tmp_root):
    """``--method radiosity`` (eq. 6 and 7 as the paper states them): eq. 7 scales the neighbours'
    interreflected radiosity with their direct part, by 1.4 on average here, so the fold gathers too
    much light.  Measured within 20 mm: radiosity -3.68 %, refined +0.08 % (docs/estimation.md)."""
    name = "fold-sheet-front"
    s, _, paper = _estimate(name, tmp_root, "radiosity")
    _, _, refined = _estimate(name, tmp_root)
    dist, concave, _ = _fold_masks(s, name)
    near = concave & np.isfinite(paper).all(-1) & np.isfinite(refined).all(-1) & (dist <= 20)
    assert -0.05 < np.median(paper[near]) < -0.02
    assert abs(np.median(refined[near])) < abs(np.median(paper[near])) / 3


def test_completed_geometry_map_of_a_fully_scanned_fold(tmp_root):
    """The boundary strips count as completed geometry: the concave side far from the crease gathers
    from the strips completing the other face's free edge (more than 1 % of H + G), the convex
    side, which sees nothing of the object, relies on none."""
    s, e, _ = _estimate("fold-sheet-front", tmp_root)
    info = e.summary["completed_geometry"]
    assert info["strip_patches"] > 200
    geo = images.read_uint8(e.folder / "completed_geometry.png")
    geo = geo[..., 0] if geo.ndim == 3 else geo
    assert info["pixels"] == int(np.count_nonzero(geo == 2))
    dist, concave, convex = _fold_masks(s, "fold-sheet-front")
    assert np.all(geo[convex] == 1)
    assert (geo[concave & (dist > 60)] == 2).mean() > 0.9


def test_completed_geometry_of_a_red_fold_is_read_in_its_red(tmp_root):
    """A fold whose green and blue gather next to nothing relies on the strips through its red.  The
    share was once read in the green alone: Mitsuba's red sheet (heldout-sheet-red, albedo
    (0.9, 0.05, 0.05)) reported 0 pixels relying on completed geometry against the white sheet's
    1341 (now 1362).  Here the white sheet with its textures' green and blue scaled to 1/16."""
    _, e, _ = _estimate("fold-sheet-front", tmp_root)
    red = Session.open(shutil.copytree(DATA / "fold-sheet-front", tmp_root / "fold-sheet-red"))
    for light in red.lights:
        red.add_texture(light, red.texture(light) * np.array([1.0, 1 / 16, 1 / 16], np.float32))
    got = run(estimate_job(red)).summary["completed_geometry"]["pixels"]
    white = e.summary["completed_geometry"]["pixels"]
    assert white > 1000
    assert abs(got - white) <= 0.05 * white


@pytest.mark.parametrize("name", ["fold-sheet-front", "fold-board-front", "fold-sheet-colour-front",
                                  "fold-sheet-behind"])
def test_rerendered_textures_with_the_true_maps_inside_the_fold(name):
    """Median relative difference inside the fold (5-60 mm from the crease), per light, within the
    issue's 1 %.

    Measured (every light): sheet -0.87 to -0.97 %, board -0.23 to -0.35 %, coloured sheet -0.51 to
    -0.58 %, the sheet behind the axis +0.01 to +0.09 %.  The relighting solves the completed back
    sides with the quads, as the estimation does; before it left them out: -1.13, -0.51, -0.68 and
    -6.96 %.  The white sheet's remaining -0.9 %: the boundary strips complete half the gap (8.6 mm)
    between the last scanned column, 84 mm from the crease, and the next column's ray, which crosses
    the sheet's plane at 101.5 mm, while the sheet goes on to 100 mm."""
    bound = 0.01
    s = Session.open(DATA / name)
    from core.scene import SessionGeometry
    geom = SessionGeometry(s, use_cache=False)
    assert max(abs(r) for r in _rerendered(s, name, geom)) <= bound
    geom.close()


@pytest.mark.parametrize("name, sheet", [("fold-sheet-front", True), ("fold-board-front", False),
                                         ("fold-sheet-colour-front", True)])
def test_our_simulator_agrees_with_the_reference_inside_the_fold(name, sheet):
    """The same object (its object.obj, not recentred) on our simulator: median within 1 % per light
    inside the fold (measured: within 0.11 %)."""
    s = Session.open(DATA / name)
    obj = reference_object(DATA / name)
    assert obj.sheet == sheet                     # the board is a closed solid, the sheets two-sided
    sim = Simulator(obj, s.rig, s.height, SimOptions())
    dist, concave, _ = _fold_masks(s, name)
    same = sim.range_scan.valid & (np.linalg.norm(sim.range_scan.points - s.points, axis=-1) < 0.05)
    inside = concave & same & (dist > 2) & (dist < 60)
    for light in s.lights[::2]:
        tex = s.texture(light)
        m = inside & (tex[..., 1] > 0.05 * np.nanmax(tex[..., 1]))
        assert m.sum() > 800
        assert abs(np.median(sim.texture(light)[m] / tex[m] - 1)) <= 0.01


@pytest.mark.parametrize("name", ["fold-sheet-behind", "fold-sheet-front", "fold-sheet-colour-front"])
def test_no_spurious_lobe_on_the_lambertian_folds(name, tmp_root):
    """The sheets are Lambertian: at most 0.5 % of their pixels keep a directly estimated lobe with
    Ks > 0.005 (measured behind the axis: 16 of 8424 pixels, 0.19 %; before, 186 of the 761
    directly estimated ones, 2.2 % of the pixels; none on the fully scanned sheets), and no pixel,
    interpolated or not, a lobe with Ks > 0.05 (measured: none; before the observations near the
    peak could refute a fit, two fits from the far tails of noise, Ks 7.2 and 0.5, reached 195
    pixels by window and row scan behind the axis, docs/estimation.md, "Lobes refuted")."""
    s, e, _ = _estimate(name, tmp_root)
    spurious = (e.status == 1) & (np.nan_to_num(e.specular[..., 1]) > 0.005)
    assert spurious.sum() <= 0.005 * s.valid.sum()
    assert not (np.nan_to_num(e.specular) > 0.05).any()


def test_specular_residuals_of_a_lambertian_fold_are_small(tmp_root):
    """The diffuse prediction of the fitted observations, the light where it was for each pixel's
    column and the completed back sides included: S / prediction behind the axis, median +0.01 %,
    10th and 90th percentiles -0.4 % and +3.1 % (measured; with every neighbour lit from its own
    column and no completed sides: -0.02 %, -9.4 % and +0.1 %)."""
    from core.estimation import estimate_diffuse
    from core.estimation.prediction import specular_residuals
    from core.selection import TH1_DEG
    s, geom, lights, textures, cls, F = classified("fold-sheet-behind")
    reuse: dict = {}
    diff = run(estimate_diffuse(geom, cls, textures, F, "refined", reuse=reuse))
    S, _, _, _, usable = specular_residuals(geom, cls, textures, diff, F, reuse["lg"],
                                            cls.fit_observations(TH1_DEG), reuse.get("completion"), reuse)
    geom.close()
    val = textures.reshape(len(lights), -1, 3)[:, np.flatnonzero(geom.valid)].sum(-1)
    pred = val - S.sum(-1)
    m = usable & (pred > 0)
    rel = S.sum(-1)[m] / pred[m]
    assert m.sum() > 10000
    assert abs(np.median(rel)) < 0.005
    p10, p90 = np.percentile(rel, [10, 90])
    assert p10 > -0.03
    assert p90 < 0.06


@pytest.mark.parametrize("name", ["glossy", "fold-sheet-behind"])
def test_specular_residuals_of_a_pixel_subset_are_the_full_ones(name):
    """The pipeline computes residuals only for pixels seen strongly specular twice (the others
    are never estimated): on the glossy vase and on the fold with completed sides the subset's S,
    theta, d and usable are the full computation's at those pixels, bit for bit, wherever an
    observation is used."""
    from core.estimation import estimate_diffuse
    from core.estimation.prediction import specular_residuals
    from core.selection import TH1_DEG
    s, geom, lights, textures, cls, F = classified(name)
    reuse: dict = {}
    diff = run(estimate_diffuse(geom, cls, textures, F, "refined", reuse=reuse))
    assert (reuse.get("completion") is not None) == (name != "glossy")
    mask = cls.fit_observations(TH1_DEG)
    full = specular_residuals(geom, cls, textures, diff, F, reuse["lg"], mask, reuse.get("completion"))
    idx = np.flatnonzero(geom.valid)
    sel = np.flatnonzero(cls.specular.reshape(len(lights), -1)[:, idx].sum(0) >= 2)
    part = specular_residuals(geom, cls, textures, diff, F, reuse["lg"], mask, reuse.get("completion"),
                              pixels=idx[sel])
    geom.close()
    assert 300 < sel.size < idx.size // 2
    use = full[4][:, sel]
    assert use.sum() > 1000
    np.testing.assert_array_equal(part[4], use)
    for a, b in zip(full[:4], part[:4], strict=True):   # unused ones differ: their patches are not gathered
        np.testing.assert_array_equal(a[:, sel][use], b[use])


def test_glossy_reference_keeps_its_lobes(tmp_root):
    """The glossy Mitsuba vase (Ks 0.2, sigma 0.1, albedo 0.7 / 0.5 / 0.3): the significance and
    consistency tests keep its lobes.  Measured: albedo 0.10 %, Ks 0.80 %, sigma 0.62 % (median
    relative errors, Ks and sigma on the 8178 directly estimated pixels; 0.88 / 0.63 % on 8448
    before the consistency test refuted the fits that predicted far more than an observation showed)."""
    s, e, err = _estimate("glossy", tmp_root)
    gt = s.maps("ground_truth")
    ok = np.isfinite(err).all(-1) & s.valid
    assert np.median(np.abs(err[ok])) <= 0.005
    est = e.status == 1
    assert est.sum() > 8000
    assert np.median(np.abs(e.specular[est] / gt.specular[est] - 1)) <= 0.02
    assert np.median(np.abs(e.roughness[est] / gt.roughness[est] - 1)) <= 0.02

"""Curved sheets scanned from both sides: two triangulations of one surface that do not coincide.

A sheet's two sides are sampled at different points (each camera ray meets it where it meets
it), and on a curved sheet each triangulation's chords cut inside the curve by their sagitta,
about edge^2 / (8 radius): the two sides lie up to hundredths of a millimetre apart, crossing
each other, far more than the ray scene's side offset.  Rays leaving one side then met the
other at once: the Mitsuba bowl's convex side, which sees nothing, gathered as if it faced the
bowl (form-factor rows near 0.5) and its refined albedo read -5 to -20 %
(core/scene/raycast.py, ``RayScene.resolve``; docs/estimation.md, "Sheets, open meshes and
unseen surfaces").
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.scene import RayScene
from core.scene.formfactors import patch_form_factors

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-bowl"
RADIUS, HALF_DEG = 70.0, 50.0


def _cap(n: int, shift: float, inward: bool) -> tuple[np.ndarray, np.ndarray]:
    """A spherical cap (centre of curvature at the origin, around -Z) on an n x n gnomonic grid whose
    samples are moved by ``shift`` of a step: (V, 3) mm, (F, 3) facing the centre when ``inward``."""
    a = np.tan(np.radians(HALF_DEG)) * (np.arange(n + 1) + shift - 0.5 * n) / (0.5 * n)
    x, y = np.meshgrid(a, a, indexing="ij")
    d = np.stack([x, y, -np.ones_like(x)], -1)
    v = (RADIUS * d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3)
    r, c = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    q = (r * (n + 1) + c).ravel()
    tri = np.concatenate([np.stack([q, q + n + 1, q + n + 2], 1), np.stack([q, q + n + 2, q + 1], 1)])
    centre_side = np.einsum("ij,ij->i", np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]]),
                            -v[tri[:, 0]]) > 0
    tri[centre_side != inward] = tri[centre_side != inward][:, ::-1]
    return v, tri


def _two_sided_cap(coincident_mm: float):
    """The cap's inside and outside, sampled half a step apart: scene, face_patch (one patch a triangle),
    inside (P,) bool, and the triangles' distance (P,) in degrees from the cap's centre."""
    vi, fi = _cap(24, 0.0, True)
    vo, fo = _cap(24, 0.5, False)
    scene = RayScene(np.concatenate([vi, vo]), np.concatenate([fi, fo + len(vi)]), coincident_mm=coincident_mm)
    P = len(fi) + len(fo)
    cent = scene.vertices[scene.faces].mean(axis=1)
    off = np.degrees(np.arccos(-cent[:, 2] / np.linalg.norm(cent, axis=1)))
    return scene, np.arange(P), np.arange(P) < len(fi), off


#: the grid's edge at the cap's middle (mm) and the tolerance the range mesh would give it
EDGE = 2 * RADIUS * np.tan(np.radians(HALF_DEG)) / 24 * np.cos(np.radians(HALF_DEG)) ** 2
TOL = 0.1 * EDGE


def test_curved_sheet_form_factors_are_the_spheres_closed_form():
    """From any point inside a sphere the form factor to a part of it is that part's share of the
    sphere's area: to the whole cap, the solid angle of its gnomonic square of half-side a = tan 50 deg
    over 4 pi, 4 asin(a^2 / (1 + a^2)) / (4 pi) = 0.1996, from every inner triangle (the chords' own
    sagitta costs a few tenths of a per cent).  The outside sees nothing.  Measured: inner rows 0.1985
    (mean of the middle ones), outer rows 0 (with no coincident tolerance: 0.5, the outside meeting the
    inside)."""
    for tol, outer_max in ((TOL, 0.02), (0.0, None)):
        scene, fp, inside, off = _two_sided_cap(tol)
        F = patch_form_factors(scene, fp, len(fp), 256, np.random.default_rng(1))
        rows = np.asarray(F.sum(axis=1)).ravel()
        outer_rows = rows[~inside]
        if outer_max is None:            # the control: the plain scene lets the outside meet the inside
            assert np.median(outer_rows) > 0.2
            continue
        assert outer_rows.max() < outer_max
        # the inside reaches the outside only past the rim, where the outside's grid reaches further
        assert F[inside][:, ~inside].sum() < 1e-3 * F[inside].sum()
        mid = inside & (off < 40)
        a2 = np.tan(np.radians(HALF_DEG)) ** 2
        closed = np.arcsin(a2 / (1 + a2)) / np.pi
        assert abs(rows[mid].mean() / closed - 1) < 0.02, rows[mid].mean()


def test_rays_take_the_facing_side_of_a_curved_sheet():
    """Shadow-free queries: a ray leaving the outside passes through the inside lying just beyond it,
    a ray leaving the inside reaches the cap's far inside, a ray from afar meets the side facing it,
    and occlusion and the primitive-only query agree with the first hit."""
    scene, _, inside, off = _two_sided_cap(TOL)
    o = scene.vertices[scene.faces].mean(axis=1)
    nrm = -o / np.linalg.norm(o, axis=1, keepdims=True)           # towards the centre of curvature
    out = ~inside
    # from the outside, outwards (away from the centre): nothing at all
    d = -nrm[out]
    org = o[out] + 1e-3 * d
    assert not scene.first_hit(org, d, normals=d).hit.any()
    assert not scene.occluded(org, d, 1e3, normals=d).any()
    assert (scene.first_prim(org, d, normals=d) < 0).all()
    assert scene.first_hit(org, d).hit.mean() > 0.2             # the inside lies just beyond, often
    # from the inside (its grid's vertices, on the sphere, where the outside's chords cut nearer the
    # centre) to another part of it: that part, never the outside on the way out
    rng = np.random.default_rng(2)
    vi = scene.vertices[np.unique(scene.faces[inside])]
    vi = vi[np.degrees(np.arccos(-vi[:, 2] / RADIUS)) < 40]
    ins = np.nonzero(inside)[0]
    i, j = rng.choice(len(vi), 2000), rng.choice(ins, 2000)
    far = np.linalg.norm(o[j] - vi[i], axis=1) > 10.0
    i, j = i[far], j[far]
    d = (o[j] - vi[i]) / np.linalg.norm(o[j] - vi[i], axis=1, keepdims=True)
    n_i = -vi[i] / RADIUS
    h = scene.first_hit(vi[i] + 1e-3 * n_i, d, normals=n_i)
    assert h.hit.all() and inside[h.prim].all()
    np.testing.assert_allclose(h.t, np.linalg.norm(o[j] - vi[i], axis=1), atol=0.1)
    assert (scene.first_hit(vi[i] + 1e-3 * n_i, d).t < 0.5).mean() > 0.5   # the control
    # a ray from the centre of curvature meets the inside (it faces the ray), whichever lies nearer
    # (short of the rim, where the outside's grid reaches further)
    h = scene.first_hit(np.zeros_like(o[off < 45]), -nrm[off < 45])
    assert h.hit.all() and inside[h.prim].all()
    np.testing.assert_allclose(h.t, RADIUS, atol=0.2)


@pytest.fixture(scope="module")
def bowl_error(tmp_path_factory):
    """(H, W) green-channel relative error of the refined albedo on the Mitsuba bowl, and its columns'
    side: True where the columns see the concave inside."""
    dst = tmp_path_factory.mktemp("bowl") / DATA.name
    shutil.copytree(DATA, dst)
    from core.session import Session

    s = Session.open(dst)
    e = run(estimate_job(s, "refined"))
    err = (e.albedo / s.maps("ground_truth").albedo - 1.0)[..., 1]
    cols = np.arange(s.width)
    concave = (cols < s.width // 4) | (cols >= 3 * s.width // 4)
    return err, np.broadcast_to(concave[None], err.shape), e


def test_bowl_albedo_on_both_sides(bowl_error):
    """The Mitsuba bowl (a two-sided spherical cap of 70 mm radius, 100 degrees across, albedo 0.8,
    256 x 96 at 1024 spp; conventional +11.6 % where interreflection matters).  Measured: inside
    -0.0 %, outside +0.0 % median, 99th percentile of |error| 3 %; before, -7.7 % and -11.9 %, 39 %."""
    err, concave, _ = bowl_error
    ok = np.isfinite(err)
    assert ok.sum() > 6000
    assert abs(np.median(err[ok & concave])) < 0.01
    assert abs(np.median(err[ok & ~concave])) < 0.005
    assert np.percentile(np.abs(err[ok]), 99) < 0.15


def test_matte_bowl_gets_no_lobe(bowl_error):
    """Lambertian: no pixel gets a lobe.  Before the observations near a lobe's peak could refute
    it, residuals of 0.1 % at 16-18 degrees at one pixel extrapolated to Ks 0.47, sigma 4 degrees, a
    highlight in the relit view, spread over 250 pixels by window and row scan (docs/estimation.md,
    "Lobes refuted")."""
    _, _, e = bowl_error
    assert e.summary["counts"]["specular_status"]["estimated"] == 0
    assert not (np.nan_to_num(e.specular) > 0.005).any()


def test_relit_bowl_with_the_true_maps_predicts_its_textures(tmp_path):
    """Relighting with the true maps re-renders the bowl's captured textures within 1 % (median over
    its pixels; measured -0.14 to -0.11 % over every fourth light).  Before, +14.5 to +14.8 %: the
    convex side gathered from the concave one."""
    from core.relight import Relighter, predict_texture
    from core.scene import SessionGeometry
    from core.session import Session

    dst = tmp_path / DATA.name
    shutil.copytree(DATA, dst)
    s = Session.open(dst)
    geom = SessionGeometry(s, use_cache=False)
    try:
        rl = Relighter.from_session(s, "ground_truth", geometry=geom)
        for light in s.lights[::8]:
            tex = s.texture(light)
            m = s.valid & (tex[..., 1] > 0.05 * np.nanmax(tex[..., 1]))
            assert m.sum() > 2000
            assert abs(np.median(predict_texture(rl, s.rig, light)[m] / tex[m] - 1)) < 0.01
    finally:
        geom.close()


@pytest.mark.parametrize("share, convex_max", [(None, 0.05), (0.0, None)])
def test_noisy_range_scan_of_a_flat_sheet(tmp_path, monkeypatch, share, convex_max):
    """Range noise parts a flat sheet's two scans too: at 0.2 mm (std along the ray) the Mitsuba
    fold sheet's geometry simulated at 256 x 96 gave its convex side form-factor rows of 0.49 and the
    albedo -8.7 % with no coincident tolerance; with it, 0.017 and +0.3 %.  Here the simulated matte
    V-fold sheet at 128 x 64: the convex side sees nothing (measured: rows 0.007) and the albedo holds
    (-0.04 % median); the control, with the tolerance off, fails both (0.505, -10.2 %)."""
    import core.scene.rangemesh as rm
    from core.scene import SessionGeometry
    from core.sim import SimOptions, make_simulator, simulate_session_job
    from core.sim.objects import vfold_sheet

    if share is not None:
        monkeypatch.setattr(rm, "COINCIDENT_EDGE_SHARE", share)
    sim = make_simulator(vfold_sheet(), (128, 64), SimOptions(range_noise=0.2, seed=3))
    s = run(simulate_session_job(tmp_path / "s", sim, [2, 30, 32, 33, 35, 56]))
    geom = SessionGeometry(s, use_cache=False)
    try:
        rows = np.asarray(run(geom.form_factors_job()).sum(axis=1)).ravel()
        convex = geom.patch_normals[:, 2] < -0.3
        assert convex.sum() > 500
        e = run(estimate_job(s, "refined", geometry=geom))
        err = (e.albedo / s.maps("ground_truth").albedo - 1.0)[..., 1]
        med = abs(np.median(err[np.isfinite(err)]))
        if convex_max is None:
            assert rows[convex].mean() > 0.2 and med > 0.02
        else:
            assert rows[convex].mean() < convex_max and med < 0.01
    finally:
        geom.close()

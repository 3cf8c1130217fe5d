"""The committed reference sessions (rendered by Mitsuba 3, ``scripts/render_reference.py``).

Every session must pass our reader's full validation and hold ground truth,
and each one must agree with a closed form of the contract's radiometry
where the light arrives only directly: the fold's outer (convex) side sees
nothing of the fold, the vase's widest ring nothing of the vase.  The closed
forms are computed here with numpy from the contract's formula, not with
our simulator.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.session import Session

DATA = Path(__file__).resolve().parents[1] / "data" / "reference"
FOLDS = ["fold-sheet-front", "fold-board-front", "fold-sheet-colour-front", "fold-sheet-behind", "fold-sheet-near",
         "fold-sheet-front-512", "fold-board-front-512", "fold-sheet-colour-front-512"]
NAMES = FOLDS + ["glossy"]


def _open(name: str) -> tuple[Session, dict]:
    s = Session.open(DATA / name)
    ref = json.loads((DATA / name / "reference.json").read_text(encoding="utf-8"))
    return s, ref


def _direct(s: Session, light: int, n: np.ndarray, rho: np.ndarray, ks=None, sigma=None) -> np.ndarray:
    """The contract's direct term (no shadows), (n_pix, 3), for the valid pixels in row-major order."""
    valid = s.valid
    x = s.points[valid].astype(np.float64)
    cols = np.nonzero(valid)[1]
    to_l = s.rig.light_world(light)[cols] - x
    d = np.linalg.norm(to_l, axis=1)
    ldir = to_l / d[:, None]
    v = s.rig.camera_world()[cols] - x
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    cos_i = np.einsum("ij,ij->i", n, ldir)
    val = rho / np.pi * cos_i[:, None]
    if ks is not None:
        cos_r = np.einsum("ij,ij->i", n, v)
        mirror = 2 * cos_i[:, None] * n - ldir
        theta = np.arccos(np.clip(np.einsum("ij,ij->i", v, mirror), -1, 1))
        val = val + ks * (np.exp(-theta ** 2 / (2 * sigma ** 2)) / cos_r)[:, None]
    val *= (s.rig.light_intensity / d ** 2)[:, None]
    val[cos_i <= 0] = 0.0
    return val


@pytest.mark.parametrize("name", NAMES)
def test_session_passes_full_validation_with_ground_truth(name):
    s, ref = _open(name)
    s.validate_pixels()
    assert s.width * s.height >= 128 * 48
    sel = s.selection()
    assert sel is not None and set(sel["lights"]) <= set(s.lights)
    assert s.lights == ref["lights"] and len(s.lights) >= 4
    gt = s.maps("ground_truth")
    for a in (gt.albedo, gt.specular, gt.roughness):
        assert a is not None
        nan = np.isnan(a) if a.ndim == 2 else np.isnan(a).any(-1)
        assert np.array_equal(nan, ~s.valid)
    assert 0.05 < s.valid.mean() < 0.95
    assert (DATA / name / "object.obj").is_file()
    assert ref["renderer"]["mitsuba"] == "3.9.1" and ref["renderer"]["integrator"].startswith("path")


def _fold_normals(s: Session, ref: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera-facing normals of the valid pixels, whether the outer side is seen, and the distance
    (mm) from the crease along the face."""
    o = ref["object"]
    x = s.points[s.valid].astype(np.float64)
    left = x[:, 0] < 0
    inner = np.where(left[:, None], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]) / np.sqrt(2)
    cols = np.nonzero(s.valid)[1]
    v = s.rig.camera_world()[cols] - x
    outer_seen = np.einsum("ij,ij->i", inner, v) < 0
    n = np.where(outer_seen[:, None], -inner, inner)
    along = np.hypot(x[:, 0], x[:, 2] - o["crease_z_mm"])
    # keep points on the face planes themselves (not a board's 1 mm edges)
    offset = np.abs(np.einsum("ij,ij->i", x - [0.0, 0.0, o["crease_z_mm"]], inner))
    plane = np.where(outer_seen, np.abs(offset - o["thickness_mm"]), offset) < 0.02
    interior = plane & (np.abs(x[:, 1]) < 40) & (along > 10) & (along < 90)
    return n, outer_seen & interior, along


@pytest.mark.parametrize("name", FOLDS)
def test_fold_outer_side_is_the_closed_form_lambertian_direct_radiance(name):
    s, ref = _open(name)
    gt = s.maps("ground_truth")
    n, outer, _ = _fold_normals(s, ref)
    rho = gt.albedo[s.valid].astype(np.float64)
    checked = 0
    for light in s.lights:
        tex = s.texture(light)[s.valid].astype(np.float64)
        expect = _direct(s, light, n, rho)
        sel = outer & (expect[:, 1] > 0.02)
        rel = tex[sel] / expect[sel] - 1
        assert np.median(np.abs(rel)) < 0.005, light
        assert np.max(np.abs(rel)) < 0.02, light
        checked += int(sel.sum())
    assert checked > 500


@pytest.mark.parametrize("name", ["fold-sheet-front", "fold-board-front"])
def test_fold_inner_side_gains_interreflection_that_grows_towards_the_crease(name):
    s, ref = _open(name)
    n, outer, along = _fold_normals(s, ref)
    x = s.points[s.valid]
    inner = ~outer & (np.abs(x[:, 1]) < 40) & (along < 90)
    rho = s.maps("ground_truth").albedo[s.valid].astype(np.float64)
    ratios_near, ratios_far = [], []
    for light in s.lights:
        tex = s.texture(light)[s.valid].astype(np.float64)
        expect = _direct(s, light, n, rho)
        lit = inner & (expect[:, 1] > 0.05)
        r = tex[lit, 1] / expect[lit, 1]
        ratios_near.append(r[along[lit] < 20])
        ratios_far.append(r[along[lit] > 60])
    near, far = np.median(np.concatenate(ratios_near)), np.median(np.concatenate(ratios_far))
    assert 1.2 < near < 2.0          # the issue's +34 % conventional bias near the crease
    assert 1.02 < far < near


def test_glossy_widest_ring_is_the_closed_form_torrance_sparrow_direct_radiance():
    s, ref = _open("glossy")
    gt = s.maps("ground_truth")
    from core.session import images
    normals = images.read_channels(DATA / "glossy" / "ground_truth" / "normals.exr", ("X", "Y", "Z"))
    v = s.valid
    n = normals[v].astype(np.float64)
    x = s.points[v]
    # the widest ring (radius 68 mm, tangent plane vertical): the vase is wholly behind that plane
    ring = (np.abs(n[:, 1]) < 0.03) & (np.hypot(x[:, 0], x[:, 2]) > 64)
    rho, ks, sigma = gt.albedo[v].astype(np.float64), gt.specular[v].astype(np.float64), gt.roughness[v]
    strong = 0
    for light in s.lights:
        tex = s.texture(light)[v].astype(np.float64)
        expect = _direct(s, light, n, rho, ks, sigma.astype(np.float64))
        sel = ring & (expect[:, 1] > 0.02)
        rel = tex[sel] / expect[sel] - 1
        assert np.median(np.abs(rel)) < 0.005, light
        assert np.max(np.abs(rel)) < 0.02, light
        diffuse = _direct(s, light, n, rho)[sel, 1]
        strong += int(np.count_nonzero(expect[sel, 1] > 1.5 * diffuse))
    assert strong >= 20              # the specular term itself was checked, not only the diffuse one
    assert np.ptp(x[ring][:, 1]) < 30


def test_colour_fold_bleeds_each_face_colour_onto_the_other():
    """Face x > 0 is blue (0.3, 0.5, 0.8) and sees the orange face: its red gains relatively more."""
    s, ref = _open("fold-sheet-colour-front")
    n, outer, along = _fold_normals(s, ref)
    x = s.points[s.valid]
    rho = s.maps("ground_truth").albedo[s.valid].astype(np.float64)
    gain = {"left": [], "right": []}
    for light in s.lights:
        tex = s.texture(light)[s.valid].astype(np.float64)
        expect = _direct(s, light, n, rho)
        lit = ~outer & (np.abs(x[:, 1]) < 40) & (along < 20) & (expect[:, 1] > 0.03)
        r = tex[lit] / expect[lit]
        gain["left"].append(r[x[lit, 0] < 0])
        gain["right"].append(r[x[lit, 0] > 0])
    left, right = (np.median(np.concatenate(gain[k]), axis=0) for k in ("left", "right"))
    assert right[0] > right[2] + 0.15       # red light from the orange face on the blue one
    assert left[2] > left[0] + 0.15         # and blue light the other way
    # green is 0.5 on both faces: its gain lies between the other two on each face
    assert right[2] < right[1] < right[0] and left[0] < left[1] < left[2]


def test_fold_behind_the_axis_leaves_part_of_each_inner_face_unscanned():
    s, ref = _open("fold-sheet-behind")
    n, outer, along = _fold_normals(s, ref)
    x = s.points[s.valid]
    for side in (x[:, 0] < 0, x[:, 0] > 0):
        inner = ~outer & side & (np.abs(x[:, 1]) < 40)
        assert np.count_nonzero(inner & (along < 20)) > 500      # scanned from the crease out...
        assert np.count_nonzero(inner & (along > 30) & (along < 90)) == 0   # ...but never its middle
        assert np.count_nonzero(outer & side & (along > 30)) > 500   # which the outer side shows

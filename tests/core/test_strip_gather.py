"""What a patch bordered by a boundary strip gathers at its inside corners (core.scene.strip_gather).

Against closed forms: a 100 x 50 mm plate at right angles to a 100 x 100 mm wall along their
common 100 mm edge, its far edge completed by a 10 mm strip that belongs to the plate's last row
of patches (as a range mesh's boundary strips belong to its boundary quads).
"""

from __future__ import annotations

import numpy as np
import pytest

from core.progress import run
from core.scene.formfactors import patch_form_factors_job
from core.scene.raycast import RayScene
from core.scene.strip_gather import SCALE_RANGE, corner_incidence, corner_scale
from tests.core.test_formfactors import grid, perpendicular_rectangles

L, W, EXTRA, H = 100.0, 50.0, 10.0, 100.0
NU, NV = 40, 20                      # plate cells: 2.5 x 2.5 mm
RAYS = 1024


def _band(y0: float, y1: float) -> float:
    """Closed-form F from the plate's band y0..y1 (mm from the wall) to the wall."""
    return (y1 * perpendicular_rectangles(L, y1, H) - y0 * perpendicular_rectangles(L, y0, H)) / (y1 - y0)


@pytest.fixture(scope="module")
def plate_with_strip():
    pv, pf, pp = grid((0, 0, 0), (L, 0, 0), (0, W, 0), NU, NV)                 # z = 0, facing +z
    sv, sf, sp_ = grid((0, W, 0), (L, 0, 0), (0, EXTRA, 0), NU, 4)            # the strip beyond y = W
    sp_ = (sp_ // 4) * NV + NV - 1                                  # strip cell (i, j) -> plate cell (i, last)
    wv, wf, wp = grid((0, 0, 0), (0, 0, H), (L, 0, 0), NU, 40)               # y = 0, facing +y
    scene = RayScene(np.concatenate([pv, sv, wv]), np.concatenate([pf, sf + len(pv), wf + len(pv) + len(sv)]))
    n_plate = NU * NV
    fp = np.concatenate([pp, sp_, wp + n_plate])
    own = np.concatenate([np.ones(len(pf), bool), np.zeros(len(sf), bool), np.ones(len(wf), bool)])
    P = n_plate + NU * 40
    out: dict = {}
    F = run(patch_form_factors_job(scene, fp, P, RAYS, np.random.default_rng(4), back=out, own=own))
    # the plate's corner vertices of each cell (i, j): the grid's (i, j), (i+1, j), (i+1, j+1), (i, j+1)
    idx = np.arange((NU + 1) * (NV + 1)).reshape(NU + 1, NV + 1)
    i, j = np.divmod(np.arange(n_plate), NV)
    corners = np.stack([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]], axis=1)
    wall = len(pv) + np.arange(NU * 40 * 4).reshape(-1, 4)   # the wall's own (unshared) corners: not inside
    return F, out["own"], np.concatenate([corners, wall]), P, n_plate, idx


def test_own_share_is_what_the_quad_itself_gathers(plate_with_strip):
    """The last row's rays leaving the quads (47.5-50 mm from the wall) see the wall as the closed form
    of that band; F, over quad and strip (47.5-60 mm), sees less, as that band does."""
    F, own, _, P, n_plate, _ = plate_with_strip
    last = np.arange(NV - 1, n_plate, NV)
    wall = np.arange(n_plate, P)
    f_full = np.asarray(F[last][:, wall].sum(axis=1)).ravel()
    assert np.mean(own[last]) == pytest.approx(_band(W - 2.5, W), rel=0.03)
    # per patch, a quad's area 2.5 x 2.5 and its strip's 2.5 x 10: the band 47.5-60 mm
    assert np.mean(f_full) == pytest.approx(_band(W - 2.5, W + EXTRA), rel=0.03)
    assert np.mean(f_full) < 0.95 * np.mean(own[last])
    # a patch without a strip: its own rays are all its rays
    inner = np.arange(NV - 2, n_plate, NV)
    assert np.allclose(own[inner], np.asarray(F[inner].sum(axis=1)).ravel())


def test_inside_corners_of_strip_patches_take_the_quads_share(plate_with_strip):
    """A pixel one row inside the boundary (its patches: the last row and the one before) then reads
    G at its own position: the mean over its four patches of G at that corner is the closed form of
    the band around it within 2 %; with the patches' own G it read 4 % low."""
    F, own, corners, P, n_plate, idx = plate_with_strip
    has_strip = np.zeros(P, bool)
    has_strip[NV - 1:n_plate:NV] = True
    n_px = int(corners.max()) + 1
    rows = np.asarray(F.sum(axis=1)).ravel()
    scale = corner_scale(corners, n_px, has_strip, own, rows)
    last = np.arange(NV - 1, n_plate, NV)
    assert np.all(scale[~has_strip] == 1.0)
    assert np.all(scale[last][:, [2, 3]] == 1.0)                     # the boundary corners (y = 50 mm)
    inside = scale[last][2:-2][:, [0, 1]]                            # y = 47.5 mm, x away from the plate's ends
    assert np.all(inside <= SCALE_RANGE[1])
    assert np.mean(inside) == pytest.approx(_band(W - 2.5, W) / _band(W - 2.5, W + EXTRA), rel=0.03)   # 1.10
    g_wall = np.zeros(P)
    g_wall[n_plate:] = 1.0                                           # the wall's radiosity 1: G_i = F_i . 1
    g = F @ g_wall
    count = np.bincount(corners.ravel(), minlength=n_px)
    at = idx[1:NU, NV - 1]                                          # the pixels at y = 47.5 mm, but the plate's ends
    with_scale = (corner_incidence(corners, n_px, scale) @ g)[at] / count[at]
    without = (corner_incidence(corners, n_px, np.ones_like(scale)) @ g)[at] / count[at]
    truth = _band(W - 5.0, W)                                       # the 5 mm band their patches cover, along L
    assert np.mean(with_scale) == pytest.approx(truth, rel=0.02)
    assert np.mean(without) < 0.975 * truth


def test_gathered_to_pixels_is_the_mean_of_g_at_each_corner_finite_or_not():
    """Two patches side by side in a 2 x 3 image: the shared pixels take the mean of the two patches'
    G at their corners (scaled), the others their one patch's; a NaN patch value is left out."""
    from types import SimpleNamespace

    import scipy.sparse as sp

    from core.scene.strip_gather import gathered_to_pixels
    pp = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    scale = np.array([[1.0, 2.0, 2.0, 1.0], [1.0, 1.0, 1.0, 1.0]])
    inc = sp.csr_matrix((np.ones(8), (pp.ravel(), np.repeat([0, 1], 4))), shape=(6, 2))
    geom = SimpleNamespace(shape=(2, 3), patch_pixels=pp, corner_gather_scale=scale, incidence=inc,
                           pixel_patch_count=np.asarray(inc.sum(axis=1)).reshape(2, 3))
    g = np.array([[1.0, 10.0], [3.0, 30.0]])                       # (P, 2): two columns
    out = gathered_to_pixels(geom, g)
    assert out.shape == (2, 3, 2)
    assert np.allclose(out[0, :, 0], [1.0, (2.0 + 3.0) / 2, 3.0])
    assert np.allclose(out[1, :, 1], [10.0, (20.0 + 30.0) / 2, 30.0])
    g[1, 0] = np.nan
    out = gathered_to_pixels(geom, g)
    assert np.allclose(out[0, :2, 0], [1.0, 2.0]) and np.isnan(out[0, 2, 0])
    assert np.allclose(out[0, :, 1], [10.0, 25.0, 30.0])
    assert np.allclose(gathered_to_pixels(geom, g, np.array([4, 0])), out.reshape(6, 2)[[4, 0]], equal_nan=True)

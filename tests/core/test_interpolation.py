"""Filling Ks and sigma: window plane fit, horizontal scan with wrap-around, status codes."""

from __future__ import annotations

import numpy as np
import pytest

from core.estimation.interpolation import (
    ESTIMATED,
    NO_SURFACE,
    NOT_ESTIMATED,
    ROW_SCAN,
    WINDOW,
    fill_specular,
    row_scan_fill,
    window_fill,
)

H, W = 24, 40


def linear_field(h: int = H, w: int = W):
    """Ks and sigma linear in column and row (different slopes per channel)."""
    r, c = np.mgrid[0:h, 0:w].astype(np.float64)
    ks = np.stack([0.1 + 0.004 * c + 0.002 * r, 0.2 + 0.003 * c - 0.001 * r, 0.3 - 0.002 * c + 0.003 * r], -1)
    sigma = 0.05 + 0.002 * c + 0.001 * r
    return ks, sigma


def test_plane_reproduces_a_linear_field_in_holes():
    ks, sigma = linear_field()
    est = np.ones((H, W), bool)
    holes = [(slice(5, 8), slice(10, 13)), (slice(12, 13), slice(20, 24)), (slice(17, 19), slice(30, 31))]
    for hole in holes:
        est[hole] = False
    # a sparse region: every third pixel estimated
    est[2:4, 28:36] = False
    est[2:4, 28:36:3] = True
    valid = np.ones((H, W), bool)
    # values at non-estimated pixels must not be read
    ks_in = np.where(est[..., None], ks, 99.0)
    sigma_in = np.where(est, sigma, np.nan)
    out_ks, out_sigma, status = fill_specular(ks_in, sigma_in, est, valid)
    assert status.dtype == np.uint8 and status.shape == (H, W)
    assert np.array_equal(status == ESTIMATED, est)
    assert np.array_equal(status == WINDOW, ~est)
    assert np.allclose(out_ks, ks, rtol=0, atol=1e-12)
    assert np.allclose(out_sigma, sigma, rtol=0, atol=1e-12)


def test_one_sided_window_extrapolates_the_plane_unless_clamped():
    ks, sigma = linear_field()
    est = np.zeros((H, W), bool)
    est[:, :20] = True                       # column 20 sees estimates in columns 18, 19 only
    valid = np.zeros((H, W), bool)
    valid[:, :22] = True
    ks2, sigma2, status = fill_specular(ks, sigma, est, valid, clamp=False)
    assert (status[:, 20:22] == WINDOW).all()
    assert np.allclose(ks2[:, 20], ks[:, 20], atol=1e-12)
    assert np.allclose(sigma2[:, 20], sigma[:, 20], atol=1e-12)
    # column 21 sees one estimated column: a line, not a plane -> the mean of the window's estimates
    rows = np.arange(H)
    lo, hi = np.clip(rows - 2, 0, H - 1), np.clip(rows + 2, 0, H - 1)
    assert np.allclose(sigma2[:, 21], (sigma[lo, 19] + sigma[hi, 19]) / 2, atol=1e-12)
    # clamped: no value beyond the window's estimates (sigma grows with column and row: its maximum)
    _, sigma3, _ = fill_specular(ks, sigma, est, valid)
    assert np.allclose(sigma3[:, 20], sigma[hi, 19], atol=1e-12)


def test_degenerate_windows_use_the_mean():
    ks, sigma = linear_field()
    est = np.zeros((H, W), bool)
    est[10, 10] = True                       # one pixel
    est[4, 30] = est[4, 32] = True           # two pixels on a row: collinear
    filled, count = window_fill(np.concatenate([ks, sigma[..., None]], -1), est, 5)
    assert count[10, 10] == 1 and count[12, 12] == 1 and count[13, 13] == 0
    assert np.allclose(filled[8:13, 8:13], np.append(ks[10, 10], sigma[10, 10]), atol=1e-15)
    assert count[4, 31] == 2
    assert np.allclose(filled[5, 31], (np.append(ks[4, 30], sigma[4, 30]) + np.append(ks[4, 32], sigma[4, 32])) / 2)
    assert np.isnan(filled[13, 13]).all()


def test_window_wraps_around_columns_but_not_rows():
    est = np.zeros((6, 20), bool)
    est[2, 0] = True
    vals = np.ones((6, 20, 1))
    _, count = window_fill(vals, est, 5)
    assert count[2, 18] == 1 and count[2, 19] == 1 and count[2, 2] == 1 and count[2, 3] == 0
    est = np.zeros((6, 20), bool)
    est[0, 5] = True
    _, count = window_fill(vals, est, 5)
    assert count[5, 5] == 0 and count[4, 5] == 0 and count[2, 5] == 1


def test_horizontal_scan_interpolates_with_wrap_around():
    h, w = 12, 40
    ks, sigma = linear_field(h, w)
    est = np.zeros((h, w), bool)
    # rows 0-3 fully estimated; row 9 has two estimates far apart and nothing within two rows
    est[0:3] = True
    a, b = 6, 27
    est[9, [a, b]] = True
    valid = np.ones((h, w), bool)
    valid[9, 15] = False
    out_ks, out_sigma, status = fill_specular(ks, sigma, est, valid)
    row = status[9]
    near = np.zeros(w, bool)
    for c in (a, b):
        near[(c + np.arange(-2, 3)) % w] = True
    assert (row[near & valid[9] & ~est[9]] == WINDOW).all()
    scan = ~near & valid[9]
    assert (row[scan] == ROW_SCAN).all() and row[15] == NO_SURFACE
    # reference: periodic linear interpolation (numpy's own) between the two estimates
    cols = np.nonzero(scan)[0]
    for ch in range(3):
        ref = np.interp(cols, [a, b], ks[9, [a, b], ch], period=w)
        assert np.allclose(out_ks[9, cols, ch], ref, atol=1e-12)
    ref = np.interp(cols, [a, b], sigma[9, [a, b]], period=w)
    assert np.allclose(out_sigma[9, cols], ref, atol=1e-12)
    # across the edge: column 39 lies between b = 27 and a + w = 46
    t = (39 - b) / (a + w - b)
    assert out_sigma[9, 39] == pytest.approx((1 - t) * sigma[9, b] + t * sigma[9, a], abs=1e-12)
    # rows 5 and 6 have no estimate in their row nor in their window: not estimated
    for r in (5, 6):
        assert (status[r] == NOT_ESTIMATED).all()
        assert np.isnan(out_ks[r]).all() and np.isnan(out_sigma[r]).all()
    assert np.isnan(out_ks[9, 15]).all() and np.isnan(out_sigma[9, 15])


def test_a_single_estimate_fills_its_row():
    est = np.zeros((1, 30), bool)
    est[0, 29] = True
    vals = np.zeros((1, 30, 2))
    vals[0, 29] = [0.2, 0.1]
    filled, has = row_scan_fill(vals, est)
    assert has.tolist() == [True]
    assert np.allclose(filled[0], [0.2, 0.1])


def test_status_codes_and_nan_outside_the_surface():
    rng = np.random.default_rng(0)
    ks = rng.uniform(0.1, 0.3, (H, W, 3))
    sigma = rng.uniform(0.05, 0.2, (H, W))
    valid = rng.random((H, W)) > 0.2
    est = rng.random((H, W)) > 0.7
    est[:, :] &= np.arange(H)[:, None] < 16            # rows 16.. have no estimate at all
    est[3, 7] = True
    valid[3, 7] = False                                # estimated but no surface: not counted
    sigma[5, 5] = np.nan
    est[5, 5] = valid[5, 5] = True                     # estimated with a NaN value: not counted
    out_ks, out_sigma, status = fill_specular(ks, sigma, est, valid)
    assert set(np.unique(status).tolist()) <= {0, 1, 2, 3, 4}
    assert np.array_equal(status == NO_SURFACE, ~valid)
    assert np.array_equal(status == ESTIMATED, est & valid & np.isfinite(sigma))
    assert status[5, 5] != ESTIMATED
    assert (status[19:][valid[19:]] == NOT_ESTIMATED).all()   # more than two rows below any estimate
    bad = (status == NO_SURFACE) | (status == NOT_ESTIMATED)
    assert np.isnan(out_ks[bad]).all() and np.isnan(out_sigma[bad]).all()
    assert np.isfinite(out_ks[~bad]).all() and np.isfinite(out_sigma[~bad]).all()
    # estimated pixels keep their values exactly
    e = status == ESTIMATED
    assert np.array_equal(out_ks[e], ks[e]) and np.array_equal(out_sigma[e], sigma[e])
    # interpolated values stay within the range of the data
    assert out_sigma[~bad].min() >= 0.05 and out_sigma[~bad].max() <= 0.2


def test_window_size_is_checked_and_respected():
    ks, sigma = linear_field()
    est = np.zeros((H, W), bool)
    est[10, 10] = True
    valid = np.ones((H, W), bool)
    _, _, s3 = fill_specular(ks, sigma, est, valid, w=3)
    _, _, s7 = fill_specular(ks, sigma, est, valid, w=7)
    assert (s3 == WINDOW).sum() == 8 and (s7 == WINDOW).sum() == 48
    assert (s3[10] == ROW_SCAN).sum() == W - 3
    with pytest.raises(ValueError, match="odd"):
        fill_specular(ks, sigma, est, valid, w=4)
    with pytest.raises(ValueError, match="fill_specular"):
        fill_specular(ks[..., :2], sigma, est, valid)


@pytest.mark.parametrize("clamp", [True, False])
def test_window_fill_matches_a_pixel_by_pixel_reference(clamp):
    """Separable window moments against an explicit least-squares plane per pixel."""
    rng = np.random.default_rng(4)
    h, w, size = 9, 13, 5
    vals = rng.uniform(0.0, 1.0, (h, w, 2))
    est = rng.random((h, w)) < 0.25
    filled, count = window_fill(vals, est, size, clamp=clamp)
    r = size // 2
    for row in range(h):
        for col in range(w):
            pts = [(du, dv) for dv in range(-r, r + 1) for du in range(-r, r + 1)
                   if 0 <= row + dv < h and est[row + dv, (col + du) % w]]
            assert count[row, col] == len(pts)
            if not pts:
                assert np.isnan(filled[row, col]).all()
                continue
            a = np.array([[1.0, du, dv] for du, dv in pts])
            y = np.array([vals[row + dv, (col + du) % w] for du, dv in pts])
            if np.linalg.matrix_rank(a) == 3:
                ref = np.linalg.lstsq(a, y, rcond=None)[0][0]
            else:
                ref = y.mean(0)
            if clamp:
                ref = np.clip(ref, y.min(0), y.max(0))
            assert np.allclose(filled[row, col], ref, atol=1e-10), (row, col)

"""A range must agree with its rig: points on their pixels' camera rays, in front of the camera."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.errors import InvalidRig, InvalidSession
from core.session import Rig, Session
from core.session.consistency import OFF_RAY_MM, OFF_RAY_PITCHES, ray_offsets


def points_on_rays(rig: Rig, height: int, t: np.ndarray) -> np.ndarray:
    """(H, W, 3) mm: the point a fraction ``t`` (H, W) of the way from each pixel's camera to its aim on the axis."""
    cam = rig.camera_world()[None]
    aim = np.zeros((height, 1, 3))
    aim[:, 0, 1] = rig.row_heights(height)
    return cam + t[..., None] * (aim - cam)


def _session(make_session, rig_change=None, points=None, w=32, h=16):
    s = make_session(width=w, height=h, points=points)
    if rig_change is not None:
        m = json.loads((s.root / "session.json").read_text())
        rig_change(m["rig"])
        (s.root / "session.json").write_text(json.dumps(m))
    return Session.open(s.root)


def test_points_on_their_rays_are_accepted_at_any_depth(make_session):
    rig = Rig.load(width=32)
    t = np.random.default_rng(0).uniform(0.5, 1.5, (16, 32))    # both sides of the axis
    s = _session(make_session, points=points_on_rays(rig, 16, t).astype(np.float32))
    off, depth = ray_offsets(s.points, s.rig, rows_known=True)
    assert off.max() < 1e-3                                        # mm, float32 rounding only
    aim = np.zeros((16, 1, 3))
    aim[:, 0, 1] = rig.row_heights(16)
    length = np.linalg.norm(aim - rig.camera_world()[None], axis=-1)  # camera to aim, mm
    np.testing.assert_allclose(depth / length, t, rtol=0, atol=1e-5)


@pytest.mark.parametrize("change, what", [
    (lambda r: r["column_angles_deg"].update(start=90.0), "off their pixel's camera ray"),
    (lambda r: r["column_angles_deg"].update(step=-r["column_angles_deg"]["step"]), "off their pixel's camera ray"),
    (lambda r: r.update(range_rows_mm={"top": 40.0, "bottom": -40.0}), "range_rows_mm do not match"),
    (lambda r: r.update(camera_head_mm=[0.0, 0.0, 60.0]), "behind the camera"),
])
def test_a_range_from_another_rig_is_refused_in_one_line(make_session, change, what):
    s = _session(make_session, change)
    with pytest.raises(InvalidSession, match=what) as e:
        _ = s.points
    assert "range.exr" in str(e.value) and "\n" not in str(e.value)


def test_the_tolerance_scales_with_the_row_pitch(make_session):
    rig = Rig.load(width=32)
    # rows' pitch, and half a column's width 100 mm from the axis (t = 0.8)
    tol = OFF_RAY_MM + OFF_RAY_PITCHES * 300.0 / 16 + 0.5 * 100.0 * 2 * np.pi / 32
    base = points_on_rays(rig, 16, np.full((16, 32), 0.8))
    for shift, refused in ((0.8 * tol, False), (1.2 * tol, True)):
        pts = base.copy()
        pts[..., 1] += shift                                       # every point moved up off its ray
        s = _session(make_session, points=pts.astype(np.float32))
        if refused:
            with pytest.raises(InvalidSession):
                _ = s.points
        else:
            assert s.valid.all()


def test_rays_jittered_within_their_pixel_are_accepted_on_a_coarse_turn(make_session):
    """A renderer that jitters its rays (anti-aliasing) puts points up to half a column step off
    the column's plane: with 16 columns and 64 rows that is far more than the row pitch."""
    w, h = 16, 64
    rig = Rig.load(width=w)
    rng = np.random.default_rng(3)
    pts = points_on_rays(rig, h, np.full((h, w), 0.8))
    turn = rng.uniform(-0.5, 0.5, (h, w)) * np.deg2rad(360.0 / w)   # within the pixel's column
    c, s_ = np.cos(turn), np.sin(turn)
    x, z = pts[..., 0].copy(), pts[..., 2].copy()
    pts[..., 0], pts[..., 2] = c * x + s_ * z, -s_ * x + c * z
    s = _session(make_session, points=pts.astype(np.float32), w=w, h=h)
    assert s.valid.all()


def test_a_camera_on_the_axis_is_refused():
    d = Rig.load(width=8).to_dict()
    d["camera_head_mm"] = [0.0, 40.0, 0.0]
    with pytest.raises(InvalidRig, match="camera_head_mm .* lies on the rotation axis"):
        Rig.from_dict(d, 8)

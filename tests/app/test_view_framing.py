"""The default framing of the 3-D view: the fit itself (pure geometry) and when the window applies it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hardware.sim_devices import SimMover, SimScanner


def project(points: np.ndarray, pos: np.ndarray, focal: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(N, 2) tangent-plane coordinates (x / depth, y / depth) of ``points`` seen from ``pos`` towards ``focal``."""
    d = (pos - focal) / np.linalg.norm(pos - focal)
    r = np.cross(up, d)
    r /= np.linalg.norm(r)
    u = np.cross(d, r)
    q = points - pos
    depth = -(q @ d)
    return np.column_stack([q @ r / depth, q @ u / depth])


@pytest.mark.parametrize("aspect", [0.6, 1.0, 1.8])
def test_frame_camera_fits_the_points_tightly_and_centred(aspect: float) -> None:
    from app.view3d import VIEW_FROM, VIEW_UP, frame_camera

    rng = np.random.default_rng(3)
    pts = np.vstack([rng.uniform(-80, 80, (50, 3)),                  # an object about the axis
                     rng.uniform([-125, -225, 480], [125, 225, 480], (60, 3))])  # a panel behind it
    angle, margin = 40.0, 0.05
    pos, focal, up = frame_camera(pts, VIEW_FROM, VIEW_UP, angle, aspect, margin)
    d = np.asarray(VIEW_FROM, float)
    assert np.allclose(np.cross(pos - focal, d), 0, atol=1e-6 * np.linalg.norm(pos - focal))   # the direction asked
    assert (pos - focal) @ d > 0
    assert abs(up @ (pos - focal)) < 1e-9 * np.linalg.norm(pos - focal) and up[1] > 0
    s = project(pts, pos, focal, up)
    half = np.tan(np.radians(angle) / 2) * (1 - margin) * np.array([aspect, 1.0])
    use = np.abs(s).max(axis=0) / half
    assert np.all(use <= 1 + 1e-9), use                        # everything inside the margin
    assert use.max() > 1 - 1e-6, use                           # and touching it on the binding axis
    centre = 0.5 * (s.max(axis=0) + s.min(axis=0)) / half
    assert np.all(np.abs(centre) < 0.02), centre               # the picture of the points centred


@pytest.mark.gui
def test_view_refits_after_a_scan_and_keeps_a_moved_camera_on_resize(qtbot: Any, make_window: Any,
                                                                     source: Any) -> None:
    win = make_window(SimScanner(source), SimMover(source.rig))
    view = win.view
    assert view.camera_untouched()
    before = np.array(view.plotter.camera.position)
    with qtbot.waitSignal(win.jobs.running, timeout=20000, check_params_cb=lambda k, on: k == "range" and not on):
        win.rig.range_scan()
    qtbot.waitUntil(lambda: view.n_triangles > 0 and view.camera_untouched(), timeout=5000)
    after = np.array(view.plotter.camera.position)
    assert np.linalg.norm(after - before) > 1.0                 # refitted to the scanned mesh
    view.plotter.camera.azimuth = 30.0                          # the operator turns the view
    moved = np.array(view.plotter.camera.position)
    assert not view.camera_untouched()
    win.resize(win.width() - 120, win.height())
    qtbot.wait(100)
    assert np.allclose(view.plotter.camera.position, moved)     # a resize keeps the operator's camera
    view.fit_view()
    assert view.camera_untouched()

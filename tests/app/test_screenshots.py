"""Screenshots of the 3-D view and the coverage panel in a real window on (X)vfb.

They must show the mesh and the markers (counted by colour).  They are
written to ``out/screenshots/`` (ignored by git) for a person to look at, or
to the folder named by ``REFLECTSCAN_SCREENSHOTS`` (relative to the
repository): ``REFLECTSCAN_SCREENSHOTS=docs/images`` refreshes the pictures
of the README and docs/gui.md.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hardware.sim_devices import SimMover, SimScanner

ROOT = Path(__file__).resolve().parents[2]


def screenshot_dir() -> Path:
    """Where the pictures go: ``$REFLECTSCAN_SCREENSHOTS`` (relative to the repository) or out/screenshots."""
    return ROOT / os.environ.get("REFLECTSCAN_SCREENSHOTS", "out/screenshots")


def near_mask(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> np.ndarray:
    """(H, W) bool: pixels within ``tol`` of colour ``rgb``."""
    return np.all(np.abs(img[..., :3].astype(int) - rgb) <= tol, axis=-1)


def near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> int:
    """Pixels within ``tol`` of colour ``rgb``."""
    return int(np.count_nonzero(near_mask(img, rgb, tol)))


@pytest.mark.gui
def test_screenshots_show_mesh_and_markers(qtbot: Any, make_window: Any, source: Any, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))            # the pictures name ~/sessions/..., not /tmp/pytest-...
    from app.view3d import BACKGROUND, CAMERA, CANDIDATE, SELECTED
    from core.session import write_png

    win = make_window(SimScanner(source), SimMover(source.rig))
    win.resize(1280, 860)
    shot0 = win.view.plotter.screenshot(return_img=True)
    assert near(shot0, SELECTED) == 0                      # nothing selected yet
    with qtbot.waitSignal(win.jobs.running, timeout=20000, check_params_cb=lambda k, on: k == "range" and not on):
        win.rig.range_scan()
    with qtbot.waitSignal(win.selection.finished, timeout=20000):
        win.selection.run()
    qtbot.wait(250)                                        # the coalesced marker redraw
    shot = win.view.plotter.screenshot(return_img=True)
    h, w, _ = shot.shape
    background = near(shot, BACKGROUND, 3)
    assert background < 0.97 * h * w, "the 3-D view is blank"
    n_sel, n_cand = near(shot, SELECTED), near(shot, CANDIDATE)
    assert n_sel > 20 * len(win.selection.lights) * 0.5, n_sel   # each selected marker ~ a 16 px disc
    assert n_cand > 20, n_cand
    # the mesh: shaded, neither background nor a marker colour, more than the markers cover
    img = shot[..., :3].astype(int)
    warm = (img[..., 0] > img[..., 2] + 25) & (img[..., 1] > img[..., 2]) & (img[..., 0] > 60)
    mesh_px = int(np.count_nonzero(warm)) - n_sel
    assert mesh_px > 0.05 * h * w, (mesh_px, h * w)          # the duck, large: > 5 % of the view (was 0.8 %)
    assert near(shot, CAMERA) > 0
    # the candidates seen face-on-ish, not edge-on: their markers span a good part of the view
    ys, xs = np.nonzero(near_mask(shot, SELECTED) | near_mask(shot, CANDIDATE))
    spread = ((xs.max() - xs.min() + 1) / w, (ys.max() - ys.min() + 1) / h)
    assert min(spread) > 0.15 and spread[0] > 0.3, spread  # was 16 % x 34 % (a thin strip)
    # the 3-D view has a fair share of the window (it had 23 % of its width)
    assert win.view.width() > 0.35 * win.width(), (win.view.width(), win.width())
    images = screenshot_dir()
    images.mkdir(parents=True, exist_ok=True)
    write_png(images / "view3d.png", np.ascontiguousarray(shot[..., :3]))

    cov = win.docks["coverage"].widget().grab().toImage()
    from PySide6.QtGui import QImage
    cov = cov.convertToFormat(QImage.Format.Format_RGB888)
    arr = np.frombuffer(cov.constBits(), np.uint8).reshape(cov.height(), cov.bytesPerLine())[:, :3 * cov.width()]
    arr = arr.reshape(cov.height(), cov.width(), 3)
    from core.selection import COLOURS
    assert near(arr, COLOURS["selected"], 30) > 50         # the live curves are drawn
    assert near(arr, COLOURS["greedy"], 30) > 50           # the all-candidate reference
    write_png(images / "coverage.png", np.ascontiguousarray(arr))
    win.grab().save(str(images / "window.png"))

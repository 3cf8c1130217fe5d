"""Screenshots of the relit 3-D view and of the whole window with it (docs/images/relit.png, window_relit.png).

Content checks: the relit duck covers a good part of the view, and a light on
the left lights the duck's left half more than its right half (and the other
way round).  ``REFLECTSCAN_SCREENSHOTS=docs/images`` refreshes the pictures of
the README and docs/gui.md (see tests/app/test_screenshots.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.session import Session, write_png
from core.sim import simulate_session
from tests.app.test_relight_view import wait_ready
from tests.app.test_screenshots import near, screenshot_dir
from tests.app.test_workflow import open_wait


@pytest.fixture(scope="module")
def estimated128(tmp_path_factory: Any) -> Session:
    s = simulate_session(tmp_path_factory.mktemp("est128") / "duck", "duck", size=(128, 64),
                         lights=[3, 7, 12, 27, 33, 41, 50], interreflection=False)
    run(estimate_job(s, "radiosity", "results"))
    run(estimate_job(s, "conventional", "conventional"))
    return Session.open(s.root)


def halves(shot: np.ndarray, background: tuple[int, int, int]) -> tuple[float, float, float]:
    """Share of the view the object covers, and the mean brightness of its left and right halves."""
    img = shot[..., :3].astype(int)
    obj = ~(np.abs(img - background).sum(-1) <= 9)
    ys, xs = np.nonzero(obj)
    mid = 0.5 * (xs.min() + xs.max())
    lum = img.sum(-1)
    left, right = xs < mid, xs > mid
    return float(obj.mean()), float(lum[ys[left], xs[left]].mean()), float(lum[ys[right], xs[right]].mean())


@pytest.mark.gui
def test_relit_view_screenshot(qtbot: Any, make_window: Any, estimated128: Session,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(estimated128.root.parent))   # the picture names ~/duck, not /tmp/pytest-...
    from app.view3d import BACKGROUND

    win = make_window()
    win.resize(1280, 860)
    panel = win.relight_panel
    panel.interreflection.setChecked(True)
    assert open_wait(qtbot, win, estimated128.root)
    wait_ready(qtbot, win, 60000)
    assert win.relight.mode == "relit" and win.relight.with_indirect
    assert win.docks["relight"].widget().isVisible()                     # the panel's tab is raised
    win.relight.set_light_relative((-150.0, 60.0, 150.0))
    wait_ready(qtbot, win, 60000)
    left = win.view.plotter.screenshot(return_img=True)
    win.relight.set_light_relative((150.0, 60.0, 150.0))
    wait_ready(qtbot, win, 60000)
    right = win.view.plotter.screenshot(return_img=True)
    cover, l_left, r_left = halves(left, BACKGROUND)
    _, l_right, r_right = halves(right, BACKGROUND)
    assert cover > 0.2, cover                                             # the duck fills the view (front preset)
    assert l_left > 1.15 * r_left and r_right > 1.15 * l_right, (l_left, r_left, l_right, r_right)
    assert near(left, BACKGROUND, 3) < 0.8 * left.shape[0] * left.shape[1]
    # the picture for the docs: the paper's light moved up and to the right, its sphere (the handle) in view
    win.relight.set_light_relative((40.0, 60.0, 200.0))
    wait_ready(qtbot, win, 60000)
    shot = win.view.plotter.screenshot(return_img=True)
    images = screenshot_dir()
    images.mkdir(parents=True, exist_ok=True)
    write_png(images / "relit.png", np.ascontiguousarray(shot[..., :3]))
    win.grab().save(str(images / "window_relit.png"))


@pytest.fixture(scope="module")
def sheet_estimated(tmp_path_factory: Any) -> Session:
    """The committed Mitsuba sheet fold (zero thickness, scanned on both sides), estimated."""
    import shutil
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "data" / "reference" / "fold-sheet-colour-front"
    root = tmp_path_factory.mktemp("sheet") / "sheet"
    shutil.copytree(src, root)
    run(estimate_job(Session.open(root), "refined", "results"))
    return Session.open(root)


@pytest.mark.gui
def test_a_sheet_seen_from_both_sides_shows_its_near_side_whole(qtbot: Any, make_window: Any,
                                                                sheet_estimated: Session) -> None:
    """The two coincident sides of a sheet do not fight in the depth buffer.

    The fold's inner faces, lit from the front, fill the view's middle; drawn with their
    coincident outer sides alike, shards of the dark outer side showed through them (about a
    third of the face dark).  The fronts win now, and the backs are a uniform grey.
    """
    from app.relight_view import BACK_COLOUR
    from app.view3d import BACKGROUND

    win = make_window()
    win.resize(1280, 860)
    assert open_wait(qtbot, win, sheet_estimated.root)
    wait_ready(qtbot, win, 60000)
    assert win.relight.mode == "relit"
    shot = win.view.plotter.screenshot(return_img=True)[..., :3].astype(int)
    obj = np.abs(shot - np.asarray(BACKGROUND)).sum(-1) > 9
    ys, xs = np.nonzero(obj)
    h0, h1 = np.percentile(ys, [30, 70]).astype(int)
    w0, w1 = np.percentile(xs, [5, 95]).astype(int)
    q = (w1 - w0) // 4
    for face in (shot[h0:h1, w0:w0 + q], shot[h0:h1, w1 - q:w1]):     # each face, off the crease and the light
        lum = face.sum(-1)
        dark = lum < 0.5 * np.median(lum)
        grey = np.abs(face - np.asarray(BACK_COLOUR) * 255).sum(-1) < 12
        assert dark.mean() < 0.002 and grey.mean() < 0.002, (dark.mean(), grey.mean())

"""The textured and relit model in the 3-D view: after capture, after estimation, moving the light.

The colours the view holds are compared with ``core``'s numbers (the
captured texture at the vertex pixels; :meth:`core.relight.Relighter.shade`
for the light where the view put it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.relight import Relighter, object_centre, srgb8
from core.session import Session, srgb_encode
from core.sim import simulate_session
from hardware.sim_devices import SimMover, SimScanner
from tests.app.test_workflow import MAX_GAP_MS, GapMeter, open_wait, wait_job

TIMEOUT = 30000
LIGHTS = [3, 12, 27, 41, 50]


@pytest.fixture(scope="module")
def estimated(tmp_path_factory: Any) -> Session:
    """A 64 x 32 duck with five textures, estimated (radiosity into results/, conventional into conventional/)."""
    s = simulate_session(tmp_path_factory.mktemp("est") / "duck", "duck", size=(64, 32), lights=LIGHTS,
                         interreflection=False)
    run(estimate_job(s, "radiosity", "results"))
    run(estimate_job(s, "conventional", "conventional"))
    return Session.open(s.root)


def wait_ready(qtbot: Any, win: Any, timeout: int = TIMEOUT) -> None:
    qtbot.waitUntil(win.is_ready, timeout=timeout)


def shown(win: Any) -> np.ndarray:
    """(V, 3) uint8 colours of the model actor's mapper input (what VTK draws)."""
    actor = win.view.plotter.actors["model"]
    data = actor.GetMapper().GetInput().GetPointData().GetArray("rgb")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    return vtk_to_numpy(data)


def test_the_captured_texture_is_on_the_mesh_after_capture(qtbot: Any, make_window: Any, source: Any) -> None:
    win = make_window(SimScanner(source), SimMover(source.rig, rate_mm_s=5000.0))
    wait_job(qtbot, win, "range", win.rig.range_scan)
    assert win.relight.mode == "" and win.view.range_shown          # an untextured mesh until a capture
    wait_job(qtbot, win, "capture", lambda: win.rig.capture([27, 7]))
    wait_ready(qtbot, win)
    c = win.relight
    assert c.mode == "texture" and c.texture_light == 7 and not win.view.range_shown
    assert "range" not in win.view.plotter.actors
    mesh, col = c.model.mesh, shown(win)
    assert col.shape == (mesh.vertices.shape[0], 3)
    tex = win.rig.session.texture(7)
    flat = tex.reshape(-1, 3)
    lin = flat[mesh.pixel_of_vertex]
    k = 1.0 / np.percentile(lin.max(axis=1), 99.5)
    rng = np.random.default_rng(0)
    for v in rng.choice(len(col), 20, replace=False):
        expect = np.round(srgb_encode(np.clip(flat[mesh.pixel_of_vertex[v]] * k, 0, 1)) * 255).astype(np.uint8)
        assert np.array_equal(col[v], expect), (v, col[v], expect)
    # another light's texture from the panel
    panel = win.relight_panel
    panel.texture.setCurrentIndex(panel.texture.findData(27))
    panel.texture.activated.emit(panel.texture.currentIndex())
    wait_ready(qtbot, win)
    col27 = shown(win)
    tex27 = win.rig.session.texture(27).reshape(-1, 3)[mesh.pixel_of_vertex]
    v = int(np.argmax(tex27.sum(1) - lin.sum(1)))                   # brighter under 27 than under 7
    assert int(col27[v].sum()) > int(col[v].sum())
    # a screenshot of the view shows the texture's colours (unlit by VTK): many pixels near the duck's yellow
    shot = win.view.plotter.screenshot(return_img=True)[..., :3].astype(int)
    warm = (shot[..., 0] > shot[..., 2] + 40) & (shot[..., 1] > shot[..., 2] + 20)
    assert warm.mean() > 0.02, warm.mean()


def test_moving_the_light_shades_as_the_relighter_predicts(qtbot: Any, make_window: Any,
                                                           estimated: Session) -> None:
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    wait_ready(qtbot, win)
    c, layer = win.relight, win.model_layer
    assert c.mode == "relit" and c.results == "results" and layer.widget is not None
    rl = Relighter.from_session(estimated, "results")
    centre = object_centre(rl)
    np.testing.assert_allclose(c.light, centre + [0.0, 0.0, 200.0])      # the paper's light, front view
    np.testing.assert_allclose(win.view.plotter.camera.position, c.eye)  # the view looks from the shading's eye
    exp = c.model.live.exposure

    def predicted(light: np.ndarray, interreflection: bool = False) -> np.ndarray:
        return srgb8(rl.shade(light, c.eye, interreflection=interreflection), exp)

    before = shown(win).copy()
    np.testing.assert_array_equal(before, predicted(c.light))
    # drag the light sideways with the sphere widget: every step is shaded at once (direct term)
    frames = c.n_frames
    path = [centre + [x, 60.0, 200.0] for x in (-40.0, -90.0, -150.0)]
    layer.drag_to(path)
    assert c.n_frames >= frames + 4                                      # 3 moves + the release
    np.testing.assert_allclose(c.light, path[-1])
    wait_ready(qtbot, win)
    now = shown(win)
    np.testing.assert_array_equal(now, predicted(path[-1]))
    # at vertices facing the new light the colour changed the way the model says
    changed = np.abs(now.astype(int) - before.astype(int)).sum(1) > 30
    assert changed.sum() > 50
    # typing a position
    panel = win.relight_panel
    for s, v in zip(panel.xyz, (120.0, -30.0, 150.0), strict=True):
        s.setValue(v)
    wait_ready(qtbot, win)
    np.testing.assert_allclose(c.light, centre + [120.0, -30.0, 150.0])
    np.testing.assert_array_equal(shown(win), predicted(centre + [120.0, -30.0, 150.0]))
    # the interreflection follows in a worker
    panel.interreflection.setChecked(True)
    wait_ready(qtbot, win)
    assert c.with_indirect
    full = shown(win)
    np.testing.assert_array_equal(full, predicted(c.light, True))
    assert (full.astype(int) - predicted(c.light).astype(int)).max() > 0    # it adds light in the beak's crease
    # the operator turns the view: once the camera stops, the specular term follows the new eye
    cam = win.view.plotter.camera
    cam.azimuth = 25.0
    cam.elevation = 10.0
    wait_ready(qtbot, win)
    np.testing.assert_allclose(c.eye, cam.position)
    np.testing.assert_array_equal(shown(win), predicted(c.light, True))
    # presets: the left view turns camera and light together
    panel.presets["left"].click()
    wait_ready(qtbot, win)
    from core.relight import light_from_view
    light, eye = light_from_view(rl, "left")
    np.testing.assert_allclose(c.light, light)
    np.testing.assert_allclose(win.view.plotter.camera.position, eye)
    np.testing.assert_array_equal(shown(win), srgb8(rl.shade(light, eye), exp))


def test_conventional_toggle_relights_with_the_other_maps(qtbot: Any, make_window: Any,
                                                          estimated: Session) -> None:
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    wait_ready(qtbot, win)
    c = win.relight
    proposed = shown(win).copy()
    assert win.relight_panel.conventional.isEnabled()
    win.relight_panel.conventional.setChecked(True)
    wait_ready(qtbot, win)
    assert c.results == "conventional"
    conv = Relighter.from_session(estimated, "conventional")
    np.testing.assert_array_equal(shown(win), srgb8(conv.shade(c.light, c.eye, interreflection=False),
                                                    c.model.live.exposure))
    assert not np.array_equal(shown(win), proposed)
    win.relight_panel.conventional.setChecked(False)
    wait_ready(qtbot, win)
    assert c.results == "results"


def test_event_loop_answers_while_the_relit_model_and_interreflection_are_computed(
        qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    # 256 x 128: the relighter and the form factors (not cached yet) take seconds in the workers
    s = simulate_session(tmp_path / "big", "duck", size=(256, 128), lights="none")
    win = make_window()
    c = win.relight
    assert open_wait(qtbot, win, s.root)
    wait_ready(qtbot, win, 120000)                 # the plain mesh (no maps chosen: only ground truth)
    assert c.mode == "" and win.view.range_shown
    c.interreflection = True
    with GapMeter() as gap:
        c.set_results("ground_truth")
        wait_ready(qtbot, win, 120000)
    assert c.mode == "relit" and c.with_indirect
    assert gap.duration_s > 0.5 and len(gap.times) > 10, gap     # the meter ticked all through seconds of work
    # a frame of this model takes Xvfb's software OpenGL 0.3-0.6 s on the GUI thread (measured, two test
    # workers): twice MAX_GAP_MS still catches the relighter or the form factors (2-3 s) run there
    assert gap.max_gap_ms < 2 * MAX_GAP_MS, f"event loop stalled while relighting: {gap}"


def test_new_maps_after_an_estimation_replace_the_texture(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    s = simulate_session(tmp_path / "duck", "duck", size=(64, 32), lights=LIGHTS, interreflection=False)
    win = make_window()
    assert open_wait(qtbot, win, s.root)
    wait_ready(qtbot, win)
    c = win.relight
    assert c.mode == "texture" and c.results is None and "ground_truth" in c.folders
    texture = shown(win).copy()
    run(estimate_job(Session.open(s.root), "radiosity", "results"))   # as the estimation panel's job does
    c.refresh()
    wait_ready(qtbot, win)
    assert c.mode == "relit" and c.results == "results"
    rl = Relighter.from_session(Session.open(s.root), "results")
    # the first maps of a session shown with its texture get the paper's view and light, as an opened session's
    # do, and the typed boxes say where it is (the light had stayed at the world's (0, 0, 200), the boxes at 0)
    from core.relight import light_from_view
    light, eye = light_from_view(rl, "front")
    np.testing.assert_allclose(c.light, light)
    np.testing.assert_allclose(c.eye, eye)
    np.testing.assert_allclose([b.value() for b in win.relight_panel.xyz], np.round(light - object_centre(rl), 1))
    assert np.linalg.norm(light - object_centre(rl)) == pytest.approx(200.0)
    np.testing.assert_array_equal(shown(win), srgb8(rl.shade(c.light, c.eye, interreflection=False),
                                                    c.model.live.exposure))
    assert not np.array_equal(shown(win), texture)
    # back to the captured texture from the panel
    panel = win.relight_panel
    panel.mode.setCurrentIndex(panel.mode.findData("texture"))
    panel.mode.activated.emit(panel.mode.currentIndex())
    wait_ready(qtbot, win)
    assert c.mode == "texture" and win.model_layer.widget is None
    np.testing.assert_array_equal(shown(win), texture)

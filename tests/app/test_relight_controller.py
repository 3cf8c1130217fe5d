"""The relight controller alone (no window): the model it builds, the light, the maps folders, the modes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.relight_controller import RelightController
from core.relight import Relighter, light_from_view, object_centre, srgb8, texture_colours
from core.session import Session
from tests.app.test_relight_view import estimated  # noqa: F401  (module fixture: an estimated duck)

TIMEOUT = 30000


@pytest.fixture(scope="module")
def relit(estimated: Session) -> Path:  # noqa: F811
    """The estimated 64 x 32 duck of the window's relight tests (results/ and conventional/)."""
    return estimated.root


@pytest.fixture
def ctl(jobs_notifier: Any) -> RelightController:
    return RelightController(*jobs_notifier)


def ready(qtbot: Any, c: RelightController) -> None:
    qtbot.waitUntil(lambda: c.ready, timeout=TIMEOUT)


def predicted(c: RelightController, rl: Relighter, light: Any, interreflection: bool = False) -> np.ndarray:
    return srgb8(rl.shade(np.asarray(light, float), c.eye, interreflection=interreflection), c.model.live.exposure)


def test_an_estimated_session_is_relit_under_the_papers_light(qtbot: Any, ctl: RelightController,
                                                              relit: Path) -> None:
    cameras: list[tuple[Any, Any]] = []
    ctl.camera_requested.connect(lambda eye, centre: cameras.append((eye, centre)))
    ctl.set_session(Session.open(relit))
    ready(qtbot, ctl)
    assert ctl.mode == "relit" and ctl.results == "results" and not ctl.notifier.history
    assert ctl.folders == {"ground_truth": "", "results": "radiosity", "conventional": "conventional"}
    rl = Relighter.from_session(Session.open(relit), "results")
    centre = object_centre(rl)
    np.testing.assert_allclose(ctl.light, centre + [0.0, 0.0, 200.0])
    assert len(cameras) == 1 and np.allclose(cameras[0][0], ctl.eye)
    np.testing.assert_array_equal(ctl.colours, predicted(ctl, rl, ctl.light))
    # a light move shades at once, with the direct term
    lights: list[Any] = []
    ctl.light_changed.connect(lights.append)
    frames = ctl.n_frames
    ctl.set_light_relative([120.0, -30.0, 150.0])
    assert ctl.n_frames == frames + 1 and len(lights) == 1
    np.testing.assert_allclose(ctl.light, centre + [120.0, -30.0, 150.0])
    np.testing.assert_array_equal(ctl.colours, predicted(ctl, rl, ctl.light))
    # the interreflection is solved in a worker, then shown
    ctl.set_interreflection(True)
    assert not ctl.ready
    ready(qtbot, ctl)
    assert ctl.with_indirect
    np.testing.assert_array_equal(ctl.colours, predicted(ctl, rl, ctl.light, True))
    # a preset turns light and camera together
    ctl.preset("left")
    light, eye = light_from_view(rl, "left")
    np.testing.assert_allclose(ctl.light, light)
    np.testing.assert_allclose(cameras[-1][0], eye)


def test_conventional_maps_texture_mode_and_clearing(qtbot: Any, ctl: RelightController, relit: Path) -> None:
    ctl.set_session(Session.open(relit))
    ready(qtbot, ctl)
    proposed = ctl.colours.copy()
    assert ctl.proposed_folder() == "results" and ctl.conventional_folder() == "conventional"
    ctl.show_conventional(True)
    ready(qtbot, ctl)
    assert ctl.results == "conventional"
    conv = Relighter.from_session(Session.open(relit), "conventional")
    np.testing.assert_array_equal(ctl.colours, predicted(ctl, conv, ctl.light))
    assert not np.array_equal(ctl.colours, proposed)
    ctl.set_texture_light(27)
    ready(qtbot, ctl)
    assert ctl.mode == "texture" and ctl.texture_light == 27
    np.testing.assert_array_equal(ctl.colours, texture_colours(Session.open(relit), 27, ctl.model.mesh)[0])
    ctl.set_texture_light(7)                                   # not captured: nothing changes
    assert ctl.texture_light == 27
    ctl.show_conventional(False)
    ready(qtbot, ctl)
    assert ctl.results == "results"
    changed: list[int] = []
    ctl.model_changed.connect(lambda: changed.append(1))
    ctl.set_session(None)
    assert changed == [1] and ctl.model is None and ctl.session is None and ctl.colours is None


def test_unreadable_maps_fall_back_to_the_captured_texture(qtbot: Any, ctl: RelightController, relit: Path,
                                                           tmp_path: Path) -> None:
    import shutil
    folder = tmp_path / "duck"
    shutil.copytree(relit, folder)
    (folder / "results" / "albedo.exr").write_bytes(b"not an image")
    (folder / "conventional" / "albedo.exr").write_bytes(b"not an image")
    ctl.set_session(Session.open(folder))
    qtbot.waitUntil(lambda: ctl.model is not None and not ctl.busy, timeout=TIMEOUT)
    assert ctl.results is None and ctl.mode == "texture" and ctl.model.live is None
    assert not ctl.notifier.history                    # the estimation view reports the folder, once


def test_a_light_not_finite_or_beyond_1_km_is_refused_with_one_message(qtbot: Any, ctl: RelightController,
                                                                        relit: Path) -> None:
    """A light at 1e308 mm overflowed the shading (NaN colours); NaN went through too. The CLI's render
    refuses beyond 1 km: so does the window, keeping the light where it was."""
    ctl.set_session(Session.open(relit))
    ready(qtbot, ctl)
    before, colours = ctl.light.copy(), ctl.colours.copy()
    moved: list[Any] = []
    ctl.light_changed.connect(moved.append)
    for rel in ([1e308, 0, 0], [float("nan"), 0, 0], [0, 0, 2e6]):
        ctl.set_light_relative(rel)
    assert len(ctl.notifier.history) == 3 and all("1 km" in p.message for p in ctl.notifier.history)
    np.testing.assert_array_equal(ctl.light, before)
    np.testing.assert_array_equal(ctl.colours, colours)
    assert all(np.array_equal(m, before) for m in moved)          # the view puts the sphere back
    ctl.set_light_relative([0, 0, 9e5])                            # within 1 km: shaded, no message
    assert len(ctl.notifier.history) == 3 and np.all(np.isfinite(ctl.light))


def test_a_texture_is_read_in_a_worker_and_a_broken_one_said_once(qtbot: Any, ctl: RelightController, relit: Path,
                                                                  tmp_path: Path, monkeypatch: Any) -> None:
    """Showing a captured texture reads its EXR in a worker (a slow disk does not hold the window); one
    whose NaN pattern breaks the contract is said once and shows nothing."""
    import shutil
    import threading

    from core.session import images
    folder = tmp_path / "duck"
    shutil.copytree(relit, folder)
    s = Session.open(folder)
    light = s.lights[-1]
    path = s.path_of(next(e["file"] for e in s.manifest["textures"] if int(e["light"]) == light))
    tex = images.read_channels(path, ("R", "G", "B"))
    tex[tuple(np.argwhere(np.isfinite(tex[..., 0]))[0])] = [np.nan, 0.5, 0.5]   # one channel NaN: refused
    images.write_exr(path, tex, ("R", "G", "B"))
    main, on_gui = threading.main_thread(), []
    read = images.read_channels

    def reading(p: Any, *a: Any, **kw: Any) -> Any:
        if threading.current_thread() is main:
            on_gui.append(str(p))
        return read(p, *a, **kw)
    monkeypatch.setattr(images, "read_channels", reading)
    ctl.set_session(s)
    ready(qtbot, ctl)
    ctl.set_texture_light(s.lights[0])
    assert not ctl.ready
    ready(qtbot, ctl)
    assert ctl.mode == "texture" and ctl.colours is not None and not ctl.notifier.history
    for shown in (light, s.lights[0], light):
        ctl.set_texture_light(shown)
        qtbot.waitUntil(lambda: not ctl.busy, timeout=TIMEOUT)
    assert ctl.colours is None and len(ctl.notifier.history) == 1 and str(path.name) in str(ctl.notifier.history[0])
    assert not [p for p in on_gui if "light_" in p], on_gui

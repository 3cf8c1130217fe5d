"""Other labs' sessions through the whole window: open, estimate (cancel, restart), maps, inspector, relit view, export.

Each session is simulated on a rig of ``scripts/reference/rigs`` with its own columns (``Rig.load(...,
keep_columns=True)``: ``reflectscan simulate --rig`` spreads the columns over a full turn instead): a half turn
(an open image), descending columns, uneven ones listed from 300 degrees, 200 x 80 with other row heights, and the
camera at 300 or 800 mm, the panel beside it or larger;
none has a ``selection.json``; one holds an estimation the CLI wrote.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.estimation import STATUS_NAMES, result_maps
from core.session import Rig, Session, is_periodic
from core.sim import simulate_session
from reflectscan.cli import main as cli
from tests.app.test_bad_sessions import one_step
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 60000
RIGS = Path(__file__).parents[2] / "scripts" / "reference" / "rigs"
LIGHTS = [2, 3, 26, 27, 14, 44]
#: rig -> (width, height): the half turn and the uneven list have 256 columns of their own; the heads of other
#: distances and panels at 64 x 32.  (The half turn at 256 x 48 had no normal at all before the jump limit per
#: direction, core.scene.normals.jump_limits; tests/core/test_normals.py tests that)
SIZES = {"halfturn": (256, 64), "descending": (256, 32), "uneven": (256, 32), "rows200": (200, 80),
         "far800": (64, 32), "near300": (64, 32), "side": (64, 32), "large": (64, 32)}


@pytest.fixture(scope="module")
def rig_sessions(tmp_path_factory: Any) -> dict[str, Path]:
    """rig name -> a simulated duck on it (six textures, no selection.json); "rows200" estimated by the CLI."""
    root = tmp_path_factory.mktemp("rigs")
    out = {}
    for name, (w, h) in SIZES.items():
        rig = Rig.load(RIGS / f"{name}.json", width=w, keep_columns=True)
        simulate_session(root / name, "duck", size=(w, h), lights=LIGHTS, rig=rig, interreflection=False)
        out[name] = root / name
    assert cli(["estimate", str(out["rows200"]), "--method", "conventional"]) == 0
    return out


def messages(win: Any) -> list[str]:
    return [p.message for p in win.notifier.history if not p.cancelled]


def estimate_cancel_restart(qtbot: Any, win: Any) -> None:
    """Estimate from the panel: cancel once the form factors run, start again, and let it end."""
    p = win.estimation_panel
    p.method.setCurrentText("radiosity")
    with qtbot.waitSignal(win.jobs.progress, timeout=TIMEOUT,
                          check_params_cb=lambda k, stage, d, t: k == "estimate" and stage == "form factors"):
        p.row.start.click()
    wait_job(qtbot, win, "estimate", p.row.cancel.click, TIMEOUT)
    assert p.row.bar.format().startswith("cancelled at"), p.row.bar.format()
    assert not (Path(win.rig.session.root) / "results").exists()
    wait_job(qtbot, win, "estimate", p.row.start.click, TIMEOUT)
    assert p.row.bar.value() == p.row.bar.maximum()
    assert (Path(win.rig.session.root) / "results" / "estimation.json").is_file()


def check_maps_and_inspector(qtbot: Any, win: Any, session: Session) -> None:
    """Every map of the picker shows the session's (H, W) grid; the inspector lists each light at a pixel."""
    qtbot.waitUntil(lambda: win.estimation.inspection is not None and not win.jobs.busy(), timeout=TIMEOUT)
    pane = win.maps_view.panes[0]
    names = [pane.picker.itemText(i) for i in range(pane.picker.count())]
    assert {"albedo", "Ks", "sigma", "status", "diffuse count", "specular count"} <= set(names), names
    for name in names:
        pane.picker.setCurrentText(name)
        assert pane.image is not None and pane.image.shape[:2] == (session.height, session.width), name
    maps = result_maps(session, win.estimation.results)
    # a pixel whose specular part was estimated; the panel beside the camera sees none: one with an albedo
    estimated = np.isfinite(maps["sigma"]) & (maps["status"] == 1)
    # (the larger panel's 64 x 32 duck has one such pixel, or none: then one with an albedo)
    pick = estimated if estimated.sum() > len(LIGHTS) else np.isfinite(maps["albedo"][..., 0])
    h, k = np.argwhere(pick)[len(LIGHTS)]
    code = int(maps["status"][h, k])
    pane.picker.setCurrentText("status")
    pane.hovered.emit(int(h), int(k))
    assert win.inspector.lights.rowCount() == len(LIGHTS)
    # the status map says what its colours and values are (it was a bare "1" and unnamed colours)
    assert pane.readout.text() == f"status at row {h}, column {k}: {code} ({STATUS_NAMES[code]})"
    assert "not estimated" in pane.legend.text() and win.maps_view.panes[1].legend.text() == ""
    assert pane.graphics.height() == win.maps_view.panes[1].graphics.height()   # linked axes: one height
    pane.picker.setCurrentText("albedo")
    assert pane.legend.text() == "" and "(" not in pane.readout.text()


def drawn(win: Any) -> tuple[np.ndarray, np.ndarray]:
    """The model actor's points (V, 3) mm and colours (V, 3) uint8, as VTK draws them."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    data = win.view.plotter.actors["model"].GetMapper().GetInput()
    return vtk_to_numpy(data.GetPoints().GetData()), vtk_to_numpy(data.GetPointData().GetArray("rgb"))


def check_relit_geometry(win: Any, session: Session) -> None:
    """The relit mesh is the session's: a half turn is not closed across its ends, descending columns are not
    mirrored (every drawn vertex lies on the camera ray of its pixel's column, at the rig's angle)."""
    mesh = win.relight.model.mesh
    points, colours = drawn(win)
    np.testing.assert_allclose(points, mesh.vertices, atol=1e-3)
    cols = mesh.pixel_of_vertex[mesh.faces] % session.width
    span = cols.max(axis=1) - cols.min(axis=1)
    if is_periodic(session.rig):
        assert (span == session.width - 1).any()            # closed across column 0 and W - 1
    else:
        assert span.max() == 1                               # the open image's two ends stay apart
    o, d = session.rig.camera_rays(session.height)           # (H, W, 3) each: the rig's rays, its column angles
    h, k = np.divmod(mesh.pixel_of_vertex, session.width)
    to = points - o[h, k]
    off = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", to / np.linalg.norm(to, axis=1)[:, None], d[h, k]),
                                       -1.0, 1.0)))
    assert off.max() < 0.01, off.max()                       # on its column's ray (the mirrored column's: ~2.7)
    assert len(np.unique(colours, axis=0)) > 50               # shaded, not one flat colour


@pytest.mark.parametrize("rig", list(SIZES))
def test_a_session_of_another_rig_runs_end_to_end(qtbot: Any, make_window: Any, rig_sessions: dict[str, Path],
                                                  tmp_path: Path, rig: str, caplog: Any) -> None:
    folder = rig_sessions[rig]
    win = make_window()
    assert open_wait(qtbot, win, folder)
    session = win.rig.session
    assert (session.width, session.height) == SIZES[rig]
    assert win.selection.lights == [] and not messages(win)
    one_step(qtbot, win)                                   # a selection step on the rig's own columns
    assert len(win.selection.steps) == 1 and not messages(win)
    if rig == "rows200":                                   # the CLI's estimation is shown at once
        assert win.estimation.results == "results"
    else:
        estimate_cancel_restart(qtbot, win)
    check_maps_and_inspector(qtbot, win, session)
    qtbot.waitUntil(win.is_ready, timeout=TIMEOUT)
    assert win.relight.mode == "relit"
    _, before = drawn(win)
    win.relight.set_light_relative((150.0, 80.0, 150.0))
    qtbot.waitUntil(win.is_ready, timeout=TIMEOUT)
    check_relit_geometry(win, session)
    assert not np.array_equal(drawn(win)[1], before)       # the light moved the shading
    shot = win.view.plotter.screenshot(return_img=True)[..., :3].astype(int)
    assert (np.abs(shot - shot[0, 0]).sum(axis=2) > 30).mean() > 0.02   # the view is not blank
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format("obj")
    dlg.folder.setText(str(tmp_path / "out"))
    dlg.name.setText("duck")
    wait_job(qtbot, win, "export", dlg.export_button.click, TIMEOUT)
    assert dlg.files and all(f.is_file() for f in dlg.files), dlg.log.toPlainText()
    assert all(f.name in dlg.log.toPlainText() for f in dlg.files)
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]
    assert not messages(win), messages(win)
    assert not [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]    # no exception logged


def test_the_command_lines_folder_opens_a_200_x_80_session_and_relights_it(qtbot: Any, rig_sessions: dict[str, Path],
                                                                  tmp_path: Path) -> None:
    """``reflectscan gui --session DIR --screenshot``: the CLI's estimation of a 200 x 80 session relit, exit 0."""
    from core.session import read_uint8
    from tests.app.test_screenshot_cli import gui
    out = tmp_path / "shot.png"
    r = gui("--session", str(rig_sessions["rows200"]), "--light", "100,50,200", "--screenshot", str(out))
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]
    rgb = read_uint8(out)[..., :3].astype(int)
    warm = (rgb[..., 0] > rgb[..., 2] + 40) & (rgb[..., 1] > rgb[..., 2] + 20)      # the relit duck's yellow
    assert warm.mean() > 0.01, warm.mean()

"""Estimation in the window: the CLI's files, a live event loop, cancel, opening results, bad folders.

Sessions are simulated (the duck, without interreflection so that the
simulation is quick; the estimation still solves the radiosity system).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.estimation import estimate_job, inspection_job, result_maps
from core.progress import run
from core.session import Session
from core.sim import simulate_session
from reflectscan.cli import main as cli
from tests.app.test_workflow import MAX_GAP_MS, GapMeter, open_wait

TIMEOUT = 60000
LIGHTS = [2, 3, 26, 27, 14, 44, 45, 15]
LIGHTS_SORTED = sorted(LIGHTS)


def simulate(folder: Path, size: tuple[int, int] = (128, 64)) -> Path:
    simulate_session(folder, "duck", size=size, lights=LIGHTS, interreflection=False)
    return folder


def files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def wait_end(qtbot: Any, win: Any, kind: str, start: Any, timeout: int = TIMEOUT) -> None:
    with qtbot.waitSignal(win.jobs.running, timeout=timeout, check_params_cb=lambda k, on: k == kind and not on):
        start()


def shown(win: Any) -> dict[str, np.ndarray]:
    """What the two map panes show, by map name."""
    return {p.name: p.image for p in win.maps_view.panes if p.image is not None}


def test_estimation_in_the_window_writes_the_cli_files(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    gui_dir = simulate(tmp_path / "gui")
    cli_dir = tmp_path / "cli"
    shutil.copytree(gui_dir, cli_dir)
    # non-default settings, so that every option must reach the job as the CLI passes it
    assert cli(["estimate", str(cli_dir), "--results", "est", "--combine", "median", "--th1", "22",
                "--th2", "7", "--fit-below", "12", "--normal-window", "7", "--specular-passes", "2"]) == 0
    win = make_window(None, None)
    assert open_wait(qtbot, win, gui_dir)
    assert win.estimation.results == "ground_truth"        # no results yet: the simulator's truth is shown
    p = win.estimation_panel
    assert p.method.currentText() == "refined"              # the CLI's default, not the paper's radiosity form
    p.results.setText("est")
    p.combine.setCurrentText("median")
    p.th1.setValue(22.0)
    p.th2.setValue(7.0)
    p.fit_below.setValue(12.0)
    p.normal_window.setValue(7)
    assert p.specular_passes.value() == 1                     # the CLI's default
    p.specular_passes.setValue(2)
    assert p.settings() == {"th1_deg": 22.0, "th2_deg": 7.0, "combine": "median", "fit_below_deg": 12.0,
                            "normal_window": 7, "specular_passes": 2}
    seen: list[tuple[bool, list[str]]] = []                # (job running, map names) at every update
    win.estimation.maps_changed.connect(lambda m: seen.append((win.jobs.busy("estimate"), sorted(m))))
    stages: list[str] = []
    win.jobs.progress.connect(lambda k, stage, d, t: stages.append(stage) if k == "estimate" else None)
    # the window settles first: opening the session revealed the maps (first paint, the 3-D view re-rendered
    # at its new size) and classified the ground truth's observations
    qtbot.waitUntil(lambda: win.estimation.inspection is not None, timeout=TIMEOUT)
    qtbot.wait(300)
    with GapMeter() as gap:
        wait_end(qtbot, win, "estimate", p.row.start.click)
    assert not win.notifier.history, win.notifier.history
    assert gap.duration_s > 0.5 and len(gap.times) > 10, gap     # the meter ticked through the whole job
    assert gap.max_gap_ms < MAX_GAP_MS, f"event loop stalled during the estimation: {gap}"
    print(f"estimation in the window: {gap}")
    for stage in ("classification", "form factors", "diffuse", "specular fit", "interpolation", "writing"):
        assert stage in stages
    # the albedo appeared while the job ran, before Ks and sigma; then all four while it still ran
    live = [names for running, names in seen if running]
    assert live[0] == ["albedo"] and ["Ks", "albedo", "sigma", "status"] in live
    # the same files as the CLI's, byte for byte, except the timings
    a, b = files(gui_dir / "est"), files(cli_dir / "est")
    assert sorted(a) == sorted(b) and len(a) >= 9
    for name in a:
        if name != "estimation.json":
            assert a[name] == b[name], name
    ja, jb = (json.loads(x["estimation.json"]) for x in (a, b))
    assert ja.pop("timings_s").keys() == jb.pop("timings_s").keys()
    assert ja == jb and ja["normal_window"] == 7 and ja["thresholds"] == {"th1_deg": 22.0, "th2_deg": 7.0}
    assert ja["specular_passes"] == 2
    # the maps shown are the files' values
    files_maps = result_maps(Session.open(gui_dir), "est")
    qtbot.waitUntil(lambda: "specular count" in win.estimation.maps, timeout=TIMEOUT)
    for name, img in shown(win).items():
        np.testing.assert_array_equal(img, files_maps[name])
    assert set(shown(win)) == {"albedo", "sigma"}
    assert win.estimation_panel.shown.currentText() == "est"


def test_cancel_stops_at_once_and_keeps_the_previous_results(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    folder = simulate(tmp_path / "s")
    run(estimate_job(Session.open(folder), "conventional", use_cache=False))   # no form-factor cache
    before = files(folder / "results")
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    assert shown(win)["albedo"] is not None
    with qtbot.waitSignal(win.jobs.progress, timeout=TIMEOUT,
                          check_params_cb=lambda k, stage, d, t: k == "estimate" and stage == "form factors"):
        win.estimation_panel.row.start.click()             # radiosity: the form factors take over a second
    t0 = time.monotonic()
    wait_end(qtbot, win, "estimate", win.estimation_panel.row.cancel.click)
    took = time.monotonic() - t0
    assert took < 1.0, took
    print(f"cancel took {1000 * took:.0f} ms")
    assert win.notifier.history[-1].cancelled and len(win.notifier.history) == 1
    assert files(folder / "results") == before
    assert not [p for p in folder.iterdir() if p.name.startswith(".tmp-")]
    maps = result_maps(Session.open(folder))
    np.testing.assert_array_equal(shown(win)["albedo"], maps["albedo"])
    assert win.estimation_panel.row.start.isEnabled()
    # the bar says the run was cancelled where it stopped (it had stayed at '2/8 form factors: 25 %', as if
    # running), and the problem bar shows the cancel in grey, not as an error
    from app.problem_bar import CANCELLED_BG, ERROR_BG
    bar = win.estimation_panel.row.bar
    assert bar.format().startswith("cancelled at 2/8 form factors"), bar.format()
    assert win.problem_bar.isVisible() and CANCELLED_BG in win.problem_bar.styleSheet()
    # a new run starts from an empty bar; a refusal is red
    with qtbot.waitSignal(win.jobs.progress, timeout=TIMEOUT, check_params_cb=lambda k, *_: k == "estimate"):
        win.estimation_panel.row.start.click()
        assert bar.value() == 0 and bar.format() == "starting"
    wait_end(qtbot, win, "estimate", win.estimation_panel.row.cancel.click)
    assert not win.scan.capture_row.start.isEnabled()        # no devices connected: disabled, and asked anyway
    win.rig.capture(win.selection.lights)
    assert ERROR_BG in win.problem_bar.styleSheet() and "scanner" in win.problem_bar.text.text()


def test_open_session_with_results_shows_them_and_the_inspector(qtbot: Any, make_window: Any,
                                                                 tmp_path: Path) -> None:
    folder = simulate(tmp_path / "s", size=(64, 32))
    session = Session.open(folder)
    run(estimate_job(session, "radiosity"))
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    maps = result_maps(Session.open(folder))
    got = shown(win)                                       # at once, before any job ends
    np.testing.assert_array_equal(got["albedo"], maps["albedo"])
    np.testing.assert_array_equal(got["sigma"], maps["sigma"])
    for pane, name in zip(win.maps_view.panes, ("Ks", "status"), strict=True):
        pane.picker.setCurrentText(name)
        np.testing.assert_array_equal(pane.image, maps[name])
    assert win.estimation_panel.shown.currentText() == "results"
    # the coverage counts and the inspector follow from the classification job
    qtbot.waitUntil(lambda: win.estimation.inspection is not None, timeout=TIMEOUT)
    insp = run(inspection_job(Session.open(folder)))
    pane = win.maps_view.panes[1]
    pane.picker.setCurrentText("specular count")
    np.testing.assert_array_equal(pane.image, insp.specular_count)
    h, k = np.argwhere(insp.specular_count >= 2)[0]
    win.maps_view.panes[0].hovered.emit(int(h), int(k))          # as a mouse move over the left pane does
    want = insp.pixel(h, k)
    ins = win.inspector
    assert ins.lights.rowCount() == len(LIGHTS)
    assert [ins.lights.item(r, 1).text() for r in range(len(LIGHTS))] == want.kinds
    assert f"{want.count('specular')} specular" in ins.title.text()
    names = [ins.values.item(r, 0).text() for r in range(ins.values.rowCount())]
    assert {"albedo", "Ks", "sigma", "status", "diffuse count", "specular count"} <= set(names)
    sigma_row = names.index("sigma")
    assert ins.values.item(sigma_row, 1).text() == f"{maps['sigma'][h, k]:.4g}"
    xs, ys = ins.curve.getData()
    np.testing.assert_allclose(ys, want.curve)
    assert all(p.vline.value() == k + 0.5 for p in win.maps_view.panes)     # linked cursors
    # zoom in the left map by hand (what the wheel does: scaleBy, then sigRangeChangedManually):
    # the right one follows (linked axes), and both keep it when a map is fitted again (a pane's
    # fit, at a re-layout or a map shown anew, undid it through the link); a typed colour range
    # is applied
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    left, right = win.maps_view.panes
    left.plot.vb.scaleBy((0.1, 0.1))
    left.plot.vb.sigRangeChangedManually.emit([True, True])
    right.fit()
    qtbot.wait(50)
    lx, rx = left.plot.vb.viewRange()[0], right.plot.vb.viewRange()[0]
    assert rx == pytest.approx(lx, abs=1e-6) and lx[1] - lx[0] < 25
    right.lo.setValue(1.0)
    right.hi.setValue(3.0)
    right.hi.editingFinished.emit()
    assert right.levels() == pytest.approx((1.0, 3.0)) and right.item.levels is not None
    np.testing.assert_allclose(right.item.levels, (1.0, 3.0))
    # a click pins the pixel: moving on no longer changes it
    win.maps_view.panes[1].clicked.emit(int(h), int(k))
    win.maps_view.panes[1].hovered.emit(0, 0)
    assert ins.pixel == (h, k)


def test_bad_folders_give_one_message_and_the_window_stays_usable(qtbot: Any, make_window: Any,
                                                                 tmp_path: Path) -> None:
    win = make_window(None, None)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert not open_wait(qtbot, win, empty)
    assert len(win.notifier.history) == 1 and "session.json" in win.notifier.history[0].message
    broken = simulate(tmp_path / "broken", size=(64, 32))
    run(estimate_job(Session.open(broken), "conventional"))
    (broken / "results" / "albedo.exr").write_bytes(b"not an image")
    assert open_wait(qtbot, win, broken)                        # the session itself is fine
    assert len(win.notifier.history) == 2 and "albedo.exr" in win.notifier.history[1].message
    assert not win.estimation.maps and not shown(win)
    # still usable: estimating again replaces the broken results; the maps then show
    wait_end(qtbot, win, "estimate", win.estimation_panel.row.start.click)
    assert len(win.notifier.history) == 2
    np.testing.assert_array_equal(shown(win)["albedo"], Session.open(broken).maps().albedo)
    # a bad results folder name: one message, nothing started
    win.estimation_panel.results.setText("../x")
    win.estimation_panel.row.start.click()
    qtbot.waitUntil(lambda: len(win.notifier.history) == 3, timeout=TIMEOUT)
    assert "not allowed" in win.notifier.history[2].message
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)


@pytest.mark.slow
def test_residuals_and_difference_maps(qtbot: Any, make_window: Any, tmp_path: Path) -> None:
    folder = simulate(tmp_path / "s", size=(64, 32))
    run(estimate_job(Session.open(folder), "radiosity"))
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    wait_end(qtbot, win, "residuals", win.estimation_panel.residuals_row.start.click)
    qtbot.waitUntil(lambda: not win.jobs.busy("maps"), timeout=TIMEOUT)     # the maps read again
    assert not win.notifier.history, win.notifier.history
    maps = result_maps(Session.open(folder))
    assert "residual RMS" in maps and "residual light 02" in win.estimation.maps
    np.testing.assert_array_equal(win.estimation.maps["residual RMS"], maps["residual RMS"])
    assert cli(["residuals", str(folder)]) == 0            # the CLI writes the same files
    again = result_maps(Session.open(folder))
    np.testing.assert_array_equal(again["residual RMS"], maps["residual RMS"])
    # Fig. 11: against the ground truth
    win.estimation_panel.diff_a.setCurrentText("results")
    win.estimation_panel.diff_b.setCurrentText("ground_truth")
    win.estimation_panel.diff_button.click()
    qtbot.waitUntil(lambda: not win.jobs.busy("maps"), timeout=TIMEOUT)
    d = win.estimation.maps["difference results - ground_truth"]
    s = Session.open(folder)
    np.testing.assert_allclose(d, np.abs(s.maps().albedo - s.maps("ground_truth").albedo).sum(-1), rtol=1e-6)


def test_scan_select_capture_estimate_in_the_window(qtbot: Any, make_window: Any, source: Any) -> None:
    """The whole workflow on the simulated rig: the estimation uses the lights the window captured."""
    from hardware.sim_devices import SimMover, SimScanner

    win = make_window(SimScanner(source), SimMover(source.rig, rate_mm_s=20000.0))
    wait_end(qtbot, win, "range", win.rig.range_scan)
    wait_end(qtbot, win, "selection", win.selection.run)
    chosen = list(win.selection.lights)
    wait_end(qtbot, win, "capture", lambda: win.rig.capture(chosen))
    root = win.rig.session.root
    assert Session.open(root).lights == sorted(chosen)
    with qtbot.waitSignal(win.estimation.finished, timeout=TIMEOUT) as done:
        win.actions["estimate"].trigger()
    assert not win.notifier.history, win.notifier.history
    assert done.args[0].summary["lights"] == sorted(chosen)
    np.testing.assert_array_equal(shown(win)["albedo"], Session.open(root).maps().albedo)
    assert np.isfinite(shown(win)["albedo"][Session.open(root).valid]).mean() > 0.9

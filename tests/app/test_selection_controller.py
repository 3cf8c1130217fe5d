"""The selection controller alone (no window): steps, stop, re-runs, thresholds, normal window, bad input."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from app.selection_controller import SelectionController
from core.progress import run
from core.selection import select_session
from core.session import Session
from tests.app.conftest import range_only_duck

TIMEOUT = 20000


@pytest.fixture(scope="module")
def scanned(tmp_path_factory: Any) -> Path:
    """A 64 x 32 duck with its range scan only (built once; tests copy it)."""
    return range_only_duck(tmp_path_factory.mktemp("sel") / "duck")


@pytest.fixture
def sel(jobs_notifier: Any, scanned: Path, tmp_path: Path) -> SelectionController:
    """A controller on a fresh copy of the scanned duck, stepping without a pause."""
    import shutil
    jobs, notifier = jobs_notifier
    shutil.copytree(scanned, tmp_path / "duck")
    c = SelectionController(jobs, notifier, pace_s=0.0)
    c.set_session(Session.open(tmp_path / "duck"))
    return c


def finish(qtbot: Any, sel: SelectionController, start: Any) -> Any:
    """Run ``start()``; wait for the selection it (re)starts to finish and its job to end; return the selection."""
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT) as done:
        start()
    qtbot.waitUntil(lambda: not sel.jobs.busy(), timeout=TIMEOUT)
    return done.args[0]


def test_steps_are_taken_one_at_a_time_and_stop_keeps_them(qtbot: Any, sel: SelectionController,
                                                           jobs_notifier: Any) -> None:
    jobs, notifier = jobs_notifier
    for _ in range(2):
        with qtbot.waitSignal(sel.step, timeout=TIMEOUT):
            sel.step_once()
    qtbot.wait(100)
    assert len(sel.steps) == 2 and jobs.busy("selection")           # the gate holds the third
    with qtbot.waitSignal(jobs.running, timeout=TIMEOUT, check_params_cb=lambda k, on: k == "selection"):
        sel.stop()
    assert len(sel.steps) == 2 and not jobs.busy() and sel.selection is None
    assert [p.cancelled for p in notifier.history] == [True]


def test_a_run_equals_the_cli_selection_and_writes_it(qtbot: Any, sel: SelectionController) -> None:
    refs: list[Any] = []
    sel.reference.connect(refs.append)
    result = finish(qtbot, sel, sel.run)
    expect = run(select_session(Session.open(sel.session.root)))
    assert result.lights == expect.selection.lights == sel.lights
    assert len(refs) == 1
    written = Session.open(sel.session.root).selection()
    assert written["lights"] == expect.selection.lights and written["excluded"] == []
    expect.mesh.close()


def test_the_lights_the_mover_cannot_reach_are_never_chosen(qtbot: Any, sel: SelectionController) -> None:
    """A light mover whose travel holds part of the grid (round 14, hardware.grbl_setup.unreachable): the
    selection re-runs without those candidates when the devices change, and records them as excluded."""
    from PySide6.QtCore import QObject, Signal

    class Devices(QObject):
        devices_changed = Signal()
        mover: Any = None

    devices = Devices()
    sel.follow_mover(devices)
    finish(qtbot, sel, sel.run)
    first = sel.lights[:2]
    devices.mover = type("Mover", (), {"unreachable": frozenset(first)})()
    finish(qtbot, sel, devices.devices_changed.emit)
    assert sel.unreachable == frozenset(first) and not set(first) & set(sel.lights)
    assert Session.open(sel.session.root).selection()["excluded"] == sorted(first)
    devices.mover = None
    finish(qtbot, sel, devices.devices_changed.emit)
    assert sel.unreachable == frozenset() and first[0] in sel.lights


def test_exclusion_prune_and_thresholds_rerun_at_once(qtbot: Any, sel: SelectionController,
                                                      jobs_notifier: Any) -> None:
    _, notifier = jobs_notifier
    finish(qtbot, sel, sel.run)
    first, n = sel.lights[0], len(sel.lights)
    excluded: list[set[int]] = []
    sel.excluded_changed.connect(excluded.append)
    finish(qtbot, sel, lambda: sel.toggle_excluded(first))
    assert excluded == [{first}] and first not in sel.lights
    assert Session.open(sel.session.root).selection()["excluded"] == [first]
    changed: list[tuple[float, float, float]] = []
    sel.thresholds_changed.connect(lambda *t: changed.append(t))
    finish(qtbot, sel, lambda: sel.set_thresholds(sel.th1, sel.th2, 0.8))
    assert changed == [(sel.th1, sel.th2, 0.8)] and len(sel.lights) < n
    assert Session.open(sel.session.root).selection()["thresholds"]["tr"] == pytest.approx(0.8)
    finish(qtbot, sel, lambda: sel.set_prune(False))
    assert Session.open(sel.session.root).selection()["pruned"] == []
    # refused: one message, nothing changes, nothing runs
    assert not sel.set_thresholds(sel.th1, 30.0, 0.8)
    assert "th2" in notifier.history[-1].message and sel.th2 == pytest.approx(8.0)
    window = sel.normal_window
    assert not sel.set_normal_window(4)
    assert "normal window" in notifier.history[-1].message and sel.normal_window == window
    assert len(notifier.history) == 2


def test_a_new_normal_window_while_predicting_predicts_again_without_a_message(qtbot: Any, sel: SelectionController,
                                                                               jobs_notifier: Any) -> None:
    jobs, notifier = jobs_notifier
    finish(qtbot, sel, sel.run)
    assert sel.set_normal_window(9)
    assert jobs.busy("predict")                                     # started at once, not finished yet
    result = finish(qtbot, sel, lambda: sel.set_normal_window(7))
    assert sel.prediction.normal_window == 7 and result.lights == sel.lights
    assert Session.open(sel.session.root).selection()["normal_window"] == 7
    assert not notifier.history
    from core.scene import choose_window
    finish(qtbot, sel, lambda: sel.set_normal_window("auto"))
    written = Session.open(sel.session.root).selection()
    assert written["normal_window"] == choose_window(Session.open(sel.session.root).points).w


def test_without_a_session_nothing_runs_and_the_operator_is_told(jobs_notifier: Any) -> None:
    jobs, notifier = jobs_notifier
    c = SelectionController(jobs, notifier)
    c.run()
    c.step_once()
    assert not jobs.busy() and len(notifier.history) == 2
    assert notifier.history[0].message == "no range scan yet: scan the object or open a session first"

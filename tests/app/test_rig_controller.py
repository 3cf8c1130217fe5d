"""The rig controller alone (no window): device actions, the range scan, the capture, cancel and resume."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.rig_controller import RigController
from core.session import Session
from hardware.sim_devices import SimMover, SimScanner

TIMEOUT = 20000


def ended(qtbot: Any, jobs: Any, kind: str, start: Any, timeout: int = TIMEOUT) -> None:
    """Run ``start()`` and wait until the job of ``kind`` has ended."""
    with qtbot.waitSignal(jobs.running, timeout=timeout, check_params_cb=lambda k, on: k == kind and not on):
        start()


@pytest.fixture
def rig_ctl(jobs_notifier: Any, source: Any, tmp_path: Path) -> Any:
    """Factory: ``rig_ctl(scanner, mover)`` -> a RigController on the simulated duck; devices closed at teardown."""
    jobs, notifier = jobs_notifier
    made: list[RigController] = []

    def factory(scanner: Any = None, mover: Any = None, **kw: Any) -> RigController:
        c = RigController(jobs, notifier, scanner or SimScanner(source), mover or SimMover(source.rig),
                          session_root=tmp_path / "sessions", object_name="duck", **kw)
        made.append(c)
        return c

    yield factory
    jobs.shutdown(10000)
    for c in made:
        c.close_devices()


def test_home_and_move_report_progress_and_the_light_follows(qtbot: Any, rig_ctl: Any, jobs_notifier: Any) -> None:
    jobs, notifier = jobs_notifier
    c = rig_ctl()
    assert c.rig.width == 64 and c.light is None
    progress: list[tuple[str, str, int, int]] = []
    jobs.progress.connect(lambda *p: progress.append(p))
    ended(qtbot, jobs, "home", c.home)
    stages = [p[1] for p in progress]
    assert sorted(set(stages), key=stages.index) == ["homing scanner", "homing light mover"]
    last = {p[1]: p[2:] for p in progress}                      # each stage ends complete, in percent
    assert last == {"homing scanner": (100, 100), "homing light mover": (100, 100)}
    moved: list[int] = []
    c.light_moved.connect(moved.append)
    ended(qtbot, jobs, "move", lambda: c.move_to(12))
    assert moved == [12] and c.light == 12 and not notifier.history
    assert progress[-1] == ("move", "moving to light 12", 100, 100)       # percent, ending complete


def test_actions_without_a_device_or_while_busy_are_refused_with_one_message(qtbot: Any, rig_ctl: Any,
                                                                             jobs_notifier: Any,
                                                                             source: Any) -> None:
    jobs, notifier = jobs_notifier
    c = RigController(jobs, notifier)
    c.move_to(3)
    c.range_scan()
    assert [p.message for p in notifier.history] == ["no light mover is connected: connect one in the device panel",
                                                     "no scanner is connected: connect one in the device panel"]
    assert not jobs.busy()
    c = rig_ctl(SimScanner(source, column_period_s=0.02))
    with qtbot.waitSignal(c.column, timeout=TIMEOUT):
        c.range_scan()
    c.move_to(5)
    assert "cannot move the light now: the range job is still running" in notifier.history[-1].message
    ended(qtbot, jobs, "range", lambda: jobs.cancel("range"))
    assert notifier.history[-1].cancelled and c.session is None


def test_range_scan_streams_every_column_and_becomes_the_session(qtbot: Any, rig_ctl: Any, jobs_notifier: Any,
                                                                 source: Any, tmp_path: Path) -> None:
    jobs, notifier = jobs_notifier
    c = rig_ctl()
    columns: list[int] = []
    c.column.connect(lambda k, col: columns.append(k))
    sessions: list[Any] = []
    c.session_changed.connect(sessions.append)
    started: list[tuple[int, int]] = []
    c.scan_started.connect(lambda w, h: started.append((w, h)))
    ended(qtbot, jobs, "range", lambda: c.range_scan(tmp_path / "scan"))
    assert not notifier.history, notifier.history
    assert started == [(64, 32)] and columns == list(range(64))
    assert sessions == [c.session] and c.session.root == tmp_path / "scan"
    truth = source.range_image()
    np.testing.assert_array_equal(Session.open(tmp_path / "scan").points, truth)
    np.testing.assert_array_equal(c.scan_points, truth)
    assert Session.open(tmp_path / "scan").manifest["object"]["name"] == "duck"


def test_a_capture_fault_is_resumable_and_resume_captures_only_what_is_missing(qtbot: Any, rig_ctl: Any,
                                                                               jobs_notifier: Any,
                                                                               source: Any) -> None:
    jobs, notifier = jobs_notifier
    c = rig_ctl(SimScanner(source, faults="disconnect@3.10"))
    ended(qtbot, jobs, "range", c.range_scan)
    root = c.session.root
    pending: list[str] = []
    c.resumable.connect(pending.append)
    ended(qtbot, jobs, "capture", lambda: c.capture([5, 27]))
    assert pending == ["capture"] and c.pending == "capture"
    p = notifier.history[-1]
    assert "simulated scanner" in p.message and p.actions == ("reconnect", "resume")
    assert c.session.lights == [5] == Session.open(root).lights        # reopened: the window shows what is kept
    c.set_scanner(SimScanner(source))
    captured: list[Any] = []
    c.captured.connect(captured.append)
    ended(qtbot, jobs, "capture", c.resume)
    assert Session.open(root).lights == [5, 27] and [s.lights for s in captured] == [[5, 27]]
    assert pending[-1] == "" and c.pending == ""
    np.testing.assert_array_equal(Session.open(root).texture(27), source.texture(27))


def test_a_bad_device_spec_is_one_message_and_keeps_the_device(rig_ctl: Any, jobs_notifier: Any) -> None:
    _, notifier = jobs_notifier
    c = rig_ctl()
    before = c.scanner
    assert not c.connect_scanner("bogus:thing")
    assert c.scanner is before and len(notifier.history) == 1 and "bogus" in notifier.history[0].message

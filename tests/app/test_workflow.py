"""The operator's workflow on the simulated rig and on the emulators over pseudo-terminals.

connect -> range scan (the mesh grows column by column) -> live selection
-> capture -> save as -> reopen; asserted on widget state and on the
session folder read back with :meth:`core.session.Session.open`.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PySide6.QtCore import Qt, QTimer

from core.session import Session
from hardware.sim_devices import SimMover, SimScanner
from tests.app.conftest import range_only_duck

TIMEOUT = 20000
#: longest the 50 ms timer may wait while a job runs. Measured on 2 cores: 70-200 ms with nothing
#: else running; up to ~500 ms with two busy processes beside the run, the GUI thread then using
#: under 60 ms of CPU in the gap (it waits for the CPU and the X server, not for our code). The
#: jobs below last over 1.2 s, so a job holding the GUI thread would exceed it more than twice.
MAX_GAP_MS = 500


def wait_job(qtbot: Any, win: Any, kind: str, start: Any, timeout: int = TIMEOUT) -> None:
    """Run ``start()`` and wait until the job of ``kind`` has ended."""
    with qtbot.waitSignal(win.jobs.running, timeout=timeout,
                          check_params_cb=lambda k, on: k == kind and not on):
        start()


def open_wait(qtbot: Any, win: Any, folder: Any, timeout: int = TIMEOUT) -> bool:
    """Open ``folder`` as *Session > Open* does (a worker reads it) and wait until it and its maps are read.

    True when ``folder`` is the window's session then (False: refused or unreadable, one message).
    """
    win.open_session(folder)
    qtbot.waitUntil(lambda: not (win.jobs.busy("open") or win.jobs.busy("maps")), timeout=timeout)
    s = win.rig.session
    return s is not None and Path(s.root).resolve() == Path(folder).resolve()


class GapMeter:
    """A 50 ms QTimer recording the longest gap (ms) between two of its ticks, its start and its stop.

    Counting from the start and to the stop, a job shorter than one interval
    still gives a finite gap (its whole duration), and a stall at either end is seen.
    """

    def __init__(self) -> None:
        self.times: list[float] = []
        self.timer = QTimer()
        self.timer.setInterval(50)
        self.timer.timeout.connect(lambda: self.times.append(time.monotonic()))

    def __enter__(self) -> GapMeter:
        self.times = [time.monotonic()]
        self.timer.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.timer.stop()
        self.times.append(time.monotonic())

    @property
    def duration_s(self) -> float:
        return self.times[-1] - self.times[0]

    @property
    def max_gap_ms(self) -> float:
        return 1000 * float(np.max(np.diff(self.times)))

    def __str__(self) -> str:
        gaps = np.diff(self.times)
        i = int(np.argmax(gaps))
        return (f"longest gap {1000 * gaps[i]:.0f} ms from {self.times[i] - self.times[0]:.2f} s "
                f"of {self.duration_s:.2f} s ({len(gaps)} gaps, median {1000 * np.median(gaps):.0f} ms)")


class EmittingThreads:
    """Records the thread each emission of ``signals`` runs in (a direct connection runs in the emitter's)."""

    def __init__(self, *signals: Any) -> None:
        self.threads: set[int] = set()
        self.count = 0
        for sig in signals:
            sig.connect(self._seen, Qt.ConnectionType.DirectConnection)

    def _seen(self, *args: object) -> None:
        self.threads.add(threading.get_ident())
        self.count += 1


#: seconds between live selection steps: the run must last long enough to measure the event loop
PACE_S = 0.15


def run_live(result):
    """The greedy's live steps (before dropping) for a prediction, as the GUI shows them first."""
    from core.selection import greedy
    job = greedy(result.measurability, result.selection.tr)
    out = []
    while True:
        try:
            out.append(next(job))
        except StopIteration:
            return out


def test_simulated_workflow(qtbot: Any, make_window: Any, source: Any, tmp_path: Path) -> None:
    # 64 columns of 20 ms, 60 ms per selection step: both jobs last over 1.2 s
    scanner = SimScanner(source, column_period_s=0.02)
    win = make_window(scanner, SimMover(source.rig, rate_mm_s=5000.0), pace_s=PACE_S)
    # the window's signals are emitted in the GUI thread only (never from a device or worker thread)
    emitted = EmittingThreads(win.rig.column, win.rig.scan_updated, win.rig.session_changed, win.jobs.progress,
                              win.jobs.running, win.selection.step, win.selection.reference,
                              win.selection.finished, win.notifier.problem)
    columns: list[int] = []
    win.rig.column.connect(lambda k, col: columns.append(k))
    triangles: list[int] = []
    win.rig.scan_updated.connect(lambda k: triangles.append(win.view.n_triangles))

    with GapMeter() as scan_gap:
        wait_job(qtbot, win, "range", win.scan.range_row.start.click)
    session = win.rig.session
    assert session is not None and not win.notifier.history
    assert columns == list(range(source.width))                   # every column reached the GUI thread in order
    truth = source.range_image()
    np.testing.assert_array_equal(Session.open(session.root).points, truth)
    # the mesh grew while scanning: several intermediate sizes before the full one
    qtbot.waitUntil(lambda: win.view.n_triangles > 0, timeout=5000)
    assert len(set(triangles)) >= 3
    assert scan_gap.duration_s > 1.2
    assert scan_gap.max_gap_ms < MAX_GAP_MS, f"event loop stalled during the scan: {scan_gap}"

    # live selection: every step reaches the views; the result equals the CLI's greedy on the same folder;
    # once the lights not needed are dropped, the views start over with the kept ones
    steps: list[Any] = []
    shown: list[Any] = []
    win.selection.step.connect(steps.append)
    win.selection.step.connect(shown.append)
    win.selection.steps_replaced.connect(lambda kept: shown.__setitem__(slice(None), kept))
    with GapMeter() as sel_gap:                 # until the job has ended: "finished" comes just before
        wait_job(qtbot, win, "selection", win.selection_panel.run_button.click)
    from core.progress import run
    from core.selection import select_session
    expect = run(select_session(Session.open(session.root)))
    live = len(expect.selection.lights) + len(expect.selection.pruned)
    assert [s.light for s in steps[:live]] == [s.light for s in run_live(expect)]
    assert [s.light for s in shown] == expect.selection.lights
    assert win.selection.lights == expect.selection.lights
    assert len(win.coverage.diffuse_curve.selected) == len(expect.selection.lights)
    assert win.coverage.specular_curve.selected[-1] == pytest.approx(expect.selection.specular_ratio)
    assert win.coverage.diffuse_curve.level == pytest.approx(expect.selection.diffuse_ratio_all)
    assert not win.coverage.diffuse_map.pixmap().isNull()
    assert sel_gap.duration_s > PACE_S * live > 1.2
    assert sel_gap.max_gap_ms < MAX_GAP_MS, f"event loop stalled during selection: {sel_gap}"
    written = Session.open(session.root).selection()
    assert written["lights"] == expect.selection.lights
    # the lights named as text, not as a Python list ("3 light(s) [7, 2, 40]" before round 15)
    said = ", ".join(str(x) for x in expect.selection.lights)
    assert win.selection_panel.result.text().startswith(f"{len(expect.selection.lights)} light(s) {said}: diffuse ")
    expect.mesh.close()

    # capture the first three chosen lights; textures equal the simulator's
    chosen = win.selection.lights[:3]
    wait_job(qtbot, win, "capture", lambda: win.rig.capture(chosen))
    assert not win.notifier.history
    s2 = Session.open(session.root)
    assert s2.lights == sorted(chosen)
    for light in chosen:
        np.testing.assert_array_equal(s2.texture(light), source.texture(light))
    assert win.scan.session_label.text().endswith(f"textures of lights {', '.join(map(str, sorted(chosen)))}")

    # save as, then reopen from the recent list
    copy = tmp_path / "copy"
    assert win.rig.save_as(copy)                # copied in a worker, then opened
    qtbot.waitUntil(lambda: not win.jobs.busy() and win.rig.session.root == copy, timeout=TIMEOUT)
    assert win.rig.session.root == copy and win.recent()[0] == str(copy)
    assert Session.open(copy).lights == sorted(chosen)
    win.new_session()
    assert win.rig.session is None
    win.recent_menu.actions()[0].trigger()
    qtbot.waitUntil(lambda: win.rig.session is not None and not win.jobs.busy(), timeout=TIMEOUT)
    assert win.rig.session.root == copy
    assert win.rig.scan_points is not None and np.isfinite(win.rig.scan_points).any()
    assert emitted.count > source.width and emitted.threads == {threading.get_ident()}


def test_step_stop_thresholds_and_exclusion(qtbot: Any, make_window: Any, make_session: Any, source: Any,
                                            tmp_path: Path) -> None:
    folder = range_only_duck(tmp_path / "sim")
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    sel = win.selection
    # two steps by hand
    with qtbot.waitSignal(sel.step, timeout=TIMEOUT):
        win.selection_panel.step_button.click()
    with qtbot.waitSignal(sel.step, timeout=TIMEOUT):
        win.selection_panel.step_button.click()
    qtbot.wait(100)
    assert len(sel.steps) == 2                       # the gate holds the third
    first = sel.lights[0]
    with qtbot.waitSignal(win.jobs.running, timeout=TIMEOUT, check_params_cb=lambda k, on: k == "selection"):
        win.selection_panel.stop_button.click()
    assert len(sel.steps) == 2 and not win.jobs.busy()

    # exclude the first light by clicking it on the candidate panel: the run restarts without it
    from PySide6.QtCore import Qt
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        sel.run()
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        qtbot.mouseClick(win.candidates, Qt.MouseButton.LeftButton, pos=win.candidates.centre_of(first).toPoint())
    assert first in sel.excluded and first not in sel.lights
    assert Session.open(folder).selection()["excluded"] == [first]

    # a stricter tr at once re-runs with fewer lights
    n_before = len(sel.lights)
    win.selection_panel.tr.setValue(0.8)
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        win.selection_panel.apply_thresholds()
    assert len(sel.lights) < n_before
    assert Session.open(folder).selection()["thresholds"]["tr"] == pytest.approx(0.8)
    assert win.settings.value("thresholds") is not None

    # keeping every chosen light re-runs at once
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        win.selection_panel.prune.setChecked(False)
    assert Session.open(folder).selection()["pruned"] == [] and not sel.prune

    # a larger normal window predicts again and re-runs; the selection records it for the estimation
    win.selection_panel.window.setValue(7)
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        win.selection_panel.apply_window()
    assert Session.open(folder).selection()["normal_window"] == 7 and sel.prediction.normal_window == 7
    win.selection_panel.window.setValue(8)                      # even: the next odd one
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        win.selection_panel.apply_window()
    assert sel.normal_window == 9 and Session.open(folder).selection()["normal_window"] == 9
    # (a window changed while the prediction runs: tests/app/test_selection_controller.py)
    # auto: the window the scan's residuals ask for
    from core.scene import choose_window
    assert win.selection_panel.window.specialValueText() == "auto"
    win.selection_panel.window.setValue(1)
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        win.selection_panel.apply_window()
    written = Session.open(folder).selection()
    choice = choose_window(Session.open(folder).points)
    assert sel.normal_window == "auto" and written["normal_window"] == choice.w
    assert written["normal_window_auto"]["range_noise_mm"] == pytest.approx(choice.range_noise_mm, abs=1e-4)
    win.selection_panel.window.setValue(3)                      # 3 is allowed, below it only auto
    with qtbot.waitSignal(sel.finished, timeout=TIMEOUT):
        win.selection_panel.apply_window()
    assert Session.open(folder).selection()["normal_window"] == 3

    # an invalid threshold is refused with one message, the previous stays
    win.selection_panel.th2.setValue(30.0)
    win.selection_panel.apply_thresholds()
    assert "th2" in win.notifier.history[-1].message and sel.th2 == pytest.approx(8.0)


def test_device_fault_offers_resume(qtbot: Any, make_window: Any, source: Any) -> None:
    """A disconnect mid-capture: one message with reconnect and resume, the session keeps what was done."""
    scanner = SimScanner(source, faults="disconnect@3.10")
    win = make_window(scanner, SimMover(source.rig))
    wait_job(qtbot, win, "range", win.rig.range_scan)
    root = win.rig.session.root
    wait_job(qtbot, win, "capture", lambda: win.rig.capture([5, 27]))
    p = win.notifier.history[-1]
    assert "simulated scanner" in p.message and "reconnect" in p.message
    assert p.actions == ("reconnect", "resume")
    assert win.problem_bar.isVisible() and win.problem_bar.buttons["resume"].isVisible()
    assert win.scan.resume_button.isEnabled()
    assert Session.open(root).lights == [5]                 # the first texture is kept, the folder valid
    # reconnect a healthy scanner (same source) and resume: only light 27 is captured
    win.rig.set_scanner(SimScanner(source))
    wait_job(qtbot, win, "capture", win.problem_bar.buttons["resume"].click)
    assert Session.open(root).lights == [5, 27]
    assert not win.scan.resume_button.isEnabled()


def test_cancel_range_scan(qtbot: Any, make_window: Any, source: Any) -> None:
    """Cancel while columns stream in (the revolution would take 3.8 s): it stops at once, nothing is kept.

    The first ``waitSignal`` disconnects from ``column`` while the scan goes on;
    columns must not still be queued to it (they were once, from the scanner's
    thread, and PySide then called the freed blocker: a segfault).
    """
    win = make_window(SimScanner(source, column_period_s=0.06), SimMover(source.rig))
    emitted = EmittingThreads(win.rig.column, win.jobs.running)
    with qtbot.waitSignal(win.rig.column, timeout=TIMEOUT):
        win.rig.range_scan()
    win.rig.move_to(5)                                          # refused while the scan runs, and said so
    assert "still running" in win.notifier.history[-1].message and win.jobs.kinds() == ["range"]
    t0 = time.monotonic()
    wait_job(qtbot, win, "range", win.scan.range_row.cancel.click)
    assert time.monotonic() - t0 < 1.5        # a third of the revolution: under two test workers' load
    assert win.notifier.history[-1].cancelled
    assert win.rig.session is None and win.scan.range_row.start.isEnabled()
    received = np.isfinite(win.rig.scan_points[..., 0]).any(axis=0)
    assert 1 <= received.sum() < source.width                  # stopped mid-revolution
    assert emitted.threads == {threading.get_ident()}


def test_excepthook_logs_instead_of_crashing(qtbot: Any, make_window: Any) -> None:
    import sys

    from app.notify import ExceptHook
    win = make_window(None, None)
    with ExceptHook(win.notifier):
        try:
            raise ZeroDivisionError("boom")
        except ZeroDivisionError:
            sys.excepthook(*sys.exc_info())
    assert "ZeroDivisionError" in win.notifier.history[-1].message
    assert "boom" in win.log_panel.toPlainText()


@pytest.mark.parametrize("dummy", [None])
def test_emulators_over_ptys(qtbot: Any, make_window: Any, source: Any, dummy: None) -> None:
    """Connect by port name (from the port picker), scan, select, capture two lights over real ptys."""
    from hardware.grbl_emulator import GrblEmulator
    from hardware.scanner_emulator import ScannerEmulator

    with ScannerEmulator(source, column_period_s=0.001, homing_s=0.02) as semu, \
            GrblEmulator.for_rig(rate_mm_s=20000.0, homing_s=0.05, alarm_delay_s=0.02, boot_s=0.005,
                                 settings={120: 1e6, 121: 1e6}) as gemu:
        semu.register()
        gemu.register()
        win = make_window(None, None)
        win.devices.refresh_button.click()
        ports = [win.devices.scanner_port.itemText(i) for i in range(win.devices.scanner_port.count())]
        assert semu.port in ports and gemu.port in ports
        win.devices.scanner_kind.setCurrentText("serial")
        win.devices.scanner_port.setEditText(semu.port)
        win.devices.mover_kind.setCurrentText("serial")
        win.devices.mover_port.setEditText(gemu.port)
        win.devices.connect_scanner_button.click()
        win.devices.connect_mover_button.click()
        assert not win.notifier.history, win.notifier.history
        assert semu.port in win.devices.state.text() and gemu.port in win.devices.state.text()
        wait_job(qtbot, win, "range", win.rig.range_scan)
        root = win.rig.session.root
        np.testing.assert_array_equal(Session.open(root).points, source.range_image())
        wait_job(qtbot, win, "selection", win.selection.run)      # the capture starts only once no job runs
        chosen = win.selection.lights[:2]
        wait_job(qtbot, win, "capture", lambda: win.rig.capture(chosen))
        assert not win.notifier.history, win.notifier.history
        for light in chosen:
            np.testing.assert_array_equal(Session.open(root).texture(light), source.texture(light))
        wait_job(qtbot, win, "move", lambda: win.rig.move_to(chosen[0]))
        assert win.rig.light == chosen[0]
        win.rig.close_devices()

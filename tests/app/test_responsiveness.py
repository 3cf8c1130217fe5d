"""The window never waits on a long job: opening a 512 x 256 session, saving it as, closing during an estimation.

Measured on this 2-core machine before the fix: opening a 512 x 256 duck held the event loop 0.45-1.2 s
in ``open_session`` (range and maps read, the range validated) and another 0.5-1.2 s building the range
mesh in a redraw.  The bounds below are far above what the fixed window takes (a few ms for the call)
and the reading is asserted by the thread it runs in, not by a time, so a busy machine does not fail them.
docs/gui.md, "Threads".
"""

from __future__ import annotations

import shutil
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from core.estimation import estimate_job
from core.progress import run
from core.scene import RangeMesh
from core.session import Session, images
from core.sim import simulate_session
from hardware.sim_devices import SimMover, SimScanner
from tests.app.conftest import range_only_duck
from tests.app.test_workflow import open_wait

pytestmark = pytest.mark.slow

TIMEOUT = 60000
#: longest the call that opens a session may take, ms: it only starts the worker (before: 450-1200 ms)
MAX_CALL_MS = 150


@pytest.fixture(scope="module")
def big(tmp_path_factory: Any) -> Path:
    """A 512 x 256 duck: its range and its ground-truth maps (no texture), made once."""
    return range_only_duck(tmp_path_factory.mktemp("resp") / "duck512", (512, 256))


class GuiThreadWork:
    """Records the files read and the range meshes built in the GUI thread (wrapping the core functions)."""

    def __init__(self, monkeypatch: Any) -> None:
        self.reads: list[str] = []
        self.meshes = 0
        read, init = images.read_channels, RangeMesh.__init__
        main = threading.main_thread()

        def reading(path: Any, *a: Any, **kw: Any) -> Any:
            if threading.current_thread() is main:
                self.reads.append(str(path))
            return read(path, *a, **kw)

        def building(mesh: Any, *a: Any, **kw: Any) -> None:
            if threading.current_thread() is main:
                self.meshes += 1
            init(mesh, *a, **kw)
        monkeypatch.setattr(images, "read_channels", reading)
        monkeypatch.setattr(RangeMesh, "__init__", building)


def test_opening_a_512x256_session_reads_and_meshes_it_in_workers(qtbot: Any, make_window: Any, big: Path,
                                                                  monkeypatch: Any) -> None:
    win = make_window(None, None)
    work = GuiThreadWork(monkeypatch)
    t = time.perf_counter()
    assert win.open_session(big)
    call_ms = 1000 * (time.perf_counter() - t)
    qtbot.waitUntil(lambda: win.rig.session is not None and bool(win.estimation.maps) and not win.jobs.busy()
                    and win.view.n_triangles > 0, timeout=TIMEOUT)
    assert call_ms < MAX_CALL_MS, f"opening held the window {call_ms:.0f} ms"
    assert work.reads == [] and work.meshes == 0, (work.reads, work.meshes)
    assert win.rig.scan_points is not None and win.rig.scan_points.shape == (256, 512, 3)
    assert "albedo" in win.estimation.maps and not win.notifier.history


def test_a_second_open_while_the_first_reads_shows_the_second(qtbot: Any, make_window: Any, big: Path,
                                                              tmp_path: Path) -> None:
    other = tmp_path / "other"
    range_only_duck(other)
    win = make_window(None, None)
    assert win.open_session(big)
    assert open_wait(qtbot, win, other)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert win.rig.session.root == other and win.rig.scan_points.shape == (32, 64, 3)
    assert next(iter(win.estimation.maps.values())).shape[:2] == (32, 64) and not win.notifier.history


def test_save_as_copies_in_a_worker_and_a_scan_refuses_another_open(qtbot: Any, make_window: Any, big: Path,
                                                                    tmp_path: Path, source: Any) -> None:
    win = make_window(SimScanner(source), SimMover(source.rig))
    # a range scan puts its own session up when it ends: no other opens meanwhile (one message)
    with qtbot.waitSignal(win.jobs.running, timeout=TIMEOUT, check_params_cb=lambda k, on: k == "range" and not on):
        win.rig.range_scan()
        assert not win.open_session(big)
    said = [p.message for p in win.notifier.history]
    assert said == ["cannot open a session now: the range job is still running; wait for it or cancel it"], said
    assert open_wait(qtbot, win, big)
    copy = tmp_path / "copy"
    assert win.rig.save_as(copy) and win.jobs.busy("save_as")       # before: shutil.copytree in the slot
    qtbot.waitUntil(lambda: not win.jobs.busy() and win.rig.session.root == copy, timeout=TIMEOUT)
    assert Session.open(copy).width == 512 and len(win.notifier.history) == 1


def test_closing_during_an_estimation_leaves_no_thread_and_no_half_results(qtbot: Any, make_window: Any,
                                                                           tmp_path: Path) -> None:
    folder = tmp_path / "duck"
    simulate_session(folder, "duck", size=(64, 32), lights=[2, 3, 26, 27, 14, 44, 45, 15], interreflection=False)
    run(estimate_job(Session.open(folder), "conventional"))
    before = {p.name: p.read_bytes() for p in (folder / "results").iterdir() if p.is_file()}
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    with qtbot.waitSignal(win.jobs.progress, timeout=TIMEOUT, check_params_cb=lambda k, *_: k == "estimate"):
        assert win.estimation.run("radiosity")
    t = time.monotonic()
    win.close()
    assert time.monotonic() - t < 10.0
    assert not [th.name for th in threading.enumerate() if th.name.startswith("job-") and th.is_alive()]
    assert {p.name: p.read_bytes() for p in (folder / "results").iterdir() if p.is_file()} == before
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")]
    shutil.rmtree(folder)

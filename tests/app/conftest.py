"""Fixtures of the window tests: fast simulated devices, emulators on ptys, windows closed at teardown.

The window embeds a QtInteractor, which renders only on a real X display:
pytest-xvfb starts Xvfb for the run when no DISPLAY is set.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from PySide6.QtCore import QSettings

from core.sim import SimOptions, make_simulator, simulate_session

SIZE = (64, 32)


def range_only_duck(folder: Path, size: tuple[int, int] = SIZE) -> Path:
    """``folder``: a simulated duck's range scan and ground truth, no texture (direct light only)."""
    simulate_session(folder, "duck", size=size, lights="none", interreflection=False)
    return folder


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark ``gui`` every test of this folder that shows widgets: all but the controller tests (no window)."""
    here = Path(__file__).parent
    for item in items:
        path = Path(str(item.fspath))
        if path.parent == here and not path.stem.endswith("_controller"):
            item.add_marker(pytest.mark.gui)


@pytest.fixture
def jobs_notifier(qtbot: Any) -> Iterator[tuple[Any, Any]]:
    """A job runner and a notifier as the window makes them, without a window: what a controller takes.

    The jobs are shut down (cancelled, workers joined) at teardown.
    """
    from app.jobs import Jobs
    from app.notify import Notifier

    jobs, notifier = Jobs(), Notifier()
    yield jobs, notifier
    assert jobs.shutdown(10000), "a job's worker did not end"


@pytest.fixture(autouse=True)
def _collect_closed_windows() -> Iterator[None]:
    """After each test (and after qtbot closed its widgets): delete them and collect their Python wrappers now.

    Otherwise the garbage collector frees a closed window's widgets at some moment of a later test.
    With superqt workers, which emitted signals from their threads, PySide deadlocked so (the GUI
    thread waited for a Qt mutex the worker held, the worker for the GIL; seen with pyqtgraph's
    menus).  The jobs' threads no longer call Qt at all (app/jobs.py); the collection stays, so
    that no test frees another's widgets.
    """
    yield
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is not None:
        app.processEvents()          # the deleteLater of the closed windows
    gc.collect()


@pytest.fixture
def source() -> Any:
    """The simulator looking at the duck, 64 x 32, without interreflection (fast textures)."""
    return make_simulator("duck", SIZE, SimOptions(interreflection=False))


@pytest.fixture
def settings(tmp_path: Path) -> QSettings:
    return QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)


@pytest.fixture
def make_window(qtbot: Any, tmp_path: Path, settings: QSettings) -> Iterator[Callable[..., Any]]:
    """Factory: ``make_window(scanner, mover)`` -> a shown MainWindow; closed (jobs joined) at teardown.

    Its close does not ask before cancelling a running job (a modal question would hold the test);
    tests/app/test_operator_pass.py asks.
    """
    from app.main import build

    made: list[Any] = []

    def factory(scanner: Any = None, mover: Any = None, **kw: Any) -> Any:
        kw.setdefault("pace_s", 0.0)
        w = build(scanner, mover, settings=settings, session_root=tmp_path / "sessions", **kw)
        w.confirm_close = lambda kinds: True    # a close while a scan or estimation runs cancels it, unasked
        qtbot.addWidget(w)
        w.show()
        qtbot.waitExposed(w)
        made.append(w)
        return w

    yield factory
    for w in made:
        w.close()
        w.rig.close_devices()


@contextlib.contextmanager
def emulated_grbl(rig: Any, settings: dict[int, float]) -> Iterator[tuple[Any, Any]]:
    """(emulator, the real driver on it): a fast emulated Grbl 1.1h for ``rig``, ``settings`` ($N: value, as
    ``{130: 200}``) over the rig file's, on a pty."""
    from hardware.grbl import GrblMover
    from hardware.grbl_emulator import GrblEmulator

    with GrblEmulator.for_rig(rate_mm_s=20000.0, homing_s=0.05, alarm_delay_s=0.02, boot_s=0.005,
                              settings={120: 1e6, 121: 1e6, **settings}) as emu:
        m = GrblMover.open(emu.port, rig, poll_hz=100.0, reply_timeout=0.5, banner_timeout=0.5,
                           homing_timeout=2.0, move_timeout=3.0)
        try:
            yield emu, m
        finally:
            m.close()

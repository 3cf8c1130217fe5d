"""A light mover without homing (Grbl's factory ``$22=0``) in the window: *Home* takes the light's place as the
rig origin (the operator put it there), and the range scan and the captures then keep that origin; before, each
of them homed the mover first, which the driver refused, so such a controller gave no session in the window.
The real driver on an emulated Grbl over a pty (docs/hardware.md, "Acquisition")."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from core.session import Session
from hardware.grbl import GrblMover
from hardware.grbl_emulator import GrblEmulator
from hardware.sim_devices import SimScanner
from tests.app.conftest import emulated_grbl
from tests.app.test_workflow import wait_job

TIMEOUT = 30000


@pytest.fixture
def no_homing(source: Any) -> Iterator[tuple[GrblEmulator, GrblMover]]:
    """The real driver on an emulated Grbl with homing off ($22=0, which turns soft limits off: $20=0)."""
    with emulated_grbl(source.rig, {22: 0, 20: 0}) as pair:
        yield pair


def test_home_sets_the_origin_by_hand_and_the_scan_and_capture_keep_it(qtbot: Any, make_window: Any, source: Any,
                                                                      no_homing: Any) -> None:
    emu, mover = no_homing
    win = make_window(SimScanner(source), mover)
    win.rig.range_scan()                                     # before Home: the driver's refusal, in one message
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    said = [p.message for p in win.notifier.history if not p.cancelled]
    assert len(said) == 1 and "$22=0" in said[0], said
    win.notifier.history.clear()
    wait_job(qtbot, win, "home", win.devices.home_button.click)
    assert mover.origin_by_hand and mover.homed and any(line.startswith("G10L20P1") for line in emu.lines_received)
    wait_job(qtbot, win, "range", win.rig.range_scan)
    wait_job(qtbot, win, "capture", lambda: win.rig.capture([3, 27]))
    assert not [p.message for p in win.notifier.history if not p.cancelled]
    assert "$H" not in emu.lines_received and sum(line.startswith("G10L20") for line in emu.lines_received) == 1
    assert Session.open(win.rig.session.root).lights == [3, 27]

"""A reopened session's saved selection (``selection.json``) that lists a light the connected mover cannot
reach (round 14: ``mover.unreachable``, docs/hardware.md): *Capture selected* refuses it in one message naming
the candidate, before anything moves, and captures nothing."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest

from core.session import Session
from hardware.grbl import GrblMover
from hardware.grbl_emulator import GrblEmulator
from hardware.sim_devices import SimScanner
from tests.app.test_workflow import open_wait, wait_job

TIMEOUT = 30000
#: $130=200 with the rig's offset X -290: the candidates of columns X 0 and 50 (i % 6 in 0, 1) are out of travel
SHORT_X = frozenset(i for i in range(60) if i % 6 in (0, 1))


@pytest.fixture
def short_mover(source: Any) -> Iterator[tuple[GrblEmulator, GrblMover]]:
    """The real driver on an emulated Grbl whose X travel ($130=200) leaves :data:`SHORT_X` out."""
    with GrblEmulator.for_rig(rate_mm_s=20000.0, homing_s=0.05, alarm_delay_s=0.02, boot_s=0.005,
                              settings={120: 1e6, 121: 1e6, 130: 200}) as emu:
        m = GrblMover.open(emu.port, source.rig, poll_hz=100.0, reply_timeout=0.5, banner_timeout=0.5,
                           homing_timeout=2.0, move_timeout=3.0)
        try:
            yield emu, m
        finally:
            m.close()


def test_a_saved_selection_with_a_light_out_of_travel_is_refused_naming_it(qtbot: Any, make_window: Any, source: Any,
                                                                          short_mover: Any) -> None:
    emu, mover = short_mover
    assert mover.unreachable == SHORT_X
    win = make_window(SimScanner(source), mover)
    wait_job(qtbot, win, "range", win.rig.range_scan)
    root = win.rig.session.root
    (root / "selection.json").write_text(json.dumps({"lights": [3, 6, 13], "excluded": []}))
    win.new_session()
    assert open_wait(qtbot, win, root)
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    assert win.selection.lights == [3, 6, 13]                # the saved selection, shown
    win.notifier.history.clear()
    sent = len(emu.lines_received)
    win.actions["capture"].trigger()
    qtbot.waitUntil(lambda: not win.jobs.busy(), timeout=TIMEOUT)
    said = [p.message for p in win.notifier.history if not p.cancelled]
    assert len(said) == 1 and "light 6" in said[0] and "outside the controller's travel" in said[0], said
    assert "$H" not in emu.lines_received[sent:]             # nothing moved
    assert Session.open(root).lights == [] and not win.jobs.busy("capture")
    assert not win.rig.pending and "resume" not in win.notifier.history[-1].actions   # Resume would be refused again

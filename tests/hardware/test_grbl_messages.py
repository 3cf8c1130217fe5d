"""``$10`` status masks, check mode (``[MSG:Enabled]``/``[MSG:Disabled]``) and the driver's error lines, against
Grbl 1.1h (gnea/grbl ``doc/markdown/interface.md``: "Real-time Status Reports", "Feedback Messages";
``report.c``; ``system.c`` ``$C``) over a real pty.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from hardware.errors import CommandRefused, DeviceError
from tests.hardware.test_grbl_emulator import _lines, _open

#: the fields of an idle report per $10 (the second report after a reset: no WCO, Ov follows it)
FIELDS = {0: ["WPos", "FS", "Ov"], 1: ["MPos", "FS", "Ov"], 2: ["WPos", "Bf", "FS", "Ov"],
          3: ["MPos", "Bf", "FS", "Ov"]}


@pytest.mark.parametrize("mask", [0, 1, 2, 3])
def test_the_report_fields_follow_the_mask(grbl_emulator, raw_port, mask) -> None:
    emu = grbl_emulator(settings={22: 0, 10: mask}, g54=(-5.0, -7.0, 0.0))
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-20Y-30\n")                        # work position; machine -25,-37
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.05)
    p.write(b"?")
    first = _lines(p, 1)[0]
    p.write(b"?")
    second = _lines(p, 1)[0]
    assert [f.split(":")[0] for f in first[1:-1].split("|")[1:]] == [*FIELDS[mask][:-1], "WCO"]
    assert [f.split(":")[0] for f in second[1:-1].split("|")[1:]] == FIELDS[mask]
    pos = "MPos:-25.000,-37.000,0.000" if mask & 1 else "WPos:-20.000,-30.000,0.000"
    assert re.match(rf"^<Idle\|{pos}(\|Bf:15,128)?\|FS:0,0\|WCO:-5.000,-7.000,0.000>$", first)


@pytest.mark.parametrize("mask", [0, 1, 2, 3])
def test_the_driver_works_at_every_mask(grbl_emulator, grbl_mover, mask) -> None:
    emu = grbl_emulator(settings={10: mask})
    m = grbl_mover(emu)
    m.home().wait(2.0)
    x, y = m.rig.mover_xy(10)
    assert m.move_to_candidate(10).wait(2.0) == pytest.approx((x, y), abs=1e-3)
    assert m.position() == pytest.approx((x, y), abs=1e-3)
    assert np.allclose(emu.wpos[:2], (x, y), atol=1e-3)


def test_check_mode_set_elsewhere_is_refused_clearly_and_leaving_it_keeps_the_position(grbl_emulator,
                                                                                       grbl_mover) -> None:
    """Before: in check mode every move 'arrived' at once (G4P0 ok) and failed as a position mismatch of an
    'Idle' controller, M8 'switched' a light that stayed off, and leaving it was taken for a reboot."""
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(3).wait(2.0)
    emu.toggle_check_mode()
    time.sleep(0.05)
    for st in (m.move_to_candidate(10), m.light_on()):
        with pytest.raises(DeviceError) as e:
            st.wait(2.0)
        assert e.value.device == m.name and "check mode ($C" in str(e.value) and "\n" not in str(e.value)
    assert not emu.light and "[MSG:Enabled]" in m.messages
    emu.toggle_check_mode()                         # off: [MSG:Disabled] and a reset, the position kept
    time.sleep(0.1)
    assert m.homed and "[MSG:Disabled]" in m.messages
    x, y = m.rig.mover_xy(10)
    assert m.move_to_candidate(10).wait(2.0) == pytest.approx((x, y), abs=1e-3)


def test_a_check_mode_missed_is_still_caught_by_the_move_s_last_report(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    emu.toggle_check_mode()
    time.sleep(0.05)
    with m._cv:
        m._check_mode = False                       # as if [MSG:Enabled] went to the other program only
    with pytest.raises(DeviceError, match="check mode"):
        m.move_to_candidate(10).wait(2.0)


def test_homing_disabled_since_connecting_says_so(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    emu.settings[22] = 0.0                          # another program: $22=0 after the driver read $$
    with pytest.raises(CommandRefused) as e:
        m.home().wait(2.0)
    assert e.value.code == 5 and "set $22=1 and reconnect" in str(e.value)


def test_sleep_set_elsewhere_is_said_and_home_wakes_it(grbl_emulator, grbl_mover) -> None:
    """``$SLP`` from another program: ``[MSG:Sleeping]``, the light and steppers off, no line runs until a reset
    (then Alarm).  Before: the next line timed out ("no reply ... within") and the light going off was not counted."""
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.light_on().wait(2.0)
    n = m.light_interruptions()
    emu.sleep_elsewhere()
    time.sleep(0.05)
    assert m.light_interruptions() == n + 1 and not m.homed
    with pytest.raises(DeviceError) as e:
        m.move_to_candidate(3).wait(2.0)
    assert "went to sleep ($SLP)" in str(e.value) and e.value.device == m.name
    with pytest.raises(DeviceError) as e:
        m.light_on().wait(2.0)
    assert "asleep ($SLP" in str(e.value) and "\n" not in str(e.value)
    m.home().wait(2.0)                              # a reset first, then homing
    x, y = m.rig.mover_xy(3)
    assert m.homed and m.move_to_candidate(3).wait(2.0) == pytest.approx((x, y), abs=1e-3)

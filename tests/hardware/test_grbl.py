"""The GRBL 1.1 light-mover driver against the GRBL emulator over a real pty.

Codes cited from the GRBL 1.1 interface (gnea/grbl doc/markdown/interface.md,
doc/csv/error_codes_en_US.csv, doc/csv/alarm_codes_en_US.csv):
error:9 G-code locked out in alarm; ALARM:1 hard limit (position lost,
"[MSG:Reset to continue]"), ALARM:3 reset while in motion (position lost).
The recoveries of issue 16 are in test_grbl_recovery.py.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.errors import Cancelled
from hardware.errors import CommandRefused, DeviceAlarm, DeviceError, DeviceTimeout, Disconnected, NeedsHoming
from hardware.grbl import GrblMover
from hardware.protocols import LightMover


def _until(cond, timeout: float = 1.0) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def test_satisfies_protocol_homes_and_reaches_every_candidate(grbl_emulator, grbl_mover, rig) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    assert isinstance(m, LightMover) and m.version == "1.1h"
    assert not m.homed
    with pytest.raises(NeedsHoming, match="not been homed"):
        m.move_to_candidate(3).wait(2.0)
    m.home().wait(2.0)
    assert m.homed and emu.state == "Idle"
    # machine space after homing is negative; the rig's work offset was written (G10 L2 P1) and checked ($#)
    assert np.allclose(emu.coords[0][:2], (-290.0, -480.0))
    assert "G10L2P1X-290.000Y-480.000" in emu.lines_received and emu.lines_received.count("$#") >= 2
    for i in (0, 7, 59, 23):
        progress: list[float] = []
        st = m.move_to_candidate(i)
        st.add_progress_callback(progress.append)
        reached = st.wait(3.0)
        want = rig.mover_xy(i)
        # the controller's machine position is the rig's mover_xy plus the work offset
        assert np.allclose(emu.mpos[:2], np.add(want, (-290.0, -480.0)), atol=1e-9)
        assert np.allclose(reached, want, atol=1e-3) and np.allclose(m.position(), want, atol=1e-3)
        assert progress[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in progress)
    x, y = rig.mover_xy(23)
    assert [ln for ln in emu.lines_received if "G0X" in ln][-1] == f"G21G90G54G0X{x:.3f}Y{y:.3f}"
    m.home().wait(2.0)                          # the offset is right already: not written again
    assert emu.lines_received.count("G10L2P1X-290.000Y-480.000") == 1


def test_work_offset_and_wpos_reports(grbl_emulator, grbl_mover, rig) -> None:
    # $10=0 reports WPos; the driver's XY is the work frame, MPos = WPos + WCO; a stale G92 is cleared
    emu = grbl_emulator(settings={10: 0}, g54=(10.0, -5.0, 0.0))
    m = grbl_mover(emu)
    emu.g92 = np.array([3.0, 3.0, 0.0])         # a G92 offset left by someone's G-code
    m.home().wait(2.0)
    assert "G92.1" in emu.lines_received and np.allclose(emu.g92, 0.0)
    m.move_to_candidate(8).wait(3.0)
    x, y = rig.mover_xy(8)
    assert np.allclose(emu.mpos[:2], (x - 290.0, y - 480.0))
    assert np.allclose(m.position(), (x, y), atol=1e-3)


def test_light_relay(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    assert m.light_on().wait(1.0) is None
    assert emu.light
    m.light_off().wait(1.0)
    assert not emu.light


def test_light_in_alarm_is_error_9(grbl_emulator, grbl_mover) -> None:
    m = grbl_mover(grbl_emulator())             # starts in Alarm (homing lock)
    with pytest.raises(CommandRefused) as e:
        m.light_on().wait(1.0)
    assert e.value.code == 9


def test_hard_limit_alarm_1_then_rehome(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator(rate_mm_s=2000.0, faults="alarm:1@2")
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(1).wait(2.0)
    with pytest.raises(DeviceAlarm, match="ALARM:1: hard limit.*re-home") as e:
        m.move_to_candidate(59).wait(2.0)
    assert e.value.code == 1 and e.value.position_lost and not m.homed
    assert _until(lambda: any("Reset to continue" in msg for msg in m.messages))
    with pytest.raises(NeedsHoming, match="ALARM:1"):
        m.move_to_candidate(2).wait(1.0)
    with pytest.raises(NeedsHoming):
        m.unlock().wait(1.0)                    # $X is not safe after a position-losing alarm
    assert "$X" not in emu.lines_received
    m.home().wait(2.0)                          # critical alarm: driver resets (0x18) first, then $H
    assert emu.resets == 1
    assert m.move_to_candidate(2).wait(2.0) == pytest.approx((100.0, 0.0), abs=1e-3)


def test_stop_sends_soft_reset_and_requires_rehoming(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator(rate_mm_s=500.0)
    m = grbl_mover(emu)
    m.home().wait(2.0)
    st = m.move_to_candidate(0)                  # from the home corner (289, 479): 560 mm at 500 mm/s
    time.sleep(0.15)
    m.stop()
    # the message is true: ALARM:3 came before the reset's banner, the position is lost
    with pytest.raises(Cancelled, match=r"during motion \(ALARM:3\): the position is lost.*re-home"):
        st.wait(2.0)
    assert _until(lambda: emu.resets == 1) and not m.homed
    assert emu.state == "Alarm"                         # ALARM:3 reset while in motion
    assert 0.0 < emu.wpos[1] < 479.0
    with pytest.raises(NeedsHoming, match="ALARM:3"):
        m.move_to_candidate(0).wait(1.0)
    m.home().wait(2.0)
    m.move_to_candidate(59).wait(2.0)


def test_reset_banner_mid_session_stops_and_says_so(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator(rate_mm_s=2000.0, faults="reset@2")
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(1).wait(2.0)
    with pytest.raises(DeviceError, match="reset itself.*re-home"):
        m.move_to_candidate(30).wait(2.0)
    assert not m.homed
    with pytest.raises(NeedsHoming, match="reset itself"):
        m.move_to_candidate(1).wait(1.0)


def test_silence_times_out_within_reply_timeout(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator(rate_mm_s=2000.0, faults="silence@1")
    m = grbl_mover(emu, reply_timeout=0.3)
    m.home().wait(2.0)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="stopped answering"):
        m.move_to_candidate(59).wait(2.0)
    assert time.monotonic() - t0 < 1.0


def test_disconnect_mid_move(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator(rate_mm_s=2000.0, faults="disconnect@1")
    m = grbl_mover(emu)
    m.home().wait(2.0)
    with pytest.raises(Disconnected, match="serial line"):
        m.move_to_candidate(59).wait(2.0)
    with pytest.raises(Disconnected):
        m.move_to_candidate(0).wait(1.0)


def test_garbage_bytes_are_skipped(grbl_emulator, grbl_mover, rig) -> None:
    emu = grbl_emulator(rate_mm_s=2000.0, faults="garbage@1,garbage@2")
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(10).wait(2.0)
    m.move_to_candidate(20).wait(2.0)
    assert m.garbage_lines == 2
    assert np.allclose(emu.wpos[:2], rig.mover_xy(20))


def test_no_banner_is_a_timeout(raw_port) -> None:
    import os
    import tty

    from core.session import Rig
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout, match="no GRBL welcome banner"):
            GrblMover.open(os.ttyname(slave), Rig.load(width=8), banner_timeout=0.2)
        assert time.monotonic() - t0 < 1.0
        assert os.read(master, 10) == b"\x18"    # it tried a soft reset to get a banner
    finally:
        os.close(master)
        os.close(slave)

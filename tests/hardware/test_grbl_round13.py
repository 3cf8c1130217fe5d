"""The real driver with the settings a lab really changes, on Grbl 1.1h's own code run on the host (round 13).

Each test quotes the host build's transcript (gnea/grbl 1.1h built for Linux, /work/grblsim; the driver runs
in /work/grblsim/r13/*.out, made by r13/drv13.py with the rig's EEPROM r11/rig11.bin and one setting or
state changed; docs/hardware.md, "Checked against the real firmware (round 13)") and checks the same on the
emulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.errors import Cancelled
from hardware.errors import CommandRefused, DeviceAlarm, NeedsHoming, SettingsMismatch
from hardware.grbl_emulator import BANNER, UNLOCK_MSG
from tests.hardware.test_grbl_emulator import _lines


def test_without_homing_every_lost_position_says_set_origin_here_not_home(grbl_emulator, grbl_mover) -> None:
    """r13/nohome.out ($20=0, $22=0): home() is refused ('homing is disabled on the controller ($22=0)'), yet
    a move said 'home the device, then resume', M8 in Alarm 'home the mover (home()) first', and after a stop
    in motion (r13/origin.out) 'ALARM:3 ... re-home the mover before the next move': advice that cannot be
    followed.  Now each says to put the light at the origin by hand and call set_origin_here()."""
    emu = grbl_emulator(settings={20: 0, 22: 0}, rate_mm_s=1000.0)     # candidate 59: 0.5 s away
    m = grbl_mover(emu)
    with pytest.raises(NeedsHoming, match=r"homing is disabled \(\$22=0\).*set_origin_here\(\), then resume"):
        m.move_to_candidate(0).wait(2.0)
    m.set_origin_here(0.0, 0.0).wait(2.0)
    m.move_to_xy(5.0, 5.0).wait(2.0)
    st = m.move_to_candidate(59)
    time.sleep(0.15)
    m.stop()
    with pytest.raises(Cancelled, match=r"ALARM:3.*light is off; homing is disabled .*set_origin_here\(\) first"):
        st.wait(2.0)
    with pytest.raises(NeedsHoming, match=r"ALARM:3.*set_origin_here\(\)") as e:
        m.move_to_candidate(1).wait(2.0)
    assert "home()" not in str(e.value)
    with pytest.raises(CommandRefused, match=r"error:9.*set_origin_here\(\)"):
        m.light_on().wait(2.0)
    with pytest.raises(NeedsHoming, match=r"unlocking is not safe.*set_origin_here\(\) instead"):
        m.unlock().wait(2.0)
    m.set_origin_here(0.0, 0.0).wait(2.0)            # r13/origin.out: then the mover works again
    assert np.allclose(m.move_to_candidate(1).wait(2.0), m.rig.mover_xy(1), atol=0.02)


def test_a_pull_off_beyond_an_axis_travel_is_refused_at_connect(grbl_emulator, grbl_mover, raw_port) -> None:
    """r13/shortz2.out ($132=0.5, $27=1, $20=1; Z 0.3 mm from its switch): home() succeeded at MPos
    -1,-1,-1, then every move was ALARM:2 ('call unlock() ... and resume', and the next move ALARM:2 again);
    r13/pulloff_z.out: the host build and the emulator both answer G0X-10 after $H with ALARM:2."""
    emu = grbl_emulator(settings={132: 0.5}, start_mm=(20.0, 20.0, 0.3))    # Z 0.3 mm from its switch
    p = raw_port(emu.port)
    p.timeout = 2.0
    assert _lines(p, 3)[1:] == [BANNER, UNLOCK_MSG]
    p.write(b"$H\nG0X-10\n")
    assert _lines(p, 2) == ["ok", "ALARM:2"]              # Z at -$27 = -1 is outside [-$132, 0]
    p.close()
    emu = grbl_emulator(settings={132: 0.5})
    with pytest.raises(SettingsMismatch, match=r"\$132 \(Z max travel, mm\) = 0.500 is shorter than the homing "
                       r"pull-off \$27=1.000.*set \$132=1.000 or more") as e:
        grbl_mover(emu)
    assert e.value.setting == 132
    assert grbl_mover(grbl_emulator(settings={132: 1.0})).warnings == []     # equal: Z at -1 is inside
    assert grbl_mover(grbl_emulator(settings={132: 0.5, 20: 0})).warnings    # no soft limits: a warning only


@pytest.mark.parametrize("line", ["G92X0Y0", "G10L2P1X0Y0"])
def test_a_reset_at_rest_does_not_let_a_startup_line_move_the_work_frame(grbl_emulator, grbl_mover, line) -> None:
    """r13/drv13b.out ($N0=G92X0Y0; home, candidate 1, stop() at rest, candidate 2): Grbl stays Idle over the
    reset and runs its startup lines ('>G92X0Y0:ok'), so the G92 came back at candidate 1 and candidate 2 went
    to MPos -140,-480 instead of -190,-480, reported as arrived at (100, 0).  Now the first move after such a
    reset waits for the startup lines, clears G92 and restores G54 (r13/drv13b_fixed.out: MPos -190,-480)."""
    emu = grbl_emulator()
    emu.startup[0] = line
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(1).wait(2.0)
    st = m.light_off()
    st.wait(2.0)
    m.stop()
    time.sleep(0.2)
    assert m.homed                                    # a reset at rest keeps the position
    assert m.move_to_candidate(2).wait(2.0) == pytest.approx(m.rig.mover_xy(2), abs=0.02)
    want = np.add(m.rig.mover_xy(2), m.frame.work_offset)
    assert emu.mpos[:2] == pytest.approx(want, abs=0.02)          # machine -190, -480
    assert f">{line}:ok" in m.messages


def test_homing_away_from_the_switches_names_the_direction_settings(grbl_emulator, grbl_mover) -> None:
    """r13/dirmask.out ($23=3, the switches at the positive end) and invert.out ($3=3): Grbl searches 1.5 x
    $13x away from the switches and gives up with ALARM:9, whose advice named only $130/$131 and $27.  The
    emulator had put its switches wherever $23 homed (it homed); now they stay where they are (switches_neg)."""
    emu = grbl_emulator(settings={23: 3, 24: 6000.0, 25: 60000.0}, homing_s=None, switches_neg=0,
                        start_mm=(5.0, 5.0, 5.0))             # searches of 750 mm at 1 m/s
    m = grbl_mover(emu, homing_timeout=30.0)
    with pytest.raises(DeviceAlarm, match=r"ALARM:9.*\$23 \(homing direction.*\$3 \(direction invert.*\$130-\$132"):
        m.home().wait(30.0)



def test_homing_towards_switches_at_the_negative_end(grbl_emulator, grbl_mover) -> None:
    """r13/dirneg.out ($23=3, the switches at the negative end, SIM_SWITCH_NEG=3): homing ends at machine
    -299, -499 (-$13x + $27), work -9, -19, and candidate 0 is reached."""
    m = grbl_mover(grbl_emulator(settings={23: 3}, switches_neg=3))
    m.home().wait(2.0)
    assert m.position() == pytest.approx((-9.0, -19.0), abs=1e-3)
    assert m.move_to_candidate(0).wait(2.0) == pytest.approx((0.0, 0.0), abs=0.02)


def test_an_origin_set_by_hand_survives_a_startup_g92_and_a_reset(grbl_emulator, grbl_mover) -> None:
    """Without homing the startup lines run at boot ($N0=G92X5Y5): G10 L20 folded that G92 into the G54 it
    computed (gcode.c: G54 = position - G92 - target), so once a reset cleared the G92 the frame was 5 mm off;
    set_origin_here() now clears G92 first, and the move after a reset at rest restores its G54 (as
    r13/drv13b_fixed.out with homing)."""
    emu = grbl_emulator(settings={20: 0, 22: 0})
    emu.startup[0] = "G92X5Y5"
    m = grbl_mover(emu)
    m.set_origin_here(10.0, 20.0).wait(2.0)          # at MPos 0, 0: G54 -10, -20
    m.move_to_xy(30.0, 40.0).wait(2.0)
    m.stop()
    time.sleep(0.2)
    assert m.move_to_xy(50.0, 60.0).wait(2.0) == pytest.approx((50.0, 60.0), abs=0.02)
    assert emu.mpos[:2] == pytest.approx((40.0, 40.0), abs=0.02)
    assert m.messages.count(">G92X5Y5:ok") == 2       # at boot and after the reset


def test_homing_and_moves_carry_the_controllers_own_time_bound(grbl_emulator, grbl_mover) -> None:
    """Round 13 on the host build: with $25=300 homing from the far side took about 100 s and the driver allows
    474 s, but the window cut every homing and move at 120 s.  The statuses now carry the driver's bound."""
    from hardware.grbl_setup import homing_time_bound, move_time_bound
    emu = grbl_emulator()
    m = grbl_mover(emu)
    slow = {**m.settings, 25: 300.0, 110: 100.0}
    assert homing_time_bound(slow) * 1.25 > 120.0 and move_time_bound(slow, (250.0, 10.0)) > 150.0
    m.settings.update(slow)           # as a controller with these rates reports them at connect
    st = m.home()
    assert st.time_bound_s is not None and st.time_bound_s >= 1.25 * homing_time_bound(slow) > 120.0
    st.wait(10.0)
    lo, hi = m.travel
    mv = m.move_to_candidate(0)
    assert mv.time_bound_s is not None
    assert mv.time_bound_s >= 60.0 * (hi[0] - lo[0]) / 100.0 + m.move_timeout
    mv.wait(10.0)

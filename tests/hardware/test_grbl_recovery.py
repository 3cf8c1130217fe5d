"""Issue 16: the driver against the firmware-faithful emulator, over a real pty.

Each test is one failure seen against real Grbl 1.1h: soft limit (ALARM:2,
critical: only a reset is heard), failed homing (ALARM:8/9, stray ok,
self-reset), homing disabled ($22=0), machine coordinates and travel
checked at connect, true stop/unlock messages, arrival by G4 P0.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.errors import Cancelled
from core.session import Rig
from hardware.errors import DeviceAlarm, NeedsHoming, OutsideTravel, SettingsMismatch
from hardware.grbl import GrblMover


def test_soft_limit_alarm_2_is_recovered_by_unlock(grbl_emulator, grbl_mover, rig) -> None:
    emu = grbl_emulator(alarm_delay_s=0.1)
    m = grbl_mover(emu)
    m.home().wait(2.0)
    emu.settings[130] = 100.0          # someone shortened the travel behind the driver's back
    with pytest.raises(DeviceAlarm, match=r"ALARM:2: soft limit.*call unlock\(\)") as e:
        m.move_to_candidate(0).wait(2.0)                       # machine X = -290 < -100
    assert e.value.code == 2 and not e.value.position_lost and m.homed
    t0 = time.monotonic()
    m.unlock().wait(2.0)               # soft reset (the only thing Grbl hears now), then $X
    assert time.monotonic() - t0 < 1.0
    assert emu.resets == 1 and emu.lines_received[-1] == "$X" and emu.state == "Idle"
    x, y = rig.mover_xy(59)            # machine X = -40: inside the shortened travel
    assert m.move_to_candidate(59).wait(2.0) == pytest.approx((x, y), abs=1e-3)


def test_targets_outside_the_travel_are_refused_before_sending(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    # $130=300, $131=500, work offset (-290, -480): work X in [-10, 290], Y in [-20, 480]
    assert m.travel == ((-10.0, -20.0), (290.0, 480.0))
    sent = len(emu.lines_received)
    for x, y in ((290.5, 0.0), (-10.5, 0.0), (0.0, 480.5), (0.0, -21.0)):
        with pytest.raises(OutsideTravel, match="outside the travel.*nothing was sent"):
            m.move_to_xy(x, y).wait(1.0)
    assert len(emu.lines_received) == sent and emu.state == "Idle"
    assert m.move_to_xy(290.0, -20.0).wait(2.0) == pytest.approx((290.0, -20.0), abs=1e-3)


@pytest.mark.parametrize("code", [9, 8])
def test_failed_homing_then_homing_again(grbl_emulator, grbl_mover, rig, code) -> None:
    emu = grbl_emulator(alarm_delay_s=0.1, faults=f"alarm:{code}@1")
    m = grbl_mover(emu)
    with pytest.raises(DeviceAlarm, match=rf"ALARM:{code}: homing fail.*limit switches") as e:
        m.home().wait(2.0)
    assert e.value.code == code and e.value.position_lost and not m.homed
    # the stray 'ok' (0.1 s later) and the self-reset are expected: the next homing works
    m.home().wait(2.0)
    assert m.homed and emu.homing_cycles == 2
    assert m.move_to_candidate(3).wait(2.0) == pytest.approx(rig.mover_xy(3), abs=1e-3)


def test_homing_disabled_origin_by_hand(grbl_emulator, grbl_mover, rig) -> None:
    emu = grbl_emulator(settings={22: 0, 20: 0})
    m = grbl_mover(emu)
    assert any("homing is disabled ($22=0)" in w and "set_origin_here" in w for w in m.warnings)
    with pytest.raises(SettingsMismatch, match=r"\$22=0.*set \$22=1.*set_origin_here") as e:
        m.home().wait(1.0)
    assert e.value.setting == 22 and "$H" not in emu.lines_received
    with pytest.raises(NeedsHoming):
        m.move_to_candidate(0).wait(1.0)
    m.set_origin_here(289.0, 479.0).wait(1.0)     # the light was put by hand where homing would end
    assert m.homed and m.origin_by_hand
    assert any("origin set by hand" in w for w in m.warnings)
    assert np.allclose(emu.coords[0][:2], (-289.0, -479.0))   # G10 L20 P1 from MPos (0, 0)
    x, y = rig.mover_xy(17)
    assert m.move_to_candidate(17).wait(2.0) == pytest.approx((x, y), abs=1e-3)
    assert np.allclose(emu.wpos[:2], (x, y))


def test_set_origin_by_hand_is_refused_when_homing_is_enabled(grbl_emulator, grbl_mover) -> None:
    m = grbl_mover(grbl_emulator())
    with pytest.raises(SettingsMismatch, match=r"homing is enabled \(\$22=1\).*call home\(\)"):
        m.set_origin_here().wait(1.0)


@pytest.mark.parametrize("settings, setting, text", [
    ({22: 1, 130: 20}, 130, r"\$130 \(X max travel, mm\) = 20.000 is too short.*candidate \d+ at X=0 mm needs machine "
                            r"X=-290.000 mm.*set \$130=290.000 or more"),
    ({22: 1, 130: 300, 131: 20}, 131, r"\$131 \(Y max travel, mm\) = 20.000 is too short.*set \$131=480.000 or more"),
    ({22: 1, 130: 300, 131: 500, 13: 1}, 13, r"\$13=1: it reports inches; set \$13=0"),
])
def test_connect_checks_the_settings_against_the_rig(grbl_emulator, rig, settings, setting, text) -> None:
    """No candidate inside the travel, or inches: refused (round 14: a travel holding some candidates connects
    and leaves the others out, tests/hardware/test_grbl_round14.py)."""
    emu = grbl_emulator(firmware=True, settings=settings)
    with pytest.raises(SettingsMismatch, match=text) as e:
        GrblMover.open(emu.port, rig, reply_timeout=0.5, banner_timeout=0.5)
    assert e.value.setting == setting


def test_the_factory_travel_leaves_out_the_candidates_it_does_not_reach(grbl_emulator, rig) -> None:
    """Grbl's factory $130=$131=200 with the rig's offset (-290, -480): work X >= 90 and Y >= 280 only."""
    emu = grbl_emulator(firmware=True, settings={22: 1})
    with GrblMover.open(emu.port, rig, reply_timeout=0.5, banner_timeout=0.5) as m:
        xy = np.array([rig.mover_xy(i) for i in range(rig.n_lights)])
        assert m.unreachable == frozenset(np.flatnonzero((xy[:, 0] < 90) | (xy[:, 1] < 280)).tolist())
        assert "set $130=290.000 or more" in m.warnings[0]


def test_connect_warns_without_soft_limits_and_rejects_an_offset_beyond_the_switches(grbl_emulator, grbl_mover):
    m = grbl_mover(grbl_emulator(settings={20: 0}))
    assert any("soft limits are off ($20=0)" in w for w in m.warnings)
    bad = Rig.load(width=64)
    bad.extra["mover"] = {"work_offset_mm": [10.0, -480.0]}
    with pytest.raises(SettingsMismatch, match=r"machine X=260.000 mm, beyond the switches.*at most -250"):
        grbl_mover(grbl_emulator(), rig=bad)


def test_unlock_after_homing_and_stop_at_rest_keep_the_position(grbl_emulator, grbl_mover, rig) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.unlock().wait(1.0)                     # nothing locked: succeeds, sends nothing
    assert "$X" not in emu.lines_received
    m.move_to_candidate(4).wait(2.0)
    m.stop()                                 # at rest: Grbl keeps its position, no ALARM:3
    assert m.move_to_candidate(5).wait(2.0) == pytest.approx(rig.mover_xy(5), abs=1e-3)
    assert m.homed and emu.resets == 1


def test_arrival_is_the_ok_of_g4_p0_not_the_next_poll(grbl_emulator, grbl_mover) -> None:
    # realistic motion: 100 mm/s, 500 mm/s^2; a 50 mm move takes 50/100 + 100/500 = 0.7 s
    emu = grbl_emulator(rate_mm_s=None, settings={110: 6000.0, 111: 6000.0, 120: 500.0, 121: 500.0})
    m = grbl_mover(emu, poll_hz=5.0)         # the default polling rate: one '?' every 0.2 s
    m.home().wait(2.0)
    done: list[float] = []
    progress: list[float] = []
    t0 = time.monotonic()
    st = m.move_to_xy(239.0, 479.0)
    st.add_callback(lambda s: done.append(time.monotonic()))
    st.add_progress_callback(progress.append)
    assert st.wait(3.0) == pytest.approx((239.0, 479.0), abs=1e-3)
    assert emu.motion_ended_at - t0 == pytest.approx(0.7, abs=0.05)
    # G4P0's ok after the steppers' idle lock ($1=25 ms: Grbl's st_go_idle(), round 14), not the next poll 0.2 s on
    assert 0.025 <= done[0] - emu.motion_ended_at < 0.045
    assert any(0.0 < f < 1.0 for f in progress)       # the polls still feed the progress display


def test_stop_during_homing_says_homing_was_stopped(grbl_emulator, grbl_mover, rig) -> None:
    emu = grbl_emulator(homing_s=0.3, alarm_delay_s=0.1)
    m = grbl_mover(emu)
    st = m.home()
    time.sleep(0.1)
    m.stop()                                 # Grbl: ALARM:6, the aborted $H's ok, then the banner
    with pytest.raises(Cancelled, match=r"homing stopped by soft reset \(ALARM:6\); home the mover again"):
        st.wait(2.0)
    assert not m.homed and emu.state == "Alarm"
    m.home().wait(2.0)                       # the stray ok was not taken for this homing's answer
    assert emu.homing_cycles == 2 and m.move_to_candidate(1).wait(2.0) == pytest.approx(rig.mover_xy(1), abs=1e-3)


def test_moves_carry_their_modes_over_the_controllers_startup_lines(grbl_emulator, grbl_mover, rig) -> None:
    # grbl/protocol.c protocol_main_loop(): a reset at rest re-runs the stored $N lines ('>G20G91:ok')
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    emu.startup[0] = "G20G91"                # someone stored inches and incremental moves in $N0
    m.stop()                                 # at rest: position kept, startup line run after the banner
    assert m.move_to_candidate(5).wait(2.0) == pytest.approx(rig.mover_xy(5), abs=1e-3)
    assert np.allclose(emu.mpos[:2], np.add(rig.mover_xy(5), (-290.0, -480.0)), atol=1e-9)
    assert ">G20G91:ok" in m.messages and m.garbage_lines == 0


def test_nothing_is_sent_while_a_critical_alarm_holds(grbl_emulator, grbl_mover, rig) -> None:
    # grbl/protocol.c: after ALARM:2 and [MSG:Reset to continue] Grbl hears only 0x18
    emu = grbl_emulator(alarm_delay_s=0.1)
    m = grbl_mover(emu)
    m.home().wait(2.0)
    emu.settings[130] = 100.0
    with pytest.raises(DeviceAlarm, match="ALARM:2"):
        m.move_to_candidate(0).wait(2.0)
    t0 = time.monotonic()
    with pytest.raises(DeviceAlarm, match=r"ignores everything until it is reset.*call unlock\(\)"):
        m.light_on().wait(2.0)               # at once, instead of waiting for an ok that never comes
    assert time.monotonic() - t0 < 0.3 and "M8" not in emu.lines_received
    m.unlock().wait(2.0)
    m.light_on().wait(2.0)
    assert emu.light


def test_a_feed_hold_during_a_move_waits_for_cycle_start(grbl_emulator, grbl_mover, rig, caplog) -> None:
    """The operator presses the mover's feed hold half-way through a move and cycle start 2 s
    later: the move waits (the reports say Hold) and ends at its target,
    though its timeout is 1 s, and the log says why it waits (before: "no reply to 'G4P0' within
    1 s", the capture failed)."""
    emu = grbl_emulator(faults="hold:2@1", rate_mm_s=200.0)
    m = grbl_mover(emu, move_timeout=1.0)
    m.home().wait(2.0)
    x, y = rig.mover_xy(30)
    t0 = time.monotonic()
    with caplog.at_level("WARNING", logger="hardware.grbl"):
        assert m.move_to_candidate(30).wait(10.0) == pytest.approx((x, y), abs=1e-3)
    assert time.monotonic() - t0 > 2.0
    assert any("holds the move (Hold" in r.getMessage() for r in caplog.records)
    assert emu.state == "Idle"

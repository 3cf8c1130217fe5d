"""The GRBL driver against what real Grbl 1.1h does that the earlier tests did not exercise, over a real pty.

Long moves at the controller's own rates (the wait goes on while the reports show progress);
homing as long as the firmware's own bound (grbl/limits.c limits_go_home(): 1.5 x max travel at
the seek rate $25, then the locate cycles at $24 over 5 x pull-off $27); ``error:9`` (G-code
locked out in Alarm, doc/csv/error_codes_en_US.csv) said as what it means; a banner of another
Grbl version refused at connect.
"""

from __future__ import annotations

import time

import pytest

import hardware.grbl_emulator as grbl_emulator_module
from hardware.errors import CommandRefused, DeviceError
from hardware.grbl import GrblMover
from hardware.grbl_setup import homing_time_bound


def test_a_long_move_at_the_configured_rate_does_not_time_out(grbl_emulator, grbl_mover) -> None:
    """40 mm at 50 mm/s (0.8 s) with a move_timeout of 0.3 s: the reports show it moving, so the
    wait goes on (before: "no reply to 'G4P0' within 0.3 s" while the gantry was still moving)."""
    emu = grbl_emulator(rate_mm_s=50.0)
    m = grbl_mover(emu, move_timeout=0.3)
    m.home().wait(2.0)                                   # at work (289, 479)
    t0 = time.monotonic()
    assert m.move_to_xy(249.0, 479.0).wait(5.0) == pytest.approx((249.0, 479.0), abs=1e-3)
    assert time.monotonic() - t0 > 0.7


def test_a_stalled_move_still_times_out(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator(rate_mm_s=50.0, faults="silence@1")
    m = grbl_mover(emu, move_timeout=0.3)
    m.home().wait(2.0)
    with pytest.raises(DeviceError, match="light mover on .*(no status report|no reply)"):
        m.move_to_xy(249.0, 479.0).wait(5.0)


def test_homing_may_take_as_long_as_the_firmware_allows(grbl_emulator, grbl_mover) -> None:
    """The cycle takes 1 s; homing_timeout is 0.5 s, but at $25=90000 mm/min and $24=6000 mm/min
    Grbl itself may take up to homing_time_bound() (> 1 s) before it gives up with ALARM:9."""
    settings = {25: 90000.0, 24: 6000.0}
    emu = grbl_emulator(homing_s=1.0, settings=settings)
    m = grbl_mover(emu, homing_timeout=0.5)
    assert homing_time_bound(m.settings) > 1.0
    m.home().wait(5.0)
    assert m.homed


def test_homing_time_bound_of_the_rig_at_factory_rates() -> None:
    rig_settings = {130: 300.0, 131: 500.0, 132: 200.0, 24: 25.0, 25: 500.0, 27: 1.0}
    # search: 3 x 1.5 x 500 mm (the longest) at 500 mm/min = 270 s; pull-offs: 3 x 2 x 1 mm at 500 mm/min =
    # 0.72 s; locate: 3 x 5 mm at 25 mm/min = 36 s; ramps at 10 mm/s^2: 3 x (3 x 8.33 + 0.42) / 10 = 7.625 s;
    # debounces: 3 x 4 x 250 ms = 3 s
    assert homing_time_bound(rig_settings) == pytest.approx(270.0 + 0.72 + 36.0 + 7.625 + 3.0)


def test_error_9_says_the_controller_is_locked_in_alarm(grbl_emulator, grbl_mover) -> None:
    m = grbl_mover(grbl_emulator())                      # $22=1: boots in Alarm
    with pytest.raises(CommandRefused) as e:
        m.light_on().wait(1.0)
    assert e.value.code == 9
    text = str(e.value)
    assert text.startswith("light mover on ") and "\n" not in text
    assert "in Alarm" in text and "home()" in text and "driver or settings problem" not in text


def test_error_9_after_an_alarm_the_driver_missed_loses_the_position(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    emu.state = "Alarm"                                  # an ALARM line lost to noise on the cable
    with pytest.raises(CommandRefused, match="in Alarm.*no ALARM line was seen") as e:
        m.move_to_candidate(3).wait(2.0)
    assert e.value.code == 9 and not m.homed
    m.home().wait(2.0)
    m.move_to_candidate(3).wait(2.0)


def test_another_grbl_version_is_refused_at_connect(grbl_emulator, rig, monkeypatch) -> None:
    monkeypatch.setattr(grbl_emulator_module, "BANNER", "Grbl 0.9j ['$' for help]")
    emu = grbl_emulator()
    with pytest.raises(DeviceError) as e:
        GrblMover.open(emu.port, rig, reply_timeout=0.5, banner_timeout=0.5)
    text = str(e.value)
    assert text.startswith(f"light mover on {emu.port}: ") and "0.9j" in text and "1.1" in text


def test_a_hold_at_rest_holds_the_next_move_and_the_light_until_cycle_start(grbl_emulator, grbl_mover,
                                                                          caplog) -> None:
    """The operator presses feed hold between two moves (Grbl: ``Hold:0``, no line runs until cycle
    start) and cycle start 1 s later; reply_timeout is 0.5 s (before: "no reply to 'G21G90G54G0...'
    within 0.5 s; check power and cable")."""
    emu = grbl_emulator()
    m = grbl_mover(emu)
    m.home().wait(2.0)
    for op in (lambda: m.move_to_xy(250.0, 400.0), m.light_on):
        emu.press_hold(1.0)
        time.sleep(0.05)
        t0 = time.monotonic()
        with caplog.at_level("WARNING", logger="hardware.grbl"):
            op().wait(5.0)
        assert time.monotonic() - t0 > 0.8
    assert emu.light and m.position() == pytest.approx((250.0, 400.0), abs=1e-3)
    assert any("holds" in r.getMessage() and "Hold:0" in r.getMessage() for r in caplog.records)


def test_a_coarse_drive_ends_within_half_a_step_of_the_target(grbl_emulator, grbl_mover) -> None:
    """$100=$101=5 steps/mm (a belt on full steps): Grbl ends on the step nearest the target, up to
    0.1 mm away per axis; tolerance_mm 0.01 (before: "controller is Idle at (100.400, 200.000) mm,
    not at the target (100.330, 200.100) mm")."""
    emu = grbl_emulator(settings={100: 5.0, 101: 5.0})
    m = grbl_mover(emu)
    m.home().wait(2.0)
    x, y = m.move_to_xy(100.33, 200.1).wait(3.0)
    assert abs(x - 100.33) <= 0.1 + 1e-3 and abs(y - 200.1) <= 0.1 + 1e-3


def test_a_target_on_the_travels_edge_is_sent_a_micrometre_inside(grbl_emulator, grbl_mover, rig) -> None:
    """Work offset X -280.3 and $130=300: the travel's far edge is work X -19.7, which Grbl adds up
    in float to machine -300.00003, beyond -$130 (before: the move failed with ALARM:2 and the
    controller needed a reset)."""
    rig.extra["mover"] = {**rig.extra["mover"], "work_offset_mm": [-280.3, -480.0]}
    emu = grbl_emulator(rig=rig)
    m = grbl_mover(emu, rig=rig)
    m.home().wait(2.0)
    (x0, y0), (x1, y1) = m.travel
    assert (x0, y0, x1, y1) == pytest.approx((-19.7, -20.0, 280.3, 480.0))
    assert m.move_to_xy(-19.7, -20.0).wait(3.0) == pytest.approx((-19.7, -20.0), abs=0.01)
    assert m.move_to_xy(280.3, 480.0).wait(3.0) == pytest.approx((280.3, 480.0), abs=0.01)
    assert [ln for ln in emu.lines_received if "G0X" in ln][-2:] == [
        "G21G90G54G0X-19.699Y-19.999", "G21G90G54G0X280.299Y479.999"]


def test_homing_with_the_safety_door_open_says_close_it(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    m = grbl_mover(emu)
    emu.open_door()
    with pytest.raises(CommandRefused) as e:
        m.home().wait(2.0)
    assert e.value.code == 13 and "close the safety door" in str(e.value)
    assert "driver or settings problem" not in str(e.value)
    emu.close_door()
    m.home().wait(2.0)


def test_the_safety_door_during_a_move_waits_and_the_light_comes_back(grbl_emulator, grbl_mover, caplog) -> None:
    emu = grbl_emulator(rate_mm_s=200.0)
    m = grbl_mover(emu, move_timeout=0.5)
    m.home().wait(2.0)
    m.light_on().wait(1.0)
    st = m.move_to_xy(100.0, 400.0)                     # 190 mm at 200 mm/s
    time.sleep(0.3)
    with caplog.at_level("WARNING", logger="hardware.grbl"):
        emu.open_door()
        time.sleep(0.4)
        assert not emu.light and not st.done
        emu.close_door(resume_s=0.5)                     # closed, and cycle start 0.5 s later
        assert st.wait(5.0) == pytest.approx((100.0, 400.0), abs=1e-3)
    assert emu.light                                     # Grbl restores the coolant (the lamp) on resume
    assert any("holds the move (Door" in r.getMessage() for r in caplog.records)


def test_the_door_opened_during_homing_is_alarm_7_and_homing_again_works(grbl_emulator, grbl_mover) -> None:
    """limits.c limits_go_home(): the door is ALARM:7 through mc_reset(), like ALARM:8/9: a stray
    ok for $H and a self-reset follow (before: that banner was taken for a reboot and failed the
    next homing: "the controller reset itself")."""
    emu = grbl_emulator(homing_s=0.3, alarm_delay_s=0.1)
    m = grbl_mover(emu)
    st = m.home()
    time.sleep(0.1)
    emu.open_door()
    with pytest.raises(DeviceError, match=r"ALARM:7.*close the safety door") as e:
        st.wait(2.0)
    assert e.value.code == 7 and not m.homed
    emu.close_door()
    m.home().wait(2.0)
    assert m.homed and emu.homing_cycles == 2


def test_connecting_with_the_safety_door_open_says_so(grbl_emulator, rig) -> None:
    """$22=0: Grbl boots Idle, finds the door ajar and suspends in Door:1 ([MSG:Check Door]): '$$'
    is never answered (before: "no reply to '$$' within 0.5 s; check power and cable")."""
    emu = grbl_emulator(settings={20: 0, 22: 0})
    emu.door_ajar = True
    with pytest.raises(DeviceError) as e:
        GrblMover.open(emu.port, rig, reply_timeout=0.5, banner_timeout=0.5)
    text = str(e.value)
    assert text.startswith(f"light mover on {emu.port}: ") and "safety door" in text and "cycle start" in text
    assert "check power" not in text

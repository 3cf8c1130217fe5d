"""The Grbl emulator against more of Grbl 1.1h's source, over a real pty with pyserial.

Each expectation names what it follows: grbl/motion_control.c mc_reset() (spindle and coolant
stopped the moment an alarm or a reset is raised), grbl/gcode.c gc_execute_line() (a change of
the coordinate system flags the WCO for the next report, system_flag_wco_change(); the word
checks of step 2 and the G10 checks of step 3 in the source's order), grbl/main.c (the serial
buffer emptied at every reset).
"""

from __future__ import annotations

import time

import pytest

from hardware.grbl_emulator import BANNER, CRITICAL_MSG
from tests.hardware.test_grbl_emulator import _lines, _open, _report, _slow_move


def test_an_alarm_switches_the_light_off_at_once(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(alarm_delay_s=0.3)            # the rig: $20=1, soft limits
    p = _open(raw_port, emu)
    p.write(b"$H\nM8\n")
    assert _lines(p, 2) == ["ok", "ok"] and emu.light
    p.write(b"G0X5\n")                                # beyond the switches: ALARM:2
    assert _lines(p, 1) == ["ALARM:2"]
    assert not emu.light                              # mc_reset(): coolant_stop() before the alarm's pause
    assert _lines(p, 1) == [CRITICAL_MSG]


def test_a_reset_in_motion_switches_the_light_off_before_alarm_3(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0}, alarm_delay_s=0.3)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"M8\nG0X-50\n")
    assert _lines(p, 2) == ["ok", "ok"] and emu.light
    time.sleep(0.1)
    p.write(b"\x18")
    assert _lines(p, 1) == ["ALARM:3"]
    assert not emu.light


def test_a_new_coordinate_system_is_reported_in_the_next_wco(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G10L2P2X-7Y-8\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).wco == (0.0, 0.0, 0.0)          # G10 of another system: G54 still in use
    assert _report(p).wco is None
    p.write(b"G55\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).wco == (-7.0, -8.0, 0.0)        # gc_execute_line: system_flag_wco_change()
    p.write(b"G54\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).wco == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("line, answer", [
    ("G10L2P1", "error:26"),          # no axis words: checked first
    ("G10", "error:26"),              # ... even before the missing P and L
    ("G10X1", "error:28"),            # P and L missing (bit_isfalse(value_words, P|L): both)
    ("G10L2X1", "ok"),                # P alone missing is P0: the active system
    ("G10P1X1", "error:20"),          # L alone missing is L0: unsupported
    ("G10L2P1.7X-3", "ok"),           # P truncated: G54
    ("G10L2P7X1", "error:29"),        # beyond G59
    ("G10L3P1X1", "error:20"),        # L neither 2 nor 20
    ("N-5G4P0", "error:4"),           # F, N, P, T, S may not be negative
    ("G4P-1", "error:4"),
    ("T-1", "error:4"),
    ("T256", "error:38"),             # MAX_TOOL_NUMBER 255
    ("T255", "ok"),
    ("G0G1X1", "error:24"),           # two axis commands: checked before the modal group
    ("G10L2P1G0X1", "error:24"),
    ("G92.1G0X1", "ok"),              # G92.1 uses no axis words
    ("G1.5X1", "error:23"),           # a fraction on a command that has none
    ("M8.5", "error:23"),
    ("G92.2X1", "error:20"),
    ("G5X1", "error:20"),
    ("N10000000G4P0", "error:27"),
    ("N9999999G4P0", "ok"),
    ("M0M2", "error:21"),             # one modal group M4 (program flow)
    ("M1M30", "error:21"),
    ("$J=G91X-1F100M2", "error:16"),  # jog: MODAL_GROUP_M4 is not among the allowed command words
    ("$J=G91X-1F100M1", "error:16"),
    # jogs as Grbl 1.1h's own code answered them on the host (docs/hardware.md, round 7)
    ("$J=G21G91X1F100", "ok"),        # gcode.c's jog mask: G90/G91, G20/G21 and the non-modal G53
    ("$J=G53X0F100", "ok"),
    ("$J=G91G40X1F100", "error:16"),  # G40 is not in it
    ("$J=G1X0F100", "error:16"),      # nor G0/G1 (the motion group)
    ("$J=G17X1F10", "error:16"),
    ("$J=M8X1F10", "error:16"),
    ("$J=G92X1F10", "error:16"),
    ("$J=G4P1X1F100", "error:16"),
    ("$J=G10L2P1X1F100", "error:16"),
    ("$J=X0F100S10", "error:36"),     # S and T are unused words in a jog
    ("$J=X1F100T2", "error:36"),
    ("$J=X1F0", "error:22"),
    ("$J=X1", "error:22"),
])
def test_word_and_g10_checks_in_the_firmwares_order(grbl_emulator, raw_port, line, answer) -> None:
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(line.encode() + b"\n")
    assert _lines(p, 1) == [answer]
    if line == "G10L2P1.7X-3":
        assert emu.coords[0][0] == -3.0


def test_a_self_reset_drops_the_part_of_a_line_received_before_it(grbl_emulator, raw_port) -> None:
    # main.c: serial_reset_read_buffer() at every reset, and protocol_main_loop() starts a new line
    emu = grbl_emulator(alarm_delay_s=0.2, faults="alarm:9@1")
    p = _open(raw_port, emu)
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ALARM:9"]
    p.write(b"G4")                                    # during the alarm's pause, before the self-reset
    assert _lines(p, 4)[1:3] == ["", BANNER]
    p.write(b"$X\n")
    assert _lines(p, 2) == ["[MSG:Caution: Unlocked]", "ok"]
    p.write(b"P0\n")
    assert _lines(p, 1) == ["error:36"]              # "P0" alone: the "G4" was dropped


def test_positions_are_whole_steps(grbl_emulator, raw_port) -> None:
    # planner.c plan_buffer_line(): target_steps = lround(target * $10x); the reports print steps / $10x
    emu = grbl_emulator(firmware=True, settings={100: 3.0, 101: 250.0, 110: 6000.0, 111: 6000.0,
                                                   120: 1000.0, 121: 1000.0})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X0.5Y1.001\nG4P0\n")
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).mpos == (0.667, 1.0, 0.0)       # 1.5 -> 2 steps of 1/3 mm; 250.25 -> 250 steps
    p.write(b"G91G0X0.1\nG4P0\n")                    # 0.3 step: no motion, but the parser moved on
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).mpos == (0.667, 1.0, 0.0)
    p.write(b"G0X0.1\nG4P0\n")                        # the parser at 0.7 mm: 2.1 -> 2 steps still
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).mpos == (0.667, 1.0, 0.0)
    p.write(b"G0X0.2\nG4P0\n")                        # 0.9 mm: 2.7 -> 3 steps
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).mpos == (1.0, 1.0, 0.0)


def test_a_target_on_the_travels_edge_may_be_beyond_it_in_float(grbl_emulator, raw_port) -> None:
    # nuts_bolts.c read_float(), gcode.c (xyz += coord_system + coord_offset) and
    # system_check_travel_limits() (target < -$130), all in 32-bit float: -19.7 + -280.3 = -300.00003
    emu = grbl_emulator(alarm_delay_s=0.05)           # the rig: $20=1, $130=300
    p = _open(raw_port, emu)
    p.write(b"$H\nG10L2P1X-280.3Y-480\nG0X-19.699Y0\nG4P0\n")
    assert _lines(p, 4) == ["ok", "ok", "ok", "ok"]   # a micrometre inside: fine
    p.write(b"G0X-19.7Y0\n")
    assert _lines(p, 2) == ["ALARM:2", CRITICAL_MSG]


@pytest.mark.parametrize("text, value", [
    ("-9.8", -9.800000190734863), ("290.2", 290.20001220703125), ("1234.56789", 1234.5677490234375),
    ("0.0000000123", 0.0), ("123456789", 123456784.0), ("+.5", 0.5),
])
def test_numbers_are_read_as_grbl_reads_them(text, value) -> None:
    from hardware.grbl_gcode import read_float
    assert read_float(text) == value


@pytest.mark.parametrize("line", ["G10L2P1X5", "G92X0", "G92.1", "G55"])
def test_an_offset_change_waits_for_the_motion_to_end(grbl_emulator, raw_port, line) -> None:
    # config.h FORCE_BUFFER_SYNC_DURING_EEPROM_WRITE and FORCE_BUFFER_SYNC_DURING_WCO_CHANGE (both on):
    # settings_write_coord_data() and system_flag_wco_change() call protocol_buffer_synchronize()
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0})   # 10 mm/s
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-3\n" + line.encode() + b"\n")
    assert _lines(p, 1) == ["ok"]
    t0 = time.monotonic()
    assert _lines(p, 1) == ["ok"]
    assert time.monotonic() - t0 > 0.2 and emu.motion_ended_at is not None
    assert emu.motion_ended_at - 0.05 <= time.monotonic()


def test_the_safety_door_at_rest_suspends_switches_the_light_off_and_resumes(grbl_emulator, raw_port) -> None:
    # protocol.c protocol_exec_rt_system() / protocol_exec_rt_suspend(), report.c Door:0..3
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"M8\n")
    assert _lines(p, 1) == ["ok"] and emu.light
    emu.open_door()
    assert _lines(p, 1) == ["[MSG:Check Door]"]
    rep = _report(p)
    assert (rep.state, rep.substate, rep.pins) == ("Door", 1, "D") and not emu.light
    p.write(b"G4P0\n~")                               # suspended; no resume while ajar
    p.timeout = 0.2
    assert p.readline() == b""
    assert _report(p).substate == 1
    emu.close_door()                                  # system.c's pin ISR: a close fires nothing (no message)
    assert (_report(p).substate, emu.light) == (0, False)
    t0 = time.monotonic()
    p.write(b"~")
    assert _report(p).substate == 3 and emu.light     # the light first, then Grbl's 1 s coolant delay
    p.timeout = 2.0
    assert _lines(p, 1) == ["ok"] and time.monotonic() - t0 >= 0.95
    assert _report(p).state == "Idle"


def test_the_safety_door_during_a_move_holds_it_and_it_ends_at_its_target(grbl_emulator, raw_port) -> None:
    emu, p = _slow_move(grbl_emulator, raw_port, b"G0X-8\n")
    p.write(b"\x84")                                  # the safety-door real-time command
    assert _lines(p, 1) == ["[MSG:Check Door]"]
    assert _report(p).substate == 2                   # braking
    time.sleep(0.3)
    rep = _report(p)
    assert (rep.state, rep.substate) == ("Door", 0) and -8 < rep.mpos[0] < 0   # 0x84: no pin ajar
    p.write(b"~G4P0\n")
    p.timeout = 3.0
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos == (-8.0, 0.0, 0.0)


def test_the_safety_door_refuses_homing_and_unlock_and_fails_a_homing_cycle(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(homing_s=0.3, alarm_delay_s=0.05)   # $22=1: boots in Alarm, the door is ignored
    p = _open(raw_port, emu)
    emu.open_door()
    time.sleep(0.05)
    p.write(b"$H\n$X\n")
    assert _lines(p, 2) == ["error:13", "error:13"]   # system.c: system_check_safety_door_ajar()
    emu.close_door()
    p.write(b"$H\n")
    time.sleep(0.1)
    emu.open_door()
    assert _lines(p, 5) == ["ALARM:7", "ok", "", BANNER, "[MSG:'$H'|'$X' to unlock]"]


def test_a_boot_with_the_door_ajar_is_suspended_in_door(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    emu.open_door()
    assert _lines(p, 1) == ["[MSG:Check Door]"]
    p.write(b"\x18")
    assert _lines(p, 3) == ["", BANNER, "[MSG:Check Door]"]
    assert (_report(p).state, _report(p).substate) == ("Door", 1)


def test_a_soft_limit_while_moving_stops_under_control_first(grbl_emulator, raw_port) -> None:
    # limits.c limits_soft_check(): in a cycle, a feed hold and a wait until stopped; then mc_reset()
    # and ALARM:2 (position kept); the line's ok comes at the reset
    emu = grbl_emulator(settings={110: 600.0, 120: 20.0}, alarm_delay_s=0.05)   # 10 mm/s, 20 mm/s^2
    p = _open(raw_port, emu)
    p.write(b"$H\nG0X-100\n")
    assert _lines(p, 2) == ["ok", "ok"]
    time.sleep(0.6)                                   # cruising at 10 mm/s
    t0 = time.monotonic()
    p.write(b"G0X5\n")                                # beyond the switches
    time.sleep(0.1)
    rep = _report(p)
    assert (rep.state, rep.substate) == ("Hold", 1)   # braking: 10 mm/s at 20 mm/s^2 takes 0.5 s
    p.timeout = 2.0
    assert _lines(p, 1) == ["ALARM:2"] and time.monotonic() - t0 >= 0.45
    assert _lines(p, 1) == [CRITICAL_MSG]
    stopped = emu.mpos.copy()
    p.write(b"\x18")
    assert _lines(p, 4) == ["ok", "", BANNER, "[MSG:'$H'|'$X' to unlock]"]
    rep = _report(p)
    assert rep.state == "Alarm" and rep.mpos == tuple(stopped) and -100 < rep.mpos[0] < -1


def test_a_full_planner_holds_back_the_next_motion_line(grbl_emulator, raw_port) -> None:
    # motion_control.c mc_line(): while plan_check_full_buffer(), no ok (15 blocks: [OPT:V,15,128])
    emu = grbl_emulator(firmware=True, settings={10: 3, 110: 600.0, 120: 1000.0})   # Bf on; 10 mm/s
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"".join(b"G0X-%d\n" % (i + 1) for i in range(16)))
    assert _lines(p, 15) == ["ok"] * 15
    t0 = time.monotonic()
    p.write(b"?")
    assert "|Bf:0," in _lines(p, 1)[0]
    assert _lines(p, 1) == ["ok"]                     # the 16th: once the first block is done
    assert time.monotonic() - t0 > 0.03
    p.timeout = 3.0
    p.write(b"G4P0\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos == (-16.0, 0.0, 0.0)


def test_check_mode_parses_on_and_still_obeys_the_soft_limits(grbl_emulator, raw_port) -> None:
    # mc_line(): soft limits checked before "if in check gcode mode, prevent motion"; gc_execute_line()
    # still moves the parser's position and writes G10 into EEPROM; coolant_sync() does nothing
    emu = grbl_emulator(alarm_delay_s=0.05)           # the rig: $20=1, $130=300
    p = _open(raw_port, emu)
    p.write(b"$H\n$C\nG91G0X-100\nG0X-100\nG10L2P2X7\nM8\n")
    assert _lines(p, 7) == ["ok", "[MSG:Enabled]", "ok", "ok", "ok", "ok", "ok"]
    assert not emu.light and emu.mpos[0] == -1.0      # nothing moved, nothing switched
    p.write(b"G0X-150\n")                             # the parser is at -201: -351 is beyond -$130
    assert _lines(p, 2) == ["ALARM:2", CRITICAL_MSG]
    p.write(b"\x18")
    assert _lines(p, 4) == ["ok", "", BANNER, "[MSG:'$H'|'$X' to unlock]"]
    p.write(b"$#\n")
    assert _lines(p, 2)[1] == "[G55:7.000,0.000,0.000]"


def _quiet(p) -> None:
    """Reports until the one carrying Ov:, then one more (the counter runs again: the next Ov: is forced)."""
    for _ in range(40):
        if _report(p).overrides is not None:
            break
    assert _report(p).overrides is None


def test_a_spindle_change_is_reported_at_once_and_a_at_s0_shows_no_spindle(grbl_emulator, raw_port) -> None:
    """spindle_control.c: spindle_set_state() sets report_ovr_counter = 0; spindle_get_state() reads the PWM, which
    is off at S0 (so M3 alone shows no S in A:); gcode.c step 4 syncs a new S while the spindle runs."""
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    _quiet(p)
    p.write(b"M3\n")
    assert _lines(p, 1) == ["ok"]
    r = _report(p)
    assert r.overrides is not None and r.accessories == "" and r.spindle == 0.0
    _quiet(p)
    p.write(b"S500M8\n")
    assert _lines(p, 1) == ["ok"]
    r = _report(p)
    assert r.overrides is not None and r.accessories == "SF" and r.spindle == 500.0
    p.write(b"\x9b")                                   # spindle override -10 %: 450 rpm, PWM still on
    time.sleep(0.05)
    r = _report(p)
    assert r.overrides == (100.0, 100.0, 90.0) and r.spindle == 450.0 and r.accessories == "SF"
    _quiet(p)
    p.write(b"S500\n")                                 # the same S: no spindle_sync(), no early Ov:
    assert _lines(p, 1) == ["ok"]
    assert _report(p).overrides is None
    p.write(b"M5\n")
    assert _lines(p, 1) == ["ok"]
    r = _report(p)
    assert r.overrides is not None and r.accessories == "F" and r.spindle == 0.0


def test_a_new_s_while_the_spindle_runs_waits_for_the_motion(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0})   # 10 mm/s
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"M3S100\nG0X-3\nS200\n")
    assert _lines(p, 2) == ["ok", "ok"]
    t0 = time.monotonic()
    assert _lines(p, 1) == ["ok"]                      # the S200 block: after the move's end
    assert time.monotonic() - t0 > 0.2 and emu.motion_ended_at is not None
    assert emu.motion_ended_at - 0.05 <= time.monotonic()
    assert _report(p).spindle == 200.0


def test_m2_ends_the_program_resetting_modes_outputs_and_overrides(grbl_emulator, raw_port) -> None:
    """gcode.c gc_execute_line() step 21, PROGRAM_FLOW_COMPLETED: G1 G17 G90 G94 G54 M5 M9 (units, F, S, T
    kept), RESTORE_OVERRIDES_AFTER_PROGRAM_END, then outside check mode system_flag_wco_change(),
    spindle_set_state() and coolant_set_state() (report_ovr_counter = 0), then report_feedback_message(
    MESSAGE_PROGRAM_END) before the ok.  report.c: a WCO report defers Ov: to the next one."""
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G10L2P2X-7Y-8\nM8\nG20G55G91G0X0F10S300T3\n\x91")
    assert _lines(p, 3) == ["ok", "ok", "ok"] and emu.light
    _quiet(p)
    p.write(b"M2\n")
    assert _lines(p, 2) == ["[MSG:Pgm End]", "ok"]
    assert not emu.light
    r = _report(p)
    assert r.wco == (0.0, 0.0, 0.0) and r.overrides is None       # G54's offset, flagged at once
    r = _report(p)
    assert r.overrides == (100.0, 100.0, 100.0) and r.accessories == ""   # no A:F: the light is off
    p.write(b"$G\n")
    assert _lines(p, 2) == ["[GC:G1 G54 G17 G20 G90 G94 M5 M9 T3 F254 S300]", "ok"]


def test_m2_and_m30_wait_for_the_running_move(grbl_emulator, raw_port) -> None:
    # gcode.c step 21: protocol_buffer_synchronize() before the program end
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0})   # 10 mm/s
    p = _open(raw_port, emu, n_boot=2)
    for line in (b"M2", b"M30"):
        p.write(b"G91G0X-3\n" + line + b"\n")
        assert _lines(p, 1) == ["ok"]
        t0 = time.monotonic()
        assert _lines(p, 2) == ["[MSG:Pgm End]", "ok"]
        assert time.monotonic() - t0 > 0.2 and emu.motion_ended_at is not None
        assert emu.motion_ended_at - 0.05 <= time.monotonic()
    assert _report(p).mpos == (-6.0, 0.0, 0.0)


def test_m0_pauses_in_hold_and_its_ok_comes_after_cycle_start(grbl_emulator, raw_port) -> None:
    """gcode.c step 21, PROGRAM_FLOW_PAUSED: protocol_buffer_synchronize(), then EXEC_FEED_HOLD and
    protocol_execute_realtime(): at rest the hold is complete at once (protocol.c, SUSPEND_HOLD_COMPLETE:
    Hold:0) and the line suspends until cycle start; the next line waits."""
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0})   # 10 mm/s
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-3\nM0\nG4P0\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).state == "Run"                  # the pause waits for the move
    time.sleep(0.5)
    r = _report(p)
    assert (r.state, r.substate, r.mpos) == ("Hold", 0, (-3.0, 0.0, 0.0))
    p.timeout = 0.3
    assert p.readline() == b""                        # no ok while paused
    p.write(b"~")
    assert _lines(p, 2) == ["ok", "ok"]               # M0's, then G4P0's
    assert _report(p).state == "Idle"


def test_m0_in_check_mode_and_m1_answer_at_once(grbl_emulator, raw_port) -> None:
    # gcode.c: M1 "Optional stop not supported. Ignore." (no sync); M0 in STATE_CHECK_MODE: no feed hold
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0})   # 10 mm/s
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-3\nM1\n")
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).state == "Run"                  # M1 did not wait for the move
    time.sleep(0.5)
    p.write(b"$C\nM0\n")
    assert _lines(p, 3) == ["[MSG:Enabled]", "ok", "ok"]
    assert _report(p).state == "Check"


def test_m2_in_check_mode_resets_the_parser_but_not_the_outputs(grbl_emulator, raw_port) -> None:
    # gcode.c step 21: spindle_set_state() / coolant_set_state() only if sys.state != STATE_CHECK_MODE;
    # the message is printed either way
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"M8\n$C\nM2\n$G\n")
    assert _lines(p, 6) == ["ok", "[MSG:Enabled]", "ok", "[MSG:Pgm End]", "ok",
                            "[GC:G1 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"]
    assert emu.light


def test_a_reset_while_m2_or_m0_waits_answers_the_line_before_the_banner(grbl_emulator, raw_port) -> None:
    """protocol_buffer_synchronize() and protocol_exec_rt_suspend() return on sys.abort; gc_execute_line() goes
    on (M2: report_feedback_message(MESSAGE_PROGRAM_END), spindle/coolant_set_state() blocked by the abort)
    and protocol_main_loop() prints its ok."""
    emu, p = _slow_move(grbl_emulator, raw_port, b"G0X-8\n")
    p.write(b"M2\n\x18")
    assert _lines(p, 6) == ["ALARM:3", "[MSG:Pgm End]", "ok", "", BANNER, "[MSG:'$H'|'$X' to unlock]"]
    p.write(b"$X\nM0\n")
    assert _lines(p, 2) == ["[MSG:Caution: Unlocked]", "ok"]
    time.sleep(0.1)
    assert _report(p).substate == 0
    p.write(b"\x18")
    assert _lines(p, 3) == ["ok", "", BANNER]
    assert _report(p).state == "Idle"


def test_a_startup_line_with_m2_prints_the_message_before_its_answer(grbl_emulator, raw_port) -> None:
    # system.c: $Nx= executes the line (gc_execute_line()) before storing it; system_execute_startup()
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"$N0=G91M2\n")
    assert _lines(p, 2) == ["[MSG:Pgm End]", "ok"]
    p.write(b"\x18")
    assert _lines(p, 4) == ["", BANNER, "[MSG:Pgm End]", ">G91M2:ok"]

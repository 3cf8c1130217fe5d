"""The Grbl emulator against Grbl 1.1h's own code run on the host (round 7).

The expectations are transcripts of the real firmware (gnea/grbl 1.1h compiled for Linux with
simulated timers, serial port and limit switches; /work/grblsim, see docs/hardware.md "Checked
against the real firmware"), answered byte for byte by the emulator over a pty.
"""

from __future__ import annotations

import time

import pytest

from hardware.grbl_emulator import BANNER, CRITICAL_MSG, UNLOCK_MSG
from tests.hardware.test_grbl_emulator import _lines, _open, _report


def _move_onto_the_switch_and_reset(p):
    """G0X5 off the homed switch with hard limits on: ALARM:1 and the lock, then 0x18; the report."""
    p.write(b"G0X5\n")
    assert _lines(p, 3) == ["ok", "ALARM:1", CRITICAL_MSG]
    p.write(b"\x18")
    assert _lines(p, 4) == ["", BANNER, "[MSG:Check Limits]", UNLOCK_MSG]
    rep = _report(p)
    assert rep.state == "Alarm" and "X" in rep.pins
    return rep


def test_hard_limits_a_switch_reached_while_moving_is_alarm_1(grbl_emulator, raw_port) -> None:
    # real firmware, $21=1 after homing (MPos -1): G0X5 -> ok, ALARM:1, [MSG:Reset to continue];
    # 0x18 -> banner, [MSG:Check Limits] (CHECK_LIMITS_AT_INIT), the unlock message; Alarm with Pn:X
    emu = grbl_emulator(settings={21: 1}, alarm_delay_s=0.05)
    p = _open(raw_port, emu)
    p.write(b"$H\n$20=0\n")
    assert _lines(p, 2) == ["ok", "ok"]
    rep = _move_onto_the_switch_and_reset(p)
    assert 0.0 <= rep.mpos[0] < 5.0                   # stopped on the switch, short of the target
    p.write(b"$X\n")
    assert _lines(p, 2) == ["[MSG:Caution: Unlocked]", "ok"]


def test_hard_limits_stop_on_the_switch_however_late_the_emulator_ticks(grbl_emulator, raw_port) -> None:
    """The pin interrupt fires where the switch changes: a tick that comes after the whole move (a
    loaded machine; seen under two test workers, MPos 5.0) still stops the axis on the switch."""
    emu = grbl_emulator(settings={21: 1, 110: 6000.0, 120: 1000.0}, alarm_delay_s=0.05)   # the move: 0.16 s
    p = _open(raw_port, emu)
    p.write(b"$H\n$20=0\n")
    assert _lines(p, 2) == ["ok", "ok"]
    real_tick, stall = emu.tick, {}

    def late_tick(now: float) -> None:     # no tick for 0.35 s once the move runs: it ends meanwhile
        if emu.planner.blocks and "until" not in stall:
            stall["until"] = now + 0.35
        if now >= stall.get("until", 0.0):
            real_tick(now)

    emu.tick = late_tick
    rep = _move_onto_the_switch_and_reset(p)
    assert 0.0 <= rep.mpos[0] < 1.0                   # on the switch, far short of the target


def test_hard_limits_off_the_switch_is_only_a_pin(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={21: 0, 20: 0})     # $21=0: the same move only shows Pn:X
    p = _open(raw_port, emu)
    p.write(b"$H\n$20=0\nG0X5\nG4P0\n")
    assert _lines(p, 4) == ["ok"] * 4
    rep = _report(p)
    assert rep.state == "Idle" and "X" in rep.pins and rep.mpos[0] == pytest.approx(5.0)


def test_a_jog_without_axis_words_goes_to_machine_zero(grbl_emulator, raw_port) -> None:
    # real firmware: G0X2, then $J=F300 -> ok, and the jog ends at MPos 0,0,0 (gcode.c never fills
    # the target when a block has no axis words)
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X2\nG4P0\n")
    assert _lines(p, 1) == ["ok"]
    deadline = time.monotonic() + 5.0
    while (line := _lines(p, 1)[0]) == "" and time.monotonic() < deadline:
        pass                                          # G4P0: its ok once the 2 mm move has ended
    assert line == "ok" and _report(p).mpos[0] == pytest.approx(2.0)
    p.write(b"$J=F3000\n")
    assert _lines(p, 1) == ["ok"]
    deadline = time.monotonic() + 5.0
    while (rep := _report(p)).state != "Idle" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert rep.state == "Idle" and list(rep.mpos) == [0.0, 0.0, 0.0]


def test_no_line_runs_while_a_jog_cancel_brakes(grbl_emulator, raw_port) -> None:
    # real firmware: $J=G91X50F600, 0x85, $G -> the reports say Jog while braking and the [GC:...]
    # comes only once it stands (protocol_exec_rt_suspend() loops until the hold ends)
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"$J=G91X50F600\n")
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.5)
    p.write(b"\x85$G\n?")
    first = _lines(p, 1)[0]
    assert first.startswith("<Jog|")                  # braking: the report, not the $G answer
    deadline = time.monotonic() + 5.0                 # braking from 10 mm/s at $120=10 mm/s^2 takes 1 s
    while (line := _lines(p, 1)[0]) == "" and time.monotonic() < deadline:
        pass
    assert line.startswith("[GC:G0") and _lines(p, 1) == ["ok"]
    assert _report(p).state == "Idle"


def test_storing_a_startup_line_that_moves_answers_once_it_has_moved(grbl_emulator, raw_port) -> None:
    # real firmware: $N0=G0X1 runs the line to check it, then settings_store_startup_line() syncs the
    # planner (FORCE_BUFFER_SYNC_DURING_EEPROM_WRITE): its ok comes only at the end of the move
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"$N0=G0X1\n")
    time.sleep(0.1)
    p.write(b"?")
    assert _lines(p, 1)[0].startswith("<Run|")        # the report first: the ok waits for the move
    deadline = time.monotonic() + 5.0
    while (line := _lines(p, 1)[0]) == "" and time.monotonic() < deadline:
        pass
    assert line == "ok"
    rep = _report(p)
    assert rep.state == "Idle" and rep.mpos[0] == pytest.approx(1.0)
    p.write(b"$N\n")
    assert _lines(p, 3) == ["$N0=G0X1", "$N1=", "ok"]


def test_driver_rehomes_after_a_hard_limit_with_check_limits_at_boot(grbl_emulator, grbl_mover) -> None:
    # with $21=1 the reset after ALARM:1 boots with [MSG:Check Limits] (the switch still pressed)
    # before the unlock message, as on the real firmware: the driver's home() still works
    from hardware.errors import DeviceAlarm

    emu = grbl_emulator(rate_mm_s=2000.0, settings={21: 1}, faults="alarm:1@2")
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(1).wait(2.0)
    with pytest.raises(DeviceAlarm) as e:
        m.move_to_candidate(59).wait(2.0)
    assert e.value.code == 1
    m.home().wait(2.0)
    assert "[MSG:Check Limits]" in m.messages
    assert m.move_to_candidate(2).wait(2.0) == pytest.approx((100.0, 0.0), abs=1e-3)

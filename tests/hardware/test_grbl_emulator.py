"""The Grbl emulator against Grbl 1.1's documented answers, over a real pty with pyserial.

Expected exchanges written from gnea/grbl doc/markdown/interface.md,
commands.md, settings.md, doc/csv/error_codes_en_US.csv and
alarm_codes_en_US.csv, and the firmware's answers in STACK_NOTES.md.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from hardware.grbl_codes import FIRMWARE_SETTINGS
from hardware.grbl_emulator import BANNER, CRITICAL_MSG, UNLOCK_MSG, GrblEmulator
from hardware.grbl_report import parse_report


def _lines(port, n: int) -> list[str]:
    return [port.readline().decode().strip() for _ in range(n)]


def _report(port):
    port.write(b"?")
    rep = parse_report(_lines(port, 1)[0])
    assert rep is not None
    return rep


def _open(raw_port, emu, n_boot: int = 3):
    p = raw_port(emu.port)
    assert _lines(p, n_boot)[1] == BANNER
    return p


def _slow_move(grbl_emulator, raw_port, line: bytes):
    """A firmware-true emulator at 10 mm/s and 50 mm/s^2 that took ``line`` (a rapid) 0.4 s ago: (emu, port)."""
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 50.0})
    p = _open(raw_port, emu, n_boot=2)
    p.write(line)
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.4)
    return emu, p


def test_power_up_errors_unlock_and_idle_reset(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator()
    p = raw_port(emu.port)
    assert _lines(p, 3) == ["", BANNER, UNLOCK_MSG]   # $22=1: starts in Alarm
    p.write(b"G0X1\n")
    assert _lines(p, 1) == ["error:9"]                # G-code lock in alarm
    p.write(b"G999\n$X\n")
    assert _lines(p, 3) == ["error:9", "[MSG:Caution: Unlocked]", "ok"]
    p.write(b"G999\n")
    assert _lines(p, 1) == ["error:20"]
    rep = _report(p)
    assert rep.state == "Idle" and rep.mpos == (0.0, 0.0, 0.0) and rep.wco == (0.0, 0.0, 0.0)
    p.write(b"\x18")                                  # idle reset: blank line and banner only
    assert _lines(p, 2) == ["", BANNER]
    p.write(b"$22=0\n$H\n")
    assert _lines(p, 2) == ["ok", "error:5"]


def test_factory_settings_are_the_34_real_defaults_with_three_decimals(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)   # $22=0: Idle, no unlock message
    p.write(b"$$\n")
    lines = _lines(p, 35)
    assert lines[-1] == "ok" and len(lines[:-1]) == 34 == len(FIRMWARE_SETTINGS)
    for want in ("$0=10", "$11=0.010", "$22=0", "$27=1.000", "$30=1000", "$110=500.000", "$120=10.000",
                 "$130=200.000"):
        assert want in lines


@pytest.mark.parametrize("line, answer", [
    ("$Q", ["error:2"]), ("$130=abc", ["error:2"]), ("$130=-5", ["error:4"]), ("$999=1", ["error:3"]),
    ("$20=1", ["error:10"]),                          # soft limits need homing ($22=0 here)
    ("(just a comment)", ["ok"]), (";comment", ["ok"]), ("G0 X1 (move) ; and a note", ["ok"]),
    ("G1X-5", ["error:22"]), ("G1X-5F100", ["ok"]), ("G0G1X1", ["error:24"]), ("G20G21", ["error:21"]),
    ("G4", ["error:28"]),
    ("X" + "1" * 85, ["error:11"]), ("M3S100", ["ok"]), ("M5", ["ok"]), ("M7", ["error:20"]),
    ("$J=X1", ["error:22"]), ("$J=X1F100", ["ok"]), ("$SX", ["error:3"]), ("$GX", ["error:3"]),
    ("$", ["[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]", "ok"]),
    ("$I", ["[VER:1.1h.20190830:]", "[OPT:V,15,128]", "ok"]),
    ("$G", ["[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]", "ok"]),
    ("$N", ["$N0=", "$N1=", "ok"]),
])
def test_line_answers(grbl_emulator, raw_port, line, answer) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)
    p.write(line.encode() + b"\n")
    assert _lines(p, len(answer)) == answer


def test_parameters_check_mode_and_work_offsets(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)
    p.write(b"G10L2P1X-290Y-480\n$#\n")
    lines = _lines(p, 13)
    assert lines[0] == "ok" and lines[1] == "[G54:-290.000,-480.000,0.000]" and lines[-1] == "ok"
    assert "[G92:0.000,0.000,0.000]" in lines and "[TLO:0.000]" in lines and lines[-2].startswith("[PRB:")
    rep = _report(p)
    assert rep.wco == (-290.0, -480.0, 0.0)           # a WCO change is reported at once
    p.write(b"$C\nG0X5\n$C\n")
    assert _lines(p, 7) == ["[MSG:Enabled]", "ok", "ok", "[MSG:Disabled]", "ok", "", BANNER]
    assert np.allclose(emu_mpos(p), (0.0, 0.0, 0.0))  # check mode did not move


def emu_mpos(port) -> tuple[float, ...]:
    return _report(port).mpos


def test_homing_reports_home_and_ends_at_the_pull_off(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(homing_s=0.2)
    p = _open(raw_port, emu)
    p.write(b"$H\n")
    time.sleep(0.05)
    rep = _report(p)                                  # a '?' during homing is answered at the cycle's end
    assert rep.state == "Home" and rep.mpos == (-1.0, -1.0, -1.0)
    assert _lines(p, 1) == ["ok"]
    rep = _report(p)
    assert rep.state == "Idle" and rep.mpos == (-1.0, -1.0, -1.0)   # 0 at the switches, $27 pull-off, Z too


def test_wco_every_10_idle_and_30_busy_reports_ov_and_accessories(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True, settings={110: 60.0})   # X at 1 mm/s: a long move
    p = _open(raw_port, emu, n_boot=2)
    idle = [_report(p) for _ in range(21)]
    assert [i for i, r in enumerate(idle) if r.wco is not None] == [0, 10, 20]
    assert [i for i, r in enumerate(idle) if r.overrides is not None] == [1, 11]   # Ov follows WCO by one
    assert idle[1].overrides == (100.0, 100.0, 100.0) and idle[1].accessories == ""
    p.write(b"M8\n")
    assert _lines(p, 1) == ["ok"]
    rep = _report(p)
    assert rep.accessories == "F" and rep.overrides is not None   # an output change is reported at once
    p.write(b"G0X-50\n")
    assert _lines(p, 1) == ["ok"]
    busy = [_report(p) for _ in range(70)]
    assert all(r.state == "Run" for r in busy)
    with_wco = [i for i, r in enumerate(busy) if r.wco is not None]
    assert len(with_wco) >= 2 and set(np.diff(with_wco)) == {30}
    with_ov = [i for i, r in enumerate(busy) if r.overrides is not None]
    assert len(with_ov) >= 3 and set(np.diff(with_ov)) <= {20, 11, 10, 9} and 20 in set(np.diff(with_ov))


def test_motion_speed_acceleration_and_per_axis_rates(grbl_emulator, raw_port) -> None:
    # $110 X 6000 mm/min, $111 Y 600 mm/min, 500 mm/s^2 on both
    emu = grbl_emulator(firmware=True, settings={110: 6000.0, 111: 600.0, 120: 500.0, 121: 500.0})
    p = _open(raw_port, emu, n_boot=2)
    t0 = time.monotonic()
    p.write(b"G0X10\nG4P0\n")
    assert _lines(p, 2) == ["ok", "ok"]
    # 10 mm cannot reach 100 mm/s at 500 mm/s^2: triangle, 2 sqrt(d / a) = 0.283 s
    assert emu.motion_ended_at - t0 == pytest.approx(2 * np.sqrt(10 / 500), abs=0.03)
    p.write(b"G0Y-4\nG0X12Y0\n")
    assert _lines(p, 2) == ["ok", "ok"]
    time.sleep(0.2)
    rep = _report(p)
    assert rep.state == "Run" and rep.feed == 600.0   # the Y rate limit, at cruise (FS is the actual speed)
    # then the diagonal (2, 4) mm: Y at its 10 mm/s limit, so 10 / (4 / sqrt(20)) = 11.18 mm/s = 671 mm/min
    for _ in range(200):
        rep = _report(p)
        if 10.3 < rep.mpos[0] < 11.7:
            break
        time.sleep(0.005)
    assert rep.state == "Run" and rep.feed == 671.0


def test_feed_hold_and_resume(grbl_emulator, raw_port) -> None:
    emu, p = _slow_move(grbl_emulator, raw_port, b"G0X8\n")
    p.write(b"!")
    braking = _report(p)
    assert (braking.state, braking.substate) == ("Hold", 1) and braking.feed > 0     # braking
    time.sleep(0.3)
    held = _report(p)
    assert (held.state, held.substate, held.feed) == ("Hold", 0, 0.0)
    time.sleep(0.1)
    assert _report(p).mpos == held.mpos and 0 < held.mpos[0] < 8
    p.write(b"~")
    assert _report(p).state == "Run"
    p.timeout = 2.0
    p.write(b"G4P0\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos == (8.0, 0.0, 0.0)


def test_light_relay_and_dwell_wait_for_the_planner(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0})
    p = _open(raw_port, emu, n_boot=2)
    p.timeout = 2.0
    p.write(b"G0X5\nM8\n")
    assert _lines(p, 1) == ["ok"]
    assert not emu.light
    assert _lines(p, 1) == ["ok"]                     # M8's ok only once the move is over
    assert emu.light and emu.motion_ended_at is not None
    assert time.monotonic() - emu.motion_ended_at < 0.05


def test_soft_limit_is_alarm_2_critical_until_reset(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(alarm_delay_s=0.1)            # the rig's settings: $20=1, $130=300
    p = _open(raw_port, emu)
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ok"]
    t0 = time.monotonic()
    p.write(b"G0X5\n")                                # machine X=+5: beyond the switches
    assert _lines(p, 1) == ["ALARM:2"]
    assert _lines(p, 1) == [CRITICAL_MSG] and time.monotonic() - t0 >= 0.1
    p.write(b"?$X\nG0X-5\n")                           # ignored: no report, no answer
    p.timeout = 0.2
    assert p.readline() == b""
    p.write(b"\x18")
    assert _lines(p, 4) == ["ok", "", BANNER, UNLOCK_MSG]   # the pending line's ok, then the boot into Alarm
    rep = _report(p)
    assert rep.state == "Alarm" and rep.mpos == (-1.0, -1.0, -1.0)   # position retained


def test_failed_homing_stray_ok_and_self_reset(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(alarm_delay_s=0.1, faults="alarm:9@1,alarm:8@2")
    p = _open(raw_port, emu)
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ALARM:9"]
    t0 = time.monotonic()
    assert _lines(p, 4) == ["ok", "", BANNER, UNLOCK_MSG]
    assert time.monotonic() - t0 >= 0.09              # the stray ok comes after the firmware's pause
    p.write(b"$H\n")
    assert _lines(p, 5) == ["ALARM:8", "ok", "", BANNER, UNLOCK_MSG]
    assert _report(p).pins == "Z"                     # Z's switch (Z homes first) still pressed
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ok"]


def test_reset_during_homing_and_during_motion(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(rate_mm_s=200.0, homing_s=0.3, alarm_delay_s=0.1, boot_s=0.02)
    p = _open(raw_port, emu)
    p.write(b"$H\n")
    time.sleep(0.05)
    p.write(b"\x18")
    assert _lines(p, 5) == ["ALARM:6", "ok", "", BANNER, UNLOCK_MSG]
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ok"]
    p.write(b"G0X-100\n")
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.1)
    rep = _report(p)
    assert rep.state == "Run" and -100.0 < rep.mpos[0] < -1.0
    t0 = time.monotonic()
    p.write(b"\x18")
    assert _lines(p, 1) == ["ALARM:3"]
    assert _lines(p, 3) == ["", BANNER, UNLOCK_MSG]
    assert time.monotonic() - t0 >= 0.1 + 0.02        # the firmware's pause, then the boot
    after = _report(p)
    assert after.state == "Alarm" and -100.0 < after.mpos[0] < rep.mpos[0]   # stopped where it was


def test_default_timings_are_the_firmwares() -> None:
    emu = GrblEmulator()
    try:
        # a reset in motion: $1 before ALARM:3, its 0.5 s pause, the boot (3 ms and $1 again): 0.553 s at $1=25
        # (host build at $1=100: ALARM:3 0.104 s after the reset, the banner 0.608 s after it, r14/lockreset.real)
        assert 2 * emu.settings[1] / 1000 + emu.alarm_delay_s + emu.boot_s == pytest.approx(0.553)
        assert emu.settings[22] == 0 and emu.settings[110] == 500.0 and emu.settings[130] == 200.0
    finally:
        emu.close()

"""The Grbl emulator against Grbl 1.1h's source where the interface documents are silent, over a real pty.

Each expectation names the gnea/grbl function it follows: grbl/serial.c (the 128-byte RX
buffer), grbl/limits.c limits_go_home() (no realtime commands during homing),
grbl/protocol.c (lines suspended while held; the stray ok of a line in flight at a reset;
startup lines after the banner), grbl/system.c system_execute_line() and grbl/settings.c
settings_store_global_setting() (the ``$`` commands).
"""

from __future__ import annotations

import time

import pytest

from hardware.grbl_emulator import BANNER, UNLOCK_MSG
from hardware.grbl_report import parse_report
from tests.hardware.test_grbl_emulator import _lines, _open, _report


def test_no_status_report_during_homing_one_at_its_end(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(homing_s=0.4)
    p = _open(raw_port, emu, n_boot=3)
    t0 = time.monotonic()
    p.write(b"$H\n")
    time.sleep(0.05)
    p.write(b"??")                                   # limits_go_home() runs no realtime command
    p.timeout = 0.2
    assert p.readline() == b""
    p.timeout = 1.0
    report, ok = _lines(p, 2)
    assert time.monotonic() - t0 >= 0.4 and ok == "ok"
    rep = parse_report(report)
    assert rep is not None and rep.state == "Home" and rep.mpos == (-1.0, -1.0, -1.0)   # mc_homing_cycle's check
    p.timeout = 0.2
    assert p.readline() == b""                       # two '?' give one report
    assert _report(p).state == "Idle"


def test_startup_lines_checked_stored_and_run_after_boot_and_homing(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator()                            # $22=1: boots into Alarm
    p = _open(raw_port, emu, n_boot=3)
    p.write(b"$N0=G20\n")
    assert _lines(p, 1) == ["error:8"]               # stored only when Idle
    p.write(b"$X\n$N0=G5\n$N0=g20 (inches)\n$N\n$G\n")
    assert _lines(p, 7) == ["[MSG:Caution: Unlocked]", "ok", "error:20", "ok", "$N0=G20", "$N1=", "ok"]
    assert _lines(p, 2) == ["[GC:G0 G54 G17 G20 G90 G94 M5 M9 T0 F0 S0]", "ok"]   # executed to check it
    p.write(b"\x18")
    assert _lines(p, 3) == ["", BANNER, ">G20:ok"]   # Idle reset: the startup line runs again
    p.write(b"G21\n$H\n")
    assert _lines(p, 3) == ["ok", ">G20:ok", "ok"]   # and after a successful $H, before its ok
    assert emu.modal.inches


def test_rx_buffer_holds_128_bytes_and_drops_the_rest(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(homing_s=0.4, settings={10: 3})   # $10=3: MPos and Bf
    p = _open(raw_port, emu, n_boot=3)
    p.write(b"$X\n")
    assert _lines(p, 2) == ["[MSG:Caution: Unlocked]", "ok"]
    assert _report(p).mpos is not None
    p.write(b"?")
    assert "|Bf:15,128|" in _lines(p, 1)[0]         # all free: 15 planner blocks, 128 RX bytes
    p.write(b"$H\n")
    time.sleep(0.05)
    first = b"G4P0" + b" " * 56 + b"\n"             # 61 bytes each
    p.write(first + first + b"G1X" + b" " * 50 + b"5F100\n")   # 122 + 6 bytes fit, the rest is lost
    p.timeout = 1.0
    assert _lines(p, 3) == ["ok", "ok", "ok"]       # $H, then the two whole lines
    p.timeout = 0.2
    assert p.readline() == b""                       # the third line's end was dropped
    p.write(b"\n")
    assert _lines(p, 1) == ["error:2"]               # what was kept: "G1X" without its number


def test_lines_wait_while_held_and_run_on_cycle_start(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)
    p.write(b"!")
    rep = _report(p)
    assert (rep.state, rep.substate) == ("Hold", 0)  # a hold at rest is complete at once
    p.write(b"G4P0\n$$\n")
    p.timeout = 0.2
    assert p.readline() == b""                       # suspended: nothing is executed, not even '$'
    p.write(b"~")
    p.timeout = 1.0
    lines = _lines(p, 36)
    assert lines[0] == "ok" and lines[1] == "$0=10" and lines[-1] == "ok"
    assert _report(p).state == "Idle"


def test_reset_in_motion_gives_the_waiting_line_its_stray_ok(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True, settings={110: 600.0, 120: 1000.0}, alarm_delay_s=0.05)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-50\nG4P0\n")                        # G4P0 waits for the planner
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.1)
    p.write(b"\x18")
    assert _lines(p, 5) == ["ALARM:3", "ok", "", BANNER, UNLOCK_MSG]


@pytest.mark.parametrize("line, answer", [
    ("$#X", ["error:3"]), ("$HX", ["error:5"]), ("$SLPX", ["error:3"]), ("$RST=X", ["error:3"]),
    ("$0=2", ["error:6"]), ("/G4P0", ["ok"]), ("g4 p0", ["ok"]),
    ("G4P0\r", ["ok"]), ("\r\n", ["ok", "ok"]),
])
def test_system_line_answers(grbl_emulator, raw_port, line, answer) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)
    p.write(line.encode() + (b"" if line.endswith(("\r", "\n")) else b"\n"))
    assert _lines(p, len(answer)) == answer
    p.timeout = 0.1
    assert p.readline() == b""


def test_sleep_restore_build_info_and_setting_rules(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator()                            # the rig: $20=1, $22=1
    p = _open(raw_port, emu, n_boot=3)
    p.write(b"$I=RIG 1\n$I\n$10=1.7\n$22=0\n")     # ($HX: tests/hardware/test_grbl_round10.py)
    assert _lines(p, 6) == ["ok", "[VER:1.1h.20190830:RIG1]", "[OPT:V,15,128]", "ok", "ok", "ok"]
    assert emu.settings[10] == 1.0 and emu.settings[20] == 0.0   # truncated; homing off clears soft limits
    p.write(b"$SLP\n")
    assert _lines(p, 2) == ["ok", "[MSG:Sleeping]"]
    assert _report(p).state == "Sleep"
    p.write(b"G4P0\n")
    p.timeout = 0.2
    assert p.readline() == b""                       # asleep until a reset
    p.timeout = 1.0
    p.write(b"\x18")
    assert _lines(p, 3) == ["", BANNER, UNLOCK_MSG]  # Sleep boots into Alarm
    p.write(b"$RST=$\n")
    assert _lines(p, 5) == ["[MSG:Restoring defaults]", "ok", "", BANNER, UNLOCK_MSG]   # Alarm kept
    assert emu.settings[22] == 0.0 and emu.settings[110] == 500.0

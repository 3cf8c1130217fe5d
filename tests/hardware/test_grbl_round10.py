"""The Grbl emulator against Grbl 1.1h's own code run on the host (round 10).

Each expectation is the real firmware's transcript (gnea/grbl 1.1h compiled for Linux with the
AVR's interrupts, timers, USART, limit switches and EEPROM simulated; docs/hardware.md, "Checked
against the real firmware (round 10)"), quoted in the comment above it.
"""

from __future__ import annotations

import time

import pytest

from hardware.errors import DeviceAlarm, DeviceTimeout
from hardware.grbl_emulator import BANNER, CRITICAL_MSG, UNLOCK_MSG
from tests.hardware.test_grbl_emulator import _lines, _open, _report


def _power_cycle(raw_port, emu, p):
    """Close the port and open it again: the emulator's DTR reset (a power-up)."""
    p.close()
    time.sleep(0.3)                  # the emulator sees the hang-up before the next open
    return raw_port(emu.port)


def test_hx_without_single_axis_homing_leaves_grbl_in_home_until_a_reset(grbl_emulator, raw_port) -> None:
    # real firmware ($22=1, Idle): $HX -> error:3; ? -> <Home|MPos:0.000,...>; G0X1 -> ok (planned, never
    # run); $X -> ok; ? -> <Home|MPos:0.000,...>; 0x18 -> ALARM:6, banner, [MSG:'$H'|'$X' to unlock]
    emu = grbl_emulator(firmware=True, settings={22: 1}, alarm_delay_s=0.05)
    p = _open(raw_port, emu, n_boot=3)
    p.write(b"$X\n")
    assert _lines(p, 2) == ["[MSG:Caution: Unlocked]", "ok"]
    p.write(b"$HX\n")
    assert _lines(p, 1) == ["error:3"]
    assert _report(p).state == "Home"
    p.write(b"G0X1\n$X\n$I=A\n")
    assert _lines(p, 3) == ["ok", "ok", "error:8"]   # $I= wants Idle or Alarm
    time.sleep(0.3)
    rep = _report(p)
    assert rep.state == "Home" and rep.mpos == (0.0, 0.0, 0.0)
    p.write(b"\x18")
    assert _lines(p, 4) == ["ALARM:6", "", BANNER, UNLOCK_MSG]
    rep = _report(p)
    assert rep.state == "Alarm" and rep.mpos == (0.0, 0.0, 0.0)


def test_a_blank_eeprom_hangs_the_first_power_up_then_boots_with_the_defaults(grbl_emulator, raw_port) -> None:
    # real firmware, 1 KiB of 0xFF: nothing at power-up, nor to ?, $$ or 0x18 (settings_init() prints
    # before sei(): the TX buffer fills and never drains); next power-up: banner, >:error:7 twice
    # (settings_restore() put the startup lines' checksums one byte early), $N0= $N1=, [VER:1.1h.20190830:]
    emu = grbl_emulator(firmware=True, blank_eeprom=True)
    p = raw_port(emu.port)
    p.timeout = 0.3
    time.sleep(0.3)                  # after the power-up (the DTR reset)
    p.write(b"?$$\n\x18")
    assert p.read(200) == b""
    p = _power_cycle(raw_port, emu, p)
    p.timeout = 1.0
    assert _lines(p, 4) == ["", BANNER, ">:error:7", ">:error:7"]
    p.write(b"$N\n$I\n")
    assert _lines(p, 6) == ["$N0=", "$N1=", "ok", "[VER:1.1h.20190830:]", "[OPT:V,15,128]", "ok"]
    assert emu.settings[22] == 0.0 and emu.settings[110] == 500.0


def test_an_unreadable_g54_is_error_7_before_the_banner(grbl_emulator, raw_port) -> None:
    # real firmware, the last byte of G54 in EEPROM flipped: error:7, then the blank line and the banner
    # (gc_init() zeroes it: the next reset boots clean); $# lists G54:0.000,0.000,0.000
    emu = grbl_emulator(firmware=True, g54=(-5.0, -6.0, 0.0))
    emu.eeprom_lost.add("G54")
    p = raw_port(emu.port)
    assert _lines(p, 3) == ["error:7", "", BANNER]
    p.write(b"$#\n")
    assert _lines(p, 1) == ["[G54:0.000,0.000,0.000]"]
    p.write(b"\x18")
    assert _lines(p, 13)[-2:] == ["", BANNER]


def test_changing_steps_per_mm_rescales_the_reported_position(grbl_emulator, raw_port) -> None:
    # real firmware, $100=80, homed (MPos -1.000): $100=160 -> MPos:-0.500; G0X-10 -> -10.000;
    # $100=80 -> MPos:-20.000 (sys_position is kept in steps)
    emu = grbl_emulator(firmware=True, settings={22: 1, 100: 80.0, 110: 3000.0, 120: 500.0}, homing_s=0.05)
    p = _open(raw_port, emu, n_boot=3)
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos[0] == -1.0
    p.write(b"$100=160\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos == (-0.5, -1.0, -1.0)
    p.write(b"G0X-10\n")
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.6)
    assert _report(p).mpos[0] == -10.0
    p.write(b"$100=80\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos[0] == -20.0


def test_startup_lines_past_the_second_write_over_the_eeprom(grbl_emulator, raw_port) -> None:
    # real firmware, $I=ABC first: $N2=G21 -> ok and $I shows [VER:1.1h.20190830:] (768 + 81*2 runs over
    # the build info); $N12=G21 -> $N lists error:7 for $N0 (716..796 over its checksum), then $N0= again;
    # $N9=G21 -> nothing seen; $N3=G21 -> ok, and the next power-up is silent (the version byte overwritten)
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"$I=ABC\n$N2=G21\n$I\n")
    assert _lines(p, 5) == ["ok", "ok", "[VER:1.1h.20190830:]", "[OPT:V,15,128]", "ok"]
    p.write(b"$I=ABC\n$N12=G21\n$N\n$N\n")
    assert _lines(p, 8) == ["ok", "ok", "error:7", "$N1=", "ok", "$N0=", "$N1=", "ok"]
    p.write(b"$N9=G21\n$#\n")
    assert _lines(p, 2) == ["ok", "[G54:0.000,0.000,0.000]"]
    _lines(p, 11)
    p.write(b"$N3=G21\n")
    assert _lines(p, 1) == ["ok"]
    p = _power_cycle(raw_port, emu, p)
    p.timeout = 0.3
    time.sleep(0.3)
    p.write(b"?")
    assert p.read(200) == b""
    assert emu.hung


def test_the_door_at_rest_reports_the_outputs_switched_off(grbl_emulator, raw_port) -> None:
    # real firmware, Idle with the light off: 0x84 -> [MSG:Check Door]; ? -> <Door:0|...|Ov:100,100,100>
    # (protocol_exec_rt_suspend() switches spindle and coolant off, each setting report_ovr_counter = 0)
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    for _ in range(2):
        _report(p)                   # the first reports carry WCO, then Ov
    assert _report(p).overrides is None
    p.write(b"\x84")
    assert _lines(p, 1) == ["[MSG:Check Door]"]
    time.sleep(0.1)
    rep = _report(p)
    assert rep.state.startswith("Door") and rep.overrides == (100, 100, 100)


def test_the_driver_on_a_blank_eeprom_says_to_power_cycle_then_connects(grbl_emulator, grbl_mover) -> None:
    # real driver on the real firmware with a blank EEPROM: DeviceTimeout "no GRBL welcome banner" (its
    # soft reset is not heard either); after switching off and on it connects (Idle, the defaults)
    emu = grbl_emulator(firmware=True, blank_eeprom=True)
    with pytest.raises(DeviceTimeout, match="blank EEPROM.*switch it off and on"):
        grbl_mover(emu, banner_timeout=0.3)
    time.sleep(0.3)                  # the port closed: the next open powers it up again
    m = grbl_mover(emu)
    assert m.version == "1.1h" and emu.settings[22] == 0.0


def test_a_reset_in_the_pause_after_alarm_1_is_dropped_and_the_driver_waits_it_out(grbl_emulator, raw_port,
                                                                                    grbl_mover) -> None:
    # real firmware, $21=1, homed: G0X1 runs onto the switch: ALARM:1; 0x18 at once -> only
    # [MSG:Reset to continue] (protocol.c clears EXEC_RESET after the 0.5 s pause); a second 0x18 -> banner,
    # [MSG:Check Limits], the unlock message
    emu = grbl_emulator(settings={21: 1, 20: 0}, alarm_delay_s=0.5)
    p = _open(raw_port, emu)
    p.write(b"$H\nG0X1\n")
    assert _lines(p, 3) == ["ok", "ok", "ALARM:1"]
    p.write(b"\x18")
    p.timeout = 2.0                  # the message ends the 0.5 s pause: the port's 0.5 s missed it under load (CI)
    assert _lines(p, 1) == ["[MSG:Reset to continue]"]
    p.timeout = 0.3
    assert p.readline() == b""
    p.timeout = 1.0
    p.write(b"\x18")
    assert _lines(p, 4) == ["", BANNER, "[MSG:Check Limits]", UNLOCK_MSG]
    p.close()
    time.sleep(0.3)
    # the driver: a hard limit during a move, then home() at once: its reset waits for the message
    emu2 = grbl_emulator(faults="alarm:1@1", alarm_delay_s=0.5)
    m = grbl_mover(emu2)
    m.home().wait(3.0)
    with pytest.raises(DeviceAlarm):
        m.move_to_candidate(1).wait(3.0)
    m.home().wait(5.0)
    assert m.move_to_candidate(2).wait(3.0) is not None


def test_a_stop_in_the_pause_after_alarm_1_is_sent_once_grbl_hears_it(grbl_emulator, grbl_mover) -> None:
    # real firmware: a 0x18 before [MSG:Reset to continue] is dropped (see above), so stop() then would
    # leave the driver waiting for a banner; it sends the reset with the message, and home() works
    _stop_in_the_pause_then_home(grbl_emulator(faults="alarm:1@1", alarm_delay_s=0.5), grbl_mover)


def _stop_in_the_pause_then_home(emu, grbl_mover) -> None:
    """Home, a move that ends in ALARM:1, stop() in the alarm's pause; then home() and a move work."""
    m = grbl_mover(emu)
    m.home().wait(3.0)
    with pytest.raises(DeviceAlarm):
        m.move_to_candidate(1).wait(3.0)
    m.stop()
    m.home().wait(6.0)
    assert m.move_to_candidate(2).wait(3.0) is not None


def test_a_stop_in_the_pause_resets_anyway_when_the_message_is_lost(grbl_emulator, grbl_mover,
                                                                    monkeypatch) -> None:
    # the stop above waits for [MSG:Reset to continue]; that line lost to noise left its 0x18 unsent for
    # ever, and the next home() waited for a banner that never came (DeviceTimeout); it goes after 1 s now
    emu = grbl_emulator(faults="alarm:1@1", alarm_delay_s=0.5)
    real_write = emu.write_line

    def noisy(line, *a, **kw):
        return real_write("[MSG:Res\x07t to continue]" if line == CRITICAL_MSG else line, *a, **kw)
    monkeypatch.setattr(emu, "write_line", noisy)
    _stop_in_the_pause_then_home(emu, grbl_mover)

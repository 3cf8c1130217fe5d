"""Round 15, checked on Grbl 1.1h's own code run on the host (/work/grblsim/r15; docs/hardware.md, "Checked against
the real firmware (round 15)").

Each test quotes the host build's transcript (the real driver by r15/drv15.py on the rig's EEPROM r11/rig11.bin
with one change) and checks the same on the emulator.
"""

from __future__ import annotations

import re
import time

import pytest

from core.errors import Cancelled
from hardware.errors import DeviceAlarm, Disconnected
from hardware.grbl_lockout import stop_message


def _until(cond, timeout: float = 2.0) -> bool:
    """Poll ``cond()`` every 5 ms for at most ``timeout`` s; its last value."""
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.005)
    return bool(cond())


@pytest.mark.parametrize("baud", [None, 115200])
def test_a_stop_at_rest_switches_the_startup_lines_light_off_once_it_has_run(grbl_emulator, grbl_mover, baud) -> None:
    """r15/m8_before.out ($N0=M8, the round-14 driver): after a stop at rest '>M8:ok' left the light on (A:F)
    until the next move.  r15/m8.out: the driver sends M9 once the reset's startup line has run (its ok comes
    after '>M8:ok': Grbl reads no line before system_execute_startup() returns), the stop says so, and the
    next move sends no second M9.  The same on a line paced at 115200 baud."""
    emu = grbl_emulator(baud=baud)
    emu.startup[0] = "M8"
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(1).wait(2.0)
    m.light_on().wait(2.0)
    assert emu.light
    sent = len(emu.lines_received)
    m.stop()
    assert _until(lambda: emu.lines_received[sent:] == ["M9"] and not emu.light)
    assert ">M8:ok" in m.messages
    assert re.search(r"standing still: position kept; the light went off, and the controller's startup line "
                     r"\$N0=M8 switches it on again \(the driver switches it off, M9, once that line has run\)",
                     stop_message(m, m._alarm_count))
    assert _until(lambda: m._light.flood is False and not m._light.by_startup)
    m.move_to_candidate(2).wait(2.0)
    assert "M9" not in emu.lines_received[sent + 1:]
    assert emu.lines_received[-2:] == ["G21G90G54G0X100.000Y0.000", "G4P0"]
    assert not emu.light


def test_a_stop_in_motion_sends_no_m9(grbl_emulator, grbl_mover) -> None:
    """r15/m8.out: a stop in motion is ALARM:3, Grbl runs no startup line in Alarm, so nothing is sent after the
    reset (an M9 would be error:9)."""
    emu = grbl_emulator(rate_mm_s=200.0)
    emu.startup[0] = "M8"
    m = grbl_mover(emu)
    m.home().wait(5.0)
    st = m.move_to_candidate(40)
    assert _until(lambda: emu.state == "Run")
    sent = len(emu.lines_received)
    m.stop()
    with pytest.raises((Cancelled, DeviceAlarm), match="ALARM:3"):
        st.wait(2.0)
    time.sleep(0.2)
    assert emu.state == "Alarm" and not emu.light and "M9" not in emu.lines_received[sent:]


def test_a_connect_after_a_boot_that_ran_the_line_switches_the_light_off(grbl_emulator, grbl_mover) -> None:
    """r15/m8boot_before.out ($22=0, $N0=M8: the boot is not locked, so it runs the line): the light was on
    (A:F) after connect.  r15/m8boot.out: connect sends M9; a reconnect the same."""
    emu = grbl_emulator(settings={22: 0, 20: 0})
    emu.startup[0] = "M8"
    for _ in range(2):                     # connect, then a reconnect (opening the port resets the board)
        m = grbl_mover(emu)
        assert not emu.light and emu.lines_received[-1] == "M9" and m._light.flood is False
        assert ">M8:ok" in m.messages
        m.close()


def _reports(port, seconds: float) -> list[tuple[float, bytes]]:
    """The status reports read from ``port`` for ``seconds`` s, each with its arrival time (time.monotonic)."""
    out, buf, end = [], b"", time.monotonic() + seconds
    while time.monotonic() < end:
        buf += port.read(port.in_waiting or 1)
        while b"\r\n" in buf:
            line, buf = buf.split(b"\r\n", 1)
            if line.startswith(b"<"):
                out.append((time.monotonic(), line))
    return out


@pytest.mark.parametrize("baud, reports", [(None, (1, 1)), (115200, (4, 6))])
def test_a_flood_of_queries_gets_the_reports_the_line_carries(grbl_emulator, raw_port, baud, reports) -> None:
    """r15/flood.real (r14/probe2.py's flood): 100 '?' in one write get 5 reports from Grbl idle (0.309 to 0.325 s):
    the bytes trickle in over 8.7 ms while each report of ~45 bytes drains from the 104-byte TX buffer.  The
    paced emulator: 5 (flood.emu, 0.308 to 0.324 s), unpaced 1 (flood.emu0).  Paced, the reports cannot come
    faster than the line carries them: the last no sooner than all their bytes take at 86.8 us each."""
    emu = grbl_emulator(baud=baud, settings={22: 0})
    port = raw_port(emu.port)
    time.sleep(0.1)
    port.reset_input_buffer()
    t0 = time.monotonic()
    port.write(b"?" * 100)
    got = _reports(port, 0.25)
    assert reports[0] <= len(got) <= reports[1], got
    if baud:     # the first '?' and every byte of the reports (with CR LF) crossed the line
        assert got[-1][0] - t0 >= (1 + sum(len(line) + 2 for _, line in got)) * 10 / baud


def test_at_115200_baud_an_answer_takes_the_time_its_bytes_need(grbl_emulator, raw_port) -> None:
    """A '$$' answer (about 370 bytes) arrives no sooner than its bytes cross the line: 86.8 us each (a lower bound
    that load cannot break); its 'ok' last."""
    emu = grbl_emulator(baud=115200)
    port = raw_port(emu.port)
    time.sleep(0.1)
    port.reset_input_buffer()
    t0 = time.monotonic()
    port.write(b"$$\n")
    buf = b""
    while not buf.endswith(b"ok\r\n") and time.monotonic() - t0 < 2.0:
        buf += port.read(port.in_waiting or 1)
    took = time.monotonic() - t0
    assert buf.endswith(b"ok\r\n") and len(buf) > 300
    assert took >= (len(buf) + 3) * 10 / 115200


def test_the_port_closing_mid_move_is_one_error_naming_the_device_and_a_reconnect_goes_on(grbl_emulator,
                                                                                          grbl_mover) -> None:
    """r15/cycle.out, gone.out (grblsim killed mid-move, started again on the same link, or not): the move and the
    next operation fail at once with Disconnected naming the port; the round-14 words were pyserial's ("device
    reports readiness to read but returned no data (device disconnected or multiple access on port?)"), now
    what happened; a new connection homes and moves (the capture resumes from there, test_acquisition.py)."""
    emu = grbl_emulator(rate_mm_s=200.0)
    m = grbl_mover(emu)
    m.home().wait(5.0)
    st = m.move_to_candidate(40)
    assert _until(lambda: emu.state == "Run")
    t0 = time.monotonic()
    emu.disconnect()
    with pytest.raises(Disconnected, match=rf"light mover on {emu.port}: the serial line closed under the driver \(the "
                       r"device lost power, or its USB cable was pulled\); reconnect the cable"):
        st.wait(2.0)
    assert time.monotonic() - t0 < 1.0                       # no timeout waited out
    with pytest.raises(Disconnected, match="the serial line closed under the driver"):
        m.move_to_candidate(1).wait(1.0)
    m.close()
    emu2 = grbl_emulator(rate_mm_s=200.0)                    # powered again: a new device on the link
    m2 = grbl_mover(emu2)
    m2.home().wait(5.0)
    assert m2.move_to_candidate(1).wait(5.0) == pytest.approx((50.0, 0.0), abs=0.02)

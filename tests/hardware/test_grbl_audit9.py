"""Audit 9: the Grbl emulator and the driver against Grbl 1.1h's source, over a real pty with pyserial.

Each expectation names the source it follows (gnea/grbl 1.1h): ``gcode.c`` gc_execute_line() (step 2 reads
and checks the words one at a time; step 3 checks the block in its order and the unused words last; G17-G19,
G61, G80, G91.1, G93 and G43.1/G49 are supported commands), ``print.c`` printFloat() (half away from zero in
float, no ``-0.000``), ``report.c`` (``$13=1`` inches, ``Pn:`` order), ``system.c`` (``$x=`` takes the
parameter as uint8), ``serial.c``/``system.c`` (the safety door is a pin-change interrupt: closing the door
fires nothing).  Each failed before its fix.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.hardware.test_grbl_emulator import _lines, _open, _report


@pytest.mark.parametrize("line, answer", [
    # gcode.c step 2: commands Grbl 1.1h supports (the emulator answered error:20 or 23)
    ("G18", "ok"), ("G19", "ok"), ("G61", "ok"), ("G80", "ok"), ("G91.1", "ok"), ("G93", "ok"),
    ("G43.1Z1", "ok"), ("G49.5", "ok"),               # G49 clears the offset whatever its fraction
    ("G17G18", "error:21"), ("G93G94", "error:21"),   # a modal group twice, not an unsupported command
    ("G90.1", "error:20"), ("G61.1", "error:20"), ("G43", "error:20"), ("G43.1X1", "error:37"),
    ("G0G49", "error:24"),                            # G43.1/G49 are axis commands
    # step 2 reads word by word: the first bad word decides
    ("G5X", "error:20"), ("G1.5.5", "error:23"), ("T1T256", "error:38"), ("N99999999G5", "error:20"),
    # step 3 in its order, the unused words (36) last
    ("G0X1I1", "error:36"), ("G0X1R2", "error:36"),   # I J K R are words Grbl reads
    ("G1X1P1", "error:22"), ("G92P1", "error:26"), ("G1", "error:22"),
    ("G10L2.9P1X1", "ok"),                            # L is truncated (values.l = int_value)
])
def test_gcode_words_and_commands_as_gcode_c_checks_them(grbl_emulator, raw_port, line, answer) -> None:
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(line.encode() + b"\n")
    assert _lines(p, 1) == [answer]


def _gc(p) -> str:
    p.write(b"$G\n")
    gc, ok = _lines(p, 2)
    assert ok == "ok"
    return gc


def test_modal_states_show_in_g_and_m2_resets_them(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)
    p.write(b"G80G19G93\n")
    assert _lines(p, 1) == ["ok"]
    assert _gc(p) == "[GC:G80 G54 G19 G21 G90 G93 M5 M9 T0 F0 S0]"
    p.write(b"X1\nG10L2P1X1\n")                       # G80 (motion cancel): axis words are error:31, G10's too
    assert _lines(p, 2) == ["error:31", "error:31"]
    p.write(b"G1X1\nG1X0.1F6000\n")                   # G93: every feed motion needs its own F
    assert _lines(p, 2) == ["error:22", "ok"]
    p.write(b"M2\n")                                  # program end: G1 G17 G90 G94 G54 M5 M9
    assert _lines(p, 2) == ["[MSG:Pgm End]", "ok"]
    assert _gc(p) == "[GC:G1 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"


def test_g93_inverse_time_takes_one_over_f_minutes(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1, 110: 60000.0})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G93G1X-10F600\n")                       # 1/600 min = 0.1 s for 10 mm, 6000 mm/min
    assert _lines(p, 1) == ["ok"]
    b = emu.planner.blocks[0]
    assert b.vc == pytest.approx(100.0, rel=0.01)  # mm/s: not 600 mm/min (10 mm/s)


def test_a_tool_length_offset_moves_z_and_shows_in_wco_and_tlo(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G43.1Z-2\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).wco == (0.0, 0.0, -2.0)         # report.c: wco[Z] += tool_length_offset
    p.write(b"$#\n")
    assert "[TLO:-2.000]" in _lines(p, 12)
    p.write(b"G0Z-1\nG4P0\n")                         # work Z -1 is machine Z -3
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).mpos[2] == -3.0
    p.write(b"G49\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).wco == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("text, setting", [("$27=2.0625", "$27=2.063"), ("$11=0.0625", "$11=0.063")])
def test_settings_print_as_printfloat_rounds(grbl_emulator, raw_port, text, setting) -> None:
    p = _open(raw_port, grbl_emulator(firmware=True), n_boot=2)
    p.write(text.encode() + b"\n$$\n")
    assert setting in _lines(p, 36)                   # print.c: + 0.5 and truncate (Python's round: 2.062)


def test_positions_print_as_printfloat_rounds_and_never_minus_zero(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1, 100: 80.0})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-0.0625\nG4P0\n")                    # 5 steps at 80 steps/mm
    assert _lines(p, 2) == ["ok", "ok"]
    p.write(b"?")
    assert _lines(p, 1)[0].startswith("<Idle|MPos:-0.063,0.000,0.000|")
    p.write(b"G10L2P2X-0\nG55\n$#\n")                 # read_float("-0") is -0.0: printed 0.000
    lines = _lines(p, 14)
    assert "[G55:0.000,0.000,0.000]" in lines


def test_report_inches_with_13(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G10L2P1X-25.4\nG0X0\nG4P0\n$13=1\n")
    assert _lines(p, 4) == ["ok"] * 4
    p.write(b"?")                                     # $13=1: system_flag_wco_change(), inches with 4 decimals
    assert _lines(p, 1)[0].startswith("<Idle|MPos:-1.0000,0.0000,0.0000|FS:0.0,0|WCO:-1.0000,0.0000,0.0000")
    p.write(b"$#\n")
    assert _lines(p, 12)[0] == "[G54:-1.0000,0.0000,0.0000]"


def test_a_setting_number_is_taken_as_uint8(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(firmware=True)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"$10.7=2\n")                             # system.c: settings_store_global_setting((uint8_t)10.7)
    assert _lines(p, 1) == ["ok"]
    assert emu.settings[10] == 2.0


def test_closing_the_safety_door_fires_nothing(grbl_emulator, raw_port) -> None:
    """system.c's pin-change ISR acts only on pins that read triggered: opening the door sets
    EXEC_SAFETY_DOOR, closing it does nothing (the suspend loop sees it closed: Door:0)."""
    emu = grbl_emulator(settings={22: 0})
    p = _open(raw_port, emu, n_boot=2)
    emu.open_door()
    assert _lines(p, 1) == ["[MSG:Check Door]"]
    emu.close_door()
    p.write(b"?")
    assert _lines(p, 1)[0].startswith("<Door:0|")     # before: a second [MSG:Check Door] came first
    p.write(b"~")
    p.write(b"G4P0\n")
    assert _lines(p, 1) == ["ok"]                     # resumed: the line runs


def test_pins_in_report_c_order(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0})
    p = _open(raw_port, emu, n_boot=2)
    emu.forced_pins = "HRX"
    assert _report(p).pins == "XRH"                   # report.c: P, X Y Z, D, R, H, S


def test_the_driver_homes_with_a_g80_startup_line(grbl_emulator, grbl_mover) -> None:
    """A stored ``$N0=G80`` (motion cancel, common in program headers) runs after ``$H``: in G80 every block
    with axis words is error:31 (gcode.c step 3 [20.]), G10 L2's too.  Before: home() failed with
    'GRBL refused 'G10L2P1X-290.000Y-480.000' with error:31'; the emulator could not even store the line
    (error:20)."""
    emu = grbl_emulator()
    emu.startup[0] = "G80"
    m = grbl_mover(emu)
    m.home().wait(5.0)
    assert ">G80:ok" in m.messages
    assert m.move_to_candidate(2).wait(5.0) == m.rig.mover_xy(2)


def test_the_driver_sets_its_origin_by_hand_in_g80(grbl_emulator, grbl_mover) -> None:
    """Without homing the startup lines run at boot: G80 left G10 L20 (set_origin_here) error:31 before."""
    emu = grbl_emulator(settings={22: 0, 20: 0})
    emu.startup[0] = "G80"
    m = grbl_mover(emu)
    m.set_origin_here(10.0, 20.0).wait(5.0)
    assert np.allclose(m.position(), (10.0, 20.0), atol=1e-3)

"""G28/G30 (go to a stored position, via an intermediate point) and G28.1/G30.1 (store it), the emulator
against Grbl 1.1h over a real pty.

From gnea/grbl ``doc/markdown/commands.md`` (``$#``: [G28:...] [G30:...] in machine coordinates, kept in
EEPROM), ``gcode.c`` (G28/G30 are non-modal axis commands: with axis words a rapid to that point in the work
frame, then the stored position on those axes only; without, every axis; G28.1/G30.1 store the parser's
position) and ``system.c`` (``$Nx=`` executes the line to check it).  Before: every one was ``error:20``.
"""

from __future__ import annotations

import time

import numpy as np

from hardware.grbl_emulator import BANNER
from tests.hardware.test_grbl_emulator import _lines, _open, _report


def _idle(p, timeout: float = 5.0) -> tuple[float, np.ndarray]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        r = _report(p)
        if r.state == "Idle":
            return time.monotonic() - t0, np.array(r.mpos)
        time.sleep(0.005)
    raise AssertionError("no Idle")


def _params(p) -> dict[str, str]:
    p.write(b"$#\n")
    lines = _lines(p, 12)
    assert lines[-1] == "ok"
    return {ln[1:].split(":", 1)[0]: ln[1:-1].split(":", 1)[1] for ln in lines[:-1]}


def test_g28_1_stores_and_g28_returns_there(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-10Y-20\nG28.1\n")
    assert _lines(p, 2) == ["ok", "ok"]               # G28.1 waits for the planner (an EEPROM write)
    assert _params(p)["G28"] == "-10.000,-20.000,0.000"
    p.write(b"G0X-50Y-5\nG28\n")
    assert _lines(p, 2) == ["ok", "ok"]
    assert np.allclose(_idle(p)[1], (-10, -20, 0))
    p.write(b"G0X0Y0\nG30.1\nG0X-40Y-40\nG30\n")      # G30: its own slot
    assert _lines(p, 4) == ["ok"] * 4
    assert np.allclose(_idle(p)[1], (0, 0, 0)) and _params(p)["G30"] == "0.000,0.000,0.000"
    p.write(b"\x18")
    assert _lines(p, 2)[1].startswith("Grbl 1.1h")
    assert _params(p)["G28"] == "-10.000,-20.000,0.000"  # EEPROM: kept by a reset
    p.write(b"$RST=#\n")
    assert _lines(p, 2) == ["[MSG:Restoring defaults]", "ok"]
    _lines(p, 2)
    assert _params(p)["G28"] == "0.000,0.000,0.000"


def test_g28_with_axis_words_goes_via_that_point_on_those_axes_only(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1}, rate_mm_s=1000.0)
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-10Y-20\nG28.1\nG0X0Y0\n")
    assert _lines(p, 3) == ["ok"] * 3
    _idle(p)
    p.write(b"G28X-100\n")                             # X only: 0 -> -100 -> -10, Y stays at 0
    assert _lines(p, 1) == ["ok"]
    took, pos = _idle(p)
    assert np.allclose(pos, (-10, 0, 0)) and took > 0.15   # 190 mm at 1 m/s, not 10 mm
    p.write(b"G91G28Y-5\nG90\n")                       # the intermediate point obeys G91
    assert _lines(p, 2) == ["ok", "ok"]
    assert np.allclose(_idle(p)[1], (-10, -20, 0))


def test_g28_errors_as_gcode_c(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(settings={22: 0}), n_boot=2)
    for line, code in ((b"G0G28\n", 24), (b"G28G1\n", 24), (b"G28.2\n", 20), (b"G28P1\n", 36),
                       (b"G28G53\n", 21), (b"G30.5\n", 20)):
        p.write(line)
        assert _lines(p, 1) == [f"error:{code}"], line


def test_a_startup_line_holding_g28_runs_it_when_stored_and_at_each_boot(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-30Y-30\nG28.1\nG0X0Y0\n")
    assert _lines(p, 3) == ["ok"] * 3
    _idle(p)
    p.write(b"$N0=G28\n")                              # executed to check it: it moves
    assert _lines(p, 1) == ["ok"]
    assert np.allclose(_idle(p)[1], (-30, -30, 0))
    p.write(b"G0X0Y0\n")
    assert _lines(p, 1) == ["ok"]
    _idle(p)
    p.write(b"\x18")
    assert _lines(p, 3)[1:] == [BANNER, ">G28:ok"]
    assert np.allclose(_idle(p)[1], (-30, -30, 0))


def test_check_mode_parses_g28_without_moving(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0, 10: 1})
    p = _open(raw_port, emu, n_boot=2)
    p.write(b"G0X-5\nG28.1\n")
    assert _lines(p, 2) == ["ok", "ok"]
    _idle(p)
    p.write(b"$C\n")
    assert _lines(p, 2) == ["[MSG:Enabled]", "ok"]
    p.write(b"G0X0\nG28\n")
    assert _lines(p, 2) == ["ok", "ok"]
    assert _report(p).state == "Check" and np.allclose(emu.mpos, (-5, 0, 0))


def test_the_driver_homes_and_connects_with_a_g28_startup_line(grbl_emulator, grbl_mover) -> None:
    """A stored ``$N0=G28`` runs after ``$H`` (before its ok) and at every boot without homing: the light moves,
    and ``$#``/``$$`` are error:8 meanwhile.  Before: home() and connect failed with error:8."""
    emu = grbl_emulator(rate_mm_s=300.0)
    emu.coords[6] = np.array([-100.0, -100.0, -1.0])
    emu.startup[0] = "G28"
    m = grbl_mover(emu)
    m.home().wait(5.0)
    assert ">G28:ok" in m.messages and np.allclose(emu.mpos, (-100, -100, -1))
    assert m.move_to_candidate(3).wait(5.0) == m.rig.mover_xy(3)
    emu2 = grbl_emulator(rate_mm_s=300.0, settings={22: 0, 20: 0})
    emu2.coords[6] = np.array([-100.0, -100.0, 0.0])
    emu2.startup[0] = "G28"
    m2 = grbl_mover(emu2)                          # the boot's G28 runs while the driver connects
    assert ">G28:ok" in m2.messages and np.allclose(emu2.mpos, (-100, -100, 0))

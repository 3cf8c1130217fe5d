"""What rounds 12 and 13 left, settled on Grbl 1.1h's own code run on the host (round 14).

Each test quotes the host build's transcript (gnea/grbl 1.1h built for Linux, /work/grblsim; the real driver in
/work/grblsim/r14/*.out, made by r14/drv14.py with the rig's EEPROM r11/rig11.bin and one change, or the bytes
of r14/lines14.py; docs/hardware.md, "Checked against the real firmware (round 14)") and checks the same on
the emulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.errors import Cancelled
from core.progress import run
from hardware.acquisition import acquire
from hardware.errors import OutsideTravel, SettingsMismatch
from hardware.grbl_light import startup_light
from hardware.sim_devices import SimMover, SimScanner
from tests.hardware.test_grbl_emulator import _lines

#: $130=200 with the rig's offset X -290: machine X = work X - 290 must be >= -200, so columns X 0 and 50 are out
SHORT_X = frozenset(i for i in range(60) if i % 6 in (0, 1))


def test_a_controller_that_reaches_part_of_the_grid_connects_and_leaves_the_rest_out(grbl_emulator,
                                                                                     grbl_mover) -> None:
    """r14/short.out ($130=200): connect refused the controller (r13/short.out, 'candidate 0 ... needs machine
    X=-290.000'); now it connects, one warning names the 20 candidates outside and the setting that reaches
    them, a move to one is refused before anything is sent, candidate 59 arrives."""
    emu = grbl_emulator(settings={130: 200})
    m = grbl_mover(emu)
    assert m.unreachable == SHORT_X
    (warning,) = m.warnings
    assert ("20 of 60 candidates lie outside the controller's travel and are left out" in warning
            and "0-1, 6-7, 12-13" in warning and "set $130=290.000 or more" in warning)
    m.home().wait(2.0)
    sent = len(emu.lines_received)
    with pytest.raises(OutsideTravel, match=r"candidate 0 at \(0, 0\) mm is outside the controller's travel"):
        m.move_to_candidate(0).wait(2.0)
    assert len(emu.lines_received) == sent                  # nothing was sent
    assert m.move_to_candidate(59).wait(2.0) == pytest.approx((250.0, 450.0), abs=0.02)


def test_a_controller_that_reaches_no_candidate_is_still_refused(grbl_emulator, grbl_mover) -> None:
    """$130=20: every candidate needs machine X <= -40 (the rig's offset -290): nothing could be captured."""
    with pytest.raises(SettingsMismatch, match=r"\$130 \(X max travel, mm\) = 20.000 is too short.*candidate 0 "
                       r"at X=0 mm needs machine X=-290.000 mm.*set \$130=290.000 or more") as e:
        grbl_mover(grbl_emulator(settings={130: 20}))
    assert e.value.setting == 130


def test_a_capture_naming_an_unreachable_light_is_refused_before_anything_moves(tmp_path, source, grbl_emulator,
                                                                               grbl_mover) -> None:
    """A capture that asks for a candidate outside the travel fails naming it before homing (r14/short.out's
    controller); the scanner is not asked for anything either."""
    emu = grbl_emulator(settings={130: 200})
    m = grbl_mover(emu, rig=source.rig)
    sc = SimScanner(source)
    try:
        with pytest.raises(OutsideTravel, match=r"light 6 \(of lights 6, 13 to capture\) is outside the "
                           r"controller's travel.*nothing moved"):
            run(acquire(tmp_path / "s", sc, m, source.rig, lights=[3, 6, 13]))
    finally:
        sc.close()
    assert "$H" not in emu.lines_received and not (tmp_path / "s" / "range.exr").exists()


def test_the_selection_of_a_capture_leaves_the_unreachable_lights_out(tmp_path, source) -> None:
    """lights='auto': the selection runs without the candidates the mover cannot reach (the path of the
    window's lights excluded by hand, Measurability.without) and records them in selection.json's 'excluded'."""
    sc, mv = SimScanner(source), SimMover(source.rig)
    try:
        full = run(acquire(tmp_path / "all", sc, mv, source.rig, lights="auto")).selection()["lights"]
        mv.unreachable = frozenset(full[:2])
        got = run(acquire(tmp_path / "part", sc, mv, source.rig, lights="auto")).selection()
    finally:
        sc.close()
        mv.close()
    assert got["excluded"] == sorted(full[:2])
    assert got["lights"] and not set(got["lights"]) & set(full[:2])


def test_without_the_mover_block_the_travel_follows_the_g54_homing_leaves(grbl_emulator, grbl_mover,
                                                                           rig) -> None:
    """r14/nomover.out: a rig without the 'mover' block, G54 -290,-480 at connect, $N0=G10L2P1X-100Y-100 (run
    after $H): the travel stayed connect's (X [-10, 290]), so candidate 59 went out as G0 and came back ALARM:2,
    and move_to_xy(-150, 0), inside the new travel, was refused.  Now the travel and the candidates outside it
    follow the G54 after homing (r14/nomover_fixed.out: X [-200, 100], 59 refused, -150 reached)."""
    emu = grbl_emulator(g54=(-290.0, -480.0, 0.0))
    emu.startup[0] = "G10L2P1X-100Y-100"
    bare = rig.with_width(rig.width)
    bare.extra.pop("mover")
    m = grbl_mover(emu, rig=bare)
    assert m.travel == ((-10.0, -20.0), (290.0, 480.0)) and not m.unreachable
    m.home().wait(2.0)
    assert m.travel == ((-200.0, -400.0), (100.0, 100.0))
    assert 59 in m.unreachable and 0 not in m.unreachable
    assert any("51 of 60 candidates lie outside" in w and "beyond the switches" in w for w in m.warnings)
    with pytest.raises(OutsideTravel, match="candidate 59"):
        m.move_to_candidate(59).wait(2.0)
    assert m.move_to_xy(-150.0, 0.0).wait(2.0) == pytest.approx((-150.0, 0.0), abs=0.02)
    assert np.allclose(emu.mpos[:2], (-250.0, -100.0), atol=0.02)


def test_a_startup_line_that_switches_the_light_on_is_undone_before_moves(grbl_emulator, grbl_mover) -> None:
    """r14/m8.out ($N0=M8): Grbl runs the line after $H and after a stop at rest ('>M8:ok'), so the light was on
    through the range scan and the moves after homing (the driver's reports said so, A:F), and the stop said
    'the light is off'.  r14/m8_fixed.out: connect warns naming the line, homing and the first move after a
    reset switch it off (M9), the stop says it comes on again."""
    emu = grbl_emulator()
    emu.startup[0] = "M8"
    m = grbl_mover(emu)
    (warning,) = m.warnings
    assert "startup line $N0=M8 switches the light on" in warning and "clear it ($N0=)" in warning
    m.home().wait(2.0)
    assert not emu.light and m._light.flood is False
    m.move_to_candidate(1).wait(2.0)
    m.stop()                                  # at rest: Grbl stays Idle and runs $N0=M8 again
    time.sleep(0.3)
    with pytest.raises(Cancelled, match=r"position kept; the light went off, and the controller's startup line "
                       r"\$N0=M8 switches it on again"):
        m._query()                            # as r14/drv14.py asked: the stop's message, after the banner
    deadline = time.monotonic() + 2.0
    while not emu.light and time.monotonic() < deadline:
        time.sleep(0.01)
    assert emu.light                          # '>M8:ok'
    m.move_to_candidate(2).wait(2.0)
    assert not emu.light and emu.lines_received[-3:-1] == ["M9", "G21G90G54G0X100.000Y0.000"]


@pytest.mark.parametrize("lines, on", [(["M8", "M9"], ""), (["G4P0", "M8"], "$N1=M8"), (["M08", ""], "$N0=M08"),
                                       (["M89", ""], ""), (["G0X1M8.0", ""], "$N0=G0X1M8.0")])
def test_which_startup_line_leaves_the_light_on(lines, on) -> None:
    """The last coolant word of the stored lines wins (r14/m8m9.out: $N0=M8 then $N1=M9 leave it off)."""
    assert startup_light([f"$N{i}={t}" for i, t in enumerate(lines)]) == on


def test_m7_cannot_be_stored_without_enable_m7(grbl_emulator, raw_port) -> None:
    """r14/m7.out: the host build (default config.h, ENABLE_M7 off) answers $N0=M7 with error:20."""
    p = raw_port(grbl_emulator(settings={22: 0}).port)
    p.timeout = 2.0
    _lines(p, 2)
    p.write(b"$N0=M7\n")
    assert _lines(p, 1) == ["error:20"]

"""The Grbl emulator's arcs, probing and planner against Grbl 1.1h's own code run on the host (round 12).

Each expectation is the real firmware's transcript (gnea/grbl 1.1h built for Linux, /work/grblsim; the
transcripts in /work/grblsim/r12/; docs/hardware.md, "Checked against the real firmware (round 12)"),
quoted in the comment above it.  The real runs: $100-$102=80, $110-$112=3000, $120-$122=500, $11=0.010,
$12=0.002, $6=0, machine at 0,0,0 after $X.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hardware import grbl_gcode as gc
from hardware.grbl_arcs import arc_segments, check_arc
from hardware.grbl_emulator import BANNER, UNLOCK_MSG
from hardware.grbl_motion import Block, Planner
from hardware.grbl_planner import SOME_LARGE_VALUE, entry_speeds_sq, junction_speed_sq
from tests.hardware.test_grbl_emulator import _lines, _report

REAL = {10: 1, 11: 0.010, 12: 0.002, 22: 1, 100: 80.0, 101: 80.0, 102: 80.0, 110: 3000.0, 111: 3000.0,
        112: 3000.0, 120: 500.0, 121: 500.0, 122: 500.0}
#: the same, 20 x faster: end positions and answers do not depend on the speeds
QUICK = {**REAL, 110: 60000.0, 111: 60000.0, 112: 60000.0, 120: 20000.0, 121: 20000.0, 122: 20000.0}


def _open(grbl_emulator, raw_port, settings=QUICK, **kw):
    emu = grbl_emulator(firmware=True, settings=settings, start_mm=(100.0, 100.0, 100.0), **kw)
    p = raw_port(emu.port)
    p.timeout = 3.0
    assert _lines(p, 3)[1:] == [BANNER, UNLOCK_MSG]
    assert _say(p, "$X") == ["[MSG:Caution: Unlocked]", "ok"]
    return emu, p


def _say(port, line: str) -> list[str]:
    """Send ``line``; its answer lines up to and including its ``ok`` or ``error:N``."""
    port.write(line.encode() + b"\n")
    out: list[str] = []
    while not out or not (out[-1] == "ok" or out[-1].startswith("error:")):
        got = port.readline().decode().strip()
        assert got, f"no answer to {line!r} after {out}"
        out.append(got)
    return out


def _idle(port, timeout: float = 5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        rep = _report(port)
        if rep.state == "Idle":
            return rep
        time.sleep(0.02)
    raise AssertionError("still moving")


# r12/arc_err.txt -> arc_err.real: each line from MPos 0,0,0 (G17 G21 G90), one answer each, in order
ARC_ERRORS = [
    ("G2X10I5", "error:22"), ("G2F100", "error:26"), ("G2Z5I5F100", "error:32"), ("G2X0Y0R5F100", "error:33"),
    ("G2X10R4F100", "error:34"), ("G2X10F100", "error:35"), ("G2X10K5F100", "error:35"),
    ("G2X10I5.6F100", "error:33"), ("G2X10I5.004F100", "error:33"), ("G2X10Y0I5R5F100", "error:36"),
    ("G2X10I5P1F100", "error:36"), ("G19G2X10I5F100", "error:32"), ("G2X10I5F100G0", "error:24"),
    ("G2G53X10I5F100", "error:30"), ("G2X10I5F100G28", "error:24"), ("G3X10J5F100", "error:33"),
    ("G17G2X10R0F100", "error:34"), ("G2X10R0.5F100", "error:34"), ("G38.1Z-5F100", "error:20"),
    ("G38.2F100", "error:26"), ("G38.2X0F100", "error:33"), ("G38.6X1F100", "error:20"),
    ("G38.2X1I1F100", "error:36"), ("$J=G2X10F100", "error:35"), ("$J=G2X10I5F100", "error:16"),
    ("G93G2X10I5", "error:22"), ("G93G38.2X5", "error:22"), ("G91.1G2X10I5F0", "error:22"),
]


def test_arc_and_probe_blocks_fail_with_grbls_codes_in_its_order(grbl_emulator, raw_port) -> None:
    emu, p = _open(grbl_emulator, raw_port)
    assert [_say(p, line)[-1] for line, _ in ARC_ERRORS] == [want for _, want in ARC_ERRORS]
    # real: $G -> [GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0] (no failed block changed the state)
    assert _say(p, "$G")[0] == "[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"
    # real: G2X-1R-0.5F100 -> ok (R = half the chord: a half circle); $G -> [GC:G2 ... F100 S0]
    assert _say(p, "G2X-1R-0.5F100") == ["ok"]
    assert _say(p, "$G")[0] == "[GC:G2 G54 G17 G21 G90 G94 M5 M9 T0 F100 S0]"


# r12/arc_pos.txt, arc_pos2.txt -> .real: the line, then MPos once Idle (the arcs end exactly on their targets)
ARC_ENDS = [
    ("G2X10Y0I5J0F3000", (10.0, 0.0, 0.0)), ("G3X0Y0R5F3000", (0.0, 0.0, 0.0)),
    ("G2X5Y5R-5F3000", (5.0, 5.0, 0.0)), ("G2X0Y0R-5F3000", (0.0, 0.0, 0.0)),
    ("G18G2X0Z0K-2.5F3000", (0.0, 0.0, 0.0)), ("G2X5Z5K5F3000", (5.0, 0.0, 5.0)),
    ("G17G20G2X0.1Y0.1R0.1F100", (2.537, 2.537, 5.0)), ("G21G91G2X-5Y-5Z2I-5F3000", (-2.463, -2.463, 7.0)),
    ("G93G2X10Y0I5F600", (7.538, -2.463, 7.0)), ("G94G3X0Y0Z0I-5F3000", (7.538, -2.463, 7.0)),
]


def test_arcs_end_on_their_targets_in_every_plane_unit_and_distance_mode(grbl_emulator, raw_port) -> None:
    emu, p = _open(grbl_emulator, raw_port)
    for line, mpos in ARC_ENDS:
        assert _say(p, line) == ["ok"], line
        assert _idle(p).mpos == pytest.approx(mpos, abs=1e-6), line
    # real (arc_pos2.real): then $G -> [GC:G3 G54 G17 G21 G91 G94 M5 M9 T0 F3000 S0]
    assert _say(p, "$G")[0] == "[GC:G3 G54 G17 G21 G91 G94 M5 M9 T0 F3000 S0]"


def test_an_arc_is_mc_arcs_chords() -> None:
    # motion_control.c: floor(|travel r / 2| / sqrt(tol (2r - tol))) chords: 157 for a full circle of r 10 at
    # $12=0.002; each end on the circle to the float's precision, the last exactly the target
    start, target = np.zeros(3), np.zeros(3)
    err, arc = check_arc(2, 17, start, target, {0, 1}, {"I": 10.0}, False)
    assert err == 0 and arc is not None
    points, n = arc_segments(start, target, arc, 0.002)
    assert n == len(points) == 157
    radii = [math.hypot(q[0] - 10.0, q[1]) for q in points]
    assert max(abs(r - 10.0) for r in radii) < 2e-5
    assert np.array_equal(points[-1], target.astype(np.float32))
    assert points[0][1] > 0            # clockwise from (0, 0) about (10, 0): up first
    # real (arc_pos2.real): $12=0.5, G2X10Y0I5F100 then ? -> Bf:12 (three chords planned)
    assert arc_segments(start, np.array([10.0, 0.0, 0.0]), check_arc(2, 17, start, np.array([10.0, 0.0, 0.0]),
                                                                      {0, 1}, {"I": 5.0}, False)[1], 0.5)[1] == 3


def test_r_form_picks_the_short_or_long_way_by_rs_sign() -> None:
    # gcode.c: R > 0 the arc under 180 degrees, R < 0 over it; G2 from 0,0 to 5,5 with R5 has its centre at
    # (5, 0), with R-5 at (0, 5)
    start, target = np.zeros(3), np.array([5.0, 5.0, 0.0])
    assert list(check_arc(2, 17, start, target, {0, 1}, {"R": 5.0}, False)[1].offset[:2]) == pytest.approx([5, 0])
    assert list(check_arc(2, 17, start, target, {0, 1}, {"R": -5.0}, False)[1].offset[:2]) == pytest.approx([0, 5])


def test_an_arc_lasts_as_long_as_on_grbl(grbl_emulator, raw_port) -> None:
    # real (arc_time.out): G2X0Y0I2F3000 (63 chords) Idle after 0.395-0.408 s (8.4 s for r 10 without the
    # look-ahead); G1 X10/X20Y1/X30Y0/X40Y1/X50Y0 at F3000 and $11=0.1: 1.143 s
    emu, p = _open(grbl_emulator, raw_port, settings=REAL)
    for lines, real in ((["G2X0Y0I2F3000"], 0.40), (["$11=0.1", "G1X10F3000", "G1X20Y1", "G1X30Y0", "G1X40Y1",
                                                    "G1X50Y0"], 1.143)):
        t0 = time.monotonic()
        for line in lines:
            assert _say(p, line) == ["ok"]
        _idle(p)
        assert emu.motion_ended_at - t0 == pytest.approx(real, rel=0.12)   # the model's end, not the poll's


def test_a_hold_in_an_arc_brakes_along_it_over_several_chords(grbl_emulator, raw_port) -> None:
    # real (arc_hold.out, hold_bf.out): ! 0.4 s into G2X0Y0I10F3000 -> Hold, stopped at MPos 15.413,8.413 (on
    # the circle; the segments prepared run on ~35 ms, then 2.5 mm of braking over ~7 chords of 0.4 mm); ~ -> ok,
    # then Idle at 0,0,0
    emu, p = _open(grbl_emulator, raw_port, settings=REAL)
    p.write(b"G2X0Y0I10F3000\n")
    time.sleep(0.4)
    p.write(b"!")
    time.sleep(0.25)
    rep = _report(p)
    assert rep.state == "Hold" and rep.substate == 0
    assert math.hypot(rep.mpos[0] - 10.0, rep.mpos[1]) == pytest.approx(10.0, abs=0.02)
    assert math.dist(rep.mpos[:2], (15.413, 8.413)) < 0.6
    p.write(b"~")
    assert _lines(p, 1) == ["ok"]
    assert _idle(p).mpos == (0.0, 0.0, 0.0)


def test_junction_speeds_and_passes_as_planner_c() -> None:
    # planner.c: v^2 = a j sin(theta/2) / (1 - sin(theta/2)); a 90 degree corner at 500 mm/s^2, $11=0.01:
    # a along the (1,-1)/sqrt2 change is 500 sqrt2 (both axes at 500): v^2 = 707.1 * 0.01 * 0.7071 / 0.2929
    x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    accels = np.full(3, 500.0)
    assert junction_speed_sq(x, y, accels, 0.01) == pytest.approx(707.107 * 0.01 * 0.70711 / 0.29289, rel=1e-4)
    assert junction_speed_sq(x, -x, accels, 0.01) == 0.0
    assert junction_speed_sq(x, x, accels, 0.01) == SOME_LARGE_VALUE
    # three 1 mm blocks straight on, at most 50 mm/s: entries from rest, capped by braking to 0 at the end
    assert entry_speeds_sq(0.0, [0.0, 2500.0, 2500.0], [1.0] * 3, [500.0] * 3) == [0.0, 1000.0, 1000.0]


def test_a_planner_of_straight_chords_cruises_through_them() -> None:
    # 10 blocks of 1 mm straight on at 50 mm/s, 500 mm/s^2: one trapezoid (0.1 s up, 0.1 s down, 5 mm
    # cruising): 0.3 s in all, as one 10 mm block; each from rest would take 10 x 0.0894 s
    planner = Planner()
    planner.junction = lambda pu, u: junction_speed_sq(pu, u, np.full(3, 500.0), 0.01)
    for i in range(10):
        planner.add(Block(np.array([i, 0, 0.0]), np.array([i + 1.0, 0, 0]), 50.0, 500.0), 0.0)
    t, done = 0.0, None
    while planner.blocks:
        t += 0.001
        done = planner.update(t) or done
    assert done is not None and done[1] == pytest.approx(0.3, abs=1e-6)


def test_g38_2_on_the_unconnected_probe_runs_to_its_target_then_alarm_5(grbl_emulator, raw_port) -> None:
    # real (probe.real): M8, G38.2Z-5F600 -> ALARM:5, [PRB:0.000,0.000,0.000:0], ok;
    # ? -> <Alarm|MPos:0.000,0.000,-5.000|...|A:F> (no reset: the light stays on); $G -> [GC:G38.2 ... M8 ...]
    emu, p = _open(grbl_emulator, raw_port)
    assert _say(p, "M8") == ["ok"]
    assert _say(p, "G38.2Z-5F600") == ["ALARM:5", "[PRB:0.000,0.000,0.000:0]", "ok"]
    rep = _report(p)
    assert (rep.state, rep.mpos, emu.light) == ("Alarm", (0.0, 0.0, -5.0), True)
    assert _say(p, "$G")[0] == "[GC:G38.2 G54 G17 G21 G90 G94 M5 M8 T0 F600 S0]"
    assert _say(p, "G0X0") == ["error:9"]
    # real: $X, G38.3Z-10F600 -> [PRB:0.000,0.000,-10.000:0], ok; Idle at -10; $# ends [PRB:0.000,0.000,-10.000:0]
    _say(p, "$X")
    assert _say(p, "G38.3Z-10F600") == ["[PRB:0.000,0.000,-10.000:0]", "ok"]
    assert _idle(p).mpos == (0.0, 0.0, -10.0)
    assert _say(p, "$#")[-2] == "[PRB:0.000,0.000,-10.000:0]"
    assert _say(p, "$G")[0].startswith("[GC:G38.3 ")


def test_probing_away_finds_the_pin_triggered_alarm_4_and_no_motion(grbl_emulator, raw_port) -> None:
    # real (probe.real): G38.4X5F600 -> ALARM:4, ok; <Alarm|MPos:0.000,0.000,-10.000|...> (nothing moved);
    # G38.5 the same; in check mode G38.2X50F100 -> ok, nothing moves
    emu, p = _open(grbl_emulator, raw_port)
    for line in ("G38.4X5F600", "G38.5Y5F600"):
        assert _say(p, line) == ["ALARM:4", "ok"]
        assert _report(p).mpos == (0.0, 0.0, 0.0)
        _say(p, "$X")
    assert _say(p, "$C") == ["[MSG:Enabled]", "ok"]
    assert _say(p, "G38.2X50F100") == ["ok"]
    assert _report(p).mpos == (0.0, 0.0, 0.0)


def test_a_report_in_alarm_4s_pause_shows_the_probe_pin(grbl_emulator, raw_port) -> None:
    # real (probe_pause.out): G38.4X5F600 at 0.1 s, ? at 0.3 -> ALARM:4 0.101; 0.609 <Alarm|...|Pn:P|...>;
    # ok (the mask stays inverted until the pause's end); with $6=1 every report has Pn:P
    emu, p = _open(grbl_emulator, raw_port, alarm_delay_s=0.3)
    p.write(b"G38.4X5F600\n")
    time.sleep(0.1)
    p.write(b"?")
    got = _lines(p, 3)
    assert got[0] == "ALARM:4" and got[1].startswith("<Alarm") and "|Pn:P" in got[1] and got[2] == "ok"
    assert "P" not in _report(p).pins
    _say(p, "$X")
    assert _say(p, "$6=1") == ["ok"]
    assert _report(p).pins == "P"
    # real: $6=1, G38.2X10F600 -> ALARM:4, ok
    assert _say(p, "G38.2X10F600") == ["ALARM:4", "ok"]


def test_gcode_module_reports_probe_modes_and_takes_arcs() -> None:
    # report.c: motion 140-143 print as G38.2-G38.5
    b = gc.parse("G38.5X1F10", gc.Modal())
    assert b.error == 0 and b.modal.motion == 143 and b.modal.report().startswith("[GC:G38.5 ")
    assert gc.parse("G3X1I0.5F10", gc.Modal()).error == 0


def test_a_dwell_in_a_motion_block_comes_first_then_the_motion(grbl_emulator, raw_port) -> None:
    # real (misc2.real): G4P0.1G2X10I5F3000 -> ok; ? -> MPos:10.000,0.000,0.000 (gcode.c: the dwell is step
    # 11, the motion step 20); the emulator had dropped the block's motion after its dwell
    emu, p = _open(grbl_emulator, raw_port)
    assert _say(p, "G4P0.1G2X10I5F3000") == ["ok"]
    assert _idle(p).mpos == (10.0, 0.0, 0.0)
    assert _say(p, "G1X0F3000G4P0.1") == ["ok"]
    assert _idle(p).mpos == (0.0, 0.0, 0.0)


def test_an_arc_in_a_startup_line_is_stored_after_its_motion_and_runs_at_boot(grbl_emulator, raw_port) -> None:
    # real (misc2.real): $N0=G2X10I5F3000 -> ok (gc_execute_line() plans its 55 chords, the store syncs);
    # $N -> $N0=G2X10I5F3000, $N1=, ok; 0x18 -> banner, >G2X10I5F3000:ok and nothing more.  The emulator
    # answered its ok with the chords still planning, then error:8 to $N, and a stray ok at boot
    emu, p = _open(grbl_emulator, raw_port)
    assert _say(p, "$N0=G2X10I5F3000") == ["ok"]
    assert _report(p).state == "Idle"
    assert _say(p, "$N") == ["$N0=G2X10I5F3000", "$N1=", "ok"]
    assert _say(p, "G0X0") == ["ok"]
    _idle(p)
    p.write(b"\x18")
    assert _lines(p, 3)[1:] == [BANNER, ">G2X10I5F3000:ok"]
    p.timeout = 0.5
    assert _idle(p).mpos == (10.0, 0.0, 0.0)
    assert p.readline() == b""


def test_an_arc_leaving_the_soft_limits_is_alarm_2_where_its_chord_does(grbl_emulator, raw_port) -> None:
    # real (soft_arc.real): $20=1, G0X-1Y-1, G3X-9Y-1I-4J0F3000 (its top at Y3, beyond machine 0) -> ALARM:2,
    # [MSG:Reset to continue]; its 5th chord is outside while the 4 before wait unstarted (Idle: no hold, no
    # motion): after 0x18 MPos:-1.000,-1.000; G3X-17Y-6I-8J0F3000 from -1,-6 (r 8): the 19th chord is outside,
    # the planner full had started the motion: held, then the alarm: MPos:-1.275,-3.900
    emu, p = _open(grbl_emulator, raw_port, settings=REAL)
    assert _say(p, "$20=1") == ["ok"]
    for start, arc, stop in (("G0X-1Y-1", "G3X-9Y-1I-4J0F3000", (-1.0, -1.0)),
                             ("G0X-1Y-6", "G3X-17Y-6I-8J0F3000", (-1.275, -3.900))):
        assert _say(p, start) == ["ok"]
        _idle(p)
        p.write(arc.encode() + b"\n")
        assert _lines(p, 2) == ["ALARM:2", "[MSG:Reset to continue]"]
        p.write(b"\x18")
        assert _lines(p, 4)[2:] == [BANNER, UNLOCK_MSG]
        assert _report(p).mpos[:2] == pytest.approx(stop, abs=0.45)   # the stop's time: to the tick
        assert _say(p, "$X")[-1] == "ok"


def test_fs_is_the_prepared_segments_speed_ahead_of_the_motion(grbl_emulator, raw_port) -> None:
    # real (probe_next.out): G91G38.3X5F600 -> <Run|MPos:4.613,...|FS:0,0> at 0.575 s and still moving
    # (5.000 at 0.652): st_get_realtime_rate() is the speed of the last segment prepared, ~45 ms ahead
    emu, p = _open(grbl_emulator, raw_port, settings=REAL)
    p.write(b"G1X5F600\n")
    assert _lines(p, 1) == ["ok"]
    seen = []
    for _ in range(200):
        rep = _report(p)
        seen.append((rep.state, rep.mpos[0], rep.feed))
        if rep.state == "Idle":
            break
        time.sleep(0.004)
    assert any(state == "Run" and feed == 0.0 and x < 4.8 for state, x, feed in seen), seen
    assert seen[-1] == ("Idle", 5.0, 0.0)


def test_a_startup_line_after_a_long_arc_runs_once_the_arc_is_planned(grbl_emulator, raw_port) -> None:
    # real (startup2.real): $N0=G2X10I5F3000, $N1=G0X0Y5; 0x18 -> banner, >G2X10I5F3000:ok, >G0X0Y5:ok;
    # Idle at 0,5,0 (the G0 after the arc's 55 chords; the emulator had planned it amid them and lost the rest)
    emu, p = _open(grbl_emulator, raw_port)
    assert _say(p, "$N0=G2X10I5F3000") == ["ok"]
    assert _say(p, "$N1=G0X0Y5") == ["ok"]
    _idle(p)
    p.write(b"\x18")
    assert _lines(p, 4)[1:] == [BANNER, ">G2X10I5F3000:ok", ">G0X0Y5:ok"]
    assert _idle(p).mpos == (0.0, 5.0, 0.0)
    assert emu._arc_rest is None

"""The Grbl emulator's homing against Grbl 1.1h's own code run on the host (round 11).

Each expectation is the real firmware's transcript (gnea/grbl 1.1h built for Linux, /work/grblsim;
docs/hardware.md, "Checked against the real firmware (round 11)"), quoted in the comment above it.  The
real runs: $100-$102=80, $110-$112=3000, $120-$122=500, $24=500, $25=3000, $26=250, $27=1, each axis
15.625 mm from its switch (SIM_START 5 at the shim's 250 steps/mm); times from the $H.
"""

from __future__ import annotations

import time

import pytest

from core.errors import Cancelled
from hardware.errors import DeviceError
from hardware.grbl_emulator import BANNER, UNLOCK_MSG, GrblEmulator
from hardware.grbl_setup import homing_time_bound
from tests.hardware.test_grbl_emulator import _lines, _report

FAST = {22: 1, 100: 80.0, 101: 80.0, 102: 80.0, 110: 3000.0, 111: 3000.0, 112: 3000.0,
        120: 500.0, 121: 500.0, 122: 500.0, 24: 500.0, 25: 3000.0}
START = (15.625, 15.625, 15.625)


def _real_time(grbl_emulator, raw_port, **kw):
    """An emulator timed as the firmware (homing_s=None) with the transcripts' settings; its open port."""
    kw.setdefault("start_mm", START)
    emu = grbl_emulator(firmware=True, homing_s=None, settings={**FAST, **kw.pop("settings", {})},
                        alarm_delay_s=0.1, **kw)
    p = raw_port(emu.port)
    p.timeout = 4.0
    assert _lines(p, 3)[1:] == [BANNER, UNLOCK_MSG]
    return emu, p


def test_homing_lasts_as_long_as_grbl_takes_for_its_phases() -> None:
    # real firmware: $H -> ok 3.395 s later (Z: search 15.6 mm, pull-off, locate, pull-off, four 250 ms
    # debounces; then X and Y together the same); MPos:-1.000,-1.000,-1.000
    emu = GrblEmulator(settings=FAST, homing_s=None, start_mm=START)
    try:
        phases, final, outcome = emu._plan(None)
        assert outcome is None and list(final) == [-1.0, -1.0, -1.0]
        assert [(ph.axes, ph.approach) for ph in phases] == [((2,), True), ((2,), False)] * 2 + \
            [((0, 1), True), ((0, 1), False)] * 2
        end = phases[-1].start + phases[-1].moving + 0.25
        assert end == pytest.approx(3.395, abs=0.08)
        assert homing_time_bound(emu.settings) > end
    finally:
        emu.close()


def test_homing_time_bound_covers_grbl_giving_up_at_its_longest() -> None:
    # limits.c: a search over 1.5 x $13x finding nothing is ALARM:9 only at its end; a switch at the far
    # end of the search is found just before it: the whole cycle then lasts longest (debounces included)
    for settings in ({**FAST, 26: 250}, {22: 1, 26: 250, 24: 25.0, 25: 500.0}, {**FAST, 110: 600.0, 130: 20.0}):
        emu = GrblEmulator(settings=settings, homing_s=None, start_mm=(0.0, 0.0, 0.0))
        try:
            far = [1.5 * emu.settings[130 + i] - 0.01 for i in range(3)]
            emu._offset[:] = [-d for d in far]
            phases, _, outcome = emu._plan(None)
            assert outcome is None
            assert homing_time_bound(emu.settings) > phases[-1].start + phases[-1].moving + 0.25
        finally:
            emu.close()


@pytest.mark.parametrize("byte, at, lines, mpos, pins", [
    # real: 0x18 at 0.3 s (Z searching) -> ALARM:6 at once, ok, banner; MPos:0.000,0.000,12.713
    (b"\x18", 0.3, ["ALARM:6"], (0.0, 0.0, (11.5, 13.5)), ""),
    # real: 0x18 at 0.45 s (the debounce after the touch) -> ALARM:8 at 0.614 (the pull-off's start, still
    # on the switch); the prepared pull-off runs on: MPos:0.000,0.000,-0.600, no Pn
    (b"\x18", 0.45, ["ALARM:8"], (0.0, 0.0, (-0.65, -0.55)), ""),
    # real: 0x84 at 0.45 s -> ALARM:8 at 0.618; the door's mc_reset() stops at once: MPos:0.000,0.000,0.000|Pn:Z
    (b"\x84", 0.45, ["ALARM:8"], (0.0, 0.0, 0.0), "Z"),
    # real: 0x18 at 0.8 s (the debounce after the pull-off) -> ALARM:6 at 0.969 (the locate's start), Z 0.338
    (b"\x18", 0.8, ["ALARM:6"], (0.0, 0.0, (0.3, 0.4)), ""),
    # real: 0x84 at 2.0 s (X and Y searching) -> ALARM:7 at once; MPos:13.375,13.375,-1.000
    (b"\x84", 2.0, ["ALARM:7"], ((12.0, 15.0), (12.0, 15.0), -1.0), ""),
    # real: 0x18 at 3.2 s (the last debounce) -> ALARM:6 at 3.364; MPos:-1.000,-1.000,-1.000 (homed, set)
    (b"\x18", 3.2, ["ALARM:6"], (-1.0, -1.0, -1.0), ""),
])
def test_a_reset_or_the_door_in_each_phase_of_homing(grbl_emulator, raw_port, byte, at, lines, mpos, pins) -> None:
    emu, p = _real_time(grbl_emulator, raw_port)
    p.write(b"$H\n")
    t0 = time.monotonic()
    time.sleep(at)
    p.write(byte)
    assert _lines(p, 1) == lines
    assert _lines(p, 4) == ["ok", "", BANNER, UNLOCK_MSG]
    rep = _report(p)
    assert rep.state == "Alarm" and rep.pins == pins
    for got, want in zip(rep.mpos, mpos, strict=True):
        assert (want[0] < got < want[1]) if isinstance(want, tuple) else got == want
    assert time.monotonic() - t0 < 4.0 and not emu.homed


def test_the_door_in_the_last_debounce_leaves_grbl_in_door_2_until_a_reset(grbl_emulator, raw_port) -> None:
    # real: 0x84 at 3.2 s -> [MSG:Check Door] at 3.368, no ok; ? -> <Door:2|MPos:-1.000,-1.000,-1.000|...>;
    # ~ changes nothing; 0x18 -> ok, banner (no unlock message); ? -> <Idle|MPos:-1.000,-1.000,-1.000|...>
    emu, p = _real_time(grbl_emulator, raw_port)
    p.write(b"$H\n")
    time.sleep(3.2)
    p.write(b"\x84")
    assert _lines(p, 1) == ["[MSG:Check Door]"]
    p.write(b"~")
    time.sleep(0.2)
    rep = _report(p)
    assert (rep.state, rep.substate) == ("Door", 2) and rep.mpos == (-1.0, -1.0, -1.0)
    p.write(b"\x18")
    assert _lines(p, 3) == ["ok", "", BANNER]
    rep = _report(p)
    assert rep.state == "Idle" and rep.mpos == (-1.0, -1.0, -1.0)


def test_a_missing_switch_is_alarm_9_at_the_end_of_the_search(grbl_emulator, raw_port) -> None:
    # real, $132=20 and Z 156 mm from its switch: $H -> ALARM:9 0.70 s later (30 mm at 50 mm/s, ramps at
    # 500 mm/s^2), ok, banner; ? -> <Alarm|MPos:0.000,0.000,30.000|...> (Z counted from 0 in the search)
    emu, p = _real_time(grbl_emulator, raw_port, settings={132: 20.0}, start_mm=(15.625, 15.625, 156.25))
    p.write(b"$H\n")
    t0 = time.monotonic()
    assert _lines(p, 1) == ["ALARM:9"]
    assert 0.65 < time.monotonic() - t0 < 0.9
    assert _lines(p, 4) == ["ok", "", BANNER, UNLOCK_MSG]
    rep = _report(p)
    assert rep.mpos == (0.0, 0.0, 30.0) and rep.pins == ""


def test_planned_homing_alarms_fail_in_their_phase_scaled_to_homing_s(grbl_emulator, raw_port) -> None:
    # alarm:9@1: the search counts 1.5 x $132 and finds nothing (ALARM:9, Z = 300 at $132=200); alarm:8@2:
    # Z's first pull-off ends on its switch (Pn:Z, Z = -1 counted from the touch); then homing works
    emu = grbl_emulator(firmware=True, settings=FAST, homing_s=0.2, faults="alarm:9@1,alarm:8@2")
    p = raw_port(emu.port)
    p.timeout = 3.0
    assert _lines(p, 3)[1:] == [BANNER, UNLOCK_MSG]
    p.write(b"$H\n")
    assert _lines(p, 5) == ["ALARM:9", "ok", "", BANNER, UNLOCK_MSG]
    assert _report(p).mpos == (0.0, 0.0, 300.0)
    p.write(b"$H\n")
    assert _lines(p, 5) == ["ALARM:8", "ok", "", BANNER, UNLOCK_MSG]
    rep = _report(p)
    assert rep.mpos == (0.0, 0.0, -1.0) and rep.pins == "Z"
    t0 = time.monotonic()
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ok"]
    assert 0.15 < time.monotonic() - t0 < 0.5           # a successful cycle lasts homing_s
    assert _report(p).mpos == (-1.0, -1.0, -1.0)


def test_a_feed_hold_in_the_stuck_home_of_hx_is_hold_1_for_good(grbl_emulator, raw_port) -> None:
    # real: $X, $HX -> error:3; G0X-5 -> ok; ? -> <Home|MPos:0.000,0.000,0.000|FS:1500,0|...> (the speed at
    # the end of the 5 segments prepared: 25 mm/s after 50 ms at 500 mm/s^2); ! -> <Hold:1|...|FS:1500,0>;
    # ~ nothing; $$ -> error:8; G0X-20 -> ok; 0x18 -> banner, no ALARM, no unlock message; ? -> Idle
    emu, p = _real_time(grbl_emulator, raw_port)
    p.write(b"$X\n$HX\nG0X-5\n")
    assert _lines(p, 4) == ["[MSG:Caution: Unlocked]", "ok", "error:3", "ok"]
    rep = _report(p)
    assert rep.state == "Home" and rep.feed == 1500.0
    p.write(b"!~")
    time.sleep(0.1)
    rep = _report(p)
    assert (rep.state, rep.substate) == ("Hold", 1) and rep.feed == 1500.0 and rep.mpos == (0.0, 0.0, 0.0)
    p.write(b"$$\nG0X-20\n")
    assert _lines(p, 2) == ["error:8", "ok"]
    p.write(b"\x18")
    assert _lines(p, 2) == ["", BANNER]
    rep = _report(p)
    assert rep.state == "Idle" and rep.mpos == (0.0, 0.0, 0.0)


def test_the_driver_stopped_in_the_debounce_after_a_touch_says_homing_was_stopped(grbl_emulator,
                                                                                 grbl_mover) -> None:
    # real: a reset in the debounce after Z's touch is ALARM:8, ok, banner (above); the driver's stop()
    # then ends home() as Cancelled naming the code, and the next home() works
    emu = grbl_emulator(homing_s=None, settings=FAST, start_mm=START, alarm_delay_s=0.1)
    m = grbl_mover(emu)
    st = m.home()
    time.sleep(0.45)
    m.stop()
    with pytest.raises(Cancelled, match=r"homing stopped by soft reset \(ALARM:8\)"):
        st.wait(3.0)
    emu.homing_s = 0.1
    m.home().wait(3.0)
    assert m.homed and emu.mpos.tolist() == [-1.0, -1.0, -1.0]


def test_stored_bytes_over_0x7f_are_printed_back_and_the_driver_takes_them(grbl_emulator, grbl_mover, raw_port,
                                                                           caplog) -> None:
    # real, with an EEPROM holding $N0 "G4P0\xe9" and the build info "R\xe9\x7fZ" (valid checksums): $N ->
    # "$N0=G4P0\xe9"; $I -> "[VER:1.1h.20190830:R\xe9\x7fZ]"; $H -> ">G4P0\xe9:error:1", ok.  (From the serial
    # line Grbl stores no byte over 0x7F: its RX interrupt drops them; DEL it keeps.)  The driver took such
    # lines for noise: the failed startup line went unsaid
    emu = grbl_emulator()
    emu.startup[0], emu.build_info = "G4P0\xe9", "R\xe9\x7fZ"
    p = raw_port(emu.port)
    assert _lines(p, 3)[1:] == [BANNER, UNLOCK_MSG]
    p.write(b"$N\n$I\n")
    got = [p.readline().strip() for _ in range(6)]
    assert got == [b"$N0=G4P0\xe9", b"$N1=", b"ok", b"[VER:1.1h.20190830:R\xe9\x7fZ]", b"[OPT:V,15,128]", b"ok"]
    p.close()
    time.sleep(0.2)
    m = grbl_mover(emu)
    with caplog.at_level("WARNING"):
        m.home().wait(3.0)
    assert m.homed and m.garbage_lines == 0
    assert ">G4P0\xe9:error:1" in m.messages
    assert any(r"startup line failed: >G4P0\xe9:error:1" in r.getMessage() for r in caplog.records)


def test_the_door_as_homing_ends_fails_the_homing_and_frees_the_controller(grbl_emulator, grbl_mover) -> None:
    # real (above): the door in the last debounce leaves Grbl in Door:2 with $H unanswered until a reset.
    # The driver waited out its homing timeout (90 s and more), the mover stuck (seen with grblsim); it
    # now resets the controller at [MSG:Check Door] and fails the homing naming the door
    emu = grbl_emulator(homing_s=None, settings={**FAST, 26: 150}, start_mm=(2.0, 2.0, 2.0), alarm_delay_s=0.1)
    phases, _, _ = emu._plan(None)
    m = grbl_mover(emu, homing_timeout=10.0)
    st = m.home()
    time.sleep(phases[-1].start + phases[-1].moving + 0.07)
    emu.open_door()
    time.sleep(0.03)
    emu.close_door()
    t0 = time.monotonic()
    with pytest.raises(DeviceError, match="safety door opened as homing ended") as e:
        st.wait(5.0)
    assert time.monotonic() - t0 < 2.0 and "close the safety door" in str(e.value) and not m.homed
    emu.homing_s = 0.1
    m.home().wait(3.0)
    assert m.homed


def test_no_pull_off_is_alarm_8_on_the_switch_and_homing_s_0_is_at_once(grbl_emulator, raw_port) -> None:
    # real, $27=0: $H -> ALARM:8 (the empty pull-off ends on the pressed switch), ok, banner;
    # ? -> <Alarm|MPos:0.000,0.000,0.000|FS:0,0|Pn:Z|...>.  (Grbl says it 0.4 s later than the emulator.)
    # homing_s=0 (a scale of nothing) homed at once; $25=0 homes at planner.c's 1 mm/min, not at 0
    emu, p = _real_time(grbl_emulator, raw_port, settings={27: 0.0})
    p.write(b"$H\n")
    assert _lines(p, 5) == ["ALARM:8", "ok", "", BANNER, UNLOCK_MSG]
    rep = _report(p)
    assert rep.mpos == (0.0, 0.0, 0.0) and rep.pins == "Z"
    p.write(b"$27=1\n")
    assert _lines(p, 1) == ["ok"]
    emu.homing_s = 0.0
    p.write(b"$H\n")
    assert _lines(p, 1) == ["ok"]
    assert _report(p).mpos == (-1.0, -1.0, -1.0)
    slow = GrblEmulator(settings={22: 1, 25: 0.0}, homing_s=None)
    try:
        assert slow._plan(None)[0][0].block.vc == pytest.approx(1.0 / 60.0)
    finally:
        slow.close()


def test_homing_the_other_way_mirrors_the_phases(grbl_emulator, raw_port) -> None:
    # real, $23=7 and the switches at the negative end (15.6 mm away): $H -> ok 3.46 s later,
    # MPos:-199.000,-199.000,-199.000 (-$13x + $27); 0x18 0.45 s after $H (the debounce after Z's touch)
    # -> ALARM:8 at 0.62 s, ok, banner; MPos:0.000,0.000,0.600 (the pull-off runs up, +Z)
    emu, p = _real_time(grbl_emulator, raw_port, settings={23: 7})
    p.write(b"$H\n")
    time.sleep(0.45)
    p.write(b"\x18")
    assert _lines(p, 5) == ["ALARM:8", "ok", "", BANNER, UNLOCK_MSG]
    rep = _report(p)
    assert rep.mpos[:2] == (0.0, 0.0) and 0.55 < rep.mpos[2] < 0.65
    phases, final, outcome = emu._plan(None)
    assert outcome is None and list(final) == [-199.0, -199.0, -199.0]


def test_the_prepared_speed_in_hxs_stuck_home_at_the_factory_settings(grbl_emulator, raw_port) -> None:
    # real, factory settings (10 mm/s^2, 250 steps/mm): $22=1, $HX -> error:3; G0X1 -> ok;
    # ? -> <Home|MPos:0.000,0.000,0.000|FS:54,0|...>: five segments prepared, each 10 ms made longer until
    # it covers 1.25 steps (40, 20, 10, 10, 10 ms): 0.9 mm/s after 90 ms
    emu = grbl_emulator(firmware=True)
    p = raw_port(emu.port)
    assert _lines(p, 2)[1] == BANNER
    p.write(b"$22=1\n$HX\nG0X1\n")
    assert _lines(p, 3) == ["ok", "error:3", "ok"]
    rep = _report(p)
    assert rep.state == "Home" and rep.feed == 54.0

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

from core.progress import run
from hardware.acquisition import acquire
from hardware.errors import DeviceAlarm, OutsideTravel, SettingsMismatch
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
    reset switch it off (M9), the stop says it comes on again (round 15: and is switched off once it has run)."""
    emu = grbl_emulator()
    emu.startup[0] = "M8"
    m = grbl_mover(emu)
    (warning,) = m.warnings
    assert "startup line $N0=M8 switches the light on" in warning and "clear it ($N0=)" in warning
    m.home().wait(2.0)
    assert not emu.light and m._light.flood is False
    m.move_to_candidate(1).wait(2.0)
    m.stop()                                  # at rest: Grbl stays Idle and runs $N0=M8 again
    deadline = time.monotonic() + 2.0
    while ">M8:ok" not in m.messages and time.monotonic() < deadline:
        time.sleep(0.01)
    assert ">M8:ok" in m.messages             # and round 15 switches it off at once (test_grbl_round15.py)
    m.move_to_candidate(2).wait(2.0)        # round 15: the M9 went after the reset, none before the move
    assert not emu.light and emu.lines_received[-3:-1] == ["$#", "G21G90G54G0X100.000Y0.000"]
    m._light.by_startup = True                # a startup line the driver did not know of: off before the move
    m.move_to_candidate(1).wait(2.0)
    assert emu.lines_received[-3:-1] == ["M9", "G21G90G54G0X50.000Y0.000"]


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


def _ok_after_motion(p, emu, line: str) -> tuple[float, list[str]]:
    """Send ``line`` and G4P0, poll '?' every 5 ms: (time of G4P0's ok after the modelled motion's end, s, the
    reports from the motion's end to that ok)."""
    p.write(line.encode() + b"\nG4P0\n")
    oks, reports, buf, last = [], [], b"", 0.0
    while len(oks) < 2:
        if time.monotonic() - last > 0.005:
            p.write(b"?")
            last = time.monotonic()
        buf += p.read(p.in_waiting or 1)
        while b"\r\n" in buf:
            ln, buf = buf.split(b"\r\n", 1)
            oks += [time.monotonic()] if ln == b"ok" else []
            reports += [(time.monotonic(), ln.decode())] if ln.startswith(b"<") else []
    end = emu.motion_ended_at
    return oks[1] - end, [r.split("|")[0] + "|" + r.split("|")[1] for t, r in reports if end <= t <= oks[1]]


@pytest.mark.parametrize("idle_ms, lock", [(25, 0.025), (100, 0.100), (255, 0.0), (0, 0.0)])
def test_every_motion_ends_with_the_steppers_idle_lock(grbl_emulator, raw_port, idle_ms, lock) -> None:
    """r14/t_real_g1*.out (G1X10F3000 at 500 mm/s^2, a 0.300 s profile): G4P0's ok came 0.330 s after the line at
    $1=25, 0.403 s at $1=100, 0.313 at $1=255, 0.309 at $1=0, the emulator's at 0.302 whatever $1: stepper.c
    st_go_idle() waits delay_ms($1) in the ISR (not at 255), the main program frozen: no ok, the reports after
    it still Run at the end (0.3288 <Run|MPos:10.000>).  Now the emulator too (its ok 0.325, 0.402, 0.301 s); the
    bound on top of $1 is the host build's 13 ms left at $1=255 (transmission, the last step) and a margin."""
    emu = grbl_emulator(firmware=True, settings={1: idle_ms, 100: 80, 110: 3000, 120: 500}, rate_mm_s=None)
    p = raw_port(emu.port)
    p.timeout = 0.002
    time.sleep(0.1)
    p.read(4096)
    late, reports = _ok_after_motion(p, emu, "G1X10F3000")
    assert lock <= late < lock + 0.025
    if lock:
        assert reports and all(r.startswith("<Run|MPos:10.000,") for r in reports[:-1])


def test_a_reset_in_the_idle_lock_is_alarm_3_and_every_reset_waits_for_it(grbl_emulator, raw_port) -> None:
    """r14/lockreset.real ($1=100): a reset 0.36 s after G1X10F3000 (the motion over at 0.30, the lock until
    0.40) is ALARM:3, printed 104 ms after the reset (mc_reset()'s own st_go_idle() waits $1), the banner 0.6 s
    later, MPos 10 kept; one at 0.5 s (after the lock) is no alarm, its banner 106 ms after it (main()'s
    st_reset(): r14/bootdelay.real, 3 ms + $1).  The emulator booted 50 ms after any reset and said nothing."""
    emu = grbl_emulator(firmware=True, settings={1: 100, 100: 80, 110: 3000, 120: 500}, rate_mm_s=None,
                        alarm_delay_s=0.5, boot_s=0.003)
    p = raw_port(emu.port)
    p.timeout = 2.0
    _lines(p, 2)
    p.write(b"G1X10F3000\n")
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.36)
    t0 = time.monotonic()
    p.write(b"\x18")
    assert _lines(p, 1) == ["ALARM:3"] and 0.09 < time.monotonic() - t0 < 0.15
    assert _lines(p, 3)[1:] == ["Grbl 1.1h ['$' for help]", "[MSG:'$H'|'$X' to unlock]"]
    assert 0.65 < time.monotonic() - t0 < 0.75
    p.write(b"$X\n")
    _lines(p, 2)
    t0 = time.monotonic()
    p.write(b"\x18")
    assert _lines(p, 2)[1] == "Grbl 1.1h ['$' for help]" and 0.1 <= time.monotonic() - t0 < 0.14


@pytest.mark.parametrize("settings, homes", [({3: 3}, False), ({3: 3, 23: 3}, True), ({3: 4}, True)])
def test_direction_invert_sends_homing_the_other_way(grbl_emulator, grbl_mover, settings, homes) -> None:
    """r13/invert.out ($3=3, the switches at the positive end): the motors search away from them, ALARM:9;
    r13/invdir.out ($3=3 and $23=3): Grbl searches negative, the inverted motors reach the positive switches,
    homing ends at MPos -299,-499 (work -9, -19) and the moves work.  The emulator ignored $3 (homed at once in
    the first case, ALARM:9 in the second); now each inverted axis moves the other way.  $3=4 (Z only): the
    Z search goes away from its switch, which ends in ALARM:9 too, so a homed Z says the model holds."""
    fast = {24: 6000.0, 25: 60000.0, **settings}
    if settings == {3: 4}:
        fast[23] = 4                           # Z searches negative: inverted, it reaches its positive switch
    m = grbl_mover(grbl_emulator(settings=fast, homing_s=None, switches_neg=0), homing_timeout=30.0)
    if not homes:
        with pytest.raises(DeviceAlarm, match=r"ALARM:9.*\$3 \(direction invert"):
            m.home().wait(30.0)
        return
    m.home().wait(30.0)
    want = (-9.0, -19.0) if settings.get(23) == 3 else (289.0, 479.0)
    assert m.position() == pytest.approx(want, abs=1e-3)
    assert m.move_to_candidate(0).wait(2.0) == pytest.approx((0.0, 0.0), abs=0.02)


def test_direction_invert_set_at_the_controller_mirrors_the_switches(grbl_emulator, raw_port) -> None:
    """'$3=3' sent to the running controller (as r13/drv13.py's prep did): the next homing searches away."""
    emu = grbl_emulator(settings={24: 6000.0, 25: 60000.0}, homing_s=None, switches_neg=0)
    p = raw_port(emu.port)
    p.timeout = 10.0
    _lines(p, 3)
    p.write(b"$3=3\n$H\n")
    assert _lines(p, 2) == ["ok", "ALARM:9"]


def test_integer_settings_are_one_byte_and_flags_one_bit(grbl_emulator, raw_port) -> None:
    """r14/probe4.real: settings.c takes `uint8_t int_value = trunc(value)` and sets a flag for any value but 0:
    $1=300 lists $1=44, $26=300 44, $3=263 7, $10=257 1, $23=259 3, $4=2 and $21=2 list 1, $22=256 and $13=256
    list 0 (homing off), $0=258 is error:6 (2 us) and $0=259 is 3.  The emulator kept 300, 2, 256, took 258."""
    p = raw_port(grbl_emulator(firmware=True).port)
    p.timeout = 2.0
    _lines(p, 2)
    sent = ["$1=300", "$26=300", "$3=263", "$10=257", "$23=259", "$4=2", "$21=2", "$22=256", "$13=256", "$0=258",
            "$0=259"]
    p.write("".join(f"{s}\n" for s in sent).encode())
    assert _lines(p, len(sent)) == ["ok"] * 9 + ["error:6", "ok"]
    p.write(b"$$\n")
    listed = dict(line.split("=") for line in _lines(p, 35)[:-1])
    assert {k: listed[k] for k in ("$0", "$1", "$3", "$4", "$10", "$13", "$21", "$22", "$23", "$26")} == {
        "$0": "3", "$1": "44", "$3": "7", "$4": "1", "$10": "1", "$13": "0", "$21": "1", "$22": "0", "$23": "3",
        "$26": "44"}


def _stop_and_poll(grbl_emulator, raw_port, line: bytes, stop: bytes, seconds: float) -> list[tuple[float, str]]:
    """``(s from the stop to its answer, report)`` of a "?" every 10 ms for ``seconds`` after ``stop``, sent 0.15 s into
    the motion ``line`` starts ($1=100, X at 80 steps/mm, 3000 mm/min, 500 mm/s^2: the host build's r14 runs)."""
    emu = grbl_emulator(firmware=True, settings={1: 100, 100: 80, 110: 3000, 120: 500}, rate_mm_s=None)
    p = raw_port(emu.port)
    p.timeout = 1.0
    _lines(p, 2)
    p.write(line)
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.15)
    p.write(stop)
    out, t0 = [], time.monotonic()
    while time.monotonic() - t0 < seconds:
        p.write(b"?")
        rep = _lines(p, 1)[0]                 # timed once it came: a silence is the wait for it
        out.append((time.monotonic() - t0, rep))
        time.sleep(0.01)
    return out


def test_a_hold_ends_after_the_idle_lock_too(grbl_emulator, raw_port) -> None:
    """r14/p2_holdend.real ($1=100, ! 0.15 s into G0X20 at 50 mm/s): the braking ends near 0.59 s, no report
    comes until 0.697 s (Hold:1, at rest), then Hold:0: st_go_idle() waits there too.  The emulator said Hold:0
    as the braking ended."""
    states = [(t, rep.split("|")[0]) for t, rep in _stop_and_poll(grbl_emulator, raw_port, b"G0X20\n", b"!", 0.5)]
    # a silence of about $1 (host build: 0.584 -> 0.697 s), the report after it Hold:1, the next Hold:0; only
    # the gap before that last Hold:1 is timed (a loaded machine may stretch any other poll)
    done = [s for _, s in states].index("<Hold:0")
    assert done >= 2 and states[done - 1][1] == "<Hold:1"
    assert 0.08 < states[done - 1][0] - states[done - 2][0] < 0.25
    assert states[-1][1] == "<Hold:0"


def test_without_homing_or_the_mover_block_moves_stay_within_the_candidates(grbl_emulator, grbl_mover,
                                                                             rig) -> None:
    """r14/handnomover.out (no 'mover' block, $20=0, $22=0, the factory G54 0): the travel was G54's at connect,
    X [-300, 0], Y [-500, 0], so after set_origin_here(0, 0) every candidate was refused and (-5, 0) was sent.
    Machine coordinates then start wherever the controller was switched on: the driver now keeps moves within
    the candidates' own box and says so once (handnomover_fixed.out: 59 and 1 reached, (-5, 0) refused)."""
    bare = rig.with_width(rig.width)
    bare.extra.pop("mover")
    m = grbl_mover(grbl_emulator(settings={20: 0, 22: 0}), rig=bare)
    assert m.travel == ((0.0, 0.0), (250.0, 450.0))
    assert any("moves are kept within the candidates' box X [0, 250], Y [0, 450] mm" in w for w in m.warnings)
    m.set_origin_here(0.0, 0.0).wait(2.0)
    assert m.move_to_candidate(59).wait(2.0) == pytest.approx((250.0, 450.0), abs=0.02)
    with pytest.raises(OutsideTravel, match=r"target \(-5, 0\) mm is outside the travel X \[0, 250\]"):
        m.move_to_xy(-5.0, 0.0).wait(2.0)


def test_a_jog_cancel_ends_after_two_idle_locks(grbl_emulator, raw_port) -> None:
    """r14/p2_jogend.real ($1=100, 0x85 0.15 s into $J=G91X20F3000): the braking ends near 0.6 s, then no report
    until 0.702 s (still Jog), none again until 0.806 s (Idle): the ISR's st_go_idle() and the cancel's
    st_reset() each wait $1.  The emulator was Idle as the braking ended (0.607 s)."""
    seen = [(t, *rep.split("|")[:2]) for t, rep in _stop_and_poll(grbl_emulator, raw_port, b"$J=G91X20F3000\n",
                                                                   b"\x85", 0.55)]
    # two silences of about $1 (host build: 0.594 -> 0.702 s, 0.702 -> 0.806 s), the report after the first Jog
    # only the gaps before the last Jog report and the first Idle one are timed (a loaded machine may stretch
    # any other poll)
    idle = [s for _, s, _ in seen].index("<Idle")
    assert idle >= 3 and seen[idle - 1][1] == "<Jog"
    assert all(0.08 < seen[i][0] - seen[i - 1][0] < 0.25 for i in (idle - 1, idle))

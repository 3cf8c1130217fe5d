"""Round 16, checked on Grbl 1.1h's own code run on the host (/work/grblsim/r16; docs/hardware.md, "Checked against
the real firmware (round 16)").

The real driver end to end (r16/sweep.py: connect, home, a capture, stops in motion and at rest, reconnect,
resume) over the settings real machines ship with; each test quotes the host build's transcript and checks the
same on the emulator.
"""

from __future__ import annotations

import time

import pytest

from hardware.errors import DeviceAlarm, DeviceTimeout, SettingsMismatch
from hardware.grbl_lockout import no_reply
from hardware.grbl_progress import HoldWatch, HomingDoor

BANNER = "Grbl 1.1h ['$' for help]"


def _lines(port, until: str, timeout: float = 4.0) -> list[tuple[float, str]]:
    """Lines read from ``port`` with their times (s, monotonic) until one starts with ``until``."""
    out: list[tuple[float, str]] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = port.readline().decode("latin1").strip()
        if line:
            out.append((time.monotonic(), line))
            if line.startswith(until):
                break
    return out


@pytest.mark.parametrize("pull, steps, axis", [(0.0, (250.0, 250.0, 250.0), "X"), (0.001, (250.0, 250.0, 250.0), "X"),
                                               (0.1, (250.0, 250.0, 4.0), "Z")])
def test_a_pull_off_under_a_step_is_refused_at_connect(grbl_emulator, grbl_mover, pull, steps, axis) -> None:
    """r16/pull0.out ($27=0): every homing ended in ALARM:8 (the pull-off leaves the switches pressed), said as
    "check the limit switches and their wiring, $23 ... $3 ... $130-$132 ... and $27"; the capture, the next
    homing, the resume all the same.  r16/pull_small.real: $27=0.001 (a quarter step at 250 steps/mm) too.  Now
    refused at connect, naming $27 and the axis."""
    i = "XYZ".index(axis)
    emu = grbl_emulator(settings={27: pull, 100: steps[0], 101: steps[1], 102: steps[2]})
    with pytest.raises(SettingsMismatch, match=rf"the homing pull-off \$27={pull:.3f} is less than a step on {axis} "
                       rf"\(\${100 + i}={steps[i]:g} steps/mm\): homing leaves the switches pressed and Grbl fails "
                       r"every homing with ALARM:8; set \$27=1\.000 \(mm, Grbl's default\) or more") as e:
        grbl_mover(emu)
    assert e.value.setting == 27


def test_a_pull_off_of_one_step_connects(grbl_emulator, grbl_mover) -> None:
    """Half a step or more moves the axis (planner.c rounds to whole steps): $27=0.004 at 250 steps/mm passes."""
    emu = grbl_emulator(settings={27: 0.004, 100: 250.0, 101: 250.0, 102: 250.0})
    assert grbl_mover(emu).settings[27] == pytest.approx(0.004)


def test_a_reset_in_the_pause_after_a_homing_failure_is_that_failures_reset(grbl_emulator, raw_port) -> None:
    """r16/pull0reset.real ($27=0): ALARM:8, Grbl's ok for $H 0.52 s later and its banner; a 0x18 0.2 s or 0.45 s
    after the alarm changes nothing (the ok still 0.51-0.52 s after it, one banner); 0.6 s after, once the banner is
    out, a second boot.  The emulator had answered the 0x18 with the ok at once."""
    emu = grbl_emulator(settings={27: 0.0}, alarm_delay_s=0.5)
    p = raw_port(emu.port)
    assert [line for _, line in _lines(p, "[MSG")][-1].startswith("[MSG")
    p.write(b"$H\n")
    lines = _lines(p, "ALARM")
    assert lines[-1][1] == "ALARM:8"
    t_alarm = lines[-1][0]
    time.sleep(0.2)
    p.write(b"\x18")
    lines = _lines(p, "[MSG")
    assert [line for _, line in lines] == ["ok", BANNER, "[MSG:'$H'|'$X' to unlock]"]
    assert lines[0][0] - t_alarm > 0.4          # the pause's ok, not one at the reset
    p.timeout = 0.3
    assert p.read(200) == b""                   # no second boot


def test_a_stop_just_after_a_homing_failure_waits_for_no_second_banner(grbl_emulator, grbl_mover) -> None:
    """r16/pull0.out: a stop 0.4 s after ALARM:8 (Grbl's own reset still to come) waited for a banner of its own
    that never came: "no welcome banner within 2.5 s after a reset; check power and cable" 3.1 s later.  Now the
    next operation runs once the one banner is in."""
    emu = grbl_emulator(alarm_delay_s=0.5)
    m = grbl_mover(emu)
    emu.settings[27] = 0.0                  # the switches stay pressed: ALARM:8 (the driver checked $27 at connect)
    with pytest.raises(DeviceAlarm, match="ALARM:8"):
        m.home().wait(5.0)
    m.stop()
    emu.settings[27] = 1.0
    t = time.monotonic()
    m.home().wait(5.0)
    assert m.homed and time.monotonic() - t < 1.4   # the driver's wait for a missing banner: 1.5 s


def test_the_work_offset_restored_after_a_startup_line_in_inches_is_in_millimetres(grbl_emulator, grbl_mover) -> None:
    """r16/n0g20g10.out ($N0=G20G10L20P1X1Y1: inches, and G54 rewritten at every reset at rest): after a stop at rest
    the next move restored the rig's G54 with 'G10L2P1X-290.000Y-480.000' in the startup line's G20, 290 inches:
    "the work offset did not take: '$#' shows G54 X-7366.000 Y-12192.000", and so every move until a homing.
    Now the modes (G21) go first; the move reaches candidate 2."""
    emu = grbl_emulator()
    emu.startup[0] = "G20G10L20P1X1Y1"
    m = grbl_mover(emu)
    m.home().wait(5.0)
    m.move_to_candidate(1).wait(5.0)
    m.stop()
    time.sleep(0.3)
    assert m.move_to_candidate(2).wait(5.0) == pytest.approx((100.0, 0.0), abs=0.01)
    assert list(emu.mpos[:2]) == pytest.approx([-190.0, -480.0], abs=0.01)
    assert list(emu.coords[0][:2]) == pytest.approx([-290.0, -480.0], abs=1e-3)


def test_a_line_held_unanswered_while_idle_is_said_as_such(grbl_emulator, grbl_mover) -> None:
    """r16/n0g91.out (once, not reproduced; the host build under load 10 on 2 cores): the capture's move stood Idle
    short of candidate 3 and its 'G4P0' got no answer for 120 s while every '?' was answered; the driver said
    "no reply to 'G4P0' within 120 s; check power and cable".  Now it says the controller answers reports, Idle,
    where: a controller that keeps a line is no cable fault.  (Here the emulator is made to keep 'G4P0'.)"""
    emu = grbl_emulator()
    m = grbl_mover(emu, move_timeout=0.6)
    m.home().wait(5.0)
    drain = emu._drain

    def keep_g4p0(now: float) -> None:
        emu._pending_lines[:] = [ln for ln in emu._pending_lines if ln.strip() != "G4P0"]
        drain(now)

    emu._drain = keep_g4p0
    with pytest.raises(DeviceTimeout, match=r"no reply to 'G4P0' within 0\.6 s, though the controller answers status "
                       r"reports: Idle at \(50\.000, 0\.000\) mm, standing still, the line unanswered; stop the mover "
                       r"\(a soft reset\), re-home it and resume"):
        m.move_to_candidate(1).wait(5.0)


def test_only_a_fresh_idle_report_makes_an_unanswered_line_a_held_one(grbl_emulator, grbl_mover) -> None:
    """'$H' asks for no reports (Grbl answers none while homing): its timeout keeps the plain words, whatever the
    report from before it said; so does a wait whose newest report is older than two reply timeouts."""
    m = grbl_mover(grbl_emulator())
    m.home().wait(5.0)
    m._query()
    assert m._report.state == "Idle"
    assert str(no_reply(m, "$H", 9.0, HomingDoor(m))).startswith(f"{m.name}: no reply to '$H' within 9 s; check power")
    watch = HoldWatch(m)
    assert "though the controller" not in str(no_reply(m, "G4P0", 9.0, watch))
    watch.seen_at = time.monotonic()
    assert "though the controller answers status reports: Idle at (289.000, 479.000) mm" in str(
        no_reply(m, "G4P0", 9.0, watch))


def test_a_target_on_half_a_step_rounds_as_grbls_float_product(grbl_emulator, grbl_mover) -> None:
    """r16/steps_odd.out ($100=6.35): candidate 2 (work X 100, machine -190) ended at MPos -190.079 on the host
    build: -190 x 6.35 is -1206.5 in float, lround() -1207 steps; the emulator multiplied in double (-1206.49998,
    -1206 steps) and ended at -189.921 (r16/steps_odd.emu).  Both within the driver's half step."""
    emu = grbl_emulator(settings={100: 6.35})
    m = grbl_mover(emu)
    m.home().wait(5.0)
    assert emu.mpos[0] == pytest.approx(-6 / 6.35)           # the pull-off: lround(6.35) = 6 steps (MPos -0.945)
    assert m.move_to_candidate(2).wait(5.0)[0] == pytest.approx(-1207 / 6.35 + 290.0, abs=1e-3)     # 99.921
    assert emu.mpos[0] == pytest.approx(-1207 / 6.35)

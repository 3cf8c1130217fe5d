"""The light switched off at the controller (flood toggle 0xA0, not a door, alarm or reset) is noticed by the
driver's ``light_interruptions()``, at every ``$10`` status mask; the driver's own M8/M9 are not counted.

From gnea/grbl ``report.c`` (``A:`` comes with ``Ov:``; ``report_ovr_counter`` set to 0 by
``coolant_set_state()`` so the change is in the next report, or the one after a ``WCO:`` report) and
``protocol.c`` (0xA0 toggles flood in Idle, Run, Hold).  Before: only doors, alarms and resets counted.
"""

from __future__ import annotations

import time

import pytest

from hardware.grbl_light import OvClock

MASKS = [0, 1, 2, 3]


def _homed(grbl_emulator, grbl_mover, mask: int):
    emu = grbl_emulator(settings={10: mask})
    m = grbl_mover(emu)
    m.home().wait(2.0)
    m.move_to_candidate(3).wait(2.0)
    return emu, m


@pytest.mark.parametrize("mask", MASKS)
def test_own_m8_m9_and_many_reports_do_not_count(grbl_emulator, grbl_mover, mask) -> None:
    emu, m = _homed(grbl_emulator, grbl_mover, mask)
    n = m.light_interruptions()
    for _ in range(3):
        m.light_on().wait(2.0)
        assert emu.light
        for _ in range(25):             # more than a busy and an idle Ov: refresh
            assert m.light_interruptions() == n
        m.light_off().wait(2.0)
        assert not emu.light and m.light_interruptions() == n
    m.move_to_candidate(10).wait(2.0)
    assert m.light_interruptions() == n


@pytest.mark.parametrize("mask", MASKS)
def test_the_flood_toggle_at_the_controller_counts(grbl_emulator, grbl_mover, mask) -> None:
    emu, m = _homed(grbl_emulator, grbl_mover, mask)
    m.light_on().wait(2.0)
    n = m.light_interruptions()
    emu.turn_override(0xA0)             # off from a pendant
    time.sleep(0.05)
    assert not emu.light and m.light_interruptions() == n + 1
    emu.turn_override(0xA0)             # on again: not an interruption
    time.sleep(0.05)
    assert emu.light and m.light_interruptions() == n + 1
    emu.turn_override(0xA0)
    emu.turn_override(0xA0)             # off and on again before any report: A:F, but an Ov: out of turn
    time.sleep(0.05)
    assert emu.light and m.light_interruptions() == n + 2
    m.light_off().wait(2.0)
    assert m.light_interruptions() == n + 2


def test_the_toggle_is_noticed_between_calls_whatever_reports_came_meanwhile(grbl_emulator, grbl_mover) -> None:
    emu, m = _homed(grbl_emulator, grbl_mover, 1)
    m.light_on().wait(2.0)
    n = m.light_interruptions()
    emu.turn_override(0xA0)
    emu.turn_override(0xA0)
    time.sleep(0.05)
    m.move_to_candidate(10).wait(2.0)   # the move's own reports carry the early Ov:
    assert m.light_interruptions() == n + 1


def test_the_ov_clock_follows_report_c() -> None:
    c = OvClock()                       # after a reset: WCO first, Ov in the next report
    assert not c.report(True, False, "Idle") and not c.report(False, True, "Idle")
    for _ in range(9):
        assert not c.report(False, False, "Idle")
    assert not c.report(False, True, "Idle")           # every 10 idle reports
    assert c.report(False, True, "Idle")               # at once again: something reset the counter
    c.report(False, False, "Run")
    c.maybe_zeroed()                                   # our M8: may or may not have zeroed it
    assert not c.report(True, False, "Run") and not c.report(False, True, "Run")
    assert c.may == {19}                               # busy refresh


def test_a_report_lost_on_the_line_is_not_taken_for_a_toggle() -> None:
    """A garbled report (a line read as garbage) or an unanswered ``?`` leaves Grbl's counter one further on
    than the reports read: its next ``Ov:`` comes one report early.  Before, that counted as the light
    switched off and on (a good texture refused); now the watch waits for the next ``Ov:`` to count again."""
    from hardware.grbl_light import LightWatch

    def ov(w: LightWatch) -> None:
        w.report(False, (100.0, 100.0, 100.0), False, "F", "Idle")

    for lost in (False, True):
        w = LightWatch()
        w.reset()
        w.sending(True)
        w.answered(True)                           # our M8: the light on
        w.report(True, None, False, "", "Idle")    # WCO
        ov(w)                                      # the forced Ov: with A:F, the counter now 9
        n = w.breaks
        for _ in range(8):                         # nine reports went by, one of them garbled
            w.report(False, None, False, "", "Idle")
        if lost:
            w.lost_line()
        ov(w)
        assert w.breaks == n + (not lost)          # read in full, an Ov: this early is a toggle
        for _ in range(9):
            w.report(False, None, False, "", "Idle")
        ov(w)
        assert w.breaks == n + (not lost)          # counting again, in turn


@pytest.mark.parametrize("mask", [0, 3])
def test_a_foreign_spindle_command_is_not_taken_for_the_light_switched_off(grbl_emulator, grbl_mover, mask) -> None:
    """spindle_control.c: spindle_set_state() forces Ov: into the next report as coolant_set_state() does.  Before,
    that early Ov: counted as the light switched off and on (a good texture refused); the spindle's FS: speed and
    A: letters changed with it, and now explain it.  The light switched off, or toggled alone, still counts."""
    emu, m = _homed(grbl_emulator, grbl_mover, mask)
    m.light_on().wait(2.0)
    n = m.light_interruptions()
    for line in ("M3S1000", "S400", "M5", "M4S300", "M5"):
        emu.foreign_line(line)
        time.sleep(0.05)
        assert m.light_interruptions() == n, line
    assert emu.light
    emu.turn_override(0xA0)
    emu.turn_override(0xA0)             # off and on again, the spindle still: counted
    time.sleep(0.05)
    assert m.light_interruptions() == n + 1
    emu.foreign_line("M9")
    time.sleep(0.05)
    assert not emu.light and m.light_interruptions() == n + 2

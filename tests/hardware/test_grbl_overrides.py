"""Overrides (real-time bytes 0x90-0xA1) and the ``Ov:`` field, the emulator against Grbl 1.1h and the driver
against a controller whose overrides were turned down, over a real pty.

From gnea/grbl ``doc/markdown/commands.md`` (the real-time command list), ``interface.md`` ("Override
Values": the field comes in the next report after a change, and every 10 / 20 reports), ``protocol.c``
and ``config.h`` (10-200 %, rapid 100/50/25 %), ``main.c`` (a reset sets them back to 100 %).
"""

from __future__ import annotations

import logging
import time

import pytest

from tests.hardware.test_grbl_emulator import _lines, _open, _report


def _until_idle(p, timeout: float = 5.0) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if _report(p).state == "Idle":
            return time.monotonic() - t0
        time.sleep(0.005)
    raise AssertionError("no Idle")


def test_overrides_are_reported_at_once_clamped_and_reset(grbl_emulator, raw_port) -> None:
    """Before: every override byte was dropped and Ov stayed 100,100,100."""
    p = _open(raw_port, grbl_emulator(settings={22: 0}), n_boot=2)
    _report(p)
    _report(p)                                             # WCO, then Ov: the refresh is spent
    p.write(b"\x97\x92\x92\x94")
    assert _report(p).overrides == (79.0, 25.0, 100.0)   # feed -10 -10 -1, rapid 25 %: in the next report
    assert _report(p).overrides is None                  # then only every 10 reports
    p.write(b"\x91" * 15 + b"\x9b" * 20)
    assert _report(p).overrides == (200.0, 25.0, 10.0)   # 10-200 %
    p.write(b"\x90\x96\x99")
    assert _report(p).overrides == (100.0, 50.0, 100.0)
    p.write(b"\x18")
    _lines(p, 2)
    reps = [_report(p) for _ in range(2)]
    assert reps[1].overrides == (100.0, 100.0, 100.0)    # a reset: 100 % again, in the second report


def test_the_rapid_override_slows_a_move_even_while_it_runs(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(settings={22: 0}, rate_mm_s=100.0), n_boot=2)
    p.write(b"G0X-20\n")                                  # 0.2 s at 100 mm/s
    assert _lines(p, 1) == ["ok"] and _until_idle(p) < 0.3
    p.write(b"\x97G0X0\n")                                # 25 %: 0.8 s
    assert _lines(p, 1) == ["ok"] and _until_idle(p) > 0.7
    p.write(b"G0X-20\n")
    assert _lines(p, 1) == ["ok"]
    time.sleep(0.2)                                       # a quarter of the way at 25 %
    p.write(b"\x95")
    assert 0.1 < _until_idle(p) < 0.3                     # the rest at full speed
    assert _report(p).mpos[0] == pytest.approx(-20.0)


def test_the_feed_override_scales_g1_up_to_the_max_rate_and_jogs_ignore_it(grbl_emulator, raw_port) -> None:
    p = _open(raw_port, grbl_emulator(settings={22: 0}, rate_mm_s=100.0), n_boot=2)
    p.write(b"\x92" * 5 + b"G1X-10F1200\n")              # 50 % of 20 mm/s: 1 s
    assert _lines(p, 1) == ["ok"] and 0.9 < _until_idle(p) < 1.2
    p.write(b"\x91" * 10 + b"G1X0F3000\n")               # 150 % of 50 mm/s: 75 mm/s, 0.13 s
    assert _lines(p, 1) == ["ok"] and _until_idle(p) < 0.2
    p.write(b"\x90\x92\x92\x92\x92\x92$J=X-10F1200\n")  # a jog at its F, whatever the feed override
    assert _lines(p, 1) == ["ok"] and 0.4 < _until_idle(p) < 0.65


def test_the_flood_toggle_switches_the_light_and_the_parsers_coolant(grbl_emulator, raw_port) -> None:
    emu = grbl_emulator(settings={22: 0})
    p = _open(raw_port, emu, n_boot=2)
    _report(p)
    _report(p)
    p.write(b"\xa0")
    rep = _report(p)
    assert emu.light and rep.accessories == "F"           # coolant_set_state(): reported at once
    p.write(b"$G\n")
    assert "M8" in _lines(p, 2)[0]
    p.write(b"\xa1\xa0")                                  # mist (M7) is not in the stock build: ignored
    assert _report(p).accessories == "" and not emu.light


def test_the_driver_moves_under_a_turned_down_rapid_override_and_says_so(grbl_emulator, grbl_mover,
                                                                         caplog) -> None:
    """25 % rapids from the controller's side: a 1.2 s move with move_timeout 0.3 s arrives (the wait goes
    on while it makes progress), the log names the override once."""
    emu = grbl_emulator(rate_mm_s=100.0)
    m = grbl_mover(emu, move_timeout=0.3)
    m.home().wait(2.0)
    emu.turn_override(0x97)
    caplog.set_level(logging.WARNING)
    t0 = time.monotonic()
    assert m.move_to_xy(259.0, 479.0).wait(5.0) == pytest.approx((259.0, 479.0), abs=1e-3)
    assert time.monotonic() - t0 > 1.1
    said = [r.getMessage() for r in caplog.records if "overrides" in r.getMessage()]
    assert len(said) == 1 and "rapid 25 %" in said[0] and m.overrides[:2] == (100.0, 25.0)

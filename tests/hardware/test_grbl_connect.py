"""Connecting to Grbl 1.1h as real boards behave when the port opens, over a real pty.

An Arduino resets when the port opens (DTR), some adapters pulse it twice, a brown-out or the
driver's own soft reset (sent when no banner came in time) may cross the first banner: a second
``Grbl 1.1h ['$' for help]`` then arrives while the driver reads ``$$``, cutting the answer short.
The line may also carry noise before the banner.  docs/hardware.md, "What the driver checks at connect".
"""

from __future__ import annotations

import time

import pytest

from hardware.errors import DeviceError
from hardware.grbl import GrblMover
from hardware.grbl_codes import FIRMWARE_SETTINGS


def test_a_second_banner_while_reading_the_settings_restarts_the_reading(grbl_emulator, grbl_mover) -> None:
    """The board resets after 10 of the 34 setting lines (before: "the controller reset itself
    (welcome banner mid-session)" at connect)."""
    emu = grbl_emulator()
    emu.reset_while_answering("$$", after=10)
    m = grbl_mover(emu)
    assert emu.lines_received.count("$$") == 2
    assert set(m.settings) == set(FIRMWARE_SETTINGS)
    assert m.settings[130] == pytest.approx(300.0)
    m.home().wait(2.0)
    assert m.move_to_xy(100.0, 200.0).wait(3.0) == pytest.approx((100.0, 200.0), abs=1e-3)


def test_a_second_banner_while_reading_the_offsets_restarts_the_reading(grbl_emulator, grbl_mover) -> None:
    emu = grbl_emulator()
    emu.reset_while_answering("$#", after=3)
    m = grbl_mover(emu)
    assert emu.lines_received.count("$#") == 2
    m.home().wait(2.0)
    assert m.homed


def test_noise_before_the_banner_is_not_taken_for_silence(grbl_emulator, grbl_mover) -> None:
    """Bytes on the line before the banner (Grbl starts its banner with a line end, so they make a line
    of their own): counted as garbage, the banner taken at once, no soft reset."""
    emu = grbl_emulator(open_noise=b"\x00\xf8\xfe\x80")
    t0 = time.monotonic()
    m = grbl_mover(emu, banner_timeout=2.0)
    assert time.monotonic() - t0 < 1.0
    assert emu.resets == 0 and m.version == "1.1h"


def test_a_board_that_keeps_resetting_is_a_clear_error(grbl_emulator, rig) -> None:
    emu = grbl_emulator()
    emu.reset_while_answering("$$", after=5, times=100)
    with pytest.raises(DeviceError, match=r"light mover on .*reset 4 times while connecting.*power supply"):
        GrblMover.open(emu.port, rig, reply_timeout=0.5, banner_timeout=0.5)

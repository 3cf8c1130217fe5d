"""The GRBL driver against noise that looks like Grbl's lines: control bytes, non-ASCII, no line end.

Grbl writes printable ASCII only; a line holding anything else came from noise on the line (a wrong
baud rate, another device on the port) and must not be taken for a startup line, a message or a report:
the driver logged a noisy ``>...`` line as a failed startup line, with its control bytes, to the terminal.
"""

from __future__ import annotations

import logging
import time

import numpy as np


def _until(cond, timeout: float = 2.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def test_a_noisy_line_is_garbage_not_a_startup_line_or_a_message(grbl_emulator, grbl_mover, rig, caplog) -> None:
    emu = grbl_emulator(rate_mm_s=2000.0)
    m = grbl_mover(emu)
    m.home().wait(2.0)
    before = m.garbage_lines
    with caplog.at_level(logging.WARNING):
        emu.write(b">\x1b[2J\x07G20:error:20\r\n")        # a startup line's form, with ESC and a bell
        emu.write(b"[MSG:\xff\xfeReset to continue]\r\n")   # a message's form, with non-ASCII bytes
        assert _until(lambda: m.garbage_lines == before + 2)
    assert not caplog.records
    assert not any("\x1b" in msg or "Reset to continue" in msg for msg in m.messages)
    m.move_to_candidate(20).wait(2.0)                     # the line still works, nothing went critical
    assert np.allclose(emu.wpos[:2], rig.mover_xy(20))


def test_noise_without_line_ends_is_dropped_and_the_line_works_on(grbl_emulator, grbl_mover, rig) -> None:
    """64 kB without a line end (a wrong baud rate): the driver had kept every byte, waiting for the end."""
    emu = grbl_emulator(rate_mm_s=2000.0)
    m = grbl_mover(emu)
    m.home().wait(2.0)
    before = m.garbage_lines
    emu.write(b"\x00" * 65536)
    assert _until(lambda: m.garbage_lines > before)
    emu.write(b"\r\n")
    m.move_to_candidate(10).wait(2.0)
    assert np.allclose(emu.wpos[:2], rig.mover_xy(10))

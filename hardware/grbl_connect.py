"""Connecting to a Grbl 1.1 controller: the welcome banner, then ``$$``, ``$#`` and a first report.

Used by :class:`hardware.grbl.GrblMover`.
Real boards reset when the port opens (DTR on an Arduino), some adapters pulse DTR twice, and the
soft reset (0x18) sent to a board that gave no banner within ``banner_timeout`` may cross the
banner of its DTR reset: a second ``Grbl 1.1h ['$' for help]`` can then arrive while the driver
reads the settings, and a reset drops the line in flight and cuts its answer short.  So a banner
that comes while connecting starts the reading again (at most :data:`CONNECT_TRIES` readings;
a board that resets on every one is a clear error).  Noise before the banner is the link's
business (it finds the banner at the end of a line).  docs/hardware.md, "What the driver checks
at connect".
"""

from __future__ import annotations

import logging
import time
from typing import Any

from hardware.errors import DeviceError, DeviceTimeout
from hardware.grbl_frame import set_travel
from hardware.grbl_light import light_after_reset, read_startup_light
from hardware.grbl_link import SOFT_RESET
from hardware.grbl_report import parse_settings
from hardware.grbl_setup import check_settings

#: readings of ``$$``/``$#`` a connect may start before it gives up on a board that keeps resetting
CONNECT_TRIES = 4
log = logging.getLogger("hardware.grbl")


def connect(m: Any) -> None:
    """Wait for the banner, then read and check the controller's setup; again after any new banner."""
    with m._cv:
        m._expected_banners = 1  # the banner of power-up, or of our reset below
    _await_banner(m)
    with m._cv:
        m._expected_banners = 0
    for _ in range(CONNECT_TRIES):
        _check_version(m)
        with m._cv:
            seen = m._banners
        m._set_mark()
        try:
            warnings = _read_setup(m)
        except DeviceError:
            if m._banners == seen:
                raise
        else:
            if m._banners == seen:
                with m._cv:
                    m._lost_reason = "it has not been homed since connecting"
                m.warnings = warnings
                for w in warnings:
                    log.warning("%s", w)
                return
        log.warning("%s: the controller reset again while connecting (another welcome banner); "
                    "reading its settings again", m.name)
    raise DeviceError(m.name, f"the controller reset {CONNECT_TRIES} times while connecting (a welcome banner "
                      "each time the driver read its settings)", "check its power supply and the USB cable, "
                      "then reconnect")


def _await_banner(m: Any) -> None:
    """The first banner; boards that do not reset on open get a soft reset, which answers with one."""
    for attempt in range(2):
        deadline = time.monotonic() + m.banner_timeout
        with m._cv:
            while m._banners == 0 and m._disconnected is None and time.monotonic() < deadline:
                m._cv.wait(min(deadline - time.monotonic(), 0.1))
            if m._disconnected is not None:
                raise m._disconnected
            if m._banners:
                return
        if attempt == 0:
            m._write(SOFT_RESET)
    raise DeviceTimeout(m.name, f"no GRBL welcome banner within {2 * m.banner_timeout:g} s",
                        "check that the port is the light mover, at 115200 baud, and that it is powered; a "
                        "controller just flashed (blank EEPROM) hangs at its first power-up in Grbl 1.1h: "
                        "switch it off and on")


def _check_version(m: Any) -> None:
    if not (m.version or "").startswith("1.1"):
        raise DeviceError(m.name, f"the controller runs Grbl {m.version}, this driver speaks Grbl 1.1 "
                          "(status reports, settings and codes differ)", "flash Grbl 1.1h on the controller")


def _read_setup(m: Any) -> list[str]:
    """``$$``, ``$#``, the checks against the rig and a first report; returns the warnings."""
    _await_rest(m)
    m.settings = parse_settings(m._command("$$", m.reply_timeout))
    g54 = m._read_offsets()
    offset = m.frame.work_offset or (float(g54[0]), float(g54[1]))
    warnings = check_settings(m.name, m.settings)
    notes = [set_travel(m, offset), read_startup_light(m)]
    light_after_reset(m)   # the boot (not in Alarm) ran the startup lines: a light they switched on goes off
    m._query()  # the state, and the first report carries WCO
    return [*(n for n in notes if n), *warnings]


def _await_rest(m: Any) -> None:
    """Without homing Grbl runs its startup lines at boot, and one may move (G28, G0): ``$$`` and ``$#`` are
    ``error:8`` while it runs (system.c), so wait (``move_timeout``) until the reports stop saying ``Run``."""
    deadline = time.monotonic() + m.move_timeout
    while m._query().state in ("Run", "Jog"):
        if time.monotonic() > deadline:
            raise DeviceTimeout(m.name, f"the controller kept moving for {m.move_timeout:g} s after it started "
                                "(its startup lines, $N, or a jog)", "check the startup lines ($N) and retry")
        time.sleep(m.poll_s)

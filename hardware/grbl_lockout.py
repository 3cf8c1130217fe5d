"""What Grbl's ``error:9`` (G-code locked out in Alarm or Jog, grbl/protocol.c protocol_main_loop) means for
the light mover (used by :meth:`hardware.grbl_link.GrblLink._command`): which state, from a fresh report, and
what to do.  docs/hardware.md, "Operations".
"""

from __future__ import annotations

from typing import Any

from hardware.errors import CommandRefused, DeviceError


def locked_out(m: Any, e: CommandRefused) -> CommandRefused:
    """``error:9``, G-code locked out in Alarm or Jog (grbl/protocol.c protocol_main_loop): which, from a
    fresh report.  In Alarm with no alarm seen since homing, an ``ALARM`` line was lost: position lost."""
    try:
        state = m._query().state
    except DeviceError:
        return e
    head = f"GRBL refused {e.command!r} with error:9 (G-code locked out)"
    if state == "Jog":
        return CommandRefused(m.name, 9, e.command, f"{head}: the controller is jogging (a pendant or "
                              "another program drives it)", "let the jog end or cancel it (0x85), then resume")
    if state != "Alarm":
        return e
    with m._cv:
        missed, kept = m._homed and m._alarm_code is None, m._homed
        if missed:
            m._set_lost("the controller was in Alarm though no ALARM line was seen")
        reason = m._lost_reason
    if missed:
        return CommandRefused(m.name, 9, e.command, f"{head}: the controller is in Alarm, but no ALARM "
                              "line was seen, so its position can no longer be trusted",
                              "home the mover (home()), then resume")
    if kept:
        return CommandRefused(m.name, 9, e.command, f"{head}: the controller is in Alarm after "
                              f"ALARM:{m._alarm_code}", "call unlock() (the position is kept), then resume")
    return CommandRefused(m.name, 9, e.command, f"{head}: the controller is in Alarm ({reason})",
                          "home the mover (home()) first")

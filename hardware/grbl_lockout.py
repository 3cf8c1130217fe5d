"""A locked controller, for the light mover: what to refuse before sending, what ``error:9`` means.

:func:`check_locked`: after a critical alarm or asleep only a reset is heard (:func:`await_reset_heard`:
once ``[MSG:Reset to continue]`` is out).  :func:`locked_out` (used by
:meth:`hardware.grbl_link.GrblLink._command`): ``error:9``, G-code locked out in Alarm or Jog
(grbl/protocol.c protocol_main_loop): which state, from a fresh report, and what to do.  And what a stop did
(:func:`stop_message`), and a line with no reply (:func:`no_reply`: the door holds every line).
docs/hardware.md, "Operations".
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any

from hardware.errors import CommandRefused, DeviceAlarm, DeviceError, DeviceTimeout, Disconnected
from hardware.grbl_codes import GRBL_ALARMS, GRBL_ALARMS_KEEP_POSITION, alarm_action


def expect_stop_banner(m: Any) -> None:
    """The banner a stop's 0x18 brings (call with ``_cv`` held): one more, or, while a reset's banner is still to
    come (the controller's own after ALARM:7-9 or leaving check mode, an earlier stop's), maybe none: Grbl runs
    one reset for both until it begins again (r16/pull0reset.real: 0x18 0.2 and 0.45 s after ALARM:8, one banner;
    0.6 s, after it, a second).  Waiting for a banner that never comes said "no welcome banner ... check power
    and cable" after 3.5 s (r16/pull0.out); a second one within the wait is taken as the stop's."""
    if m._expected_banners > 0:
        m._spare_banner_until = time.monotonic() + m.banner_timeout + 1.0
    else:
        m._expected_banners += 1


def rehome_action(m: Any, then: str = ", then resume") -> str:
    """How the position is found again: ``home()``, or with homing disabled (``$22=0``, where ``home()`` is
    refused) the light put at the origin by hand and ``set_origin_here()`` (round 13, r13/origin.out)."""
    if m.settings and not m.settings.get(22):
        return (f"homing is disabled ($22=0): put the light at the rig origin by hand and call "
                f"set_origin_here(){then}")
    return f"home the mover (home()){then}"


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
                              "line was seen, so its position can no longer be trusted", rehome_action(m))
    if kept:
        return CommandRefused(m.name, 9, e.command, f"{head}: the controller is in Alarm after "
                              f"ALARM:{m._alarm_code}", "call unlock() (the position is kept), then resume")
    return CommandRefused(m.name, 9, e.command, f"{head}: the controller is in Alarm ({reason})",
                          rehome_action(m))


def check_locked(m: Any) -> None:
    """Raise before sending while a critical alarm holds or the controller sleeps (call with ``_cv`` held).

    Grbl blocks everything but 0x18 after ALARM:1/2 (grbl/protocol.c, protocol_exec_rt_system:
    the "Reset to continue" loop): a line or ``?`` sent now is never answered; asleep
    (``[MSG:Sleeping]``, protocol_exec_rt_suspend) it runs no line until a reset.
    """
    if m._asleep:
        raise DeviceError(m.name, "the controller is asleep ($SLP, from another program or a pendant): it "
                          "runs no line until it is reset, and its steppers were off", "home the mover (home() "
                          "resets it first)")
    if m._critical:
        code = m._alarm_code or 0
        raise DeviceAlarm(m.name, code, f"ALARM:{code}: {GRBL_ALARMS.get(code, 'unknown alarm')}; "
                          "the controller ignores everything until it is reset", alarm_action(code),
                          position_lost=code not in GRBL_ALARMS_KEEP_POSITION)


def await_reset_heard(m: Any) -> None:
    """After ``ALARM:1``/``2`` wait (``_cv`` held) for ``[MSG:Reset to continue]``, at most 1 s + the reply
    timeout: Grbl drops a reset that comes during the alarm's 0.5 s pause (protocol.c clears EXEC_RESET
    before its lock loop; seen on Grbl 1.1h)."""
    deadline = time.monotonic() + 1.0 + m.reply_timeout
    while m._critical and not m._critical_msg and time.monotonic() < deadline:
        m._cv.wait(min(deadline - time.monotonic(), 0.1))


def reset_heard(m: Any) -> None:
    """``[MSG:Reset to continue]`` read (reader thread, ``_cv`` held): a reset is heard from now on; the
    0x18 of a ``stop()`` made during the pause goes now."""
    m._critical = m._critical_msg = True
    if m._stop_deferred:
        _send_deferred_reset(m)


#: how long a stop() in ALARM:1/2's pause waits for [MSG:Reset to continue] before it resets anyway, s
#: (Grbl's pause is 0.5 s; the line may be lost to noise)
RESET_PAUSE_S = 1.0


def late_reset(m: Any) -> None:
    """The deferred 0x18 of a stop() (reader thread, ``_cv`` held) once its :data:`RESET_PAUSE_S` is over:
    without it a lost ``[MSG:Reset to continue]`` left the stop waiting for a banner that never came."""
    if m._stop_deferred and time.monotonic() >= m._stop_deferred:
        _send_deferred_reset(m)


def _send_deferred_reset(m: Any) -> None:
    m._stop_deferred = 0.0
    with contextlib.suppress(Disconnected):
        m._write(b"\x18")


def stop_message(m: Any, alarms_before: int) -> str:
    """What a stop (soft reset) did, once its banner has come (so ALARM:3/6 has been seen)."""
    code = m._alarm_code if m._alarm_count != alarms_before else None
    again = "re-home the mover before the next move" if m.settings.get(22, 1) else rehome_action(m, " first")
    if code == 3:
        return (f"{m.name}: stopped by soft reset during motion (ALARM:3): the position is lost "
                f"and the light is off; {again}")
    if code in (6, 8):                   # 8: the reset came while Grbl pulled off a switch still pressed
        return f"{m.name}: homing stopped by soft reset (ALARM:{code}); home the mover again"
    state = "position kept" if m._homed else f"still not homed ({m._lost_reason})"
    light = (f"the light went off, and the controller's startup line {m.startup_light} switches it on again (the "
             "driver switches it off, M9, once that line has run)" if m.startup_light else "the light is off")
    return f"{m.name}: stopped by soft reset while standing still: {state}; {light}"


def no_reply(m: Any, line: str, timeout: float, poll: Any = None) -> DeviceTimeout:
    """The timeout of ``line``; in the safety-door state Grbl runs no line until the door is closed and
    cycle start is pressed (protocol.c protocol_exec_rt_suspend()).  ``poll``: the wait's (a
    :class:`hardware.grbl_progress.HoldWatch` notes when its newest report came): a fresh report saying Idle,
    the line unanswered, is no cable fault (round 16, r16/n0g91.out: 'G4P0' for 120 s, Idle mid-move on the
    host build)."""
    if m._door:
        return DeviceTimeout(m.name, f"no reply to {line!r}: the controller is in its safety-door state "
                             "(the door is open, or was opened): it runs nothing until the door is closed "
                             "and cycle start is pressed", "close the safety door, press cycle start (~), retry")
    r, fresh = m._report, time.monotonic() - getattr(poll, "seen_at", -math.inf) < 2 * m.reply_timeout
    if fresh and r is not None and r.state == "Idle":
        w = m._work_pos(r)
        return DeviceTimeout(m.name, f"no reply to {line!r} within {timeout:g} s, though the controller answers "
                             f"status reports: Idle at ({w[0]:.3f}, {w[1]:.3f}) mm, standing still, the line "
                             "unanswered", "stop the mover (a soft reset), re-home it and resume")
    return DeviceTimeout(m.name, f"no reply to {line!r} within {timeout:g} s")


def not_in_check_mode(m: Any, what: str, r: Any = None) -> None:
    """Refuse ``what`` in check mode (``$C``, commands.md): Grbl answers every line ``ok`` but moves and switches
    nothing; ``r``: the report to judge by (default the link's state)."""
    with m._cv:
        check = m._check_mode if r is None else r.state == "Check"
    if check:
        raise DeviceError(m.name, f"cannot {what}: the controller is in check mode ($C, set by another "
                          "program or a pendant): it answers every line but moves and switches nothing",
                          "send $C again to leave it (Grbl then resets, keeping its position), then retry")

"""Injected faults for emulators and simulated devices.

A fault plan is a comma-separated list of ``KIND[:CODE][@WHEN]``: ``silence`` (the device stops
answering), ``disconnect`` (the pty is closed), ``alarm[:N]`` (the mover throws ``ALARM:N``,
default 1; the scanner head stops with a hardware fault naming N), ``garbage`` (noise bytes),
``reset`` (the controller reboots by itself), ``corrupt`` (one scanner frame with a bad CRC-32),
``hold[:S]`` (the operator presses the mover's feed hold, then cycle start S s later, default 1).
``WHEN`` is the 1-based move number for the mover (the fault fires half-way through it; for
``alarm:8`` and ``alarm:9`` the homing cycle number) and ``R`` or ``R.C`` for the scanner
(revolution ``R`` from 1, column ``C`` from 0, default the middle column).  Without ``WHEN`` a
fault fires at the first occasion.  Each fault fires once.  docs/hardware.md, "Emulators".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from core.errors import InvalidInput
from core.textlist import integer, split_items

#: the longest hold, s (a wait of 1e14 s raised OverflowError in the emulator's timer)
MAX_HOLD_S = 3600
KINDS = ("silence", "disconnect", "alarm", "garbage", "reset", "corrupt", "hold")
#: the kinds each device injects (a plan naming another kind is refused, not ignored)
DEVICE_KINDS = {
    "mover emulator": ("silence", "disconnect", "alarm", "garbage", "reset", "hold"),
    "scanner emulator": ("silence", "disconnect", "alarm", "garbage", "corrupt"),
    "simulated mover": ("silence", "disconnect", "alarm", "reset"),
    "simulated scanner": ("silence", "disconnect", "alarm", "corrupt"),
}


@dataclass
class Fault:
    """One planned fault.

    Attributes
    ----------
    kind : one of :data:`KINDS`.
    code : alarm/error number for ``alarm``, seconds held for ``hold`` (None otherwise).
    at : (move,) for the mover, (revolution,) or (revolution, column) for the scanner; () = first chance.
    fired : set once the fault has happened.
    """

    kind: str
    code: int | None = None
    at: tuple[int, ...] = ()
    fired: bool = field(default=False, compare=False)

    def __str__(self) -> str:
        s = self.kind + (f":{self.code}" if self.code is not None else "")
        return s + ("@" + ".".join(map(str, self.at)) if self.at else "")


def parse_faults(spec: str | None, devices: tuple[str, ...] = ()) -> list[Fault]:
    """Parse a fault plan (see module docstring); empty or None gives [].

    ``devices``: names in :data:`DEVICE_KINDS` the plan is for; a kind none of them injects is refused.
    """
    kinds = sorted({k for d in devices for k in DEVICE_KINDS[d]}) if devices else list(KINDS)
    faults: list[Fault] = []
    for item in split_items(spec or "", "fault plan"):
        what, _, when = item.partition("@")
        kind, _, code_s = what.partition(":")
        kind = kind.strip().lower()
        if kind not in KINDS:
            raise InvalidInput(f"fault {item!r}: unknown kind {kind!r} (one of {', '.join(KINDS)})")
        try:
            code = integer(code_s) if code_s else (1 if kind == "alarm" else None)
            at = tuple(integer(x) for x in when.split(".")) if when else ()
        except ValueError:
            raise InvalidInput(f"fault {item!r}: code and position must be integers, "
                               "e.g. alarm:1@2 or corrupt@1.10") from None
        if at and (len(at) > 2 or at[0] < 1 or min(at) < 0):
            raise InvalidInput(f"fault {item!r}: the position is a move or revolution from 1, then for the "
                               "scanner a column from 0, e.g. reset@3 or corrupt@1.10")
        if kind not in kinds:
            raise InvalidInput(f"fault {item!r}: the {' and the '.join(devices)} cannot inject {kind!r} "
                               f"(faults: {', '.join(kinds)})")
        if kind == "hold" and code is not None and not 0 <= code <= MAX_HOLD_S:
            raise InvalidInput(f"fault {item!r}: a hold lasts 0 or more seconds, at most {MAX_HOLD_S}")
        faults.append(Fault(kind, code, at))
    return faults


def check_columns(spec: str | None, width: int, device: str = "simulated scanner") -> None:
    """InvalidInput when a fault of ``spec`` falls at a column a revolution of ``width`` columns never reaches
    (``corrupt@1.99999`` of a 16-column scan was never injected: the scan ended with exit 0)."""
    for f in parse_faults(spec):
        if len(f.at) > 1 and f.at[1] >= width:
            raise InvalidInput(f"fault '{f}': the {device} takes {width} columns a revolution (0..{width - 1}), "
                               f"so column {f.at[1]} never comes")


def _homing_alarm(f: Fault) -> bool:
    return f.kind == "alarm" and f.code in (8, 9)


class FaultPlan:
    """The faults still to fire, looked up by occasion."""

    def __init__(self, faults: list[Fault] | str | None = None):
        self.faults = parse_faults(faults) if isinstance(faults, str) or faults is None else list(faults)

    def add(self, kind: str, code: int | None = None, at: tuple[int, ...] = ()) -> None:
        """Plan one more fault (tests and the emulators' own methods use this)."""
        self.faults.append(Fault(kind, code if code is not None or kind != "alarm" else 1, at))

    def take_mover(self, move: int) -> list[Fault]:
        """Unfired faults due during move number ``move`` (1-based); marks them fired.

        Homing alarms (``alarm:8``, ``alarm:9``) are not moves' faults: see :meth:`take_homing`.
        """
        due = [f for f in self.faults if not f.fired and not _homing_alarm(f) and (not f.at or f.at[0] == move)]
        for f in due:
            f.fired = True
        return due

    def take_homing(self, cycle: int) -> list[Fault]:
        """Unfired homing alarms (``alarm:8``/``alarm:9``) due in homing cycle ``cycle`` (1-based)."""
        due = [f for f in self.faults if not f.fired and _homing_alarm(f) and (not f.at or f.at[0] == cycle)]
        for f in due:
            f.fired = True
        return due

    def take_scanner(self, revolution: int, column: int, width: int) -> list[Fault]:
        """Unfired faults due at ``column`` of ``revolution``; marks them fired."""
        due = []
        for f in self.faults:
            if f.fired:
                continue
            rev = f.at[0] if f.at else revolution
            col = f.at[1] if len(f.at) > 1 else width // 2
            if rev == revolution and column == col:
                f.fired = True
                due.append(f)
        return due

    def __str__(self) -> str:
        return ",".join(map(str, self.faults))

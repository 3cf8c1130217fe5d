"""Device specs, one syntax for the command line and the window: ``sim[:OBJECT]`` or ``serial:PORT``."""

from __future__ import annotations

from dataclasses import dataclass

from core.errors import InvalidInput

#: the catalogue object a plain ``sim`` scanner looks at
DEFAULT_OBJECT = "duck"


@dataclass(frozen=True)
class DeviceSpec:
    """A parsed spec: ``kind`` is ``"sim"`` or ``"serial"``; ``arg`` the object or the port."""

    kind: str
    arg: str = ""

    def __str__(self) -> str:
        return self.kind + (f":{self.arg}" if self.arg else "")

    @property
    def sim_object(self) -> str:
        """The catalogue object (or mesh file) a simulated scanner looks at."""
        return self.arg or DEFAULT_OBJECT


def parse_spec(text: str, what: str, *, sim_arg: bool = True) -> DeviceSpec:
    """Parse ``sim[:OBJECT]`` (``sim`` alone when ``sim_arg`` is False: the mover) or ``serial:PORT``.

    Raises InvalidInput naming ``what`` (for example ``"--scanner"``) when the spec is malformed.
    """
    kind, colon, arg = text.strip().partition(":")
    if kind == "sim" and colon and not arg.strip():     # 'sim:$OBJECT' with OBJECT unset scanned the duck
        raise InvalidInput(f"{what} {text!r}: nothing after 'sim:' (an empty variable?): give sim:OBJECT, "
                           f"or sim alone for the {DEFAULT_OBJECT}" if sim_arg else
                           f"{what} {text!r}: expected sim or serial:PORT (see 'reflectscan ports')")
    if kind == "sim" and (sim_arg or not arg):
        return DeviceSpec("sim", arg)
    if kind == "serial" and arg:
        return DeviceSpec("serial", arg)
    expected = "sim[:OBJECT] or serial:PORT" if sim_arg else "sim or serial:PORT"
    raise InvalidInput(f"{what} {text!r}: expected {expected} (see 'reflectscan ports')")

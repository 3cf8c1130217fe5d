"""One ``typing.Protocol`` per device kind: what the application may ask of a device.

Serial drivers (:mod:`hardware.grbl`, :mod:`hardware.scanner_serial`) and the
in-process simulated devices (:mod:`hardware.sim_devices`) all satisfy these.
Every operation that takes time returns a :class:`hardware.status.Status` at
once; errors arrive through it as :class:`hardware.errors.DeviceError`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hardware.status import Status

#: called with (column index k, column (H, 3) float32) as each column arrives
ColumnCallback = Callable[[int, np.ndarray], None]


@dataclass(frozen=True)
class ScannerInfo:
    """What a scanner says about itself.

    Attributes
    ----------
    model, serial, firmware : identification strings.
    width : columns per revolution.
    height : rows per column.
    n_lights : candidate light positions it knows of.
    extra : any other key=value the device reported.
    """

    model: str
    serial: str
    firmware: str
    width: int
    height: int
    n_lights: int
    extra: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Scanner(Protocol):
    """A cylindrical range-and-colour head."""

    name: str

    def identify(self) -> ScannerInfo:
        """Ask the head who it is (blocks for at most its reply timeout)."""
        ...

    def home(self) -> Status:
        """Rotate to the index position; result None."""
        ...

    def range_revolution(self, on_column: ColumnCallback | None = None) -> Status:
        """One revolution of range data.

        The status's progress is the fraction of columns received; its result
        is the (H, W, 3) float32 range image, mm, world frame, NaN where no
        surface was measured.  ``on_column(k, (H, 3) float32)`` is called as
        each column arrives (in the device thread).
        """
        ...

    def texture_revolution(self, light_index: int, on_column: ColumnCallback | None = None) -> Status:
        """One revolution of colour under candidate light ``light_index``.

        Result: (H, W, 3) float32 linear RGB (contract radiometry), NaN where invalid.
        """
        ...

    def abort(self) -> None:
        """Stop the revolution in progress; its status fails with ``Cancelled``."""
        ...

    def close(self) -> None:
        """Release the port and stop every thread of the device."""
        ...


@runtime_checkable
class LightMover(Protocol):
    """An XY gantry that carries the single light to the candidate positions."""

    name: str
    #: candidates outside the travel the controller reports (a selection leaves them out, a move or capture
    #: naming one is refused); empty when it reaches every candidate
    unreachable: frozenset[int]

    def home(self) -> Status:
        """Run the homing cycle; result None."""
        ...

    def move_to_candidate(self, index: int) -> Status:
        """Move to candidate light ``index`` (rig's ``mover_xy_mm``); result (x, y) mm."""
        ...

    def move_to_xy(self, x: float, y: float) -> Status:
        """Move to (x, y) mm in the mover's work frame; result the reached (x, y) mm."""
        ...

    def position(self) -> tuple[float, float]:
        """Last known (x, y) mm in the work frame."""
        ...

    def light_on(self) -> Status:
        """Switch the light on; result None."""
        ...

    def light_off(self) -> Status:
        """Switch the light off; result None."""
        ...

    def light_interruptions(self) -> int:
        """How many times the light went off other than by :meth:`light_off` since it was opened (a safety
        door, an alarm, a reset, the light switched at the controller): a texture revolution during which
        this changed was lit in part."""
        ...

    def stop(self) -> None:
        """Stop at once (a running move's status fails with ``Cancelled``)."""
        ...

    def close(self) -> None:
        """Release the port and stop every thread of the device."""
        ...

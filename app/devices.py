"""Opening devices from a parsed spec, and listing the serial ports to pick from.

Specs are parsed by :func:`hardware.device_spec.parse_spec` (one syntax for the command line and
the device panel): scanner ``sim``, ``sim:OBJECT`` (the simulated head looking at a catalogue
object or mesh file; ``duck`` by default) or ``serial:PORT``; mover ``sim`` or ``serial:PORT``.
Simulated devices are the product's default.  docs/hardware.md, "Simulated devices".
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from core.session import Rig
from hardware.device_spec import DeviceSpec

if TYPE_CHECKING:      # the drivers themselves are imported when a device is opened
    from hardware.protocols import LightMover, Scanner

#: image size (W, H) of the simulated scanner
DEFAULT_SIZE = (128, 64)


def open_scanner(spec: DeviceSpec, *, size: tuple[int, int] = DEFAULT_SIZE, column_period_s: float = 0.002,
                 homing_s: float = 0.1, source: Any = None, **kw: Any) -> Scanner:
    """A :class:`hardware.protocols.Scanner` for ``spec``.

    Parameters
    ----------
    size : (W, H) of the simulated head.
    column_period_s, homing_s : simulated timings, s.
    source : a column source to use instead of the simulator (tests).
    kw : passed to the simulated scanner (``faults``) or the serial driver.
    """
    if spec.kind == "sim":
        from hardware.sim_devices import SimScanner, make_column_source
        src = source if source is not None else make_column_source(spec.sim_object, size)
        return SimScanner(src, column_period_s=column_period_s, homing_s=homing_s,
                          name=f"simulated scanner ({spec.sim_object})", **kw)
    from hardware.scanner_serial import SerialScanner
    return SerialScanner.open(spec.arg, **kw)


def open_mover(spec: DeviceSpec, rig: Rig, *, rate_mm_s: float = 2000.0, homing_s: float = 0.1,
               **kw: Any) -> LightMover:
    """A :class:`hardware.protocols.LightMover` for ``spec`` driving the candidates of ``rig``."""
    if spec.kind == "sim":
        from hardware.sim_devices import SimMover
        return SimMover(rig, rate_mm_s=rate_mm_s, homing_s=homing_s, **kw)
    from hardware.grbl import GrblMover
    return GrblMover.open(spec.arg, rig, **kw)


def rig_of(scanner: Scanner, rig: Rig) -> Rig:
    """The rig the light mover drives with ``scanner``: the simulator's own, else ``rig`` at the scanner's width."""
    src = getattr(scanner, "source", None)
    if src is not None and getattr(src, "rig", None) is not None:
        return src.rig
    return rig.with_width(scanner.identify().width)


def startup_devices(scanner: str, mover: str, size: str) -> tuple[Scanner, LightMover, DeviceSpec, DeviceSpec]:
    """The devices of ``--scanner`` (``--size`` if simulated) and ``--mover``, opened, and their parsed specs.

    Raises a :class:`core.errors.ReflectScanError` naming the option or the device: a bad spec or size, or a
    port that does not open (``python -m app`` printed a traceback for each; a mover's port was reported in
    the window while a scanner's was one line).  The scanner is closed again when the mover does not open.
    """
    from hardware.device_spec import parse_spec
    from reflectscan.options import sim_size

    sspec, mspec = parse_spec(scanner, "--scanner"), parse_spec(mover, "--mover", sim_arg=False)
    size_wh = sim_size(size)
    opened = open_scanner(sspec, size=size_wh)
    try:
        return opened, open_mover(mspec, rig_of(opened, Rig.load())), sspec, mspec
    except BaseException:
        opened.close()
        raise


def list_ports() -> list[tuple[str, str]]:
    """Serial ports to offer: ``(port, description)``, real ports then running emulators.

    The same sources as ``reflectscan ports``: pyserial's port list and the
    registry of running emulators (:func:`hardware.pty_server.running_emulators`).
    """
    from serial.tools import list_ports as lp

    from hardware.pty_server import running_emulators

    rows = []
    for info in sorted(lp.comports(), key=lambda i: i.device):
        desc = info.description if info.description and info.description != "n/a" else "serial port"
        rows.append((info.device, desc))
    for emu in running_emulators():
        rows.append((emu["port"], f"{emu['kind']} emulator (pid {emu['pid']})"))
    return rows

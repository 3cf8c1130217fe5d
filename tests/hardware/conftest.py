"""Fixtures for the device tests: emulators on real pseudo-terminals, drivers on pyserial.

Every factory closes what it made at teardown, and :func:`no_device_thread_left`
fails a test that leaves a driver or emulator thread (they are daemon threads,
so the shared non-daemon check would not see them).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import serial

from core.session import Rig
from hardware.grbl import GrblMover
from hardware.grbl_emulator import GrblEmulator
from hardware.scanner_emulator import ScannerEmulator
from hardware.scanner_serial import SerialScanner

#: fast settings for tests: 20 m/s travel, 1e6 mm/s^2, 50 ms homing, 20 ms alarm pause, 5 ms boot,
#: 100 Hz polling, short timeouts
FAST_RATE_MM_S = 20000.0
FAST_ACCEL = {120: 1e6, 121: 1e6, 122: 1e6}
FAST_HOMING_S = 0.05
FAST_ALARM_DELAY_S = 0.02
FAST_BOOT_S = 0.005


class TinySource:
    """A deterministic column source: what the scanner emulator needs, no simulator.

    Range: a cylinder of radius 100 mm seen by column ``k`` at angle ``phi_k``;
    texture: a function of light, row and column with NaN where the range is
    NaN.  Values are irregular floats so a bit flip anywhere would show.
    """

    def __init__(self, width: int = 64, height: int = 32, seed: int = 3):
        self.width, self.height = width, height
        self.rig = Rig.load(width=width)
        rng = np.random.default_rng(seed)
        phi = np.deg2rad(self.rig.column_angles_deg)
        y = np.linspace(100.0, -100.0, height)
        pts = np.empty((height, width, 3))
        pts[..., 0] = 100.0 * np.sin(phi)[None, :]
        pts[..., 1] = y[:, None]
        pts[..., 2] = 100.0 * np.cos(phi)[None, :]
        pts += rng.normal(0.0, 0.01, pts.shape)
        pts[0] = np.nan
        pts[5, ::4] = np.nan
        self._range = pts.astype(np.float32)
        self._noise = rng.random((height, width, 3)).astype(np.float32)
        self.calls: list[Any] = []

    def range_image(self) -> np.ndarray:
        self.calls.append("range")
        return self._range.copy()

    def texture(self, light: int) -> np.ndarray:
        self.calls.append(light)
        t = (self._noise * np.float32(0.01 * (light + 1))).astype(np.float32)
        t[np.isnan(self._range[..., 0])] = np.nan
        return t


def _device_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("reflectscan-") and t.is_alive()]


@pytest.fixture(autouse=True)
def no_device_thread_left() -> Iterator[None]:
    before = set(_device_threads())
    yield
    left = [t for t in _device_threads() if t not in before]
    for t in left:
        t.join(timeout=2.0)
    left = [t.name for t in left if t.is_alive()]
    if left:
        pytest.fail(f"device threads still running after the test: {left}")


@pytest.fixture
def rig() -> Rig:
    return Rig.load(width=64)


@pytest.fixture
def grbl_emulator() -> Iterator[Callable[..., GrblEmulator]]:
    """Factory: ``grbl_emulator(**kw)`` starts a :class:`GrblEmulator` configured as the rig file says.

    Fast by default; ``settings`` override the rig's (``firmware=True``: start from the factory defaults);
    ``baud=115200``: the line paced at that rate (``PtyServer.baud``; default: at once, or the rate in the
    environment's ``REFLECTSCAN_EMU_BAUD``, to run the device tests on a paced line).
    """
    made: list[GrblEmulator] = []

    def factory(*, firmware: bool = False, baud: float | None = None, **kw: Any) -> GrblEmulator:
        kw["settings"] = {**({} if firmware else FAST_ACCEL), **kw.get("settings", {})}
        kw.setdefault("rate_mm_s", None if firmware else FAST_RATE_MM_S)
        kw.setdefault("homing_s", FAST_HOMING_S)
        kw.setdefault("alarm_delay_s", FAST_ALARM_DELAY_S)
        kw.setdefault("boot_s", FAST_BOOT_S)
        emu = GrblEmulator(**kw) if firmware else GrblEmulator.for_rig(**kw)
        emu.baud = baud if baud is not None else (float(os.environ.get("REFLECTSCAN_EMU_BAUD", 0)) or None)
        made.append(emu.start())
        return emu

    yield factory
    for emu in made:
        emu.close()


@pytest.fixture
def grbl_mover(rig: Rig) -> Iterator[Callable[..., GrblMover]]:
    """Factory: ``grbl_mover(emulator, **kw)`` opens the real driver on the emulator's pty."""
    made: list[GrblMover] = []

    def factory(emu: GrblEmulator, **kw: Any) -> GrblMover:
        kw.setdefault("poll_hz", 100.0)
        kw.setdefault("reply_timeout", 0.5)
        kw.setdefault("banner_timeout", 0.5)
        kw.setdefault("homing_timeout", 2.0)
        kw.setdefault("move_timeout", 3.0)
        m = GrblMover.open(emu.port, kw.pop("rig", rig), **kw)
        made.append(m)
        return m

    yield factory
    for m in made:
        m.close()


@pytest.fixture
def raw_port() -> Iterator[Callable[[str], serial.Serial]]:
    """Factory: a plain pyserial port on an emulator, to talk GRBL by hand."""
    made: list[serial.Serial] = []

    def factory(port: str) -> serial.Serial:
        s = serial.Serial(port, 115200, timeout=0.5)
        made.append(s)
        return s

    yield factory
    for s in made:
        s.close()


@pytest.fixture
def source() -> TinySource:
    return TinySource()


@pytest.fixture
def scanner_emulator(source: TinySource) -> Iterator[Callable[..., ScannerEmulator]]:
    """Factory: ``scanner_emulator(source=None, **kw)`` starts a :class:`ScannerEmulator`."""
    made: list[ScannerEmulator] = []

    def factory(src: Any = None, **kw: Any) -> ScannerEmulator:
        kw.setdefault("column_period_s", 0.0005)
        kw.setdefault("homing_s", 0.01)
        emu = ScannerEmulator(src if src is not None else source, **kw).start()
        made.append(emu)
        return emu

    yield factory
    for emu in made:
        emu.close()


@pytest.fixture
def serial_scanner() -> Iterator[Callable[..., SerialScanner]]:
    """Factory: ``serial_scanner(emulator, **kw)`` opens the real driver on the emulator's pty."""
    made: list[SerialScanner] = []

    def factory(emu: ScannerEmulator, **kw: Any) -> SerialScanner:
        kw.setdefault("reply_timeout", 0.5)
        kw.setdefault("column_timeout", 0.3)
        kw.setdefault("homing_timeout", 1.0)
        s = SerialScanner.open(emu.port, **kw)
        made.append(s)
        return s

    yield factory
    for s in made:
        s.close()

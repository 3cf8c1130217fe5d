"""The scanner head on a pseudo-terminal: the protocol of ``docs/scanner_protocol.md``.

Columns come from a *column source*: any object with ``width``, ``height``,
``rig``, ``range_image() -> (H, W, 3) float32`` and ``texture(light) -> (H,
W, 3) float32`` (the simulator, :class:`core.sim.simulator.Simulator`, is one).
The image of a revolution is computed once when the revolution starts, then
streamed one column every ``column_period_s``, as a real head delivers them
while it turns.  Faults (:mod:`hardware.faults`, ``@R.C`` = revolution R,
column C): ``silence``, ``disconnect``, ``garbage`` (noise bytes before the
column), ``corrupt`` (one byte of the column flipped after its CRC was
computed), ``alarm:N`` (the head stops: an ``E`` frame, code 6 hardware fault, its text naming N).
"""

from __future__ import annotations

import random
import time
from typing import Any

import numpy as np

from hardware import scanner_frames as fr
from hardware.faults import Fault, FaultPlan
from hardware.pty_server import PtyServer

MODEL = "ReflectScan-Emu 3030"
FIRMWARE = "1.0"


class ScannerEmulator(PtyServer):
    """Serve the scanner protocol on a pty.

    Parameters
    ----------
    source : the column source.
    column_period_s : time between two columns, s (0 streams as fast as the line takes).
    homing_s : duration of HOME, s.
    faults : fault plan.
    serial : the serial number it reports.
    """

    def __init__(self, source: Any, *, column_period_s: float = 0.001, homing_s: float = 0.02,
                 faults: str | list[Fault] | None = None, serial: str = "EMU-0001", seed: int = 0):
        super().__init__("scanner", tick_s=0.002)
        self.source = source
        self.column_period_s = float(column_period_s)
        self.homing_s = float(homing_s)
        self.faults = faults if isinstance(faults, FaultPlan) else FaultPlan(faults)
        self.serial = serial
        self.rng = random.Random(seed)
        self.homed = False
        self.revolutions = 0
        self.commands: list[str] = []
        self._seq = 0
        self._line = b""
        self._home_until: float | None = None
        self._image: np.ndarray | None = None
        self._kind = ""
        self._col = 0
        self._due = 0.0

    # ---------------------------------------------------------------- send
    def _send(self, kind: bytes, payload: bytes) -> None:
        self.write(fr.encode(kind, self._seq, payload))
        self._seq += 1

    def _reply(self, text: str) -> None:
        self._send(b"R", text.encode("ascii"))

    def _error(self, code: int, text: str) -> None:
        self.write(fr.encode_error(self._seq, code, text))
        self._seq += 1

    # ------------------------------------------------------------- receive
    def on_bytes(self, data: bytes) -> None:
        self._line += data
        while b"\n" in self._line:
            raw, self._line = self._line.split(b"\n", 1)
            line = raw.decode("ascii", "replace").strip()
            if line:
                self.commands.append(line)
                self._command(line.upper().split(), time.monotonic())

    def _command(self, words: list[str], now: float) -> None:
        cmd, args = words[0], words[1:]
        if cmd == "ABORT":
            if self._image is not None:
                at = self._col
                self._image = None
                self._reply(f"ABORTED {self._kind} rev={self.revolutions} at={at}")
            else:
                self._reply("ABORTED idle")
            return
        if self._image is not None or self._home_until is not None:
            return self._error(fr.ERR_BUSY, f"busy: {cmd} refused while a revolution or homing runs")
        if cmd == "ID":
            w, h = self.source.width, self.source.height
            return self._reply(f"RSCAN1 model={MODEL.replace(' ', '_')} serial={self.serial} fw={FIRMWARE} "
                               f"width={w} height={h} lights={self.source.rig.n_lights}")
        if cmd == "HOME":
            self._home_until = now + self.homing_s
            return
        if cmd in ("RANGE", "TEXTURE"):
            if not self.homed:
                return self._error(fr.ERR_NOT_HOMED, "not homed: send HOME first")
            if cmd == "TEXTURE":
                try:
                    light = int(args[0])
                    self.source.rig.check_light(light)
                except Exception:  # missing, not a number, or not a candidate
                    return self._error(fr.ERR_BAD_ARGUMENT,
                                       f"TEXTURE needs a light index 0..{self.source.rig.n_lights - 1}")
                image, kind = self.source.texture(light), f"TEXTURE {light}"
            else:
                image, kind = self.source.range_image(), "RANGE"
            self.revolutions += 1
            self._image = np.ascontiguousarray(image, dtype=np.float32)
            self._kind, self._col = kind, 0
            h, w = self._image.shape[:2]
            self._reply(f"START {kind} rev={self.revolutions} width={w} height={h}")
            self._due = time.monotonic()
            return
        self._error(fr.ERR_UNKNOWN_COMMAND, f"unknown command {cmd!r} (ID, HOME, RANGE, TEXTURE n, ABORT)")

    # ----------------------------------------------------------------- time
    def next_timeout(self) -> float:
        if self._image is not None:
            return max(0.0, min(self.tick_s, self._due - time.monotonic()))
        return self.tick_s

    def tick(self, now: float) -> None:
        if self._home_until is not None and now >= self._home_until:
            self._home_until = None
            self.homed = True
            self._reply("HOMED")
        while self._image is not None and now >= self._due:
            self._stream_one()
            self._due += self.column_period_s
            if self._silent or self._master < 0:
                return

    def _stream_one(self) -> None:
        assert self._image is not None
        k = self._col
        w = self._image.shape[1]
        frame = fr.encode_column(self._seq, self.revolutions, k, self._image[:, k, :])
        for fault in self.faults.take_scanner(self.revolutions, k, w):
            if fault.kind == "silence":
                return self.go_silent()
            if fault.kind == "disconnect":
                return self.disconnect()
            if fault.kind == "garbage":
                self.write(bytes(self.rng.randrange(256) for _ in range(40)))
            elif fault.kind == "corrupt":
                b = bytearray(frame)
                b[fr.HEADER.size + fr.COLUMN_HEAD.size + 5] ^= 0x40
                frame = bytes(b)
            elif fault.kind == "alarm":
                self._image = None
                return self._error(fr.ERR_HARDWARE, f"head stopped at column {k}: hardware fault {fault.code}")
        self.write(frame)
        self._seq += 1
        self._col += 1
        if self._col == w:
            self._image = None
            self._send(b"D", f"END {self._kind} rev={self.revolutions} columns={w}".encode("ascii"))

"""Scanner driver over a serial line: the protocol of ``docs/scanner_protocol.md``.

Commands go out as ASCII lines; everything comes back in CRC-32 checked
frames (:mod:`hardware.scanner_frames`).  A reader thread owns the input,
decodes frames, fills the revolution's image column by column (float32 bit
for bit), reports progress and watches the timeouts: ``reply_timeout`` for a
reply, ``column_timeout`` between two columns, ``homing_timeout`` for HOME.
One operation runs at a time.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import Cancelled
from hardware import scanner_frames as fr
from hardware import transport
from hardware.errors import CommandRefused, DeviceError, DeviceTimeout, Disconnected, ProtocolError
from hardware.protocols import ColumnCallback, ScannerInfo
from hardware.status import Status

ERROR_TEXT = {
    fr.ERR_UNKNOWN_COMMAND: "unknown command",
    fr.ERR_BAD_ARGUMENT: "bad argument",
    fr.ERR_BUSY: "busy",
    fr.ERR_NOT_HOMED: "not homed",
    fr.ERR_ABORTED: "aborted",
    fr.ERR_HARDWARE: "hardware fault",
}


@dataclass
class _Op:
    what: str
    command: str
    expect: str                      # prefix of the reply that starts (or ends) it
    status: Status
    timeout: float
    deadline: float
    on_column: ColumnCallback | None = None
    streaming: bool = False
    image: np.ndarray | None = None
    next_col: int = 0
    rev: int = 0
    reply: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


class SerialScanner:
    """A scanner head on a serial line.

    Parameters
    ----------
    transport : an open ``serial.Serial`` (or alike) with a short read timeout.
    name : device name for messages.
    reply_timeout, column_timeout, homing_timeout : s (see module docstring).
    """

    def __init__(self, transport: Any, *, name: str | None = None, reply_timeout: float = 2.0,
                 column_timeout: float = 2.0, homing_timeout: float = 60.0):
        self._t = transport
        self.name = name or f"scanner on {getattr(transport, 'port', None) or 'serial line'}"
        self.reply_timeout = reply_timeout
        self.column_timeout = column_timeout
        self.homing_timeout = homing_timeout
        self.bad_frames = 0
        self.stray_frames = 0
        self._frames = fr.FrameReader()
        self._lock = threading.Lock()
        self._wlock = threading.Lock()
        self._op: _Op | None = None
        self._disconnected: Disconnected | None = None
        self._closing = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name="reflectscan-scanner-reader", daemon=True)
        self._reader.start()

    @classmethod
    def open(cls, port: str, *, baudrate: int = 921600, **kw: Any) -> SerialScanner:
        """Open ``port`` with pyserial.  Raises Disconnected if it cannot be opened."""
        import serial

        try:
            t = serial.Serial(port, baudrate, timeout=0.05, write_timeout=2.0)
        except (serial.SerialException, OSError) as e:
            raise Disconnected(f"scanner on {port}", f"cannot open the port ({e})",
                               "check the port name (reflectscan ports), the cable and permissions") from None
        return cls(t, name=f"scanner on {port}", **kw)

    @property
    def skipped_bytes(self) -> int:
        """Noise bytes skipped between frames so far."""
        return self._frames.skipped

    # ================================================================ public
    def identify(self) -> ScannerInfo:
        st = self._start("identify", "ID", "RSCAN1", self.reply_timeout)
        text = st.wait(self.reply_timeout + 1.0)
        kv = dict(w.split("=", 1) for w in text.split()[1:] if "=" in w)
        try:
            return ScannerInfo(kv.pop("model", "?").replace("_", " "), kv.pop("serial", "?"), kv.pop("fw", "?"),
                               int(kv.pop("width")), int(kv.pop("height")), int(kv.pop("lights", 0)), kv)
        except (KeyError, ValueError):
            raise ProtocolError(self.name, f"identification reply {text!r} lacks width/height") from None

    def home(self) -> Status:
        return self._start("homing", "HOME", "HOMED", self.homing_timeout)

    def range_revolution(self, on_column: ColumnCallback | None = None) -> Status:
        return self._start("range revolution", "RANGE", "START RANGE", self.reply_timeout, on_column)

    def texture_revolution(self, light_index: int, on_column: ColumnCallback | None = None) -> Status:
        return self._start(f"texture revolution of light {int(light_index)}", f"TEXTURE {int(light_index)}",
                           f"START TEXTURE {int(light_index)}", self.reply_timeout, on_column)

    def abort(self) -> None:
        with self._lock:
            op, self._op = self._op, None
        with contextlib.suppress(Disconnected):
            self._write(b"ABORT\n")
        if op is not None:
            op.status.try_set_exception(Cancelled(f"{self.name}: {op.what} aborted by the operator; "
                                                  "completed revolutions are kept"))

    def close(self) -> None:
        self._closing.set()
        transport.release(self._t, self._reader)
        with self._lock:
            op, self._op = self._op, None
        if op is not None:
            op.status.try_set_exception(Disconnected(self.name, "the driver was closed", "reconnect the scanner"))
        transport.close(self._t)

    def __enter__(self) -> SerialScanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ================================================================ internals
    def _start(self, what: str, command: str, expect: str, timeout: float,
               on_column: ColumnCallback | None = None) -> Status:
        st = Status(self.name, what)
        with self._lock:
            if self._disconnected is not None or self._closing.is_set():
                st.set_exception(self._disconnected or Disconnected(self.name, "the driver is closed",
                                                                    "reconnect the scanner"))
                return st
            if self._op is not None:
                st.set_exception(DeviceError(self.name, f"busy with {self._op.what}",
                                             "wait for it to finish or abort it"))
                return st
            self._op = _Op(what, command, expect, st, timeout, time.monotonic() + timeout, on_column)
        try:
            self._write(command.encode("ascii") + b"\n")
        except Disconnected as e:
            self._fail(e)
        return st

    def _write(self, data: bytes) -> None:
        try:
            transport.write(self._t, self._wlock, data)
        except Exception as e:
            exc = Disconnected(self.name, f"cannot write to the serial line ({e})")
            with self._lock:
                self._disconnected = exc
            raise exc from None

    def _fail(self, exc: BaseException, op: _Op | None = None) -> None:
        with self._lock:
            if op is None:
                op = self._op
            if op is not None and self._op is op:
                self._op = None
        if op is not None:
            op.status.try_set_exception(exc)

    def _read_loop(self) -> None:
        while not self._closing.is_set():
            try:
                data = self._t.read(max(1, self._t.in_waiting))
            except Exception as e:
                if not self._closing.is_set():
                    exc = Disconnected(self.name, transport.line_failed(e))
                    with self._lock:
                        self._disconnected = exc
                    self._fail(exc)
                return
            for frame in self._frames.feed(data) if data else ():
                self._dispatch(frame)
            self._watch_deadline()

    def _watch_deadline(self) -> None:
        op = self._op
        if op is None or time.monotonic() <= op.deadline:
            return
        if op.streaming:
            problem = (f"no column for {self.column_timeout:g} s during the {op.what} "
                       f"(got {op.next_col} of {op.image.shape[1] if op.image is not None else '?'})")
        else:
            problem = f"no reply to {op.command!r} within {op.timeout:g} s"
        self._fail(DeviceTimeout(self.name, problem, "check power and cable, reconnect and rerun the revolution; "
                                 "completed revolutions are kept"), op)
        with contextlib.suppress(Disconnected):
            self._write(b"ABORT\n")

    def _dispatch(self, frame: fr.Frame | fr.BadFrame) -> None:
        op = self._op
        if isinstance(frame, fr.BadFrame):
            self.bad_frames += 1
            if op is not None:
                self._fail(ProtocolError(self.name, f"frame {frame.seq} ({frame.kind.decode()!s}, "
                                         f"{frame.length} bytes) failed its CRC-32 check during the {op.what}"), op)
                with contextlib.suppress(Disconnected):
                    self._write(b"ABORT\n")
            return
        if op is None:
            self.stray_frames += 1      # late frames of an aborted revolution, stale replies
            return
        if frame.kind == b"E":
            code, text = fr.decode_error(frame.payload)
            self._fail(CommandRefused(self.name, code, op.command,
                                      f"{op.command!r} refused with ERR {code} ({ERROR_TEXT.get(code, '?')}): {text}",
                                      "home the scanner first" if code == fr.ERR_NOT_HOMED
                                      else "check the scanner, reconnect and rerun the revolution"), op)
        elif frame.kind == b"R":
            self._reply(op, frame.text)
        elif frame.kind == b"C":
            self._column(op, frame)
        elif frame.kind == b"D":
            if not op.streaming or op.image is None:
                self.stray_frames += 1
                return
            w = op.image.shape[1]
            if op.next_col != w:
                return self._fail(ProtocolError(self.name, f"revolution ended after {op.next_col} of {w} columns"), op)
            self._finish(op, op.image)

    def _reply(self, op: _Op, text: str) -> None:
        if not text.startswith(op.expect):
            self.stray_frames += 1
            return
        if op.expect.startswith("START"):
            kv = dict(w.split("=", 1) for w in text.split() if "=" in w)
            try:
                w, h, op.rev = int(kv["width"]), int(kv["height"]), int(kv["rev"])
            except (KeyError, ValueError):
                return self._fail(ProtocolError(self.name, f"bad start reply {text!r}"), op)
            op.image = np.full((h, w, 3), np.nan, dtype=np.float32)
            op.streaming = True
            op.deadline = time.monotonic() + self.column_timeout
        else:
            self._finish(op, text)

    def _column(self, op: _Op, frame: fr.Frame) -> None:
        if not op.streaming or op.image is None:
            self.stray_frames += 1
            return
        try:
            rev, k, col = fr.decode_column(frame.payload)
        except ValueError as e:
            return self._fail(ProtocolError(self.name, str(e)), op)
        if rev != op.rev:
            self.stray_frames += 1
            return
        h, w, _ = op.image.shape
        if k != op.next_col or col.shape != (h, 3):
            return self._fail(ProtocolError(self.name, f"expected column {op.next_col} of shape ({h}, 3), "
                                            f"got column {k} of shape {col.shape}"), op)
        op.image[:, k, :] = col
        op.next_col += 1
        op.deadline = time.monotonic() + self.column_timeout
        if op.on_column is not None:
            try:
                op.on_column(k, col)
            except Exception as e:  # the caller's callback failed: stop the revolution, report it
                self._fail(e, op)
                self._write(b"ABORT\n")
                return
        op.status.update_progress(op.next_col / w)

    def _finish(self, op: _Op, result: Any) -> None:
        with self._lock:
            if self._op is op:
                self._op = None
        if not op.status.done:
            op.status.set_finished(result)

"""Binary frames of the scanner serial protocol (docs/scanner_protocol.md, "Device to host: frames only").

Every byte the head sends is inside a frame: magic ``b"RS"``, type (``R`` reply, ``E`` error,
``C`` column, ``D`` revolution done), version 1, sequence number u32, payload length u32, the
payload, and the CRC-32 (``zlib.crc32``) of everything before it, all little-endian.  A column
payload is revolution, column, height, channels (3) as u32, then ``height * 3`` float32, row 0
first (X Y Z in mm or linear R G B per row, NaN an invalid pixel).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

MAGIC = b"RS"
VERSION = 1
HEADER = struct.Struct("<2scBII")
CRC = struct.Struct("<I")
COLUMN_HEAD = struct.Struct("<IIII")
TYPES = (b"R", b"E", b"C", b"D")
#: no frame is larger (a column of 65535 rows is 786 kB)
MAX_PAYLOAD = 1 << 20

#: error codes of ``E`` frames
ERR_UNKNOWN_COMMAND = 1
ERR_BAD_ARGUMENT = 2
ERR_BUSY = 3
ERR_NOT_HOMED = 4
ERR_ABORTED = 5
ERR_HARDWARE = 6


@dataclass(frozen=True)
class Frame:
    """One decoded frame."""

    kind: bytes
    seq: int
    payload: bytes

    @property
    def text(self) -> str:
        return self.payload.decode("ascii", "replace")


@dataclass(frozen=True)
class BadFrame:
    """A frame whose CRC-32 did not match (the header was plausible)."""

    kind: bytes
    seq: int
    length: int


def encode(kind: bytes, seq: int, payload: bytes) -> bytes:
    """One frame as bytes."""
    head = HEADER.pack(MAGIC, kind, VERSION, seq & 0xFFFFFFFF, len(payload))
    body = head + payload
    return body + CRC.pack(zlib.crc32(body))


def encode_column(seq: int, revolution: int, column: int, data: np.ndarray) -> bytes:
    """A ``C`` frame for column ``column`` of ``data`` (H, 3) float32 (sent bit for bit)."""
    col = np.ascontiguousarray(data, dtype="<f4")
    h, c = col.shape
    return encode(b"C", seq, COLUMN_HEAD.pack(revolution, column, h, c) + col.tobytes())


def decode_column(payload: bytes) -> tuple[int, int, np.ndarray]:
    """(revolution, column, (H, 3) float32) from a ``C`` payload.

    Raises
    ------
    ValueError if the payload length does not match its own header.
    """
    rev, col, h, c = COLUMN_HEAD.unpack_from(payload)
    n = h * c * 4
    if len(payload) != COLUMN_HEAD.size + n:
        raise ValueError(f"column payload of {len(payload)} bytes does not hold {h} x {c} floats")
    data = np.frombuffer(payload, dtype="<f4", count=h * c, offset=COLUMN_HEAD.size).reshape(h, c)
    return rev, col, data.astype(np.float32)


def encode_error(seq: int, code: int, text: str) -> bytes:
    return encode(b"E", seq, struct.pack("<H", code) + text.encode("ascii", "replace"))


def decode_error(payload: bytes) -> tuple[int, str]:
    (code,) = struct.unpack_from("<H", payload)
    return code, payload[2:].decode("ascii", "replace")


class FrameReader:
    """Incremental decoder: feed bytes, get frames; noise between frames is skipped.

    Attributes
    ----------
    skipped : bytes discarded while looking for a frame start.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped = 0

    def feed(self, data: bytes) -> list[Frame | BadFrame]:
        """Add bytes; return every complete frame (``BadFrame`` for a CRC mismatch)."""
        self._buf += data
        out: list[Frame | BadFrame] = []
        while True:
            i = self._buf.find(MAGIC)
            if i < 0:
                keep = 1 if self._buf.endswith(MAGIC[:1]) else 0
                self.skipped += len(self._buf) - keep
                del self._buf[:len(self._buf) - keep]
                return out
            if i:
                self.skipped += i
                del self._buf[:i]
            if len(self._buf) < HEADER.size:
                return out
            _, kind, version, seq, n = HEADER.unpack_from(self._buf)
            if kind not in TYPES or version != VERSION or n > MAX_PAYLOAD:
                self.skipped += 1       # a false start inside noise: slide on
                del self._buf[:1]
                continue
            total = HEADER.size + n + CRC.size
            if len(self._buf) < total:
                return out
            body = bytes(self._buf[:HEADER.size + n])
            (crc,) = CRC.unpack_from(self._buf, HEADER.size + n)
            del self._buf[:total]
            if zlib.crc32(body) != crc:
                out.append(BadFrame(kind, seq, n))
            else:
                out.append(Frame(kind, seq, body[HEADER.size:]))

"""The serial line's own time for the emulators: bytes cross a UART at ``baud`` / 10 bytes per second.

A pty carries bytes at once; a real controller's line at 115200 baud takes 86.8 us a byte (a start bit, 8 data
bits, a stop bit), so 100 ``?`` in one write trickle in over 8.7 ms and a 70-byte status report takes 6 ms
to arrive.  :class:`Pacer` holds the bytes of one direction and lets them through at that rate; used by
:class:`hardware.pty_server.PtyServer` when its ``baud`` is set (docs/hardware.md, "The GRBL emulator").
"""

from __future__ import annotations

#: bytes whose arrival the reader acts on at once: line ends, Grbl's real-time bytes (?, !, ~, 0x18, over 0x7F)
_PROMPT = frozenset(b"\n\r?!~\x18") | frozenset(range(0x80, 0x100))


class Pacer:
    """One direction of a UART: bytes queued at a time come out one per ``10 / baud`` s, in order."""

    def __init__(self, baud: float):
        self.byte_s = 10.0 / float(baud)
        self._queue = bytearray()
        self._next = 0.0           # time.monotonic() at which the first queued byte has fully crossed, s

    def __len__(self) -> int:
        return len(self._queue)

    def push(self, data: bytes, now: float) -> None:
        """Queue ``data`` sent at ``now`` (s): it starts crossing once the bytes before it have."""
        if not self._queue:
            self._next = now + self.byte_s
        self._queue += data

    def take(self, now: float) -> bytes:
        """The bytes that have fully crossed by ``now`` (s), removed from the queue."""
        if not self._queue or now < self._next:
            return b""
        n = min(len(self._queue), 1 + int((now - self._next) / self.byte_s))
        out = bytes(self._queue[:n])
        del self._queue[:n]
        self._next += n * self.byte_s
        return out

    def wake(self, now: float) -> float | None:
        """Seconds from ``now`` until the next byte worth acting on has crossed (a line end, a real-time byte;
        else the last one); None if nothing is queued."""
        if not self._queue:
            return None
        k = next((i for i, b in enumerate(self._queue) if b in _PROMPT), len(self._queue) - 1)
        return max(0.0, self._next + k * self.byte_s - now)

"""The Grbl emulator's serial side: the RX interrupt, real-time bytes, the 128-byte buffer, the port-open reset.

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`.  As ``grbl/serial.c`` does, 0x18, ``?``
``!`` ``~`` and the bytes over 0x7F are picked off as they arrive (0x84 safety door, 0x85 jog
cancel, 0x90-0xA1 overrides: :mod:`hardware.grbl_emu_overrides`; other extended bytes are
dropped), the rest fill the 128-byte RX buffer.  Opening the
port resets the board (DTR on an Arduino): ``open_noise`` is what the line carries before that banner (an adapter's or a
bootloader's bytes); :meth:`EmulatorSerial.reset_while_answering` makes the board reset again in
the middle of an answer (a second DTR pulse, a brown-out), for tests.  docs/hardware.md,
"The GRBL emulator".
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from hardware.grbl_emu_commands import RX_BUFFER
from hardware.pty_server import PtyServer

#: serial.h: TX_BUFFER_SIZE (without line numbers), bytes
TX_BUFFER = 104


class EmulatorSerial:
    """Receive side and port-open reset of the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    state: str
    open_noise: bytes
    boot_s: float
    _buf: bytes
    _boot_at: float | None
    _busy_until: float | None
    _homing: object | None
    _pending_lines: list[str]
    _report_pending: bool
    _power_boot: bool
    hung: bool                         # a blank EEPROM's power-up: hung with interrupts off
    _cut: tuple[str, int, int] | None  # (line, answer lines before the reset, times) from reset_while_answering
    _cut_left: int | None              # answer lines still written before the reset; 0: resetting

    if TYPE_CHECKING:   # GrblEmulator's and the other mixins' methods, called from here
        def soft_reset(self, now: float | None = None) -> None: ...
        def tick(self, now: float) -> None: ...
        def _free(self) -> bool: ...
        def _feed_hold(self, now: float) -> None: ...
        def _cycle_start(self, now: float) -> None: ...
        def _door_event(self, now: float) -> None: ...
        def _override(self, b: int, now: float) -> None: ...
        def _boot(self, *, power_cycle: bool, now: float | None = None) -> None: ...
        def _halt(self, now: float) -> None: ...
        def write(self, data: bytes) -> None: ...
        def tx_backlog(self) -> int: ...

    def on_connect(self) -> None:
        """Opening the port resets the board (DTR on an Arduino): ``open_noise``, then a power-up banner."""
        if self.open_noise:
            self.write(self.open_noise)
        self._boot(power_cycle=True)

    def reset_while_answering(self, line: str, after: int = 1, times: int = 1) -> None:
        """For tests: the next ``times`` times ``line`` is executed, the board resets (a hardware reset, as
        a second DTR pulse or a brown-out: position lost) once ``after`` lines of its answer are out; the
        rest of the answer is lost."""
        self._cut = (line, int(after), int(times))

    def _answering(self, line: str) -> None:
        """``line`` is about to be executed: arm the reset planned for it, if any."""
        if self._cut is not None and self._cut[0] == line:
            text, after, times = self._cut
            self._cut_left, self._cut = after, ((text, after, times - 1) if times > 1 else None)

    def write_line(self, text: str) -> None:
        """Send ``text`` + CR LF, unless a planned reset cuts the answer here."""
        if self._cut_left is not None:
            if self._cut_left <= 0:
                return                           # resetting: nothing more comes out
            self._cut_left -= 1
            if self._cut_left == 0:
                PtyServer.write_line(self, text)  # type: ignore[arg-type]
                now = time.monotonic()
                self._halt(now)
                self._power_boot, self._boot_at = True, now + self.boot_s
                return
        PtyServer.write_line(self, text)  # type: ignore[arg-type]

    def on_bytes(self, data: bytes) -> None:
        """The serial RX interrupt (grbl/serial.c): real-time bytes picked off, the rest buffered."""
        now = time.monotonic()
        if self.hung:
            return                               # interrupts off: nothing is received
        for b in data:
            if b == 0x18:
                self.soft_reset(now)
                self._buf = b""
            elif self._boot_at is not None:
                continue                         # booting: the serial buffer is reset
            elif b in b"?!~" or b >= 0x80:
                self._realtime(b, now)
            elif self._blocked() and self._rx_used() >= RX_BUFFER:
                continue                         # RX buffer full: the byte is lost, as on the board
            elif b in (0x0A, 0x0D):
                self._pending_lines.append(self._buf.decode("ascii", "replace"))
                self._buf = b""
                self.tick(now)                   # the main loop takes the line at once if it is free
            else:
                self._buf += bytes([b])
        self.tick(now)

    def _realtime(self, b: int, now: float) -> None:
        """``?`` ``!`` ``~``, 0x84 (safety door), 0x85 (jog cancel), 0x90-0xA1 (overrides); other bytes
        over 0x7F are dropped."""
        if b == ord("?"):
            self._report_pending = True
        elif b == ord("!"):
            self._feed_hold(now)
        elif b == ord("~"):
            self._cycle_start(now)
        elif b == 0x84:
            self._door_event(now)
        elif b == 0x85 and self.state == "Jog":
            self._feed_hold(now)
        elif 0x90 <= b <= 0xA1:
            self._override(b, now)

    def _may_report(self) -> bool:
        """A ``?`` is answered now: not busy, booting or homing, and (at a paced ``baud``) the last report is all
        in the 104-byte TX buffer (serial.c: serial_write() waits while it is full, the main program with it)."""
        return (self._busy_until is None and self._boot_at is None and self._homing is None
                and self.tx_backlog() <= TX_BUFFER)

    def _blocked(self) -> bool:
        return bool(self._pending_lines) or not self._free()

    def _rx_used(self) -> int:
        """Bytes waiting in the 128-byte RX buffer: the queued lines with their ends, and the line
        being typed while the main loop is busy (when free, Grbl has moved it into its line buffer)."""
        queued = sum(len(line) + 1 for line in self._pending_lines)
        return queued + (len(self._buf) if self._blocked() else 0)

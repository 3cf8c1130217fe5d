"""Serve the far end of a serial line on a pseudo-terminal.

An emulator owns the master side of ``os.openpty()``; the driver under test
opens ``server.port`` (``os.ttyname`` of the slave) with ``serial.Serial``,
exactly as it would open ``/dev/ttyUSB0``.  One thread runs the emulator's
event loop; :meth:`PtyServer.close` stops it and closes both descriptors.

Running emulators can register their port in a small runtime file (one JSON
per process, removed on exit) so that ``reflectscan ports`` lists them.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import threading
import time
import tty
from pathlib import Path
from typing import Any

from hardware.serial_pace import Pacer


def registry_dir() -> Path:
    """Folder of the emulator port files.

    ``$REFLECTSCAN_EMULATOR_DIR`` if set, else ``$XDG_RUNTIME_DIR/reflectscan-emulators``,
    else ``/tmp/reflectscan-emulators``.
    """
    env = os.environ.get("REFLECTSCAN_EMULATOR_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    return Path(xdg) / "reflectscan-emulators" if xdg else Path("/tmp/reflectscan-emulators")


def running_emulators() -> list[dict[str, Any]]:
    """Registered emulators whose process is still alive: dicts with kind, port, pid, faults."""
    out: list[dict[str, Any]] = []
    folder = registry_dir()
    if not folder.is_dir():
        return out
    for f in sorted(folder.glob("*.json")):
        try:
            d = json.loads(f.read_text(encoding="utf-8"))
            os.kill(int(d["pid"]), 0)
        except (OSError, ValueError, KeyError, json.JSONDecodeError):
            continue  # stale file of a killed emulator: ignore it
        if Path(d.get("port", "")).exists():
            out.append(d)
    return out


class PtyServer:
    """Base of the emulators: a pty pair and one event-loop thread.

    Subclasses implement :meth:`on_bytes` (bytes written by the driver) and
    :meth:`tick` (called every loop, at least every ``tick_s`` seconds) and
    send with :meth:`write`.

    Parameters
    ----------
    kind : ``"mover"`` or ``"scanner"``, for the thread name and the registry.
    tick_s : loop period when the driver is quiet, s.
    """

    def __init__(self, kind: str, tick_s: float = 0.002):
        self.kind = kind
        self.tick_s = tick_s
        self._master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no newline translation
        self.port = os.ttyname(slave)
        # the slave is closed here: the master then sees a hang-up until a driver
        # opens the port, which is how the emulator notices a client (as DTR resets an Arduino)
        os.close(slave)
        self._slave = -1
        self._client = False
        self._connect_at: float | None = None
        #: seconds between the driver opening the port and :meth:`on_connect`
        #: (pyserial flushes its input just after opening, as a real board boots)
        self.connect_delay_s = 0.05
        self._stop = threading.Event()
        self._silent = False
        self._lock = threading.RLock()
        self._registry_file: Path | None = None
        self._thread = threading.Thread(target=self._loop, name=f"reflectscan-{kind}-emulator", daemon=True)
        self._rx: Pacer | None = None
        self._tx: Pacer | None = None

    @property
    def baud(self) -> float | None:
        """The line's rate, baud (10 bits a byte): what the driver writes reaches :meth:`on_bytes`, and what
        :meth:`write` sends reaches the driver, at that rate (:mod:`hardware.serial_pace`); None (the default):
        at once, as the pty carries them."""
        return None if self._rx is None else 10.0 / self._rx.byte_s

    @baud.setter
    def baud(self, value: float | None) -> None:
        with self._lock:
            self._rx, self._tx = (None, None) if value is None else (Pacer(value), Pacer(value))

    # ------------------------------------------------------------ lifecycle
    def start(self) -> PtyServer:
        """Start serving; return self."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the loop, close the pty and remove the registry file (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        self._close_fds()
        if self._registry_file is not None:
            with contextlib.suppress(FileNotFoundError):
                self._registry_file.unlink()
            self._registry_file = None

    def __enter__(self) -> PtyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def alive(self) -> bool:
        """True while the loop runs and the line is connected."""
        return self._thread.is_alive() and self._master >= 0

    def register(self, faults: str = "") -> Path:
        """Write the runtime file that ``reflectscan ports`` reads; removed by :meth:`close`."""
        folder = registry_dir()
        folder.mkdir(parents=True, exist_ok=True)
        f = folder / f"{os.getpid()}-{self.kind}-{Path(self.port).name}.json"
        f.write_text(json.dumps({"kind": self.kind, "port": self.port, "pid": os.getpid(),
                                 "faults": faults, "started": time.time()}), encoding="utf-8")
        self._registry_file = f
        return f

    # -------------------------------------------------------------- faults
    def go_silent(self) -> None:
        """Stop answering: input is read and dropped, nothing is written."""
        self._silent = True

    def disconnect(self) -> None:
        """Close the line as a pulled cable does (the driver's next read fails)."""
        self._close_fds()

    def _close_fds(self) -> None:
        with self._lock:
            for name in ("_master", "_slave"):
                fd = getattr(self, name)
                if fd >= 0:
                    with contextlib.suppress(OSError):
                        os.close(fd)
                    setattr(self, name, -1)

    # ------------------------------------------------------------- I/O
    def write(self, data: bytes) -> None:
        """Send bytes to the driver (dropped when silent or disconnected; at :attr:`baud` if set)."""
        with self._lock:
            if self._silent or self._master < 0:
                return
            if self._tx is not None:
                self._tx.push(data, time.monotonic())
                return
            self._write_now(data)

    def _write_now(self, data: bytes) -> None:
        with self._lock:
            view = memoryview(data)
            while view:
                try:
                    n = os.write(self._master, view)
                except BlockingIOError:
                    time.sleep(0.001)
                    continue
                except OSError:
                    return
                view = view[n:]

    def write_line(self, text: str) -> None:
        """Send ``text`` + CR LF (GRBL's line ending); characters up to U+00FF as one byte each."""
        self.write(text.encode("latin-1") + b"\r\n")

    @property
    def connected(self) -> bool:
        """True while a driver holds the port open."""
        return self._client

    def _loop(self) -> None:
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        while not self._stop.is_set():
            fd = self._master
            if fd < 0:
                return
            try:
                events = poller.poll(self._timeout() * 1000.0)
            except (OSError, ValueError):
                return
            mask = 0
            for _, ev in events:
                mask |= ev
            if mask & select.POLLNVAL:
                return
            hangup = bool(mask & select.POLLHUP) and not mask & select.POLLIN
            if hangup:
                if self._client:
                    self._client = False
                    self.baud = self.baud        # the port closed: what was on the line is gone
                    self.on_disconnect()
                time.sleep(self.tick_s)
                continue
            self._serve(fd, mask)

    def _serve(self, fd: int, mask: int) -> None:
        """One poll round with a driver on the port: connect (after the delay), read, tick."""
        if not self._client:
            self._client = True
            self._connect_at = time.monotonic() + self.connect_delay_s
        if self._connect_at is not None and time.monotonic() >= self._connect_at:
            self._connect_at = None
            if not self._silent:
                self.on_connect()
        if mask & select.POLLIN:
            try:
                data = os.read(fd, 4096)
            except OSError:
                data = b""
            if data and not self._silent:
                self._received(data)
        self._pace(time.monotonic())
        if not self._silent and self._master >= 0 and self._connect_at is None:
            self.tick(time.monotonic())

    def _received(self, data: bytes) -> None:
        if self._rx is None:
            self.on_bytes(data)
        else:
            with self._lock:
                self._rx.push(data, time.monotonic())

    def _pace(self, now: float) -> None:
        """At :attr:`baud`: hand on the bytes that have crossed the line by ``now`` (s), both ways."""
        with self._lock:      # write() queues from other threads too
            got = b"" if self._rx is None else self._rx.take(now)
            out = b"" if self._tx is None else self._tx.take(now)
        if got and not self._silent:
            self.on_bytes(got)
        if out:
            self._write_now(out)

    def _timeout(self) -> float:
        """The loop's wait, s: the subclass's, or less until a paced byte worth acting on has crossed."""
        now, waits = time.monotonic(), [self.next_timeout()]
        with self._lock:
            waits += [w for p in (self._rx, self._tx) if p is not None for w in [p.wake(now)] if w is not None]
        return min(waits)

    def tx_backlog(self) -> int:
        """Bytes written but not yet across the line (0 without :attr:`baud`)."""
        return 0 if self._tx is None else len(self._tx)

    # --------------------------------------------------------- subclass API
    def on_connect(self) -> None:
        """A driver opened the port (after :attr:`connect_delay_s`)."""

    def on_disconnect(self) -> None:
        """The driver closed the port."""

    def next_timeout(self) -> float:
        """Seconds the loop may sleep waiting for input."""
        return self.tick_s

    def on_bytes(self, data: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def tick(self, now: float) -> None:
        """Advance time-driven behaviour (motion, streaming)."""

"""Helpers for the serial transports the drivers own (anything ``serial.Serial``-like)."""

from __future__ import annotations

import contextlib
import threading
from typing import Any


def release(transport: Any, *threads: threading.Thread, join_s: float = 5.0) -> None:
    """Wake a blocked read, join the driver's ``threads`` and close ``transport``.

    Safe to call twice and from one of the threads itself (it is not joined).
    """
    cancel = getattr(transport, "cancel_read", None)
    if cancel is not None:
        with contextlib.suppress(Exception):
            cancel()
    for th in threads:
        if th.is_alive() and th is not threading.current_thread():
            th.join(timeout=join_s)


def write(transport: Any, lock: threading.Lock, data: bytes) -> None:
    """Write ``data`` and flush it, holding ``lock`` (exceptions of the port propagate)."""
    with lock:
        transport.write(data)
        flush = getattr(transport, "flush", None)
        if flush is not None:
            flush()


def close(transport: Any) -> None:
    """Close ``transport``, ignoring a port that is already gone."""
    with contextlib.suppress(Exception):
        transport.close()


#: what pyserial (serialposix) says when a read finds the port gone: the pty's far end closed, a USB adapter unplugged
_GONE = ("returned no data", "Input/output error", "No such device")


def line_failed(e: BaseException) -> str:
    """The reason for a :class:`hardware.errors.Disconnected` from a failed read: a port that went away (the device
    powered off or unplugged: pyserial's "device reports readiness to read but returned no data", EIO) said as
    that, anything else with the port's own words."""
    if any(g in str(e) for g in _GONE):
        return "the serial line closed under the driver (the device lost power, or its USB cable was pulled)"
    return f"the serial line failed ({e})"

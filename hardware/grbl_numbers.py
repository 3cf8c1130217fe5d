"""Grbl 1.1h's numbers as the AVR makes them.

32-bit floats, ``read_float()`` (nuts_bolts.c) and ``printFloat()`` (print.c).  docs/hardware.md, "The GRBL
emulator".
"""

from __future__ import annotations

import numpy as np

#: inches per mm as report.c converts with $13=1 (INCH_PER_MM)
INCH_PER_MM = 0.0393701


def f32(v: float | np.floating) -> float:
    """``v`` as the AVR's 32-bit ``float`` holds it (Grbl computes every position in float)."""
    return float(np.float32(v))


def print_float(v: float | np.floating, decimals: int) -> str:
    """``v`` as print.c printFloat() writes it: in 32-bit float, times 100 (and 10) per decimal, plus 0.5,
    truncated: half away from zero (``0.0625`` is ``0.063``), and -0 is ``0.000``."""
    n = np.float32(v)
    sign = "-" if n < 0 else ""
    n = abs(n)
    d = decimals
    while d >= 2:
        n, d = np.float32(n * np.float32(100.0)), d - 2
    if d:
        n = np.float32(n * np.float32(10.0))
    digits = str(int(np.float32(n + np.float32(0.5)))).rjust(decimals + 1, "0")
    return sign + (f"{digits[:-decimals]}.{digits[-decimals:]}" if decimals else digits)


def read_float(text: str) -> float:
    """A number as Grbl's ``read_float()`` (nuts_bolts.c) makes it: its first 8 digits (leading
    zeros count) as an integer, later ones dropped, then scaled by float multiplications (0.01,
    0.1 or 10 at a time): ``"-9.8"`` is 98 x 0.1 in float, not the float nearest -9.8."""
    negative, body = text.startswith("-"), text.lstrip("+-")
    value, exp, n, decimal = 0, 0, 0, False
    for c in body:
        if c == ".":
            decimal = True
            continue
        n += 1
        if n <= 8:
            value, exp = value * 10 + int(c), exp - decimal
        elif not decimal:
            exp += 1
    v = np.float32(value)
    if v != 0:
        while exp <= -2:
            v, exp = np.float32(v * np.float32(0.01)), exp + 2
        if exp < 0:
            v = np.float32(v * np.float32(0.1))
        while exp > 0:
            v, exp = np.float32(v * np.float32(10.0)), exp - 1
    return float(-v if negative else v)

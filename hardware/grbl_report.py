"""Parsing Grbl 1.1's answers: status reports, ``$$`` settings, ``$#`` parameters.

Status report (gnea/grbl ``doc/markdown/interface.md``)::

    <Idle|MPos:-1.000,-1.000,-1.000|FS:0,0|Pn:X|WCO:-290.000,-480.000,0.000|Ov:100,100,100|A:F>

State (``Hold:0``, ``Door:1``: the sub-state after the colon), ``MPos`` or
``WPos`` (``$10``), ``FS`` (or ``F``) feed and spindle speed, optional
``Bf``, ``Ln``, ``Pn`` (limit/control pins), ``WCO`` (work coordinate offset,
``WPos = MPos - WCO``), ``Ov`` (overrides, %) and ``A`` (accessories: ``S``/``C``
spindle, ``F`` flood = the light relay, ``M`` mist).  Unknown fields are kept
out; a report without a position is not a report.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_REPORT = re.compile(r"^<([A-Za-z]+)(?::(\d+))?\|(.*)>$")
_SETTING = re.compile(r"^\$(\d+)=([-+]?\d*\.?\d+)$")
_PARAM = re.compile(r"^\[(G5[4-9]|G28|G30|G92|TLO|PRB):([-+\d.,]+)(?::\d)?\]$")
#: the lines in which Grbl prints bytes it stored (``$I=`` build info, ``$N0=``/``$N1=`` startup lines) as they
#: are: DEL (0x7F, which its serial line keeps) or bytes over 0x7F an EEPROM holds; control bytes, which
#: neither the line nor a sane EEPROM gives, mark noise
_STORED = re.compile(r"\[VER:[!-~]+:[ -\xff]*\]|\$N[01]=[ -\xff]*|>[ -\xff]*:(?:ok|error:\d+)")


@dataclass(frozen=True)
class GrblReport:
    """One parsed ``?`` status report.

    Attributes
    ----------
    state : ``Idle``, ``Run``, ``Hold``, ``Jog``, ``Alarm``, ``Door``, ``Check``, ``Home``, ``Sleep``.
    substate : the number after ``Hold:``/``Door:`` (``Hold:0`` = held, ready to resume), else None.
    mpos : (3,) machine position, mm, or None if the report gave WPos.
    wpos : (3,) work position, mm, or None if the report gave MPos.
    wco : (3,) work coordinate offset, mm, when the report carried it.
    feed : current speed, mm/min.
    spindle : spindle speed (``FS`` second value), 0 when absent.
    pins : triggered pins of ``Pn:`` (e.g. ``"XY"``), "" when absent.
    overrides : (feed, rapid, spindle) %, when the report carried ``Ov:``.
    accessories : ``A:`` letters (``"F"`` while the light relay M8 is on), "" when absent
        (only meaningful in a report that carries ``Ov:``).
    """

    state: str
    mpos: tuple[float, ...] | None
    wpos: tuple[float, ...] | None
    wco: tuple[float, ...] | None
    feed: float
    substate: int | None = None
    spindle: float = 0.0
    pins: str = ""
    overrides: tuple[float, ...] | None = None
    accessories: str = ""


def grbl_line(raw: bytes) -> str | None:
    """One line read from Grbl (without its line end), stripped; None if Grbl cannot have sent it.

    Grbl prints printable ASCII, except where it prints stored bytes back (``[VER:...]``, ``$N0=...``,
    ``>line:ok``: DEL and bytes over 0x7F, seen on Grbl 1.1h); any other line is noise.  Bytes decode
    one to one (latin-1): :func:`shown` escapes them for a log."""
    line = raw.strip().decode("latin-1")
    if (line.isascii() and line.isprintable()) or _STORED.fullmatch(line):
        return line
    return None


def shown(line: str) -> str:
    """``line`` for a terminal: bytes outside printable ASCII as ``\\xNN``."""
    return "".join(c if " " <= c <= "~" else f"\\x{ord(c):02x}" for c in line)


def parse_report(line: str) -> GrblReport | None:
    """Parse one ``<...>`` status line; None if ``line`` is not a valid report."""
    m = _REPORT.match(line)
    if not m:
        return None
    nums: dict[str, tuple[float, ...]] = {}
    text: dict[str, str] = {}
    try:
        for item in m.group(3).split("|"):
            key, _, value = item.partition(":")
            if key in ("MPos", "WPos", "WCO", "FS", "F", "Ov", "Bf"):
                nums[key] = tuple(float(v) for v in value.split(","))
            elif key in ("Pn", "A"):
                text[key] = value
    except ValueError:
        return None
    pos = nums.get("MPos", nums.get("WPos"))
    if pos is None or len(pos) < 3:
        return None
    fs = nums.get("FS", nums.get("F", (0.0,)))
    return GrblReport(m.group(1), nums.get("MPos"), nums.get("WPos"), nums.get("WCO"), fs[0],
                      substate=int(m.group(2)) if m.group(2) else None,
                      spindle=fs[1] if len(fs) > 1 else 0.0, pins=text.get("Pn", ""),
                      overrides=nums.get("Ov"), accessories=text.get("A", ""))


def parse_settings(lines: list[str]) -> dict[int, float]:
    """``$N=value`` lines of a ``$$`` answer -> {N: value} (other lines ignored)."""
    out: dict[int, float] = {}
    for line in lines:
        m = _SETTING.match(line)
        if m:
            out[int(m.group(1))] = float(m.group(2))
    return out


def parse_parameters(lines: list[str]) -> dict[str, tuple[float, ...]]:
    """``[G54:x,y,z]``... lines of a ``$#`` answer -> {"G54": (x, y, z), "G92": ..., "TLO": (t,)}."""
    out: dict[str, tuple[float, ...]] = {}
    for line in lines:
        m = _PARAM.match(line)
        if m:
            try:
                out[m.group(1)] = tuple(float(v) for v in m.group(2).split(","))
            except ValueError:
                continue
    return out

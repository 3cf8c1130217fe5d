"""The Grbl emulator's line pre-parser and g-code block parser.

As Grbl 1.1h's ``protocol.c`` and ``gcode.c`` do: spaces, control
characters, ``/`` (block delete, ignored) and comments (``( ... )`` and ``; ...``) are dropped and letters
upper-cased; a line of 80 or more remaining characters is ``error:11``.  A
block is split into words (``error:1`` for a character that is not a letter,
``error:2`` for a letter without a number; numbers read in 32-bit float as
``read_float()`` does) and checked as Grbl checks (``doc/csv/error_codes_en_US.csv``).
Supported: G0 G1 G4 G10 (L2/L20) G17 G20 G21 G28 G28.1 G30 G30.1 G40 G49 G53 G54-G59 G90 G91 G92
G92.1 G94, M0 M1 M2 M30 (program flow, modal group M4: executed by :mod:`hardware.grbl_emu_flow`)
M3 M4 M5 M8 M9, words F N P L S T X Y Z; anything else (arcs, probing, M7) is ``error:20``.
docs/hardware.md, "The GRBL emulator".
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

LINE_BUFFER = 80
#: largest tool number (``MAX_TOOL_NUMBER``, error:38) and line number (1-9,999,999, error:27)
_MAXIMA = {"T": (255, 38), "N": (9999999, 27)}
#: the errors gcode.c finds while it reads the words (step 2), before any block check
WORD_ERRORS = frozenset({1, 2, 4, 20, 21, 23, 24, 25, 27, 38})
_WORD = re.compile(r"([A-Z])([-+]?(?:\d+\.?\d*|\.\d+))?")


def f32(v: float | np.floating) -> float:
    """``v`` as the AVR's 32-bit ``float`` holds it (Grbl computes every position in float)."""
    return float(np.float32(v))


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


def preprocess(raw: str) -> tuple[str, bool]:
    """(cleaned line, overflowed) as Grbl's serial pre-parser stores it."""
    out: list[str] = []
    paren = overflow = False
    for c in raw:
        if paren:
            paren = c != ")"
        elif c == "(":
            paren = True
        elif c == ";":
            break
        elif c <= " " or c == "/":
            continue                 # spaces, control characters and block delete (not supported) dropped
        elif len(out) >= LINE_BUFFER - 1:
            overflow = True
        else:
            out.append(c.upper())
    return "".join(out), overflow


@dataclass
class Modal:
    """The parser's modal state (what ``$G`` reports)."""

    motion: int = 0          # 0 rapid, 1 linear
    coord: int = 0           # 0..5 = G54..G59
    inches: bool = False
    incremental: bool = False
    feed: float = 0.0        # mm/min
    spindle: int = 5         # 3 CW, 4 CCW, 5 off
    speed: float = 0.0       # spindle S
    coolant: int = 9         # 8 flood, 9 off
    tool: int = 0

    def report(self) -> str:
        return (f"[GC:G{self.motion} G{54 + self.coord} G17 G{20 if self.inches else 21} "
                f"G{91 if self.incremental else 90} G94 M{self.spindle} M{self.coolant} "
                f"T{self.tool} F{self.feed:.0f} S{self.speed:.0f}]")


@dataclass
class Block:
    """A parsed block; values in mm (inches converted).  ``error`` is 0 when valid."""

    error: int = 0
    motion: int | None = None         # G0/G1 given in the block
    nonmodal: str | None = None       # "4", "10", "28", "28.1", "30", "30.1", "53", "92", "92.1"
    axes: dict[int, float] = field(default_factory=dict)
    modal: Modal = field(default_factory=Modal)   # the modal state after this block
    p: float | None = None
    l_word: float | None = None
    sync: bool = False                # spindle or coolant change: waits for the planner
    flow: int | None = None           # the M4-group word (program flow): 0, 1, 2 or 30


_G_GROUPS: dict[float, str] = {
    0: "motion", 1: "motion", 17: "plane", 20: "units", 21: "units", 90: "distance", 91: "distance",
    94: "feedmode", 40: "cutter", 49: "tlo", 4: "nonmodal", 10: "nonmodal", 53: "nonmodal",
    92: "nonmodal", 92.1: "nonmodal", 28: "nonmodal", 28.1: "nonmodal", 30: "nonmodal", 30.1: "nonmodal",
    **{54 + i: "coord" for i in range(6)},
}
_M_GROUPS: dict[float, str] = {0: "flow", 1: "flow", 2: "flow", 30: "flow",
                               3: "spindle", 4: "spindle", 5: "spindle", 8: "coolant", 9: "coolant"}


def words(line: str) -> list[tuple[str, float]] | int:
    """The block's (letter, value) words, or an error code (1 or 2)."""
    out, pos = [], 0
    for m in _WORD.finditer(line):
        if m.start() != pos:
            return 1
        if m.group(2) is None:
            return 2
        out.append((m.group(1), read_float(m.group(2))))
        pos = m.end()
    return 1 if pos != len(line) else out


def _split(value: float) -> tuple[int, int]:
    """gcode.c: the command number and its hundredths (``G92.1`` is 92 and 10), in float as Grbl rounds."""
    whole = int(value)
    return whole, int(round(float(np.float32(100.0) * np.float32(value - whole))))


def _apply_g(b: Block, value: float, seen: set[str]) -> int:
    """One G word as gcode.c checks it: unknown (20), G0/G1 with G10/G28/G30/G92 (24, checked first), a
    fraction other than G28.1, G30.1, G92.1 (23; 20 for G28, G30, G92), a second word of a modal group (21)."""
    whole, hundredths = _split(value)
    if whole not in _G_GROUPS:
        return 20
    if whole in (0, 1) or (whole in (10, 28, 30, 92) and hundredths == 0):
        if "axis command" in seen:
            return 24
        seen.add("axis command")
    tenth = whole in (28, 30, 92)
    if tenth and hundredths not in (0, 10):
        return 20
    code = float(f"{whole}.1") if tenth and hundredths == 10 else float(whole)
    if hundredths and not tenth:
        return 23
    group = _G_GROUPS[code]
    if group in seen:
        return 21
    seen.add(group)
    m = b.modal
    if group == "motion":
        b.motion = m.motion = int(code)
    elif group == "units":
        m.inches = code == 20
    elif group == "distance":
        m.incremental = code == 91
    elif group == "coord":
        m.coord = int(code) - 54
    elif group == "nonmodal":
        b.nonmodal = f"{code:g}"
    return 0


def _apply_m(b: Block, value: float, seen: set[str]) -> int:
    """One M word as gcode.c step 2 checks it: a fraction (23), unknown (20), a second word of a modal group (21:
    ``M0M2`` too, both program flow, MODAL_GROUP_M4)."""
    whole, hundredths = _split(value)
    if hundredths:
        return 23                    # gcode.c: no Mxx.x commands
    group = _M_GROUPS.get(whole)
    if group is None:
        return 20
    if group in seen:
        return 21
    seen.add(group)
    if group == "flow":
        b.flow = whole
    elif group == "spindle":
        b.sync, b.modal.spindle = b.sync or b.modal.spindle != whole, whole
    else:
        b.sync, b.modal.coolant = b.sync or b.modal.coolant != whole, whole
    return 0


def parse(line: str, modal: Modal) -> Block:
    """Parse a cleaned block against ``modal`` (not modified: the result carries the new state)."""
    ws = words(line)
    if isinstance(ws, int):
        return Block(error=ws)
    b = Block(modal=Modal(**vars(modal)))
    seen: set[str] = set()
    letters: set[str] = set()
    raw: dict[str, float] = {}       # words applied after the block (F: scaled by the block's units)
    for letter, value in ws:
        if letter in letters and letter not in "GM":
            return Block(error=25)
        letters.add(letter)
        err = _apply_word(b, letter, value, seen, raw)
        if err:
            return Block(error=err)
    if modal.spindle != 5 and b.modal.speed != modal.speed:
        b.sync = True                # gcode.c step 4: a new S while the spindle runs is spindle_sync()ed
    scale = 25.4 if b.modal.inches else 1.0
    b.axes = {i: f32(v * np.float32(scale)) for i, v in b.axes.items()}
    if "F" in raw:
        b.modal.feed = f32(raw["F"] * np.float32(scale))
    b.error = _validate(b)
    return b


def _apply_word(b: Block, letter: str, value: float, seen: set[str], raw: dict[str, float]) -> int:
    """One word of a block; the error code (0: none)."""
    if letter == "G":
        return _apply_g(b, value, seen)
    if letter == "M":
        return _apply_m(b, value, seen)
    if letter in "XYZ":
        b.axes["XYZ".index(letter)] = value
    elif letter in "FNPTS" and value < 0:
        return 4                     # gcode.c step 2: F, N, P, T and S may not be negative
    elif letter in _MAXIMA and value > _MAXIMA[letter][0]:
        return _MAXIMA[letter][1]
    elif letter == "F":
        raw["F"] = value
    elif letter == "P":
        b.p = value
    elif letter == "L":
        b.l_word = value
    elif letter == "S":
        b.modal.speed = value
    elif letter == "T":
        b.modal.tool = int(value)
    elif letter != "N":
        return 20
    return 0


def _validate(b: Block) -> int:
    """Grbl's block checks, in its order, for the commands supported here."""
    nm = b.nonmodal
    if b.p is not None and nm not in ("4", "10"):
        return 36
    if b.l_word is not None and nm != "10":
        return 36
    if nm == "4":
        if b.p is None:
            return 28
        return 4 if b.p < 0 else 0
    if nm == "10":                   # gcode.c: axis words, then P and L, then P (truncated) <= 6, then L
        if not b.axes:
            return 26
        if b.p is None or b.l_word is None:
            return 28
        if int(b.p) > 6:
            return 29
        return 0 if b.l_word in (2, 20) else 20
    if nm in ("92",) and not b.axes:
        return 26
    if nm == "53" and b.modal.motion not in (0, 1):
        return 30
    if b.axes and nm not in ("10", "92", "28", "30") and b.modal.motion == 1 and b.modal.feed <= 0:
        return 22
    return 0

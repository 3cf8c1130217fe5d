"""The Grbl emulator's line pre-parser and g-code block parser, as Grbl 1.1h's ``protocol.c`` and ``gcode.c``.

Spaces, control characters, ``/`` and comments (``( ... )``, ``; ...``) are dropped, letters upper-cased;
80 or more remaining characters is ``error:11``.  Words are read and checked one at a time (step 2: a
letter, else 1; a number as ``read_float()`` makes it in 32-bit float, else 2; then 20, 21, 23, 24, 25,
38, 4 as they come), then the block (step 3, in gcode.c's order, the unused words, 36, last).
Supported: G0 G1 G2 G3 (arcs: :mod:`hardware.grbl_arcs`) G4 G10 (L2/L20) G17-G19 G20 G21 G28 G28.1 G30
G30.1 G38.2-G38.5 (probing) G40 G43.1 G49 G53 G54-G59 G61 G80 G90 G91 G91.1 G92 G92.1 G93 G94, M0 M1 M2
M30 (program flow: :mod:`hardware.grbl_emu_flow`) M3 M4 M5 M8 M9, words F I J K L N P R S T X Y Z; M7
(not in the stock 1.1h) is ``error:20``.  Numbers: :mod:`hardware.grbl_numbers`.  docs/hardware.md,
"The GRBL emulator".
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from hardware.grbl_arcs import Arc, check_arc
from hardware.grbl_numbers import INCH_PER_MM as INCH_PER_MM  # re-exported: the emulator reads it here
from hardware.grbl_numbers import f32, print_float, read_float

LINE_BUFFER = 80
#: ``where(block)``: (the parser's position, the block's target), (3,) machine mm
Where = Callable[["Block"], tuple[np.ndarray, np.ndarray]]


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
    """The parser's modal state (what ``$G`` reports) and its tool length offset (``$#`` TLO)."""

    motion: int = 0          # 0 rapid, 1 linear, 2/3 arcs, 80 cancel (G80), 140-143 probing G38.2-G38.5
    coord: int = 0           # 0..5 = G54..G59
    plane: int = 17          # G17, G18, G19
    inches: bool = False
    incremental: bool = False
    inverse_time: bool = False   # G93 (G94 when False)
    feed: float = 0.0        # mm/min (G93: the block's F, 1/min)
    spindle: int = 5         # 3 CW, 4 CCW, 5 off
    speed: float = 0.0       # spindle S
    coolant: int = 9         # 8 flood, 9 off
    tool: int = 0
    tlo: float = 0.0         # G43.1 Z: the tool length offset, mm (G49 clears it)

    def report(self, feed: str | None = None) -> str:
        """``[GC:...]`` (report.c report_gcode_modes()); ``feed`` as printed (printFloat_RateValue)."""
        motion = f"38.{self.motion - 138}" if self.motion >= 140 else str(self.motion)
        return (f"[GC:G{motion} G{54 + self.coord} G{self.plane} G{20 if self.inches else 21} "
                f"G{91 if self.incremental else 90} G{93 if self.inverse_time else 94} M{self.spindle} "
                f"M{self.coolant} T{self.tool} F{feed if feed is not None else print_float(self.feed, 0)} "
                f"S{print_float(self.speed, 0)}]")


@dataclass
class Block:
    """A parsed block; values in mm (inches converted).  ``error`` is 0 when valid."""

    error: int = 0
    motion: int | None = None         # the motion word given in the block (as Modal.motion)
    nonmodal: str | None = None       # "4", "10", "28", "28.1", "30", "30.1", "53", "92", "92.1"
    axes: dict[int, float] = field(default_factory=dict)
    modal: Modal = field(default_factory=Modal)   # the modal state after this block
    p: float | None = None
    l_word: int | None = None         # L, truncated (gcode.c: values.l = int_value)
    sync: bool = False                # spindle or coolant change: waits for the planner
    flow: int | None = None           # the M4-group word (program flow): 0, 1, 2 or 30
    groups: set[str] = field(default_factory=set)    # the modal groups of the block's G and M words
    axis_command: str | None = None   # "motion", "nonmodal" or "tlo" (gcode.c axis_command)
    values: set[str] = field(default_factory=set)    # the value words given (F, N, P, L, S, T, I, J, K, R, X..)
    n: int = 0                        # N, truncated
    tlo_cmd: int | None = None        # 43 (G43.1) or 49 (G49)
    raw: dict[str, float] = field(default_factory=dict)   # F I J K R as read (the block's units)
    arc: Arc | None = None            # G2/G3: the checked arc (offset, radius)
    after: str = ""                   # its ok: "sync" once the planner empties ($Nx=), "silent" none (startup)


#: G commands (gcode.c step 2): their modal group; the axis commands (24 when two meet in a block)
_G_GROUPS: dict[int, str] = {
    0: "motion", 1: "motion", 2: "motion", 3: "motion", 38: "motion", 80: "motion", 17: "plane", 18: "plane",
    19: "plane", 90: "distance",
    91: "distance", 93: "feedmode", 94: "feedmode", 20: "units", 21: "units", 40: "cutter", 43: "tlo",
    49: "tlo", 61: "control", 4: "nonmodal", 10: "nonmodal", 28: "nonmodal", 30: "nonmodal", 53: "nonmodal",
    92: "nonmodal", **{54 + i: "coord" for i in range(6)},
}
_M_GROUPS: dict[int, str] = {0: "flow", 1: "flow", 2: "flow", 30: "flow",
                             3: "spindle", 4: "spindle", 5: "spindle", 8: "coolant", 9: "coolant"}
#: value words gcode.c reads (A, B, C, D, H, Q... are error:20); I J K R only arcs use (else error:36)
_VALUE_LETTERS = "FIJKLNPRSTXYZ"
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)")


def _scan(line: str) -> Iterator[tuple[str, float] | int]:
    """The block's words one at a time, as gcode.c reads them: a letter (else error 1), then a number
    (read_float(), else error 2); the caller checks each word before the next is read."""
    pos = 0
    while pos < len(line):
        letter = line[pos]
        if not "A" <= letter <= "Z":
            yield 1
            return
        m = _NUMBER.match(line, pos + 1)
        if not m:
            yield 2
            return
        yield letter, read_float(m.group())
        pos = m.end()


def words(line: str) -> list[tuple[str, float]] | int:
    """The block's (letter, value) words, or the code of the first lexical error (1 or 2)."""
    out: list[tuple[str, float]] = []
    for w in _scan(line):
        if isinstance(w, int):
            return w
        out.append(w)
    return out


def _split(value: float) -> tuple[int, int]:
    """gcode.c: the command number and its hundredths (``G92.1`` is 92 and 10), in float as Grbl rounds."""
    whole = int(value)
    return whole, int(round(float(np.float32(100.0) * np.float32(value - whole))))


def _axis_command(b: Block, kind: str) -> int:
    """gcode.c: a second axis command in the block (G0/G1 with G10/G28/G30/G92, G43.1/G49) is error 24."""
    if b.axis_command is not None:
        return 24
    b.axis_command = kind
    return 0


def _g_command(b: Block, whole: int, hundredths: int) -> tuple[int, int]:
    """gcode.c step 2's switch on a G number: (error, hundredths left over: error 23 when not 0)."""
    if whole in (10, 28, 30, 92) and hundredths == 0 or whole in (0, 1, 2, 3, 38):
        err = _axis_command(b, "motion" if whole in (0, 1, 2, 3, 38) else "nonmodal")
        if err:
            return err, 0
    if whole == 38:                  # G38.2-G38.5 (probing), any other G38.x unsupported
        return (0 if hundredths in (20, 30, 40, 50) else 20), 0
    if whole in (28, 30, 92):
        if hundredths not in (0, 10):
            return 20, 0
        b.nonmodal = f"{whole}.1" if hundredths else str(whole)
        return 0, 0
    if whole in (4, 10, 53):
        b.nonmodal = str(whole)
    elif whole in (90, 91) and hundredths:
        return (20 if hundredths != 10 or whole == 90 else 0), 0     # G91.1 (arc IJK mode) does nothing
    elif whole in (43, 49):
        err = _axis_command(b, "tlo")
        if err or (whole == 43 and hundredths != 10):
            return err or 20, 0                       # G43 is not supported, G43.1 is
        b.tlo_cmd = whole
        return 0, 0
    elif whole == 61 and hundredths:
        return 20, 0
    return 0, hundredths


def _apply_g(b: Block, value: float) -> int:
    """One G word as gcode.c step 2 checks it: unknown (20), a second axis command (24, checked first), an
    unsupported fraction (20: G28.2, G90.1, G43, G61.1) or any other (23), a second word of a modal group (21)."""
    whole, hundredths = _split(value)
    if whole not in _G_GROUPS:
        return 20
    group = "arc distance" if whole in (90, 91) and hundredths else _G_GROUPS[whole]
    sub = hundredths
    err, hundredths = _g_command(b, whole, hundredths)
    if err:
        return err
    if hundredths:
        return 23
    if group in b.groups:
        return 21
    b.groups.add(group)
    m = b.modal
    if group == "motion":
        b.motion = m.motion = 100 + whole + sub // 10 if whole == 38 else whole
    elif group == "plane":
        m.plane = whole
    elif group == "units":
        m.inches = whole == 20
    elif group == "distance":
        m.incremental = whole == 91
    elif group == "feedmode":
        m.inverse_time = whole == 93
    elif group == "coord":
        m.coord = whole - 54
    return 0


def _apply_m(b: Block, value: float) -> int:
    """One M word as gcode.c step 2 checks it: a fraction (23), unknown (20), a second word of a modal group (21:
    ``M0M2`` too, both program flow, MODAL_GROUP_M4)."""
    whole, hundredths = _split(value)
    if hundredths:
        return 23                    # gcode.c: no Mxx.x commands
    group = _M_GROUPS.get(whole)
    if group is None:
        return 20
    if group in b.groups:
        return 21
    b.groups.add(group)
    if group == "flow":
        b.flow = whole
    elif group == "spindle":
        b.sync, b.modal.spindle = b.sync or b.modal.spindle != whole, whole
    else:
        b.sync, b.modal.coolant = b.sync or b.modal.coolant != whole, whole
    return 0


def _apply_value(b: Block, letter: str, value: float, raw: dict[str, float]) -> int:
    """A value word (gcode.c step 2): unsupported letter (20), T over 255 (38), repeated (25), negative F, N, P,
    T or S (4), in that order."""
    if letter not in _VALUE_LETTERS:
        return 20
    if letter == "T" and value > 255:
        return 38                    # MAX_TOOL_NUMBER, checked before the repeat
    if letter in b.values:
        return 25
    if letter in "FNPTS" and value < 0:
        return 4
    b.values.add(letter)
    if letter in "XYZ":
        b.axes["XYZ".index(letter)] = value
    elif letter == "P":
        b.p = value
    elif letter == "L":
        b.l_word = int(value)        # values.l = int_value
    elif letter == "N":
        b.n = int(value)
    elif letter == "S":
        b.modal.speed = value
    elif letter == "T":
        b.modal.tool = int(value)
    else:
        raw[letter] = value          # F (scaled by the block's units later), I J K R
    return 0


def parse(line: str, modal: Modal, *, jog: bool = False, where: Where | None = None) -> Block:
    """Parse a cleaned block against ``modal`` (not modified: the result carries the new state).

    ``jog``: a ``$J=`` block (gcode.c: G1 and G94 enforced, F required); ``where(block)``: (the parser's
    position, the block's target), (3,) machine mm, for the arcs' and probes' checks (else from 0)."""
    b = Block(modal=Modal(**vars(modal)))
    if jog:
        b.modal.motion, b.modal.inverse_time = 1, False
    raw: dict[str, float] = {}
    for w in _scan(line):
        if isinstance(w, int):
            return Block(error=w)
        letter, value = w
        err = _apply_g(b, value) if letter == "G" else _apply_m(b, value) if letter == "M" \
            else _apply_value(b, letter, value, raw)
        if err:
            return Block(error=err)
    if b.axes and b.axis_command is None:
        b.axis_command = "motion"    # axis words alone: the motion mode
    if modal.spindle != 5 and b.modal.speed != modal.speed:
        b.sync = True                # gcode.c step 4: a new S while the spindle runs is spindle_sync()ed
    scale = 25.4 if b.modal.inches else 1.0
    b.axes = {i: f32(v * np.float32(scale)) for i, v in b.axes.items()}
    b.raw = raw
    b.error = _validate(b, modal, raw, jog, where)
    if b.axis_command == "tlo" and not b.error:
        b.modal.tlo = 0.0 if b.tlo_cmd == 49 else b.axes[2]    # gcode.c step 14: G49 clears, G43.1 Z sets
    return b


def _feed(b: Block, before: Modal, raw: dict[str, float], jog: bool) -> int:
    """gcode.c step 3 [2., 3.]: the block's feed (G93: its own F or none; G94: F in mm/min, else the last one,
    unless switching from G93); error 22 for a jog, or a G93 feed motion, without F."""
    scale = np.float32(25.4 if b.modal.inches else 1.0)
    if jog or not b.modal.inverse_time and not before.inverse_time:
        if "F" in raw:
            b.modal.feed = f32(raw["F"] * scale)
        elif jog:
            return 22
        return 0
    b.modal.feed = f32(raw["F"] * (1.0 if b.modal.inverse_time else scale)) if "F" in raw else 0.0
    if b.modal.inverse_time and b.axis_command == "motion" and b.modal.motion not in (0, 80) and "F" not in raw:
        return 22
    return 0


def _nonmodal(b: Block, raw: dict[str, float]) -> int:
    """gcode.c step 3 [10., 14., 19.]: G4 (28), G43.1 (37), G10 (axis words, then P and L both missing, then P
    truncated to at most 6, then L: 26, 28, 29, 20), G92 (26), G53 (30)."""
    nm = b.nonmodal
    if nm == "4" and b.p is None:
        return 28
    if b.axis_command == "tlo" and b.tlo_cmd == 43 and set(b.axes) != {2}:
        return 37                    # G43.1: the Z word and no other axis
    if nm == "10":
        if not b.axes:
            return 26
        if b.p is None and b.l_word is None:
            return 28
        if int(b.p or 0) > 6:
            return 29
        if b.l_word not in (2, 20) or b.l_word == 2 and "R" in raw:
            return 20
    elif nm == "92" and not b.axes:
        return 26
    elif nm == "53" and b.modal.motion not in (0, 1):
        return 30
    return 0


def _motion(b: Block, raw: dict[str, float], where: Where | None) -> int:
    """gcode.c step 3 [20.] for a feed motion: no feed (22); G2/G3 (:func:`hardware.grbl_arcs.check_arc`: 26,
    32, 33, 34, 35); G38.x: no axis word (26), the target is the position (33)."""
    if b.modal.feed == 0.0:
        return 22
    if b.modal.motion in (1, 80):
        return 0
    position, target = where(b) if where is not None else (np.zeros(3), np.array([b.axes.get(i, 0.0)
                                                                                    for i in range(3)]))
    if b.modal.motion in (2, 3):
        err, b.arc = check_arc(b.modal.motion, b.modal.plane, position, target, set(b.axes), raw,
                               b.modal.inches)
        return err
    if not b.axes:
        return 26
    return 33 if np.array_equal(position.astype(np.float32), target.astype(np.float32)) else 0


def _validate(b: Block, before: Modal, raw: dict[str, float], jog: bool, where: Where | None) -> int:
    """gcode.c step 3, in its order, for the commands supported here; the unused words (36) last (the arcs'
    I J K, or R, used)."""
    if b.n > 9999999:
        return 27
    err = _feed(b, before, raw, jog) or _nonmodal(b, raw)
    if err:
        return err
    if b.modal.motion == 80:
        if b.axes:
            return 31                # G80: no axis words, even for G10/G28/G92 or G43.1
    elif b.axis_command == "motion" and b.modal.motion != 0:
        err = _motion(b, raw, where)
        if err:
            return err
    used = set("NF" if jog else "NFST") | set("XYZ" if b.axis_command else "")
    used |= {"4": {"P"}, "10": {"P", "L"}}.get(b.nonmodal or "", set())
    if b.arc is not None:
        used |= {"R"} if "R" in raw else {"I", "J", "K"}
    return 36 if b.values - used or set(raw) - used else 0

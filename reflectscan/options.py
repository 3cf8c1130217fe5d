"""Option parsers shared by the subcommands."""

from __future__ import annotations

import argparse
import math
import sys
import unicodedata
from pathlib import Path
from typing import Any

from core.errors import InvalidInput
from core.textlist import integer, number

#: the smallest image (W, H) any command takes: every later command works on it
MIN_SIZE = (8, 4)


#: bidirectional overrides and isolates: they reorder what follows them on the terminal
_BIDI = set("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def shown(text: object) -> str:
    """``text`` fit for one terminal line: control characters (a newline, ESC of a colour or clear-screen
    sequence, a bidirectional override, a Unicode line or paragraph separator) written as escapes (``\\n``,
    ``\\x1b``, ``\\u202e``, ``\\u2028``).

    Names from another lab's folder (its manifest's object, its folder and file names) are printed by
    ``info`` and in error messages: an object named ``"duck\\nline2\\x1b[2J"`` printed two lines and cleared the
    terminal."""
    out = []
    for ch in str(text):     # Zl, Zp: U+2028 and U+2029 end a line as a newline does (str.splitlines, editors)
        if ch in _BIDI or unicodedata.category(ch) in ("Cc", "Zl", "Zp"):
            out.append(ch.encode("unicode_escape").decode("ascii"))
        else:
            out.append(ch)
    return "".join(out)


#: peak memory of a command per pixel of its image, bytes, with a margin (measured on the sphere from 1024 x 512
#: to 2048 x 2048: render 253, simulate 230-300), and what a command takes before its first image, bytes
RENDER_BYTES_PER_PIXEL, SIMULATE_BYTES_PER_PIXEL, BASE_BYTES = 320, 400, 300_000_000


def available_memory() -> int | None:
    """Memory the kernel can give without swapping (``MemAvailable`` of /proc/meminfo), bytes; None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def parse_size(text: str, *, maximum: int = 8192, option: str = "--size",
               bytes_per_pixel: int | None = None) -> tuple[int, int]:
    """``'512x256'`` -> (512, 256), or :class:`InvalidInput` saying what is wrong (one rule for every command).

    With ``bytes_per_pixel`` (the command's peak memory per pixel) a size the memory available cannot hold is
    refused: ``render --size 8192x8192`` grew to 18 GB in 7 minutes on a machine of 23 GB, and the kernel's
    out-of-memory killer ends such a run without a word."""
    minimum = MIN_SIZE
    try:
        w, h = (integer(x) for x in text.lower().split("x"))
    except ValueError:
        raise InvalidInput(f"{option} must be WxH, e.g. 512x256, got {text!r}") from None
    if not (minimum[0] <= w <= maximum and minimum[1] <= h <= maximum):
        raise InvalidInput(f"{option} {text}: width must be in {minimum[0]}..{maximum} "
                           f"and height in {minimum[1]}..{maximum}")
    free = available_memory() if bytes_per_pixel else None
    need = BASE_BYTES + w * h * (bytes_per_pixel or 0)
    if free is not None and need > free:
        raise InvalidInput(f"{option} {text}: needs about {need / 1e9:.1f} GB of memory and {free / 1e9:.1f} GB "
                           f"are available: choose a smaller size")
    return w, h


#: peak memory of a command per pixel of the session, bytes: a part of every pixel and one per captured texture
#: (estimate, residuals) or candidate light (select), 5-40 % over what the duck took from 128 x 64 to 1024 x 512
#: (estimate with 12 and 60 textures: 0.17-2.8 GB; select with 60 candidates: 0.21-1.4 GB; residuals with 12,
#: render and export at 256 x 128 and 512 x 256: 0.52-1.05, 0.30-0.50 and 0.23-0.52 GB)
PER_PIXEL_BYTES = {"estimate": (2500, 300), "select": (500, 45), "residuals": (4500, 300), "render": (2500, 0),
                   "export": (3500, 0), "info": (250, 0)}    # info: 145 measured at 2048 x 1024, one texture at a time
#: what each command does to a session, for the refusal's line
DOING = {"estimate": "estimating", "select": "selecting the lights of", "residuals": "predicting the textures of",
         "render": "rendering", "export": "exporting", "info": "checking every pixel of"}


def session_bytes(command: str, width: int, height: int, lights: int) -> int:
    """Memory ``estimate`` or ``select`` needs for a ``width`` x ``height`` session with ``lights`` captured
    textures (estimate) or candidate lights (select), bytes, with :data:`BASE_BYTES`."""
    per_pixel, per_light = PER_PIXEL_BYTES[command]
    return BASE_BYTES + width * height * (per_pixel + per_light * lights)


def check_session_memory(session: Any, command: str, extra: int = 0) -> None:
    """:class:`InvalidInput` naming ``session`` when the memory available cannot hold ``command``'s run on it
    (:func:`session_bytes`, plus ``extra`` bytes: a rendering's own image): the kernel's out-of-memory killer
    would end it without a word, maybe hours in."""
    lights = session.rig.n_lights if command == "select" else len(session.lights)
    need, free = session_bytes(command, session.width, session.height, lights) + extra, available_memory()
    if free is not None and need > free:
        kind = "candidate lights" if command == "select" else "captured textures"
        raise InvalidInput(f"{session.root}: {DOING[command]} this {session.width}x{session.height} session with "
                           f"{lights} {kind} needs about {need / 1e9:.1f} GB of memory and {free / 1e9:.1f} GB "
                           f"are available")


def sim_size(text: str, option: str = "--size") -> tuple[int, int]:
    """:func:`parse_size` of an image the simulator makes (``simulate``, a simulated scanner), memory checked."""
    return parse_size(text, option=option, bytes_per_pixel=SIMULATE_BYTES_PER_PIXEL)


def resolved(path: Path, option: str = "--out") -> Path:
    """``path`` with every symbolic link followed, or :class:`InvalidInput` naming ``option`` for a link loop."""
    try:
        return path.resolve()
    except (RuntimeError, OSError):      # a symbolic link loop (RuntimeError before Python 3.13)
        raise InvalidInput(f"{option} {path}: is a symbolic link that loops back on itself") from None


def output_folder(text: str, option: str = "--out") -> Path:
    """A session folder to write: ``text`` as a path, or :class:`InvalidInput` naming ``option`` when a folder
    above it is a file (``mkdir`` said "Not a directory") or it is a file itself."""
    from core.session import parent_problem
    out = Path(text)
    problem = parent_problem(out / "session.json")
    if problem is None and out.exists() and not out.is_dir():
        problem = "is a file: give a folder"
    if problem:
        raise InvalidInput(f"{option} {out}: {problem}")
    return out


def normal_window_arg(text: str) -> int | str:
    """``--normal-window``: ``auto`` or an integer (checked later, with a clear error)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return integer(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an odd number of pixels or auto, got {text!r}") from None


def _number(text: str, what: str) -> float:
    try:
        v = number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r} (not finite)")
    return v


def finite(text: str) -> float:
    """argparse type: a finite number (no nan, no inf)."""
    return _number(text, "a finite number")


def non_negative(text: str) -> float:
    """argparse type: a finite number >= 0."""
    v = _number(text, "a finite number >= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


#: the longest wait an option may ask for, s (a column period, a homing): a timer of 1e308 s raised OverflowError
MAX_SECONDS = 3600.0


def seconds(text: str) -> float:
    """argparse type: a duration, a finite number of seconds from 0 to :data:`MAX_SECONDS` (an hour)."""
    v = non_negative(text)
    if v > MAX_SECONDS:
        raise argparse.ArgumentTypeError(f"expected a duration from 0 to {MAX_SECONDS:g} s, got {text!r}")
    return v


def positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    v = _number(text, "a finite number > 0")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def within(name: str):
    """argparse type: a finite number in the physical range :data:`core.limits.RANGES` gives ``name``."""
    from core import limits

    def parse(text: str) -> float:
        v = finite(text)
        why = limits.problem(name, v)
        if why is not None:
            raise argparse.ArgumentTypeError(why)
        return v

    parse.__name__ = name      # argparse names the type in its own messages
    return parse


def seed(text: str) -> int:
    """argparse type: a random seed, an integer in 0 .. 2**32 - 1."""
    try:
        v = integer(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"a seed must be in 0..{2**32 - 1}, got {text!r}")
    return v


def count(text: str, lo: int = 1, hi: int = 1 << 20) -> int:
    """argparse type: an integer in ``lo .. hi``."""
    try:
        v = integer(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not lo <= v <= hi:
        raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}, got {text!r}")
    return v


def results_folder(text: str) -> str:
    """argparse type: the name of a folder inside the session (one plain name, not hidden)."""
    if not text or text in (".", "..") or "/" in text or "\\" in text or text.startswith(".") or "\x00" in text:
        raise argparse.ArgumentTypeError(f"give the name of a folder inside the session, e.g. results; got {text!r}")
    return text


def light_list(spec: str | list[int], n_lights: int) -> list[int]:
    """``--lights``: ``all``, ``none`` or ``i,j,k`` as candidate indices; errors name the option."""
    from core.errors import InvalidInput
    from core.sim import parse_lights
    try:
        return parse_lights(spec, n_lights)
    except InvalidInput as e:
        raise InvalidInput(f"--lights: {e}") from None


#: warning lines of the running command, printed on stderr once it succeeded (a refusal stays one line)
WARNINGS: list[str] = []


def check_results(session: Any, results: str, command: str) -> None:
    """Refuse the maps of ``results`` when they are of other geometry (:class:`core.errors.ResultsMismatch`,
    one line and exit 2); when they are stale, a ``warning:`` line for the end of the run (:data:`WARNINGS`;
    :func:`core.session.provenance.require_inputs`, ``docs/session_format.md``)."""
    from core.session.provenance import require_inputs
    check = require_inputs(session, results)
    if check.stale:
        WARNINGS.append(shown(f"reflectscan {command}: warning: {check.message()}"))


def print_warnings() -> None:
    """Print (on stderr) and forget the :data:`WARNINGS` of the command that ran."""
    for line in WARNINGS:
        print(line, file=sys.stderr)
    WARNINGS.clear()

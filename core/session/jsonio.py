"""Strict JSON for every file the product reads or writes.

Reading refuses what strict JSON readers refuse (``NaN``, ``Infinity``,
numbers beyond the range of a 64-bit float such as ``1e400`` or a 400-digit
integer), duplicate keys, nesting deeper than :data:`MAX_DEPTH`, files larger
than ``max_bytes`` and anything that is not a regular file (a FIFO would block).
Writing never emits ``NaN`` or ``Infinity``.  Every refusal is an
:class:`InvalidSession` naming the file.
"""

from __future__ import annotations

import json
import math
import os
import stat
import sys
import unicodedata
from pathlib import Path
from typing import Any

from core.errors import InvalidSession

#: deepest nesting of arrays/objects accepted (a session manifest needs 4)
MAX_DEPTH = 32
#: largest JSON file read, bytes (a manifest of 8192 columns is ~0.3 MB)
MAX_BYTES = 16 * 1024 * 1024


def missing(what: str, path: Path, fix: str = "rename the file or correct the manifest", gone: str = "is missing"
            ) -> str:
    """``"WHAT is missing"``, with the file that is there under the name in another letter case or Unicode form
    (:func:`near_miss`): a folder from a lab on Windows or macOS, whose file systems do not tell them apart."""
    other = near_miss(path)
    if other is None:
        return f"{what} {gone}"
    nfc = unicodedata.normalize("NFC", str(other)) == unicodedata.normalize("NFC", str(path))
    how = "Unicode form (NFC, NFD)" if nfc else "letter case"
    return f"{what} {gone} ({other} is there: the names differ in {how}, which this file system tells apart; {fix})"


def near_miss(path: Path) -> Path | None:
    """The one existing path that is ``path`` up to letter case and Unicode normalisation (NFC, NFD) of each
    missing component, or None (none, or more than one, so that no guess is made)."""
    def same(a: str) -> str:
        return unicodedata.normalize("NFC", a).casefold()

    found = Path(path.anchor) if path.is_absolute() else Path()
    for part in path.parts[1:] if path.is_absolute() else path.parts:
        if os.path.lexists(found / part) or part in (".", ".."):
            found = found / part
            continue
        try:
            hits = [e for e in os.listdir(found) if same(e) == same(part)]
        except OSError:
            return None
        if len(hits) != 1:
            return None
        found = found / hits[0]
    return found if found != path else None


def check_regular_file(path: str | Path, what: str = "file") -> Path:
    """``path`` if it is a regular file (symlinks followed), else InvalidSession saying what it is."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise InvalidSession(path, missing(what, path)) from None
    except (OSError, ValueError) as e:
        raise InvalidSession(path, f"{what} cannot be read ({getattr(e, 'strerror', None) or e})") from None
    if stat.S_ISDIR(mode):
        raise InvalidSession(path, f"is a folder, not a {what}")
    if not stat.S_ISREG(mode):
        raise InvalidSession(path, f"is not a regular file (a FIFO, socket or device), expected a {what}")
    return path


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not valid JSON (strict JSON has no NaN or Infinity)")


class _TooLarge(ValueError):
    """A JSON number that no 64-bit float holds: strict readers (JavaScript, databases) cannot read it."""

    def __init__(self, text: str):
        shown = text if len(text) <= 24 else f"{text[:12]}... ({len(text)} characters)"
        super().__init__(f"holds the number {shown}, beyond the range of a 64-bit float")


def _finite_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:          # more digits than Python converts (4300)
        raise _TooLarge(text) from None
    if abs(v) > sys.float_info.max:
        raise _TooLarge(text)
    return v


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise _TooLarge(text)
    return v


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    d: dict[str, Any] = {}
    for k, v in pairs:
        if k in d:
            raise ValueError(f"key {k!r} appears twice")
        d[k] = v
    return d


def depth(obj: Any) -> int:
    """Nesting depth of a parsed JSON value (scalars 0), computed without recursion."""
    best, stack = 0, [(obj, 0)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, (list, dict)):
            d += 1
            best = max(best, d)
            if d > MAX_DEPTH:
                return d
            stack.extend((v, d) for v in (o.values() if isinstance(o, dict) else o))
    return best


def loads(text: str, source: str | Path) -> Any:
    """Parse strict JSON ``text``; InvalidSession naming ``source`` on any problem."""
    if not text.strip():                 # said "Expecting value at line 1, column 1"
        raise InvalidSession(source, "is empty: not JSON")
    if text.startswith("\ufeff"):        # said "Unexpected UTF-8 BOM (decode using utf-8-sig)", Python's words
        raise InvalidSession(source, "starts with a byte order mark (U+FEFF), which JSON text does not have: "
                                     "save it as UTF-8 without BOM")
    try:
        obj = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_no_duplicates,
                         parse_int=_finite_int, parse_float=_finite_float)
    except json.JSONDecodeError as e:
        raise InvalidSession(source, f"is not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}") from None
    except _TooLarge as e:
        raise InvalidSession(source, str(e)) from None
    except RecursionError:
        raise InvalidSession(source, f"is nested too deeply (more than {MAX_DEPTH} levels)") from None
    except ValueError as e:
        raise InvalidSession(source, f"is not valid JSON: {e}") from None
    if depth(obj) > MAX_DEPTH:
        raise InvalidSession(source, f"is nested too deeply (more than {MAX_DEPTH} levels)")
    lone = _lone_surrogate(obj)
    if lone is not None:     # "\ud800" parses, but is no character: printing or rewriting it raised a traceback
        at = text.lower().find(f"\\u{lone:04x}")
        where = f" at line {text.count(chr(10), 0, at) + 1}" if at >= 0 else ""
        raise InvalidSession(source, f"holds the escape \\u{lone:04x}{where}, half of a surrogate pair alone: "
                                     f"not Unicode text (strict JSON readers refuse it)")
    return obj


def _lone_surrogate(obj: Any) -> int | None:
    """The code of the first unpaired surrogate in any string of ``obj`` (keys included), or None."""
    try:
        json.dumps(obj, ensure_ascii=False).encode("utf-8")
    except UnicodeEncodeError as e:
        return ord(e.object[e.start])
    return None


def load(path: str | Path, what: str = "JSON file", max_bytes: int = MAX_BYTES) -> Any:
    """Read and parse a strict JSON file (UTF-8)."""
    path = check_regular_file(path, what)
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise InvalidSession(path, f"cannot be read ({e.strerror or e})") from None
    if len(data) > max_bytes:
        raise InvalidSession(path, f"is larger than {max_bytes // (1024 * 1024)} MB: not a {what}")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InvalidSession(path, "is not UTF-8 text" + _utf16(data)) from None
    if "\x00" in text:       # JSON has none; UTF-16 without a byte order mark decodes as UTF-8 with them
        raise InvalidSession(path, "is not JSON text (it holds NUL characters)" + _utf16(data))
    return loads(text, path)


def _utf16(data: bytes) -> str:
    """What to say of ``data``, undecodable as UTF-8, when it is UTF-16 (another lab's tool on Windows writes it:
    a byte order mark, or a NUL beside every ASCII character), else ""."""
    odd, even = data[1:200:2], data[0:200:2]
    if data[:2] in (b"\xff\xfe", b"\xfe\xff") or (len(data) > 3 and (odd.count(0) > len(odd) // 2
                                                                     or even.count(0) > len(even) // 2)):
        return ": it is UTF-16 (as tools on Windows write it); save it as UTF-8"
    return ""


def finite_or_none(obj: Any) -> Any:
    """A copy of ``obj`` with every non-finite float (NaN, +-inf) replaced by None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj


def dumps(obj: Any, **kw: Any) -> str:
    """Strict JSON text: ValueError if ``obj`` holds NaN or Infinity (a bug in the caller)."""
    return json.dumps(obj, allow_nan=False, **kw)


def link_dotdot(root: Path, rel: str, full: Path) -> str | None:
    """Why the manifest path ``rel`` (read as ``full``: its ``..`` taken away by name) is ambiguous, or None: a
    ``..`` after a symbolic link leads the system (and other labs' readers) to the link target's parent, another
    file than ours (``textures/../range.exr`` with ``textures`` a link into ``store/tex``)."""
    parts = rel.replace("\\", "/").split("/")
    if ".." not in parts:
        return None
    try:
        theirs = (root / Path(*[p for p in parts if p])).resolve()
    except (RuntimeError, OSError):
        theirs = None
    if theirs == full:
        return None
    return (f"path {rel!r} goes back ('..') through a symbolic link: this reader opens {full}, the system and other "
            f"readers {theirs}; give the path without '..'")

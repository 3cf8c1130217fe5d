"""Text typed by a user: comma-separated lists and the numbers in options and lists.

Lists: ``--lights 3,5``, ``--faults alarm@2,silence``, ``--objects a,b``.  One rule for every such list:
items are stripped, a blank text is no item, one trailing comma is allowed (a list generated item by item),
and any other empty item is refused: ``--faults ,,,`` had been read as no fault and ``--objects sphere,,duck``
as two objects, both with exit 0.  Messages name a list as text (``3, 5``), never its repr: :func:`names`.

One rule for every typed number: ASCII digits in the form a JSON or C reader takes (:func:`integer`,
:func:`number`).  Python's ``int`` and ``float`` also read other scripts' digits and underscores:
``--th1 ٣٠`` selected with 30 degrees, ``--size ８x８`` rendered 8 x 8, ``--seed 1_0`` seeded 10,
while the manifest, the rig file and every other tool read such text as no number.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from core.errors import InvalidInput

_INTEGER = re.compile(r"[+-]?[0-9]+")
_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|[+-]?(nan|inf|infinity)", re.IGNORECASE)


def integer(text: str) -> int:
    """``text`` (surrounding white space allowed) as an integer of ASCII digits, else ValueError."""
    t = text.strip()
    if not _INTEGER.fullmatch(t):
        raise ValueError(f"not an integer: {text!r}")
    return int(t)


def number(text: str) -> float:
    """``text`` as a float written with ASCII digits (``nan`` and ``inf`` are read: callers refuse them with
    their own words), else ValueError."""
    t = text.strip()
    if not _NUMBER.fullmatch(t):
        raise ValueError(f"not a number: {text!r}")
    return float(t)


def split_items(text: str, what: str) -> list[str]:
    """The stripped items of ``text``; :class:`InvalidInput` naming ``what`` (an option, a field) when one of
    them is empty (``,,``, ``3,,5``, ``,3``)."""
    if not text.strip():
        return []
    items = [x.strip() for x in text.split(",")]
    if items[-1] == "" and len(items) > 1:
        items.pop()                      # one trailing comma
    if "" in items:
        n = items.index("") + 1
        raise InvalidInput(f"{what} {text!r}: item {n} is empty (a comma too many): give a comma-separated list "
                           f"without empty items")
    return items


def names(items: Iterable[object], empty: str = "none", most: int = 0) -> str:
    """``items`` as text in a message: each by ``str`` (a path as its text), joined by ``", "`` (``3, 5``,
    ``R, G, B``); ``empty`` when there is none; past ``most`` items (0: no limit) ``3, 5, ... (12 in all)``."""
    shown = [str(x) for x in items]
    if not shown:
        return empty
    if 0 < most < len(shown):
        return f"{', '.join(shown[:most])}, ... ({len(shown)} in all)"
    return ", ".join(shown)

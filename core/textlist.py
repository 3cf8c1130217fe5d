"""Comma-separated lists typed by a user (``--lights 3,5``, ``--faults alarm@2,silence``, ``--objects a,b``).

One rule for every such list: items are stripped, a blank text is no item, one trailing comma is allowed
(a list generated item by item), and any other empty item is refused: ``--faults ,,,`` had been read as
no fault and ``--objects sphere,,duck`` as two objects, both with exit 0.
"""

from __future__ import annotations

from core.errors import InvalidInput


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

"""Option parsers shared by the subcommands."""

from __future__ import annotations

import argparse

from core.errors import InvalidInput


def parse_size(text: str, *, minimum: tuple[int, int] = (8, 4), maximum: int = 8192,
               option: str = "--size") -> tuple[int, int]:
    """``'512x256'`` -> (512, 256), or :class:`InvalidInput` saying what is wrong."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise InvalidInput(f"{option} must be WxH, e.g. 512x256, got {text!r}") from None
    if not (minimum[0] <= w <= maximum and minimum[1] <= h <= maximum):
        raise InvalidInput(f"{option} {text}: width must be in {minimum[0]}..{maximum} "
                           f"and height in {minimum[1]}..{maximum}")
    return w, h


def normal_window_arg(text: str) -> int | str:
    """``--normal-window``: ``auto`` or an integer (checked later, with a clear error)."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an odd number of pixels or auto, got {text!r}") from None

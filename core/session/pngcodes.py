"""The codes a PNG code map stores (``specular_status.png``, ``completed_geometry.png``), in any lossless form.

The contract asks for one 8-bit channel of codes.  A PNG holds such a channel in more than one form, and
PNG optimisers (optipng, oxipng, pngcrush) pick the smallest: 1, 2 or 4 bits a sample when the codes fit,
or a palette whose indices are the codes, with or without a transparency chunk (``tRNS``).  OpenImageIO
reads each as an image to look at: low bit depths scaled to 0..255 (code 4 of a 4-bit map read as 68), a
palette expanded to its colours and ``tRNS`` to an alpha channel; the map was refused as holding code 68,
or 3 channels.  :func:`read_png_codes` undoes each of these and returns the stored samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InvalidSession

SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: PNG colour types: 0 grey, 2 RGB, 3 palette, 4 grey and alpha, 6 RGBA (ISO 15948 11.2.2)
GREY, PALETTE = 0, 3
CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


@dataclass(frozen=True)
class Layout:
    """What a PNG's chunks before its image data say: ``depth`` bits a sample, ``colour`` type, the palette
    (``(n, 4)`` uint8 RGBA, alpha from ``tRNS``) and whether a ``tRNS`` chunk is there."""

    depth: int
    colour: int
    palette: np.ndarray | None
    trns: bool


def png_layout(path: Path) -> Layout:
    """The :class:`Layout` of the PNG at ``path`` (read up to its first ``IDAT``); InvalidSession when the
    chunks before it are not a PNG's."""
    chunks: dict[bytes, bytes] = {}
    with open(path, "rb") as f:
        if f.read(8) != SIGNATURE:
            raise InvalidSession(path, "is not a PNG file (its suffix says it is)")
        while True:
            head = f.read(8)
            if len(head) < 8:
                raise InvalidSession(path, "is cut short before its image data")
            n, kind = int.from_bytes(head[:4], "big"), head[4:]
            if kind in (b"IDAT", b"IEND"):
                break
            if kind in (b"IHDR", b"PLTE", b"tRNS"):
                chunks[kind] = f.read(n)
                f.seek(4, 1)                                        # the CRC: libpng checks it on reading
            else:
                f.seek(n + 4, 1)
    ihdr = chunks.get(b"IHDR", b"")
    if len(ihdr) != 13:
        raise InvalidSession(path, "has no valid IHDR chunk")
    depth, colour = ihdr[8], ihdr[9]
    palette = None
    if colour == PALETTE:
        rgb = np.frombuffer(chunks.get(b"PLTE", b""), np.uint8)
        rgb = rgb[: len(rgb) // 3 * 3].reshape(-1, 3)
        alpha = np.full(len(rgb), 255, np.uint8)
        trns = np.frombuffer(chunks.get(b"tRNS", b""), np.uint8)[: len(rgb)]
        alpha[: len(trns)] = trns
        palette = np.column_stack([rgb, alpha])
    return Layout(depth, colour, palette, b"tRNS" in chunks)


def read_png_codes(path: Path, pixels: np.ndarray) -> np.ndarray:
    """(H, W) uint8: the samples a one-channel PNG stores, from ``pixels`` (H, W, C) uint8, OpenImageIO's
    reading of it.  InvalidSession naming ``path`` when it is no one-channel PNG of 8 bits or fewer (RGB, grey
    and alpha, 16 bits), or a palette that gives two codes one colour (they cannot be told apart)."""
    layout = png_layout(path)
    if CHANNELS.get(layout.colour, 0) != 1:
        raise InvalidSession(path, f"has {CHANNELS.get(layout.colour, '?')} channels, expected one 8-bit "
                                   f"channel of codes")
    if layout.depth > 8:
        raise InvalidSession(path, f"holds {layout.depth}-bit samples, expected 8-bit codes")
    if layout.colour == GREY:       # 1, 2, 4 bits were scaled to 0..255 (by 255, 85, 17); tRNS added an alpha
        scale = 255 // ((1 << layout.depth) - 1)
        codes = pixels[..., 0]
        if np.any(codes % scale):
            raise InvalidSession(path, f"could not be read as {layout.depth}-bit codes")
        return (codes // scale).astype(np.uint8)
    assert layout.palette is not None
    return _indices(path, pixels, layout.palette)


def _indices(path: Path, pixels: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """(H, W) uint8 palette indices of ``pixels`` (H, W, 3 or 4), the colours OpenImageIO expanded them to."""
    key = palette.astype(np.uint32) @ np.array([1 << 24, 1 << 16, 1 << 8, 1], np.uint32)
    if len(np.unique(key)) != len(key):
        raise InvalidSession(path, "is a palette image whose palette gives two codes one colour: the codes "
                                   "cannot be told apart")
    px = pixels.astype(np.uint32)
    alpha = px[..., 3] if px.shape[-1] > 3 else np.full(px.shape[:2], 255, np.uint32)
    seen = (px[..., 0] << 24) | (px[..., 1] << 16) | (px[..., 2] << 8) | alpha
    order = np.argsort(key)
    at = np.clip(np.searchsorted(key[order], seen), 0, len(key) - 1)
    if not np.array_equal(key[order][at], seen):
        raise InvalidSession(path, "holds a colour its palette does not list")
    return order[at].astype(np.uint8)

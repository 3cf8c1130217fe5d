"""PNG pictures of light selection: coverage maps and coverage curves.

Drawn with numpy alone (no plotting library) and written with
:func:`core.session.images.write_png`.  Maps use a perceptual colour ramp from dark
blue (seen 0 times) to yellow (seen ``vmax`` times or more); pixels without
surface are black.  Curves are line plots of ratio against number of lights
on a white canvas with a 10 % grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from core.session import write_png

#: anchor colours of the ramp (approximately viridis), RGB 0..255
_RAMP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float)
#: line colours of the curves
COLOURS = {"selected": (214, 39, 40), "greedy": (31, 119, 180), "all": (120, 120, 120)}


def colour_ramp(t: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 colours for values ``t`` in [0, 1]."""
    x = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * (len(_RAMP) - 1)
    i = np.minimum(x.astype(int), len(_RAMP) - 2)
    f = (x - i)[..., None]
    return np.round(_RAMP[i] * (1 - f) + _RAMP[i + 1] * f).astype(np.uint8)


def count_map_image(count: np.ndarray, surface: np.ndarray, vmax: int | None = None, scale: int = 1) -> np.ndarray:
    """Colour-mapped coverage counts.

    Parameters
    ----------
    count : (H, W) int, times each pixel is covered.
    surface : (H, W) bool; other pixels are drawn black.
    vmax : count drawn in the top colour (default: the largest count, at least 1).
    scale : integer upscaling factor (nearest neighbour).

    Returns
    -------
    (H * scale, W * scale, 3) uint8.
    """
    c = np.asarray(count)
    top = max(1, int(c[surface].max()) if np.any(surface) else 1) if vmax is None else max(1, int(vmax))
    img = colour_ramp(c / top)
    img[~surface] = 0
    if scale > 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    return img


def write_count_map(path: str | Path, count: np.ndarray, surface: np.ndarray, vmax: int | None = None) -> None:
    """Write :func:`count_map_image` as a PNG (upscaled to at least 256 pixels wide)."""
    scale = max(1, int(np.ceil(256 / count.shape[1])))
    write_png(path, count_map_image(count, surface, vmax, scale))


def _draw_line(img: np.ndarray, x: np.ndarray, y: np.ndarray, colour: Sequence[int], width: int = 2,
               dash: int = 0) -> None:
    """Rasterise a polyline (pixel coordinates) by dense sampling, ``width`` pixels thick."""
    if len(x) == 0:
        return
    if len(x) == 1:
        px, py = np.asarray(x, float), np.asarray(y, float)
    else:
        seg = np.hypot(np.diff(x), np.diff(y))
        n = np.maximum(2, np.ceil(seg * 2).astype(int))
        px = np.concatenate([np.linspace(x[i], x[i + 1], n[i]) for i in range(len(seg))])
        py = np.concatenate([np.linspace(y[i], y[i + 1], n[i]) for i in range(len(seg))])
        if dash:
            s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(px), np.diff(py)))])
            keep = (s // dash) % 2 == 0
            px, py = px[keep], py[keep]
    r = width // 2
    for dx in range(-r, width - r):
        for dy in range(-r, width - r):
            xi = np.round(px + dx).astype(int)
            yi = np.round(py + dy).astype(int)
            ok = (xi >= 0) & (xi < img.shape[1]) & (yi >= 0) & (yi < img.shape[0])
            img[yi[ok], xi[ok]] = colour


def curve_image(curves: dict[str, Sequence[float]], n_max: int, size: tuple[int, int] = (480, 320),
                level: float | None = None) -> np.ndarray:
    """Line plot of coverage ratio against number of lights.

    Parameters
    ----------
    curves : name (a key of :data:`COLOURS`) -> ratios after 1, 2, ... lights.
    n_max : number of lights at the right edge of the plot.
    size : (width, height) pixels.
    level : a dashed horizontal line at this ratio (what all candidates reach).

    Returns
    -------
    (height, width, 3) uint8.
    """
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 30, w - 10, 10, h - 25
    sx = (right - left) / max(1, n_max)
    sy = bottom - top

    def to_px(k: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return left + k * sx, bottom - np.asarray(r, float) * sy

    for g in np.arange(0.0, 1.01, 0.1):            # horizontal grid every 10 %
        _, yy = to_px(np.array([0.0]), np.array([g]))
        img[int(round(yy[0])), left:right + 1] = (200, 200, 200) if g not in (0.0, 1.0) else (150, 150, 150)
    tick = 5 if n_max <= 30 else 10
    for k in range(0, n_max + 1, tick):            # vertical ticks every 5 or 10 lights
        xx, _ = to_px(np.array([float(k)]), np.array([0.0]))
        img[bottom:bottom + 6, int(round(xx[0]))] = (0, 0, 0)
    img[top:bottom + 1, left] = (0, 0, 0)
    img[bottom, left:right + 1] = (0, 0, 0)
    if level is not None:
        xs, ys = to_px(np.array([0.0, float(n_max)]), np.array([level, level]))
        _draw_line(img, xs, ys, COLOURS["all"], width=1, dash=6)
    for name, ratios in curves.items():
        r = np.asarray(ratios, float)
        steps = np.arange(len(r) + 1, dtype=float)
        xs, ys = to_px(steps, np.concatenate([[0.0], r]))
        _draw_line(img, xs, ys, COLOURS.get(name, (0, 0, 0)), width=2)
    return img


def write_curve(path: str | Path, curves: dict[str, Sequence[float]], n_max: int, level: float | None = None) -> None:
    """Write :func:`curve_image` as a PNG."""
    write_png(path, curve_image(curves, n_max, level=level))

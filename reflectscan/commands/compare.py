"""``reflectscan compare DIR A B``: the paper's Fig. 11 albedo difference map between two results."""

from __future__ import annotations

import argparse

import numpy as np

from core import imageio
from core.errors import InvalidInput
from core.session import Session
from reflectscan import options

NAME = "compare"
HELP = "map |A - B| of the albedo of two results folders, summed over RGB (the paper's Fig. 11)"
ORDER = 65


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder")
    p.add_argument("a", metavar="A", help="first results folder (e.g. results)")
    p.add_argument("b", metavar="B", help="second results folder (e.g. conventional, or ground_truth)")
    p.add_argument("--out", default=None, metavar="NAME",
                   help="file stem inside the session (default compare_A_B)")
    p.add_argument("--scale", type=options.positive, default=None, metavar="X",
                   help="difference shown white in the preview (default: 99th percentile)")


def difference_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(H, W) sum over RGB of |a - b|; NaN where either is NaN."""
    return np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).sum(axis=-1)


def run(args: argparse.Namespace) -> int:
    session = Session.open(args.session)
    maps = []
    for name in (args.a, args.b):
        m = session.maps(name)
        if m.albedo is None:
            raise InvalidInput(f"{session.root / name}: no albedo.exr (run 'reflectscan estimate' first)")
        maps.append(m.albedo)
    diff = difference_map(*maps)
    ok = np.isfinite(diff)
    if not ok.any():
        raise InvalidInput(f"{session.root}: {args.a} and {args.b} share no estimated pixel")
    stem = args.out or f"compare_{args.a}_{args.b}"
    exr = session.root / f"{stem}.exr"
    png = session.root / f"{stem}.png"
    imageio.write_exr(exr, diff, ("Y",))
    v = diff[ok]
    scale = args.scale or float(np.percentile(v, 99)) or 1.0
    img = np.round(255 * np.clip(np.nan_to_num(diff) / scale, 0, 1)).astype(np.uint8)
    imageio.write_png(png, img)
    rel = v / np.maximum(np.abs(maps[1]).sum(-1)[ok], 1e-12)
    print(f"pixels compared: {int(ok.sum())}")
    print(f"|{args.a} - {args.b}| summed over RGB: mean {v.mean():.4f}, median {np.median(v):.4f}, "
          f"p95 {np.percentile(v, 95):.4f}, max {v.max():.4f}")
    print(f"relative to {args.b}: median {100 * np.median(rel):.2f}%, p95 {100 * np.percentile(rel, 95):.2f}%")
    print(f"wrote {exr} and {png} (white = {scale:.4g})")
    return 0

"""``reflectscan compare DIR A B``: the paper's Fig. 11 albedo difference map between two results."""

from __future__ import annotations

import argparse
import posixpath
from pathlib import Path, PurePosixPath

import numpy as np

from core.errors import InvalidInput
from core.session import MANIFEST, RESERVED, Session, images, parent_problem
from core.session.atomic import check_output_file, portable_problem
from core.session.journal import clean_stale_pairs, publish_files
from core.session.lock import SessionLock, clean_stale
from core.session.results import absent_map
from reflectscan import options

NAME = "compare"
HELP = "map |A - B| of the albedo of two results folders, summed over RGB (the paper's Fig. 11)"
ORDER = 65


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder")
    p.add_argument("a", metavar="A", help="first results folder (e.g. results)")
    p.add_argument("b", metavar="B", help="second results folder (e.g. conventional, or ground_truth)")
    p.add_argument("--out", default=None, metavar="NAME",
                   help="file stem inside the session, relative to it (default compare_A_B)")
    p.add_argument("--replace", action="store_true",
                   help="write over NAME.exr and NAME.png if they exist (by default they are never replaced)")
    p.add_argument("--scale", type=options.within("scale"), default=None, metavar="X",
                   help="difference shown white in the preview (default: 99th percentile)")


def difference_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(H, W) sum over RGB of |a - b|; NaN where either is NaN."""
    return np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).sum(axis=-1)


def own_files(session: Session) -> list[Path]:
    """The session's manifest, range and textures: never written over, never cleaned up."""
    return [session.path_of(rel) for rel in [session.manifest["range"]]
            + [e["file"] for e in session.manifest.get("textures", [])]] + [session.root / MANIFEST]


def output_files(session: Session, stem: str) -> tuple[Path, Path]:
    """``stem``.exr and .png inside the session, never over a file of the session or outside it."""
    norm = posixpath.normpath(stem.replace("\\", "/"))
    parts = PurePosixPath(norm).parts
    if (not stem.strip() or PurePosixPath(norm).is_absolute() or (len(stem) > 1 and stem[1] == ":")
            or norm in (".", "..") or parts[0] == ".." or any(p.startswith(".") for p in parts)):
        raise InvalidInput(f"--out {stem!r}: give a file stem inside the session (relative, no '..', "
                           f"no hidden names), e.g. compare_results_conventional")
    problem = next((f"{p!r} {why}" for p in parts if (why := portable_problem(p))), None)
    if problem:
        raise InvalidInput(f"--out {stem!r}: {problem}: the session is a folder labs copy between systems; "
                           f"choose another name")
    if parts[0] in RESERVED or parts[0] in session.result_folders():
        raise InvalidInput(f"--out {stem!r}: {parts[0]}/ holds the session's own files; choose a stem outside it")
    files = tuple(session.root / Path(*parts[:-1]) / f"{parts[-1]}.{ext}" for ext in ("exr", "png"))
    own = {p.resolve() for p in own_files(session)}
    root = session.root.resolve()
    for f in files:
        if not options.resolved(f).is_relative_to(root) or f.resolve() in own:
            raise InvalidInput(f"--out {stem!r}: {f} is outside the session or one of its own files")
        problem = parent_problem(f)
        if problem:
            raise InvalidInput(f"--out {stem!r}: {problem}")
    return files  # type: ignore[return-value]


def run(args: argparse.Namespace) -> int:
    session = Session.open(args.session)
    with SessionLock(session.root, "reflectscan compare"):
        clean_stale(session.root)      # a pair a kill stopped among its renames is put in place before any check
        return _compare(session, args)


def _compare(session: Session, args: argparse.Namespace) -> int:
    maps = []
    for name, what in ((args.a, "A"), (args.b, "B")):
        if name in ("", ".", "..") or "/" in name or "\\" in name or name.startswith("."):
            raise InvalidInput(f"{what} {name!r}: give the name of a results folder inside the session, e.g. results")
        options.check_results(session, name, NAME)
        m = session.maps(name)
        if m.albedo is None:
            folder = session.root / name
            raise InvalidInput(f"{folder}: {absent_map(folder)} (run 'reflectscan estimate' first)")
        maps.append(m.albedo)
    if (session.root / args.a).resolve() == (session.root / args.b).resolve():   # a map of zeros, exit 0
        same = "" if args.a == args.b else f" ({args.a} leads to {args.b})"
        raise InvalidInput(f"A {args.a!r} and B {args.b!r} are the same results folder{same}: compare two "
                           f"different folders, e.g. results and ground_truth")
    diff = difference_map(*maps)
    ok = np.isfinite(diff)
    if not ok.any():
        raise InvalidInput(f"{session.root}: {args.a} and {args.b} share no estimated pixel")
    exr, png = output_files(session, args.out or f"compare_{args.a}_{args.b}")
    for f in (exr, png):
        check_output_file(f, replace=args.replace, create_folder=True)
    v = diff[ok]
    scale = args.scale or float(np.percentile(v, 99)) or 1.0
    img = np.round(255 * np.clip(np.nan_to_num(diff) / scale, 0, 1)).astype(np.uint8)
    clean_stale_pairs(exr.parent, own_files(session))   # a killed first run's stages there (the top's: clean_stale)
    # one change: a kill between them left the new .exr beside the old .png (core.session.journal)
    publish_files(session.root, [(exr, lambda p: images.write_exr(p, diff, ("Y",))),
                                 (png, lambda p: images.write_png(p, img))])
    rel = v / np.maximum(np.abs(maps[1]).sum(-1)[ok], 1e-12)
    print(f"pixels compared: {int(ok.sum())}")
    print(f"|{args.a} - {args.b}| summed over RGB: mean {v.mean():.4f}, median {np.median(v):.4f}, "
          f"p95 {np.percentile(v, 95):.4f}, max {v.max():.4f}")
    print(f"relative to {args.b}: median {100 * np.median(rel):.2f}%, p95 {100 * np.percentile(rel, 95):.2f}%")
    print(f"wrote {exr} and {png} (white = {scale:.4g})")
    return 0

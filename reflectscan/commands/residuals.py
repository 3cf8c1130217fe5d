"""``reflectscan residuals DIR``: predict every captured texture from the maps and compare."""

from __future__ import annotations

import argparse

from core.errors import InvalidInput
from core.relight import DEFAULT_ANGLE_SAMPLES, Relighter, session_residuals, write_residuals
from core.relight.residuals import residual_targets
from core.session import Session
from core.session.lock import SessionLock, clean_stale
from reflectscan import options
from reflectscan.progress import run_with_progress

NAME = "residuals"
HELP = "re-render every captured texture from the maps; write residual maps and print RMSE per light"
ORDER = 62


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder with textures and estimated maps")
    p.add_argument("--results", type=options.results_folder, default="results", metavar="NAME",
                   help="maps folder (default results)")
    p.add_argument("--no-interreflection", action="store_true", help="predict the direct term only")
    p.add_argument("--angle-samples", type=lambda t: options.count(t, 1, 4096), default=DEFAULT_ANGLE_SAMPLES,
                   metavar="N",
                   help=f"head angles at which the interreflection is solved (default {DEFAULT_ANGLE_SAMPLES})")


def run(args: argparse.Namespace) -> int:
    if args.angle_samples < 1:
        raise InvalidInput("--angle-samples must be at least 1")
    session = Session.open(args.session)
    options.check_session_memory(session, NAME)
    if not session.lights:
        raise InvalidInput(f"{session.root}: no captured texture to compare with")
    residual_targets(session, args.results, session.lights)   # where it writes, before any work
    options.check_results(session, args.results, NAME)
    rl = Relighter.from_session(session, args.results)
    with SessionLock(session.root, "reflectscan residuals"):
        clean_stale(session.root)      # residuals a SIGKILL stopped among their renames are completed
        return _residuals(session, rl, args)


def _residuals(session: Session, rl: Relighter, args: argparse.Namespace) -> int:
    res = run_with_progress(session_residuals(session, args.results, relighter=rl,
                                              interreflection=not args.no_interreflection,
                                              angle_samples=args.angle_samples))
    print(f"{'light':>5}  {'rmse':>10}  {'relative':>8}  {'pixels':>7}  {'interior':>8}  {'pixels':>7}")
    for x in res.lights:
        print(f"{x.light:>5}  {x.rmse:>10.4g}  {100 * x.relative:>7.2f}%  {x.pixels:>7}  "
              f"{100 * x.interior_relative:>7.2f}%  {x.interior_pixels:>7}")
    print("interior: pixels with a full range-mesh neighbourhood (silhouettes and thin rims left out)")
    files = write_residuals(session, res)
    print(f"wrote {len(files) - 1} residual maps in {session.root / args.results / 'residuals'} and {files[-1]}")
    return 0

"""``reflectscan select DIR``: choose the lights to capture, from the range scan alone."""

from __future__ import annotations

import argparse
from pathlib import Path

from core.errors import InvalidInput
from core.selection import (
    NORMAL_WINDOW,
    TH1_DEG,
    TH2_DEG,
    TR,
    TR_DIFFUSE,
    SessionSelection,
    check_normal_window,
    check_thresholds,
    coverage_plots,
    select_session,
)
from core.session import Session, atomic, swap
from core.session.lock import SessionLock, clean_stale
from reflectscan import options
from reflectscan.options import normal_window_arg
from reflectscan.progress import run_with_progress

NAME = "select"
HELP = "predict what every candidate light shows and select a few that cover the object"
ORDER = 40

PICTURES = swap.PICTURES


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder with a range scan")
    p.add_argument("--th1", type=options.finite, default=TH1_DEG, metavar="DEG",
                   help=f"diffuse-only when theta exceeds this angle (default {TH1_DEG:g})")
    p.add_argument("--th2", type=options.finite, default=TH2_DEG, metavar="DEG",
                   help=f"strong specular when theta is below this angle (default {TH2_DEG:g})")
    p.add_argument("--tr", type=options.finite, default=TR, metavar="R",
                   help=f"stop at this share of what all candidates reach (default {TR:g})")
    p.add_argument("--tr-diffuse", type=options.finite, default=TR_DIFFUSE, metavar="R",
                   help=f"the same for the diffuse ratio (default {TR_DIFFUSE:g}: every pixel any candidate "
                        "sees diffuse-only, since the others get no albedo)")
    p.add_argument("--normal-window", type=normal_window_arg, default=NORMAL_WINDOW, metavar="W|auto",
                   help="window of the quadratic normal fit, odd, pixels (default auto: 5 unless the scan's range "
                        "noise scatters the normals by more than 0.5 deg, then larger); the estimation uses the same")
    p.add_argument("--no-prune", dest="prune", action="store_false",
                   help="keep every light the greedy chose (by default the ones the stopping rule "
                        "no longer needs at the end are dropped)")


def write_pictures(folder: Path, result: SessionSelection) -> list[Path]:
    """Coverage maps (selected and all candidates) and the two coverage curves, into ``folder`` (it exists)."""
    sel = result.selection
    d_map, s_map = sel.count_maps()
    surface = sel.surface
    n = result.measurability.n_lights
    _, d_all, s_all = sel.greedy_all
    coverage_plots.write_count_map(folder / PICTURES[0], d_map, surface)
    coverage_plots.write_count_map(folder / PICTURES[1], s_map, surface)
    coverage_plots.write_count_map(folder / PICTURES[2], sel.diffuse_count_all, surface)
    coverage_plots.write_count_map(folder / PICTURES[3], sel.specular_count_all, surface)
    coverage_plots.write_curve(folder / PICTURES[4],
                               {"greedy": d_all, "selected": [s.diffuse_ratio for s in sel.steps]},
                               n, level=sel.diffuse_ratio_all)
    coverage_plots.write_curve(folder / PICTURES[5],
                               {"greedy": s_all, "selected": [s.specular_ratio for s in sel.steps]},
                               n, level=sel.specular_ratio_all)
    return [folder / p for p in PICTURES]


def run(args: argparse.Namespace) -> int:
    check_thresholds(args.th1, args.th2, args.tr, args.tr_diffuse)
    check_normal_window(args.normal_window)
    session = Session.open(args.session)
    options.check_session_memory(session, "select")
    check_outputs(session.root)
    with SessionLock(session.root, "reflectscan select"):
        clean_stale(session.root)      # a selection a SIGKILL stopped midway is completed (core.session.swap)
        return _select(session, args)


def check_outputs(root: Path) -> None:
    """InvalidInput naming the first of selection.json, selection/ and its pictures that cannot be written, before
    the selection runs (a folder named selection.json was found after it, and selection.json was written before
    a file named selection stopped the pictures)."""
    folder = root / "selection"
    for path, is_folder in [(root / "selection.json", False), (folder, True), *((folder / p, False) for p in PICTURES)]:
        problem = atomic.write_problem(path, folder=is_folder)
        if problem is not None:
            raise InvalidInput(f"{path}: cannot write the selection: {problem}")
    swap.check_pictures_folder(folder)


def _select(session: Session, args: argparse.Namespace) -> int:
    result = run_with_progress(select_session(session, args.th1, args.th2, args.tr, tr_diffuse=args.tr_diffuse,
                                              normal_window=args.normal_window, prune=args.prune))
    sel = result.selection
    if not sel.steps:
        result.mesh.close()
        raise InvalidInput(f"{session.root}: no candidate light shows any surface pixel of range.exr diffuse-only "
                           f"or specular; nothing selected, {session.root / 'selection.json'} is left as it was")
    print(f"{'step':>4}  {'light':>5}  {'purpose':<8}  {'gain':>7}  {'diffuse':>8}  {'specular':>8}")
    for s in sel.steps:
        print(f"{s.number:>4}  {s.light:>5}  {s.purpose:<8}  {s.gain:>7}  "
              f"{100 * s.diffuse_ratio:>7.2f}%  {100 * s.specular_ratio:>7.2f}%")
    if sel.pruned:
        print(f"dropped light(s) {', '.join(map(str, sel.pruned))}: chosen early, not needed once the rule was met")
    print(f"selected {len(sel.steps)} light(s), diffuse complete after {sel.diffuse_complete_after}: "
          f"diffuse {100 * sel.diffuse_ratio:.2f}%, specular {100 * sel.specular_ratio:.2f}%")
    if result.window_choice is not None:
        c = result.window_choice
        print(f"normal window {result.normal_window} (auto: range noise {c.range_noise_mm:.3f} mm estimated from the "
              f"scan, normals scatter {c.normal_noise_deg:.2f} deg)")
    else:
        print(f"normal window {result.normal_window}")
    print(f"all {result.measurability.n_lights} candidates: diffuse {100 * sel.diffuse_ratio_all:.2f}%, "
          f"specular {100 * sel.specular_ratio_all:.2f}%")
    try:      # the pictures and selection.json go into place together, or neither (core.session.swap)
        session.write_selection(result.to_json(), lambda folder: write_pictures(folder, result))
    finally:
        result.mesh.close()
    print(f"wrote {session.root / 'selection.json'} and {len(PICTURES)} pictures in {session.root / 'selection'}")
    return 0

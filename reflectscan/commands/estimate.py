"""``reflectscan estimate DIR``: albedo, Ks and roughness from the captured textures."""

from __future__ import annotations

import argparse

from core.errors import InvalidInput
from core.estimation import COMBINES, DEFAULT_METHOD, MAX_SPECULAR_PASSES, METHODS, estimate_job
from core.estimation.remarks import remarks
from core.selection import TH1_DEG, TH2_DEG
from core.session import Session
from reflectscan import options
from reflectscan.options import normal_window_arg
from reflectscan.progress import run_with_progress

NAME = "estimate"
HELP = "estimate diffuse albedo (with interreflections), specular reflectance and roughness"
ORDER = 60


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder with range scan and textures")
    p.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help="diffuse estimate: refined (default; iterated to a fixed point), the paper's "
                        "radiosity form (over-corrects by 1.5-7 %% in a fold) or conventional "
                        "(no interreflections)")
    p.add_argument("--results", default="results", metavar="NAME",
                   help="results folder inside the session (default 'results')")
    p.add_argument("--combine", choices=COMBINES, default="brightest",
                   help="which diffuse observation each patch uses (default brightest)")
    p.add_argument("--th1", type=options.finite, default=TH1_DEG, metavar="DEG",
                   help=f"diffuse-only threshold (default {TH1_DEG:g})")
    p.add_argument("--th2", type=options.finite, default=TH2_DEG, metavar="DEG",
                   help=f"strong-specular threshold (default {TH2_DEG:g})")
    p.add_argument("--fit-below", type=options.finite, default=None, metavar="DEG",
                   help="the specular fit of a pixel seen strongly specular twice also uses its observations "
                        "with theta below DEG (default th1; th2 gives the paper's fit)")
    p.add_argument("--specular-passes", type=lambda t: options.count(t, 0, MAX_SPECULAR_PASSES), default=1,
                   metavar="N", help="times the fitted lobes are removed from the diffuse-only observations and the "
                   "estimate runs again (default 1; 0: the paper; each pass about a quarter more time; 2 takes a "
                   "broad lobe's remaining bias near 0, docs/estimation.md 'Broad lobes')")
    p.add_argument("--normal-window", type=normal_window_arg, default=None, metavar="W|auto",
                   help="window of the quadratic normal fit, odd, pixels, or auto (chosen from the scan's range "
                        "noise, as select does); default: the one the light selection used, else 5")


def run(args: argparse.Namespace) -> int:
    session = Session.open(args.session)
    options.check_session_memory(session, "estimate")
    target = session.root / args.results
    if target.is_dir() and any(target.iterdir()) and not (target / "estimation.json").is_file():
        raise InvalidInput(f"--results {args.results}: {target} holds files that are not results of "
                           f"'reflectscan estimate' (no estimation.json); they are never replaced: pick another name")
    result = run_with_progress(estimate_job(session, args.method, args.results, th1_deg=args.th1, th2_deg=args.th2,
                                  combine=args.combine, fit_below_deg=args.fit_below,
                                  normal_window=args.normal_window, specular_passes=args.specular_passes))
    s = result.summary
    cov = s["coverage"]
    print(f"method {s['method']}, {len(s['lights'])} light(s): {s['lights']}")
    print(f"albedo: {100 * cov['diffuse_ratio']:.2f}% of {s['pixels']} pixels "
          f"({100 * cov['albedo_from_patches_ratio']:.2f}% from patches)")
    for remark in remarks(s).values():
        print(f"{remark} (docs/estimation.md)")
    st = s["counts"]["specular_status"]
    print(f"specular: {100 * cov['specular_ratio']:.2f}% estimated, window {st['window']}, "
          f"row scan {st['row_scan']}, not estimated {st['not_estimated']}")
    print("timings: " + ", ".join(f"{k} {v:.2f}s" for k, v in s["timings_s"].items()))
    print(f"wrote {result.folder}")
    return 0

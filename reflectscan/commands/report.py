"""``reflectscan report --out DIR``: the paper's experiments reproduced in one self-contained HTML page.

Each object is simulated (or a reference session copied), its lights selected,
the selected textures simulated, the reflectance estimated (proposed and
conventional) and rendered; the thresholds and the panel are swept to show
where the paper's coverage figures arise.  Writes ``DIR/report.html``,
``DIR/report.json`` (every number shown) and the sessions under
``DIR/sessions/``.  Deterministic for a seed (the run times aside).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.session import atomic, parent_problem
from core.sim import OBJECTS
from core.textlist import split_items
from reflectscan import options
from reflectscan.options import sim_size

NAME = "report"
HELP = "simulate, select, estimate and render the sample objects: one HTML report of the paper's experiments"
ORDER = 70
DEFAULT_OBJECTS = ("duck", "vfold-matte", "vfold-colour", "vfold-glossy", "vase", "sphere", "panel", "duck-lying")
DEFAULT_SIZE = "256x128"
DEFAULT_SWEEP_SIZE = "128x64"
PANEL_OBJECTS = ("duck", "vase", "vfold-matte")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--objects", default=",".join(DEFAULT_OBJECTS), metavar="A,B,...",
                   help=f"catalogue objects (default all: {','.join(DEFAULT_OBJECTS)}); '' for none")
    p.add_argument("--size", default=DEFAULT_SIZE, metavar="WxH", help=f"image size (default {DEFAULT_SIZE})")
    p.add_argument("--reference", action="append", default=[], metavar="DIR",
                   help="a reference session folder with ground_truth/ and textures (repeatable)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report.html, report.json and sessions/")
    p.add_argument("--replace", action="store_true",
                   help="write over the report already in DIR (its report.html, report.json and the sessions/ "
                        "folders of the objects reported on); a folder without report.json is never written into")
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of the simulation and the form-factor rays (default 0)")
    p.add_argument("--sweep-size", default=DEFAULT_SWEEP_SIZE, metavar="WxH",
                   help=f"image size of the threshold and panel sweeps (default {DEFAULT_SWEEP_SIZE})")
    p.add_argument("--sweep-objects", default=",".join(PANEL_OBJECTS), metavar="A,B,...",
                   help="objects of the panel sweep; the first also carries the Ks / sigma cost sweeps")
    p.add_argument("--no-sweep", action="store_true", help="leave out the threshold and panel sweeps")


def _names(text: str, option: str) -> list[str]:
    names = split_items(text, option)
    bad = [x for x in names if x not in OBJECTS]
    if bad:
        raise InvalidInput(f"{option}: unknown object {bad[0]!r}: use some of {', '.join(OBJECTS)}")
    twice = [x for i, x in enumerate(names) if x in names[:i]]
    if twice:                    # 'sphere,sphere' simulated and reported the sphere twice
        raise InvalidInput(f"{option}: object {twice[0]!r} is listed twice: give each once")
    return names


def _check(args: argparse.Namespace) -> tuple[list[str], list[Path], Path]:
    objects = _names(args.objects, "--objects")
    refs = [Path(r) for r in args.reference]
    seen: dict[Path, Path] = {}
    for r in refs:
        same = seen.setdefault(options.resolved(r, "--reference"), r)
        if same is not r:
            raise InvalidInput(f"--reference {r}: the same folder as --reference {same}: give each once")
        if not (r / "session.json").is_file():
            raise InvalidInput(f"--reference {r}: not a session folder (no session.json)")
        if not (r / "ground_truth").is_dir():
            raise InvalidInput(f"--reference {r}: no ground_truth/ folder")
    if not objects and not refs:
        raise InvalidInput("--objects and --reference: nothing to report on")
    out = Path(args.out)
    _check_out(out, args.replace)
    _check_apart(out, refs)
    return objects, refs, out


def _check_apart(out: Path, refs: list[Path]) -> None:
    """Refuse an ``out`` inside a reference (copying the reference copied the copy into itself until Python's
    recursion limit: a traceback and 500 nested folders in the user's session) and a reference inside ``out``
    (its copy ``sessions/ref-NAME`` is deleted first: that could be the reference itself)."""
    where = options.resolved(out)
    for r in refs:
        ref = options.resolved(r, "--reference")
        if where == ref or ref in where.parents:
            raise InvalidInput(f"--out {out}: inside --reference {r}: the report would copy the reference into "
                               f"itself; choose an --out outside it")
        if where in ref.parents:
            raise InvalidInput(f"--reference {r}: inside --out {out}, whose sessions/ the report rewrites; "
                               f"copy the reference elsewhere first")


def _unique(name: str, taken: set[str]) -> str:
    """``name``, or ``name-2``, ``name-3``... the first not in ``taken``; added to it."""
    unique, k = name, 2
    while unique in taken:
        unique, k = f"{name}-{k}", k + 1
    taken.add(unique)
    return unique


#: marks the --out of a report still being written: an interrupted run can be rerun there with --replace
UNFINISHED = ".report-unfinished"


def _check_out(out: Path, replace: bool) -> None:
    """``out`` is new, empty, or (with ``replace``) a previous report: a user's folder is never written into.

    The report deletes and rewrites ``sessions/NAME`` for every object: it deleted a session of the user's
    there, and wrote over any report.html, without a word.
    """
    if out.exists() and not out.is_dir():
        raise InvalidInput(f"--out {out}: a file of that name is in the way")
    problem = parent_problem(out / "report.json") or atomic.write_problem(out, folder=True)   # before the work
    if problem:
        raise InvalidInput(f"--out {out}: {problem}")
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if not entries:
        return
    if (out / UNFINISHED).is_file() and not (out / "report.json").is_file():   # a run stopped before its end
        if not replace:
            raise InvalidInput(f"--out {out} holds an unfinished report (interrupted): add --replace to write "
                               f"over it, or choose another --out")
        return
    if not (out / "report.json").is_file():
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise InvalidInput(f"--out {out}: holds {len(entries)} entr{'y' if len(entries) == 1 else 'ies'} "
                           f"({shown}) and no report.json: choose a new or empty folder")
    if not replace:
        raise InvalidInput(f"--out {out} already holds a report: add --replace to write over it, "
                           f"or choose another --out")


def _clean(v):
    """JSON-safe copy: arrays to lists, NaN to None."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def run(args: argparse.Namespace) -> int:
    objects, refs, out = _check(args)
    size = sim_size(args.size)
    sweep_size = sim_size(args.sweep_size, option="--sweep-size")
    sweep_objects = _names(args.sweep_objects, "--sweep-objects") if not args.no_sweep else []
    from reflectscan.report import experiments, html, provenance, sweep
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(out / UNFINISHED, b"a report is being written here (reflectscan report)\n")
    sessions = out / "sessions"
    sessions.mkdir(exist_ok=True)
    doc = {**provenance.provenance(), "machine": provenance.machine(), "seed": args.seed,
           "size": list(size), "sweep_size": list(sweep_size)}
    t0 = time.perf_counter()
    runs = []
    for name in objects:
        runs.append(experiments.simulated_object(name, size, sessions, args.seed))
        print(f"{name}: {len(runs[-1].selection['lights'])} lights, {time.perf_counter() - t0:.0f} s", flush=True)
    taken = {r.name for r in runs}
    folders: set[str] = set()
    for ref in refs:   # two references named alike: the second copy replaced the first, and its numbers
        runs.append(experiments.reference_object(ref, sessions, args.seed, _unique(f"ref-{ref.name}", folders)))
        runs[-1].name = _unique(runs[-1].name, taken)
        print(f"{ref}: {len(runs[-1].selection['lights'])} lights", flush=True)
    extra: dict[str, float] = {"objects (all stages)": time.perf_counter() - t0}
    th_rows, cost, panels = [], [], []
    if sweep_objects:
        t = time.perf_counter()
        th_rows = sweep.threshold_sweep({r.name: r.measurability for r in runs if r.measurability is not None})
        cost = sweep.threshold_cost(sweep_objects[0], sweep_size, sessions, args.seed)
        extra["threshold sweep and its cost"] = time.perf_counter() - t
        t = time.perf_counter()
        panels = sweep.panel_sweep(sweep_objects, sweep_objects[0], sweep_size, sessions, args.seed)
        extra["panel sweep"] = time.perf_counter() - t
    doc["machine"]["load_end"] = os.getloadavg()[0]
    doc["fig7d"] = html.fig7d_rows(runs)
    folds = [r for r in runs if r.name in ("vfold-matte", "vfold-colour")]
    t = time.perf_counter()
    page = html.page(doc, runs, folds, th_rows, cost, panels, extra)
    extra["writing the report"] = time.perf_counter() - t
    extra["total"] = time.perf_counter() - t0
    extra["total CPU time, all threads"] = time.process_time()
    # a stop or a full disk: the old or the new; names from the command line keep their bytes
    atomic.write_bytes(out / "report.html", page.encode("utf-8", "surrogateescape"))
    numbers = {**doc, "errors": {r.name: r.errors for r in runs}, "threshold_sweep": th_rows,
               "threshold_cost": cost, "panel_sweep": panels,
               "timings_s": {"objects": {r.name: r.timings for r in runs}, **extra}}
    atomic.write_bytes(out / "report.json", (json.dumps(_clean(numbers), indent=1) + "\n").encode("utf-8"))
    (out / UNFINISHED).unlink(missing_ok=True)
    for x in doc["fig7d"]:
        print(f"{x['object']}: {x['lights']} ({x['diffuse_complete_after']}) lights, diffuse "
              f"{100 * x['diffuse_ratio']:.2f} %, specular {100 * x['specular_ratio']:.2f} % "
              f"(all 60: {100 * x['specular_ratio_all']:.2f} %)")
    print(f"wrote {out / 'report.html'} and {out / 'report.json'} in {extra['total']:.0f} s "
          f"(CPU {extra['total CPU time, all threads']:.0f} s, load {doc['machine']['load_end']:.1f})")
    return 0

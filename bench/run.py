"""``make bench``: every speed figure of ReflectScan in one table, with its target, written as JSON.

    .venv/bin/python bench/run.py [--quick] [--json PATH] [--sessions DIR]

Measured in one run, so that ratios share the machine's load, each simulation, estimation and
relighting in a fresh child process: the 512 x 256 duck's estimation (per stage, peak memory),
form-factor and shadow rays beside embree alone, time against size and its growth exponent, the
relit view's light move and the light selection.  The JSON (default
``bench/results/bench-<commit>.json``) records commit, date, machine, load and versions.
``--quick`` (64 x 32 and 128 x 64, rows not judged) is what the suite runs; ``--sessions DIR``
keeps the simulated sessions.  docs/report.md, "`make bench`".
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import measure  # noqa: E402
import numpy as np  # noqa: E402
from table import judge, machine, print_table, provenance  # noqa: E402

FULL = {"sizes": [(128, 64), (256, 128), (512, 256), (1024, 512)], "main": (512, 256)}
QUICK = {"sizes": [(64, 32), (128, 64)], "main": (128, 64)}
NOT_OURS = ("the gap is numpy work around embree (ray generation, hit mapping, assembly), float32 and "
            "gathered with np.take since the issue-12 speed work: near what numpy allows")


def child(fn, *args):
    """Run ``fn(*args)`` in a fresh spawned process and return its result."""
    with mp.get_context("spawn").Pool(1) as pool:
        return pool.apply(fn, args)


def measure_all(cfg: dict, sessions: Path) -> dict:
    """Simulate, estimate, select and relight in child processes; the raw figures."""
    out: dict = {"sizes": [], "simulation": {}, "selection": None, "relight": None}
    for w, h in cfg["sizes"]:
        folder = str(sessions / f"duck_{w}x{h}")
        sim = child(measure.simulate, (w, h), folder)
        out["simulation"][f"{w}x{h}"] = sim
        r = child(measure.estimate, folder, (w, h))
        out["sizes"].append(r)
        print(f"  {w}x{h}: estimation {r['total_s']:.2f} s, peak {r['peak_mb']:.0f} MB, "
              f"load {r['load'][0]:.1f} -> {r['load'][1]:.1f}", file=sys.stderr, flush=True)
        if (w, h) == tuple(cfg["main"]):
            out["selection"] = child(measure.select, folder)
            out["relight"] = child(measure.relight, folder)
    return out


def growth(sizes: list[dict], key=lambda r: r["total_s"]) -> float:
    """Exponent e of time ~ pixels^e, least squares on log-log over every size."""
    if len(sizes) < 2:
        return float("nan")
    x = np.log([r["pixels"] for r in sizes])
    y = np.log([max(key(r), 1e-9) for r in sizes])
    return float(np.polyfit(x, y, 1)[0])


def _stage_cause(main: dict) -> str:
    st = sorted(main["stages_s"].items(), key=lambda kv: -kv[1])
    top = ", ".join(f"{k} {v:.2f} s" for k, v in st[:3])
    return f"largest stages {top} (load {main['load'][0]:.1f} on {os.cpu_count()} cores); {NOT_OURS}"


def _ff_cause(main: dict) -> str:
    raw = main["raw"]
    total = main["ff_s"]
    cast = raw["cast_s_per_ray"] * main["ff_rays"]
    gen = raw["generation_s_per_ray"] * main["ff_rays"]
    wait = main["stages_s"].get("form factors", float("nan"))
    return (f"of their own {total:.2f} s (cast while the classification runs; the stage, the wait after it, "
            f"{wait:.2f} s) embree takes {cast:.2f} s, ray generation (patch sampler) {gen:.2f} s, the rest (hit "
            f"to patch, sparse assembly) {max(total - cast - gen, 0):.2f} s; {NOT_OURS}")


def _growth_cause(sizes: list[dict]) -> str:
    names = sorted({k for r in sizes for k in r["stages_s"]})
    per = {k: growth(sizes, key=lambda r, k=k: r["stages_s"].get(k, 0.0)) for k in names}
    worst = sorted(per.items(), key=lambda kv: -kv[1])[:3]
    return "fastest-growing stages (wall) " + ", ".join(f"{k} e = {v:.2f}" for k, v in worst) + f"; {NOT_OURS}"


def _memory_cause(main: dict, sizes: list[dict]) -> str:
    mb = [(r["pixels"], r["peak_mb"]) for r in sizes]
    slope = np.polyfit([p for p, _ in mb], [m for _, m in mb], 1)[0] * 1e5 if len(mb) > 1 else float("nan")
    return f"peak grows {slope:.0f} MB per 100k pixels (per-light arrays and the form-factor matrix); {NOT_OURS}"


def rows(raw: dict, cfg: dict, judged: bool) -> list[dict]:
    """The table: one dict per row (name, value, unit, target, status, note)."""
    sizes = raw["sizes"]
    main = next(r for r in sizes if tuple(r["size"]) == tuple(cfg["main"]))
    tag = f"{cfg['main'][0]}x{cfg['main'][1]}"
    out = [judge(f"estimation, duck {tag}, 12 lights", main["total_s"], "s", "<=", 5.0, judged,
                 f"CPU time {main['cpu_s']:.1f} s; " + _stage_cause(main))]
    for k, v in main["stages_s"].items():
        out.append(judge(f"  {k}", v, "s", None, None, judged))
    out.append(judge(f"peak memory of the estimation, {tag}", main["peak_mb"], "MB", "<=", 1024.0, judged,
                     _memory_cause(main, sizes)))
    ffr = main["ff_rays_per_s"] / main["raw"]["rays_per_s"]
    out.append(judge(f"form factors {main['ff_rays_per_s'] / 1e6:.2f} vs raw embree "
                     f"{main['raw']['rays_per_s'] / 1e6:.2f} M rays/s", 100 * ffr, "%", ">=", 70.0, judged,
                     _ff_cause(main)))
    sh = main["shadow"]
    out.append(judge(f"shadow rays {sh['stage_rays_per_s'] / 1e6:.2f} vs raw embree "
                     f"{sh['raw_rays_per_s'] / 1e6:.2f} M rays/s", 100 * sh["stage_rays_per_s"] / sh["raw_rays_per_s"],
                     "%", None, None, judged, "patch_irradiance on the 12 lights' lit patches"))
    for r in sizes:
        out.append(judge(f"  time at {r['size'][0]}x{r['size'][1]} ({r['pixels']} pixels)", r["total_s"], "s",
                         None, None, judged, f"CPU {r['cpu_s']:.2f} s, peak {r['peak_mb']:.0f} MB, "
                                             f"load {r['load'][0]:.1f} -> {r['load'][1]:.1f}"))
    e_wall = growth(sizes)
    e = growth(sizes, key=lambda r: r["cpu_s"])
    span = f"{sizes[0]['size'][0]}x{sizes[0]['size'][1]}-{sizes[-1]['size'][0]}x{sizes[-1]['size'][1]}"
    row = judge(f"growth exponent, CPU time ~ pixels^e, {span}", e, "", "<=", 1.1, judged, _growth_cause(sizes))
    row["note"] = (f"wall-clock exponent {e_wall:.2f} (the load changes between sizes; CPU time is the work). "
                   + row["note"]).strip()
    out.append(row)
    rl = raw["relight"]
    out.append(judge(f"light move, direct term, {tag} duck ({rl['vertices']} vertices)", rl["direct_ms"], "ms",
                     "<=", 50.0, judged, f"its thread's CPU time {rl['direct_cpu_ms']:.1f} ms (the wall time "
                     f"waits for a core at load {raw['sizes'][-1]['load'][1]:.1f}); Relighter.shade per vertex, "
                     "numpy on one thread"))
    out.append(judge("  light update: shadow rays", rl["shadow_ms"], "ms", None, None, judged))
    out.append(judge("  light update: interreflection solve", rl["indirect_ms"], "ms", None, None, judged))
    sel = raw["selection"]
    out.append(judge(f"light selection, {tag}, 60 candidates ({sel['lights']} lights)", sel["seconds"], "s",
                     None, None, judged, "normals w=5, mesh, shadows, classification and the greedy"))
    sim = raw["simulation"].get(tag, {})
    if sim.get("seconds") is not None:
        out.append(judge(f"simulation, duck {tag}, 12 lights", sim["seconds"], "s", None, None, judged))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="64x32 and 128x64 only; rows not judged")
    ap.add_argument("--json", type=Path, default=None, help="where to write the JSON")
    ap.add_argument("--sessions", type=Path, default=None, help="keep (and reuse) the simulated sessions here")
    args = ap.parse_args(argv)
    cfg = QUICK if args.quick else FULL
    prov = provenance()
    mach = machine()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        sessions = args.sessions or Path(tmp)
        sessions.mkdir(parents=True, exist_ok=True)
        raw = measure_all(cfg, sessions)
    mach["load_end"] = os.getloadavg()[0]
    table = rows(raw, cfg, judged=not args.quick)
    doc = {**prov, "quick": bool(args.quick), "machine": mach, "wall_s": round(time.perf_counter() - t0, 1),
           "rows": table, "raw": raw}
    path = args.json or Path(__file__).resolve().parent / "results" / (
        f"bench-{prov['commit'][:12]}{'-quick' if args.quick else ''}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, default=float) + "\n")
    print_table(doc)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

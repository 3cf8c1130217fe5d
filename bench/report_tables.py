"""The tables of docs/report.md from a ``report.json`` (run by hand, prints markdown).

    .venv/bin/python bench/report_tables.py out/report/report.json

``reflectscan report --out DIR [--reference D ...]`` writes ``DIR/report.json``; this
prints its Fig. 7(d), error, sweep, run-time and reference-session tables in the
form docs/report.md shows them, so the page's figures are pasted, not retyped.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def pct(x: Any) -> str:
    return "-" if x is None else f"{100 * x:.2f} %"


def lights(r: dict) -> str:
    n = r.get("lights", r.get("n_lights"))
    n = len(n) if isinstance(n, list) else n
    return f"{n} ({r['diffuse_complete_after']})"


def err(rows: list[dict], method: str, map_: str, region: str) -> dict | None:
    """The error row of ``method``, ``map_`` and ``region``, None where it has no pixel."""
    return next((r for r in rows if (r["method"], r["map"], r["region"]) == (method, map_, region) and r["n"]), None)


def table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def fig7d(d: dict, reference: bool) -> str:
    paper = {"duck": "12 (5), 100 %, 83.46 %", "vase": "10 (3), 100 %, 89.17 %"}
    rows = [[r["object"], lights(r), pct(r["diffuse_ratio"]), pct(r["specular_ratio"]), pct(r["diffuse_ratio_all"]),
             pct(r["specular_ratio_all"]), pct(r["specular_estimated_ratio"]), paper.get(r["object"], "-")]
            for r in d["fig7d"] if (r["source"] != "simulated") == reference]
    return table(["object", "lights (diffuse complete after)", "diffuse", "specular", "all 60: diffuse",
                  "all 60: specular", "specular estimated directly", "paper"], rows)


def medp90(r: dict | None) -> str:
    return "-" if r is None else f"{pct(r['rel_median'])} / {pct(r['rel_p90'])}"


def albedo(d: dict, objects: list[str]) -> str:
    rows = []
    for o in objects:
        e = d["errors"][o]
        for region in ("all", "near crease", "far"):
            p = err(e, "proposed", "albedo", region)
            if p is not None:
                rows.append([o, region, str(p["n"]), medp90(p), medp90(err(e, "conventional", "albedo", region))])
    return table(["object", "region", "pixels", "proposed", "conventional"], rows)


def specular(d: dict, objects: list[str]) -> str:
    rows = []
    for o in objects:
        e = d["errors"][o]
        for region in ("all", "directly estimated", "interpolated", "near crease"):
            k = err(e, "proposed", "specular", region)
            if k is not None:
                rows.append([o, region, str(k["n"]), medp90(k), medp90(err(e, "proposed", "roughness", region))])
    return table(["object", "region", "pixels", "Ks", "sigma"], rows)


def sweeps(d: dict) -> str:
    cost = table(["th1", "th2", "lights", "specular", "all 60: specular", "estimated directly", "Ks error",
                  "sigma error"],
                 [[f"{r['th1']:g}", f"{r['th2']:g}", lights(r), pct(r["specular_ratio"]), pct(r["specular_ratio_all"]),
                   pct(r["specular_estimated_ratio"]), pct(r["ks_rel_median"]), pct(r["sigma_rel_median"])]
                  for r in d["threshold_cost"]])
    th2 = sorted({r["th2"] for r in d["threshold_sweep"] if r["sweep"] == "th2"})
    objs = list(dict.fromkeys(r["object"] for r in d["threshold_sweep"]))
    cells = {(r["object"], r["th2"]): f"{pct(r['specular_ratio_all'])} ({r['n_lights']})"
             for r in d["threshold_sweep"] if r["sweep"] == "th2"}
    cover = table(["object"] + [f"th2 {t:g}" for t in th2], [[o] + [cells.get((o, t), "-") for t in th2] for o in objs])
    panel = table(["panel", "object", "lights", "all 60: specular", "Ks error", "sigma error"],
                  [[r["panel"], r["object"], lights(r), pct(r["specular_ratio_all"]), pct(r.get("ks_rel_median")),
                    pct(r.get("sigma_rel_median"))] for r in d["panel_sweep"]])
    return (f"Threshold sweep with its cost:\n\n{cost}\n\nAll-60 specular coverage against th2 "
            f"(th1 = max(20, th2 + 5)):\n\n{cover}\n\nPanel sweep:\n\n{panel}")


def references(d: dict, objects: list[str]) -> str:
    rows = []
    for r in d["fig7d"]:
        if r["object"] not in objects:
            continue
        e = d["errors"][r["object"]]
        a = [err(e, m, "albedo", g) for m in ("proposed", "conventional") for g in ("all", "near crease")]
        ks = err(e, "proposed", "specular", "directly estimated")
        sg = err(e, "proposed", "roughness", "directly estimated")
        med = [("-" if x is None else pct(x["rel_median"])) for x in a]
        rows.append([r["object"], lights(r), pct(r["diffuse_ratio"]), pct(r["specular_ratio"]),
                     f"{med[0]} / {med[1]}", f"{med[2]} / {med[3]}",
                     f"{pct(ks and ks['rel_median'])} / {pct(sg and sg['rel_median'])}"])
    return table(["reference session", "lights (diffuse complete after)", "diffuse", "specular",
                  "albedo, proposed (all / near crease)", "albedo, conventional (all / near crease)",
                  "Ks / sigma, proposed (directly estimated)"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", type=Path, help="report.json")
    d = json.loads(ap.parse_args().report.read_text())
    sim = [r["object"] for r in d["fig7d"] if r["source"] == "simulated"]
    ref = [r["object"] for r in d["fig7d"] if r["source"] != "simulated"]
    t, m = d["timings_s"], d["machine"]
    print(f"Run at commit `{d['commit'][:12]}`, {d['date']}, size {'x'.join(map(str, d['size']))}, sweeps at "
          f"{'x'.join(map(str, d['sweep_size']))}, seed {d['seed']}; {m['cpus']} x {m['cpu_model']}, load "
          f"{m['load_start']:.1f} -> {m['load_end']:.1f}.\n")
    print(fig7d(d, False), "\n\nAlbedo error against ground truth (median / p90 of |relative error|), proposed vs "
          "conventional:\n\n" + albedo(d, sim), "\n\nKs and sigma (proposed; median / p90 of |relative error|):\n\n"
          + specular(d, sim), "\n\n" + sweeps(d))
    print(f"\nRun time: {t['total']:.0f} s wall, {t['total CPU time, all threads']:.0f} s CPU time (all threads); "
          f"objects {t['objects (all stages)']:.0f} s, threshold sweep and its cost "
          f"{t['threshold sweep and its cost']:.0f} s, panel sweep {t['panel sweep']:.0f} s, writing "
          f"{t['writing the report']:.0f} s.\n")
    if ref:
        print("Reference sessions (median |relative error|):\n\n" + references(d, ref))


if __name__ == "__main__":
    main()

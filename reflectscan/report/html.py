"""The self-contained HTML page of ``reflectscan report`` (inline CSS, images as data URIs, no link out)."""

from __future__ import annotations

import html
import math
from typing import Any

from reflectscan.report import figures

#: the paper's Fig. 7(d): lights (diffuse complete after), diffuse and specular coverage
PAPER_7D = {"duck": ("12 (5)", "100 %", "83.46 %", "object A"), "vase": ("10 (3)", "100 %", "89.17 %", "object C")}

PAPER_NOTE = ("<p class=note>The paper's Fig. 7(d): object A (our duck) " + ", ".join(PAPER_7D["duck"][:3])
              + "; object C (our vase) " + ", ".join(PAPER_7D["vase"][:3]) + " (lights (diffuse complete after), "
              "diffuse, specular); it does not give what all 60 candidates reach beyond 'close to'. Coverage: "
              "shares of the surface pixels; specular: seen strongly specular by at least two lights.</p>")

CSS = """body{font-family:sans-serif;max-width:1300px;margin:1em auto;color:#222}
table{border-collapse:collapse;margin:.5em 0;font-size:12px}
td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}
th{background:#eee}td:first-child,th:first-child{text-align:left}img{max-width:100%}
.note{color:#555;font-size:13px}h2{border-bottom:2px solid #ccc;margin-top:2em}"""


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{100 * v:.2f} %" if pct else f"{v:.3g}"
    return html.escape(str(v))


def table(header: list[str], rows: list[list[Any]]) -> str:
    """An HTML table; cells are escaped strings (floats formatted by the caller or with 3 digits)."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c if isinstance(c, str) else _fmt(c)}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def fig7d_rows(runs) -> list[dict]:
    """The Fig. 7(d) numbers per object (also the report's JSON)."""
    out = []
    for r in runs:
        s = r.selection
        steps = s.get("steps", [])
        out.append({"object": r.name, "source": r.source, "size": f"{r.size[0]}x{r.size[1]}",
                    "lights": len(s["lights"]), "diffuse_complete_after": s.get("diffuse_complete_after"),
                    "diffuse_ratio": steps[-1]["diffuse_ratio"] if steps else float("nan"),
                    "specular_ratio": steps[-1]["specular_ratio"] if steps else float("nan"),
                    "diffuse_ratio_all": s.get("diffuse_ratio_all"), "specular_ratio_all": s.get("specular_ratio_all"),
                    "specular_estimated_ratio": r.summary["coverage"]["specular_ratio"]})
    return out


def fig7d_table(rows: list[dict]) -> str:
    body = []
    for x in rows:
        paper = PAPER_7D.get(x["object"], ("", "", "", ""))
        body.append([x["object"], x["size"], f"{x['lights']} ({x['diffuse_complete_after']})",
                     _fmt(x["diffuse_ratio"], True), _fmt(x["specular_ratio"], True),
                     _fmt(x["diffuse_ratio_all"], True), _fmt(x["specular_ratio_all"], True),
                     _fmt(x["specular_estimated_ratio"], True),
                     " ".join(p for p in (paper[3], paper[0]) if p) or "-", paper[1] or "-", paper[2] or "-"])
    return table(["object", "size", "lights (diffuse complete after)", "diffuse", "specular", "all 60: diffuse",
                  "all 60: specular", "specular estimated directly", "paper: object, lights", "paper: diffuse",
                  "paper: specular"], body)


def error_table(runs) -> str:
    body = []
    for r in runs:
        for e in r.errors:
            if e["n"] == 0:
                continue
            body.append([r.name, e["method"], e["map"], e["region"], str(e["n"]), _fmt(e["rel_median"], True),
                         _fmt(e["rel_p90"], True), _fmt(e["abs_median"])])
    return table(["object", "method", "map", "region", "pixels", "median |rel. error|", "p90 |rel. error|",
                  "median |abs. error|"], body)


def timing_table(runs, extra: dict[str, float]) -> str:
    stages = list(dict.fromkeys(k for r in runs for k in r.timings))
    body = [[r.name] + [f"{r.timings[k]:.2f}" if k in r.timings else "-" for k in stages] for r in runs]
    tail = "".join(f"<li>{html.escape(k)}: {v:.1f} s</li>" for k, v in extra.items())
    return table(["object (s)"] + stages, body) + f"<ul class=note>{tail}</ul>"


def sweep_tables(th_rows: list[dict], cost: list[dict], panels: list[dict]) -> str:
    cost_body = [[r["sweep"], f"{r['th1']:g}", f"{r['th2']:g}", f"{r['n_lights']} ({r['diffuse_complete_after']})",
                  _fmt(r["specular_ratio"], True), _fmt(r["specular_ratio_all"], True),
                  _fmt(r["specular_estimated_ratio"], True), _fmt(r["ks_rel_median"], True),
                  _fmt(r["sigma_rel_median"], True), _fmt(r["ks_rel_median_direct"], True),
                  _fmt(r["sigma_rel_median_direct"], True)] for r in cost]
    out = table(["sweep", "th1", "th2", "lights", "specular", "all 60: specular", "estimated directly",
                 "Ks error", "sigma error", "Ks error (direct)", "sigma error (direct)"], cost_body)
    pb = [[r["panel"], r["object"], f"{r['n_lights']} ({r['diffuse_complete_after']})",
           _fmt(r["diffuse_ratio"], True), _fmt(r["specular_ratio"], True), _fmt(r["specular_ratio_all"], True),
           _fmt(r.get("ks_rel_median"), True), _fmt(r.get("sigma_rel_median"), True)] for r in panels]
    out += table(["panel", "object", "lights", "diffuse", "specular", "all 60: specular", "Ks error",
                  "sigma error"], pb)
    th = [[r["object"], r["sweep"], f"{r['th1']:g}", f"{r['th2']:g}",
           f"{r['n_lights']} ({r['diffuse_complete_after']})",
           _fmt(r["specular_ratio"], True), _fmt(r["specular_ratio_all"], True)] for r in th_rows]
    out += "<details><summary>every object and threshold pair</summary>" + table(
        ["object", "sweep", "th1", "th2", "lights", "specular", "all 60: specular"], th) + "</details>"
    return out


def _object_section(r) -> str:
    parts = [f"<h3>{html.escape(r.name)} ({html.escape(r.source)}, {r.size[0]}x{r.size[1]})</h3>"]
    if r.note:
        parts.append(f"<p class=note>{html.escape(r.note)}</p>")
    parts.append(f"<p class=note>lights {r.selection['lights']}</p>")
    parts.append(f"<h4>Fig. 8</h4><img alt='Fig. 8 {html.escape(r.name)}' src='{figures.fig8(r)}'>")
    parts.append(f"<h4>Fig. 11</h4><img alt='Fig. 11 {html.escape(r.name)}' src='{figures.fig11(r)}'>")
    parts.append(f"<h4>Fig. 12</h4><img alt='Fig. 12 {html.escape(r.name)}' src='{figures.fig12(r)}'>")
    return "\n".join(parts)


GAP_TEXT = """<p>The paper reports 83-89 % of the pixels seen strongly specular at least twice; with its
thresholds as we have them (th2 = 8 deg, th1 = 20 deg) and the 6 x 10 panel at 50 mm pitch, all 60 of our candidates
reach far less on our objects (the Fig. 7(d) table's "all 60: specular"). A pixel is strongly specular only when its
mirror direction points into the panel within th2, so only normals within about half the panel's angular extent plus
th2 / 2 of the view ray can ever count (docs/rig.md). The paper's threshold values did not survive in our copy; the
sweeps below show under which thresholds and panels its figures arise and what they cost in the error of Ks and sigma
(estimation run with those thresholds on the selection they give). The defaults are not changed.</p>"""


def page(doc: dict, runs, folds, th_rows, cost, panels, extra_times: dict[str, float]) -> str:
    """The whole report as one HTML string."""
    m, v = doc["machine"], doc["versions"]
    head = (f"<p class=note>commit {html.escape(doc['commit'])}{' (modified)' if doc['dirty'] else ''}, "
            f"{html.escape(doc['date'])}; {m['cpus']} x {html.escape(m['cpu_model'])}, {m['memory_gb']} GB, load "
            f"{m['load_start']:.1f} at start, {m.get('load_end', float('nan')):.1f} at end; seed {doc['seed']}; "
            + ", ".join(f"{html.escape(k)} {html.escape(x)}" for k, x in v.items()) + "</p>"
            f"<p class=note>command: <code>{html.escape(' '.join(doc['argv']))}</code></p>")
    body = [f"<h1>ReflectScan: the paper's experiments reproduced</h1>{head}",
            "<h2>Fig. 7(d): light selection</h2>", fig7d_table(doc["fig7d"]), PAPER_NOTE]
    if folds:
        body += ["<h2>Fig. 9 and 10: albedo along the fold</h2>",
                 "<p class=note>median over rows 40-60 % of the range image; the crease is where the two boards "
                 "meet (the head angle facing the camera: the image's left and right edges wrap around).</p>",
                 f"<img alt='Fig. 9 and 10' src='{figures.fold_figure(folds)}'>"]
    body += ["<h2>Error against ground truth</h2>", "<p class=note>near crease: within W/32 pixels of a concave bend "
             "of more than 30 deg; directly estimated / interpolated: specular status 1 / 2-3. Relative errors need a "
             "true value (none for Ks of a matte object, whose sigma then has no effect on any pixel).</p>",
             error_table(runs)]
    body += ["<h2>Why our coverage differs from the paper's</h2>", GAP_TEXT]
    if th_rows or cost:
        body.append(f"<img alt='threshold sweep' src='{figures.threshold_figure(th_rows, cost)}'>")
    if panels:
        body.append(f"<img alt='panel sweep' src='{figures.panel_figure(panels)}'>")
    body.append(sweep_tables(th_rows, cost, panels))
    body += ["<h2>Objects: Fig. 8, 11 and 12</h2>"] + [_object_section(r) for r in runs]
    body += ["<h2>Run times per stage (s)</h2>", timing_table(runs, extra_times)]
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>ReflectScan report</title>"
            f"<style>{CSS}</style></head><body>{''.join(body)}</body></html>\n")

"""The one table of ``bench/run.py``: rows judged against their targets, printed, with the provenance."""

from __future__ import annotations

import math

from reflectscan.report.provenance import machine, provenance

__all__ = ["judge", "machine", "print_table", "provenance"]

STATUSES = ("met", "missed", "info", "not judged")


def judge(name: str, value: float, unit: str, op: str | None, target: float | None, judged: bool,
          cause: str = "") -> dict:
    """One row: ``status`` is met / missed against ``op target`` (``"<="`` or ``">="``), ``info`` without
    a target, ``not judged`` in a quick run.  ``note`` keeps ``cause`` only where it explains something:
    a missed target, or an info row's context."""
    value = float(value)
    if op is None:
        status, note = "info", cause
    elif not judged:
        status, note = "not judged", "quick run: the targets are for 512x256"
    else:
        ok = math.isfinite(value) and (value <= target if op == "<=" else value >= target)
        status, note = ("met", "") if ok else ("missed", cause)
    tgt = None if op is None else f"{op} {target:g} {unit}".strip()
    return {"name": name, "value": value, "unit": unit, "target": tgt, "status": status, "note": note}


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "nan"
    return f"{v:.3g}" if abs(v) < 10 else f"{v:.1f}" if abs(v) < 1000 else f"{v:.0f}"


def print_table(doc: dict) -> None:
    """Print the provenance, then one line per row (measurement, value, target, status, note)."""
    m = doc["machine"]
    v = doc["versions"]
    print(f"commit {doc['commit'][:12]}{' (modified)' if doc['dirty'] else ''}, {doc['date']}, "
          f"{m['cpus']} x {m['cpu_model']}, {m['memory_gb']} GB, load {m['load_start']:.1f} -> {m['load_end']:.1f}"
          f"{', quick' if doc['quick'] else ''}")
    print("versions: " + ", ".join(f"{k} {x}" for k, x in v.items()))
    w = max(len(r["name"]) for r in doc["rows"])
    print(f"{'measurement':{w}s}  {'value':>9s}  {'target':12s}  {'status':10s}  note")
    for r in doc["rows"]:
        val = f"{r['value']:.3f}" if r["unit"] == "" else f"{_fmt(r['value'])} {r['unit']}"
        print(f"{r['name']:{w}s}  {val:>9s}  {r['target'] or '':12s}  {r['status']:10s}  {r['note']}")

"""Paired estimation timing of two checkouts on one session (run by hand, prints figures).

    .venv/bin/python bench/pair_timing.py SESSION TREE:METHOD TREE:METHOD [--rounds 5]

Each round estimates a fresh copy of SESSION (range, manifest and textures: no form-factor cache)
with each checkout's own ``.venv`` in turn, ``reflectscan estimate --method METHOD``, and reads the
estimation's own total from its ``timings`` line (start-up excluded).  Alternating the two in every
round shares the machine's drifting speed between them; prints each round, the means and the
ratio to the first checkout, with each checkout's commit.  docs/estimation.md, "Speed".
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def run_once(tree: Path, method: str, session: Path) -> dict[str, float]:
    """The ``timings`` of one estimate of a fresh copy of ``session`` by ``tree``'s own venv (s per stage)."""
    with tempfile.TemporaryDirectory(prefix="pair-") as tmp:
        copy = Path(tmp) / "s"
        copy.mkdir()
        for name in ("range.exr", "session.json", "textures"):
            src = session / name
            (shutil.copytree if src.is_dir() else shutil.copy)(src, copy / name)
        r = subprocess.run([str(tree / ".venv/bin/python"), "-m", "reflectscan", "estimate", "--method", method,
                            str(copy)], cwd=tree, capture_output=True, text=True)
    line = next((x for x in (r.stdout + r.stderr).splitlines() if x.startswith("timings:")), None)
    if r.returncode != 0 or line is None:
        sys.exit(f"{tree}: estimate failed (exit {r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    return {k.strip(): float(v) for k, v in re.findall(r"([a-z ]+) ([0-9.]+)s", line[len("timings:"):])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("session", type=Path)
    ap.add_argument("runs", nargs=2, metavar="TREE:METHOD")
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    runs = [(Path(t).resolve(), m) for t, m in (x.rsplit(":", 1) for x in a.runs)]
    for tree, method in runs:
        rev = subprocess.run(["git", "rev-parse", "--short=7", "HEAD"], cwd=tree, capture_output=True, text=True)
        print(f"{tree} at {rev.stdout.strip() or '?'}: --method {method}")
    totals: list[list[float]] = [[] for _ in runs]
    for k in range(a.rounds):
        out = []
        for n, (tree, method) in enumerate(runs):
            t = run_once(tree, method, a.session.resolve())
            totals[n].append(t["total"])
            out.append(f"{tree.name} {t['total']:.2f} s (diffuse {t.get('diffuse', 0):.2f})")
        print(f"round {k + 1}: " + ", ".join(out))
    means = [sum(t) / len(t) for t in totals]
    print("means: " + ", ".join(f"{tree.name} {m:.2f} s" for (tree, _), m in zip(runs, means, strict=True))
          + f"; ratio {means[1] / means[0]:.3f}")


if __name__ == "__main__":
    main()

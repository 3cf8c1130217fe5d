"""The other rigs' table of docs/reference_renderer.md, "Other rigs" (run by hand, prints markdown).

    .venv/bin/python bench/rig_table.py DIR [--methods refined]

DIR holds one folder per rig (``scripts/render_reference.py ... --rig FILE --out DIR/RIG``), each with
reference sessions.  For each session, the default ``refined`` estimate on a copy: a fold's median
relative albedo error (three channels) on the concave side by distance from the crease and on the
convex side; the glossy vase's median |albedo error| and, on the directly estimated pixels, the
median |relative error| of Ks and sigma; another shape's median albedo error over all pixels and
where interreflection matters (the conventional estimate's excess over the truth above 2 %).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import shapes_table  # noqa: E402  (bench/, beside this script)

from core.sim.reference import fold_regions  # noqa: E402

BINS = [(0, 20), (20, 40), (40, 60), (60, 100)]


def estimate(folder: Path, method: str, tmp: Path):
    """``(session, estimation, err)``: ``method`` on a copy of ``folder``; err (H, W, 3) relative albedo error."""
    return shapes_table.estimate(folder, method, tmp, prefix=f"{folder.parent.name}-")


def _pc(x: np.ndarray, n_min: int = 20) -> str:
    return f"{100 * np.median(x):+.2f} %" if x.size > n_min else "-"


def fold_cells(folder: Path, method: str, tmp: Path) -> list[str]:
    s, _, err = estimate(folder, method, tmp)
    ref = json.loads((folder / "reference.json").read_text())["object"]
    ok = np.isfinite(err).all(-1)
    dist, concave, convex = fold_regions(s, ref)
    cells = [_pc(err[ok & concave & (dist > lo) & (dist <= hi)]) for lo, hi in BINS]
    return cells + [_pc(err[ok & convex]), f"{(s.valid & ~ok).sum()}"]


def glossy_cells(folder: Path, method: str, tmp: Path) -> list[str]:
    s, e, err = estimate(folder, method, tmp)
    gt = s.maps("ground_truth")
    ok = np.isfinite(err).all(-1) & s.valid
    est = e.status == 1
    ks = np.abs(e.specular[est] / gt.specular[est] - 1)
    sig = np.abs(e.roughness[est] / gt.roughness[est] - 1)
    return [f"{100 * np.median(np.abs(err[ok])):.2f} %", f"{100 * np.median(ks):.2f} %" if est.any() else "-",
            f"{100 * np.median(sig):.2f} %" if est.any() else "-", f"{int(est.sum())}", f"{(s.valid & ~ok).sum()}"]


def shape_cells(folder: Path, method: str, tmp: Path) -> list[str]:
    s, _, err = estimate(folder, method, tmp)
    _, _, conv = estimate(folder, "conventional", tmp)
    ok = s.valid & np.isfinite(err).all(-1) & np.isfinite(conv).all(-1)
    inter = ok & (conv.mean(-1) > 0.02)
    return [_pc(err[ok]), f"{_pc(err[inter])} ({inter.sum()})", _pc(conv[inter]), f"{(s.valid & ~ok).sum()}"]


def kind(folder: Path) -> str:
    """``fold`` (a V-fold: a crease in reference.json), ``glossy`` (a specular lobe) or ``shape``."""
    ref = json.loads((folder / "reference.json").read_text())["object"]
    if "crease_z_mm" in ref and "rolled_about_z_deg" not in ref:
        return "fold"
    return "glossy" if any(ref.get("ks", (0.0,))) and ref.get("board_mm", 0.0) == 0 else "shape"


HEADS = {"fold": "| rig | session | 0-20 mm | 20-40 mm | 40-60 mm | 60-100 mm | convex side | not estimated |",
         "glossy": "| rig | session | albedo | Ks | sigma | direct px | not estimated |",
         "shape": "| rig | session | all | interreflection (conv > 2 %) | conventional there | not estimated |"}
CELLS = {"fold": fold_cells, "glossy": glossy_cells, "shape": shape_cells}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path, help="folder of rig folders of rendered sessions")
    ap.add_argument("--methods", default="refined")
    ap.add_argument("--rigs", default=None, help="comma-separated rig folders (default all)")
    args = ap.parse_args()
    rigs = args.rigs.split(",") if args.rigs else sorted(p.name for p in args.folder.iterdir() if p.is_dir())
    sessions = [args.folder / r / n.name for r in rigs if (args.folder / r).is_dir()
                for n in sorted((args.folder / r).iterdir()) if (n / "reference.json").is_file()]
    with tempfile.TemporaryDirectory() as tmp:
        for k in ("fold", "glossy", "shape"):
            mine = [f for f in sessions if kind(f) == k]
            if not mine:
                continue
            print(HEADS[k])
            print("|" + "---|" * (HEADS[k].count("|") - 1))
            for f in mine:
                for method in args.methods.split(","):
                    label = f.name if method == "refined" else f"{f.name} ({method})"
                    print(f"| {f.parent.name} | {label} | " + " | ".join(CELLS[k](f, method, Path(tmp))) + " |",
                          flush=True)
            print()


if __name__ == "__main__":
    main()

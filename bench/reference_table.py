"""The reference-session table of docs/estimation.md (run by hand, prints markdown).

    .venv/bin/python bench/reference_table.py [--methods conventional,radiosity,refined]

For each Mitsuba fold of tests/data/reference: the median relative albedo error
(three channels) on the concave side by distance from the crease, and on the
convex side, for each method (each estimated on a copy of the session); then,
with the true maps, the re-rendered textures inside the fold (5-60 mm) and our
simulator on the same object.obj against the reference (median over lights
of the per-light medians).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.estimation import estimate_job  # noqa: E402
from core.progress import run  # noqa: E402
from core.relight import Relighter, predict_texture  # noqa: E402
from core.scene import SessionGeometry  # noqa: E402
from core.session import Session  # noqa: E402
from core.sim import SimOptions, Simulator, reference_object  # noqa: E402
from core.sim.reference import fold_regions  # noqa: E402

DATA = ROOT / "tests" / "data" / "reference"
FOLDS = ["fold-sheet-front", "fold-board-front", "fold-sheet-colour-front", "fold-sheet-behind", "fold-sheet-near"]
BINS = [(0, 20), (20, 40), (40, 60), (60, 100)]


def albedo_row(name: str, method: str, tmp: Path) -> str:
    dst = tmp / f"{name}-{method}"
    shutil.copytree(DATA / name, dst)
    s = Session.open(dst)
    ref = json.loads((dst / "reference.json").read_text())["object"]
    e = run(estimate_job(s, method))
    with np.errstate(invalid="ignore", divide="ignore"):
        err = e.albedo / s.maps("ground_truth").albedo - 1
    ok = np.isfinite(err).all(-1)
    dist, concave, convex = fold_regions(s, ref)
    cells = []
    for lo, hi in BINS:
        m = ok & concave & (dist > lo) & (dist <= hi)
        cells.append(f"{100 * np.median(err[m]):+.2f} %" if m.sum() > 20 else "-")
    cells.append(f"{100 * np.median(err[ok & convex]):+.2f} %")
    done = e.summary.get("completed_geometry", {}).get("pixels_ratio", 0.0)
    return f"| {name} | {method} | " + " | ".join(cells) + f" | {100 * done:.1f} % |"


def model_row(name: str) -> str:
    s = Session.open(DATA / name)
    ref = json.loads((DATA / name / "reference.json").read_text())["object"]
    dist, concave, _ = fold_regions(s, ref)
    geom = SessionGeometry(s, use_cache=False)
    rl = Relighter.from_session(s, "ground_truth", geometry=geom)
    obj = reference_object(DATA / name)
    sim = Simulator(obj, s.rig, s.height, SimOptions())
    same = sim.range_scan.valid & (np.linalg.norm(sim.range_scan.points - s.points, axis=-1) < 0.05)
    relit, ours = [], []
    for light in s.lights:
        tex = s.texture(light)
        m = concave & (dist > 5) & (dist < 60) & (tex[..., 1] > 0.05 * np.nanmax(tex[..., 1]))
        relit.append(np.median(predict_texture(rl, s.rig, light)[m] / tex[m] - 1))
        ms = m & same
        ours.append(np.median(sim.texture(light)[ms] / tex[ms] - 1))
    geom.close()
    kind = "two-sided sheet" if obj.sheet else "closed"
    return (f"| {name} | {100 * np.median(relit):+.2f} % ({100 * min(relit):+.2f} to {100 * max(relit):+.2f}) | "
            f"{100 * np.median(ours):+.2f} % ({kind}) |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--methods", default="conventional,radiosity,refined")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        print("| session | method | 0-20 mm | 20-40 mm | 40-60 mm | 60-100 mm | convex side | completed px |")
        print("|---|---|---|---|---|---|---|---|")
        for name in FOLDS:
            for method in args.methods.split(","):
                print(albedo_row(name, method, Path(tmp)), flush=True)
    print()
    print("| session | re-rendered with the true maps / reference | our simulator / reference |")
    print("|---|---|---|")
    for name in [n for n in FOLDS if n != "fold-sheet-behind"]:
        print(model_row(name), flush=True)


if __name__ == "__main__":
    main()

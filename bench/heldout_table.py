"""The held-out fold table of docs/reference_renderer.md (run by hand, prints markdown).

    .venv/bin/python bench/heldout_table.py DIR [--method refined]

For every session folder in DIR rendered by ``scripts/render_reference.py`` from
``scripts/reference/variants.py`` (or the committed folds): the median relative albedo
error (three channels) on the concave side by distance from the crease and on the convex
side, each estimated on a copy; and the textures re-rendered with the true maps, 5-60 mm
from the crease (median over the lights of the per-light medians).  For an arc about the
axis the distance is along the arc from its nearer free side.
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
from core.sim.reference import arc_regions, fold_regions  # noqa: E402

BINS = [(0, 20), (20, 40), (40, 60), (60, 100)]


def row(folder: Path, method: str, tmp: Path) -> str:
    ref = json.loads((folder / "reference.json").read_text())["object"]
    dst = tmp / folder.name
    shutil.copytree(folder, dst)
    s = Session.open(dst)
    dist, concave, convex = (arc_regions(s, ref) if "radius_mm" in ref
                             else fold_regions(s, ref, on_plane_mm=0.5))
    e = run(estimate_job(s, method))
    with np.errstate(invalid="ignore", divide="ignore"):
        err = e.albedo / s.maps("ground_truth").albedo - 1
    ok = np.isfinite(err).all(-1)
    cells = []
    for lo, hi in BINS:
        m = ok & concave & (dist > lo) & (dist <= hi)
        cells.append(f"{100 * np.median(err[m]):+.2f} %" if m.sum() > 20 else "-")
    cells.append(f"{100 * np.median(err[ok & convex]):+.2f} %" if (ok & convex).sum() > 20 else "-")
    geom = SessionGeometry(s, use_cache=False)
    rl = Relighter.from_session(s, "ground_truth", geometry=geom)
    rel = []
    for light in s.lights:
        tex = s.texture(light)
        m = concave & (dist > 5) & (dist < 60) & (tex[..., 1] > 0.05 * np.nanmax(tex[..., 1]))
        if m.sum() > 20:
            rel.append(np.median(predict_texture(rl, s.rig, light)[m] / tex[m] - 1))
    geom.close()
    relit = f"{100 * np.median(rel):+.2f} %" if rel else "-"
    return f"| {folder.name} | " + " | ".join(cells) + f" | {relit} |"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path, help="folder of rendered fold sessions")
    ap.add_argument("--method", default="refined")
    args = ap.parse_args()
    print("| session | 0-20 mm | 20-40 mm | 40-60 mm | 60-100 mm | convex side | re-rendered, 5-60 mm |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for folder in sorted(p for p in args.folder.iterdir() if (p / "reference.json").is_file()):
            ref = json.loads((folder / "reference.json").read_text())["object"]
            if "crease_z_mm" in ref or "radius_mm" in ref:
                print(row(folder, args.method, Path(tmp)), flush=True)


if __name__ == "__main__":
    main()

"""The held-out shapes' table of docs/reference_renderer.md, "Held-out shapes" (run by hand, prints markdown).

    .venv/bin/python bench/shapes_table.py DIR

For every session folder in DIR: the median relative albedo error (three channels) of the
default ``refined`` estimate and of the ``conventional`` one (each on a copy), over all
pixels, over the pixels where interreflection matters (the conventional estimate's excess
over the truth above 2 %) and where it does not (its error within 0.5 %).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.estimation import estimate_job  # noqa: E402
from core.progress import run  # noqa: E402
from core.session import Session  # noqa: E402


def estimate(folder: Path, method: str, tmp: Path, prefix: str = ""):
    """``(session, estimation, err)``: ``method`` on a copy of ``folder`` (named ``prefix`` + its name) in
    ``tmp``; err (H, W, 3) relative albedo error against the session's ground truth."""
    dst = tmp / f"{prefix}{folder.name}-{method}"
    shutil.copytree(folder, dst)
    s = Session.open(dst)
    e = run(estimate_job(s, method))
    with np.errstate(invalid="ignore", divide="ignore"):
        err = e.albedo / s.maps("ground_truth").albedo - 1
    return s, e, err


def errors(folder: Path, method: str, tmp: Path) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) relative albedo error of ``method`` on a copy of the session, and its valid (H, W)."""
    s, _, err = estimate(folder, method, tmp)
    return err, s.valid


def row(folder: Path, tmp: Path) -> str:
    ref, valid = errors(folder, "refined", tmp)
    conv, _ = errors(folder, "conventional", tmp)
    ok = valid & np.isfinite(ref).all(-1) & np.isfinite(conv).all(-1)
    c = conv.mean(-1)
    cells = [f"{(valid & ~ok).sum()}"]
    for m in (ok, ok & (c > 0.02), ok & (np.abs(c) < 0.005)):
        cells.append(f"{100 * np.median(ref[m]):+.2f} / {100 * np.median(conv[m]):+.2f} % ({m.sum()})"
                     if m.sum() > 20 else "-")
    return f"| {folder.name} | " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path, help="folder of rendered sessions")
    args = ap.parse_args()
    print("| session | valid, not estimated | all: refined / conventional (pixels) | interreflection (conv > 2 %) "
          "| none (conv within 0.5 %) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for folder in sorted(p for p in args.folder.iterdir() if (p / "reference.json").is_file()):
            print(row(folder, Path(tmp)), flush=True)


if __name__ == "__main__":
    main()

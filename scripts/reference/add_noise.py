"""A reference session with a camera's noise added (docs/reference_renderer.md, "Round 16 kinds").

    .venv/bin/python scripts/reference/add_noise.py SRC DST [--gain 2e-5] [--read 5e-4] [--range-mm 0.1] [--seed 0]

Copies the session folder SRC to DST (DST must not exist) and adds to every texture pixel a
Gaussian of variance ``gain * value + read^2`` (contract units: shot noise and read noise; 1 %
at 0.2, 10 % of the default 2.0 full scale), clipped at 0, and to every range point a Gaussian
of ``range-mm`` std along its camera ray.  Mitsuba's own noise is in the interreflected part
only (a point light's direct term is exact); a camera's is in every pixel.  The ground truth
is left as it is.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from core.session import Session  # noqa: E402


def add_noise(src: Path, dst: Path, gain: float, read: float, range_mm: float, seed: int) -> None:
    """Copy ``src`` to ``dst`` and add the noise (module docstring) to its textures and range."""
    if dst.exists():
        raise SystemExit(f"add_noise: {dst} exists (never replaced)")
    shutil.copytree(src, dst)
    rng = np.random.default_rng(seed)
    s = Session.open(dst)
    for light in s.lights:
        tex = s.texture(light).astype(np.float64)
        noisy = tex + rng.standard_normal(tex.shape) * np.sqrt(gain * np.clip(tex, 0.0, None) + read ** 2)
        s.add_texture(light, np.clip(noisy, 0.0, None))
    if range_mm > 0:
        p = s.points.astype(np.float64)
        ray = p - s.rig.camera_world()[None]
        ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
        s.write_range(p + ray * rng.standard_normal(p.shape[:2])[..., None] * range_mm)
    for cached in ("geometry_cache", "results"):
        shutil.rmtree(dst / cached, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("--gain", type=float, default=2e-5, help="shot noise: variance per unit value (default 2e-5)")
    ap.add_argument("--read", type=float, default=5e-4, help="read noise std, contract units (default 5e-4)")
    ap.add_argument("--range-mm", type=float, default=0.1, help="range noise std along the ray, mm (default 0.1)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    add_noise(a.src, a.dst, a.gain, a.read, a.range_mm, a.seed)


if __name__ == "__main__":
    main()

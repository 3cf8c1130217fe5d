"""Benchmark: whole estimation of a simulated duck (run by hand, prints figures).

    .venv/bin/python bench/bench_estimation.py [--sizes 128x64,256x128,512x256,1024x512]

Reports for a 512x256 duck with 12 lights: total and per-stage seconds, peak
memory (resource.getrusage), form-factor rays/s beside raw embree first-hit
throughput measured in the same run, and time against pixel count.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from core.estimate import estimate_job
from core.geometry import SessionGeometry
from core.progress import run
from core.raycast import cosine_hemisphere
from core.simsession import simulate_session

LIGHTS = [26, 50, 51, 55, 58, 42, 47, 24, 29, 44, 54, 59]


def raw_embree(geom: SessionGeometry, n: int = 2_000_000) -> float:
    """First-hit rays/s of cosine rays from patch centroids (no form-factor bookkeeping)."""
    rng = np.random.default_rng(0)
    idx = rng.integers(0, geom.n_patches, n)
    nrm = geom.patch_normals[idx]
    d = cosine_hemisphere(nrm, rng.random(n), rng.random(n))
    o = geom.patch_centroids[idx] + 1e-3 * nrm
    t = time.perf_counter()
    geom.scene.first_hit(o, d)
    return n / (time.perf_counter() - t)


def one(size: tuple[int, int], folder: Path) -> dict:
    s = simulate_session(folder, "duck", size=size, lights=LIGHTS)
    t = time.perf_counter()
    res = run(estimate_job(s, "radiosity", use_cache=False))
    total = time.perf_counter() - t
    geom = SessionGeometry(s, use_cache=False)
    ff_t = res.summary["timings_s"]["form factors"]
    rays = geom.rays_per_patch * geom.n_patches
    return {"size": size, "pixels": size[0] * size[1], "total": total, "stages": res.summary["timings_s"],
            "ff_rays_per_s": rays / ff_t if ff_t else float("nan"), "raw": raw_embree(geom)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="128x64,256x128,512x256,1024x512")
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in x.split("x")) for x in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for w, h in sizes:
            r = one((w, h), Path(tmp) / f"duck_{w}x{h}")
            rows.append(r)
            print(f"{w}x{h}: {r['total']:.2f} s  " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items()))
            print(f"   form factors {r['ff_rays_per_s'] / 1e6:.2f} M rays/s, raw embree {r['raw'] / 1e6:.2f} M rays/s "
                  f"({100 * r['ff_rays_per_s'] / r['raw']:.0f} %)")
        print("time vs pixels (s per Mpixel): " + ", ".join(f"{r['pixels']}: {r['total'] / r['pixels'] * 1e6:.1f}"
                                                          for r in rows))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory {peak_mb:.0f} MB (whole process, simulation included)")


if __name__ == "__main__":
    main()

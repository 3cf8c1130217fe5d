"""Benchmark: whole estimation of a simulated duck (run by hand, prints figures).

    .venv/bin/python bench/bench_estimation.py [--sizes 128x64,256x128,512x256,1024x512]

Reports for a 512x256 duck with 12 lights: total and per-stage seconds, peak memory of the
estimation (each size simulated in one child process, estimated in a fresh one: its
``ru_maxrss``), form-factor rays/s beside raw embree on the same rays in the same run (a quarter
of the sampler's batches regenerated with the same seeds, cast with the job's own query
``RayScene.first_prim``, only the embree calls timed), time against pixel count, and the load
average before and after each estimation (the machine is shared).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import resource
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from core.estimation import DEFAULT_METHOD, estimate_job
from core.estimation.summary import FF_CAST
from core.parallel import thread_count
from core.progress import run
from core.scene import SessionGeometry
from core.scene import formfactors as ff
from core.session import Session
from core.sim import simulate_session

LIGHTS = [26, 50, 51, 55, 58, 42, 47, 24, 29, 44, 54, 59]


def raw_embree(geom: SessionGeometry, share: int = 4) -> float:
    """First-hit rays/s of embree alone on the form-factor rays (every ``share``-th batch).

    The rays are those :func:`core.scene.formfactors.patch_form_factors_job` casts
    (same sampler, same seeds per batch), generated before timing; each batch
    is one ``first_prim`` call, ``thread_count()`` at a time, as in the job.
    """
    scene = geom.scene
    sampler = ff._PatchSampler(scene, geom.mesh.face_quad, geom.n_patches, geom.patch_normals)
    todo = np.nonzero(sampler.area > 0)[0]
    per = max(1, ff._BATCH_RAYS // geom.rays_per_patch)
    batches = [todo[s:s + per] for s in range(0, todo.shape[0], per)]
    seeds = np.random.default_rng(geom.seed).spawn(len(batches))
    rays = [sampler.rays(b, geom.rays_per_patch, g)[:2] for b, g in list(zip(batches, seeds, strict=True))[::share]]
    n = sum(o.shape[0] for o, _ in rays)
    t = time.perf_counter()
    with ThreadPoolExecutor(thread_count()) as pool:
        list(pool.map(lambda od: scene.first_prim(*od, centred=True), rays))
    return n / (time.perf_counter() - t)


def simulate(size: tuple[int, int], folder: Path) -> None:
    simulate_session(folder, "duck", size=size, lights=LIGHTS)


def one(size: tuple[int, int], folder: Path) -> dict:
    """Estimate the session in ``folder`` (run in a fresh process: its peak memory is the estimation's)."""
    s = Session.open(folder)
    load0 = os.getloadavg()
    t = time.perf_counter()
    res = run(estimate_job(s, DEFAULT_METHOD, use_cache=False))
    total = time.perf_counter() - t
    load1 = os.getloadavg()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    geom = SessionGeometry(s, use_cache=False)
    ff_t = res.summary["timings_s"][FF_CAST]    # their own time: the stage overlaps the classification
    rays = geom.rays_per_patch * int(np.count_nonzero(geom.patch_areas > 0))
    out = {"size": size, "pixels": size[0] * size[1], "total": total, "stages": res.summary["timings_s"],
           "ff_rays_per_s": rays / ff_t if ff_t else float("nan"), "raw": raw_embree(geom),
           "load": (load0[0], load1[0]), "peak_mb": peak}
    geom.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="128x64,256x128,512x256,1024x512")
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in x.split("x")) for x in args.sizes.split(",")]
    print(f"cpus {os.cpu_count()}, load average at start {os.getloadavg()[0]:.2f} (1 min)")
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for w, h in sizes:
            folder = Path(tmp) / f"duck_{w}x{h}"
            with ctx.Pool(1) as pool:
                pool.apply(simulate, ((w, h), folder))
            with ctx.Pool(1) as pool:
                r = pool.apply(one, ((w, h), folder))
            rows.append(r)
            print(f"{w}x{h}: {r['total']:.2f} s  " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items()))
            print(f"   form factors {r['ff_rays_per_s'] / 1e6:.2f} M rays/s, raw embree on the same rays "
                  f"{r['raw'] / 1e6:.2f} M rays/s ({100 * r['ff_rays_per_s'] / r['raw']:.0f} %); "
                  f"peak memory of the estimation {r['peak_mb']:.0f} MB; "
                  f"load average {r['load'][0]:.2f} before, {r['load'][1]:.2f} after", flush=True)
        print("time vs pixels (s per Mpixel): " + ", ".join(f"{r['pixels']}: {r['total'] / r['pixels'] * 1e6:.1f}"
                                                          for r in rows))
        if len(rows) > 1:
            a, b = rows[0], rows[-1]
            exp = np.log(b["total"] / a["total"]) / np.log(b["pixels"] / a["pixels"])
            print(f"growth exponent (time ~ pixels^e) from {a['pixels']} to {b['pixels']} pixels: e = {exp:.2f}")
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"largest child process peak {peak_mb:.0f} MB (simulations included)")


if __name__ == "__main__":
    main()

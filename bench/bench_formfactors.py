"""Form-factor throughput on a range-image-sized mesh, beside raw embree in the same run.

Run by hand:  .venv/bin/python bench/bench_formfactors.py [--width 512 --height 256 --rays 128]

The mesh is what a 512x256 range image of a V-shaped fold gives: one vertex
per pixel, one patch per quad of four neighbouring pixels, two triangles per
quad (about 260k triangles).  Printed:

- raw embree: ``RayScene.first_hit`` on (a) random rays in the bounding box
  and (b) exactly the rays the form-factor stage casts (all of them, generated
  untimed, cast in 1 M-ray batches, only the embree calls timed);
- the whole matrix: ``patch_form_factors`` wall time and its rays per second,
  as a share of (b);
- the time for one radiosity solve with 12 light positions at once.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.scene import (
    RayScene,  # noqa: E402
    solve,  # noqa: E402
)
from core.scene.formfactors import DEFAULT_RAYS_PER_PATCH, _PatchSampler, patch_form_factors  # noqa: E402


def vfold_range_mesh(width: int, height: int, *, size_mm: float = 200.0,
                     angle_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """A V-fold sampled like a range image: crease along y, opening toward +z.

    Returns
    -------
    vertices (H W, 3) mm, faces (2 (H-1)(W-1), 3), face_patch (2 (H-1)(W-1),), n_patches.
    """
    x = np.linspace(-size_mm / 2, size_mm / 2, width)
    y = np.linspace(size_mm / 2, -size_mm / 2, height)
    X, Y = np.meshgrid(x, y)
    Z = np.abs(X) / np.tan(np.deg2rad(angle_deg) / 2)
    v = np.stack([X, Y, Z], -1).reshape(-1, 3)
    idx = np.arange(height * width).reshape(height, width)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    # rows go down (-y), columns right (+x): (b - a) x (d - a) = x x (-y) = -z; wind a, d, c for +z
    faces = np.concatenate([np.stack([a, d, c], 1), np.stack([a, c, b], 1)])
    q = (height - 1) * (width - 1)
    return v, faces, np.tile(np.arange(q), 2), q


def _args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--height", type=int, default=256)
    p.add_argument("--rays", type=int, default=DEFAULT_RAYS_PER_PATCH, help="rays per patch")
    p.add_argument("--lights", type=int, default=12, help="light positions solved at once")
    p.add_argument("--repeat", type=int, default=3, help="interleaved repeats (best is kept)")
    return p.parse_args(argv)


def _matrix_and_solve(F, P: int, lights: int) -> None:
    """Print the size of the form-factor matrix and time a radiosity solve for ``lights`` positions."""
    mb = (F.data.nbytes + F.indices.nbytes + F.indptr.nbytes) / 2**20
    rows = np.asarray(F.sum(axis=1)).ravel()
    print(f"matrix: {F.nnz / 1e6:.1f} M entries ({F.nnz / P:.0f} per row), {mb:.0f} MB, "
          f"row sums mean {rows.mean():.3f} max {rows.max():.3f}")

    rho = np.full((P, 3), 0.8)
    E = np.random.default_rng(2).random((P, lights, 3))
    t = time.perf_counter()
    solve(F, rho, irradiance=E, tol=1e-4)
    print(f"radiosity solve, {lights} light positions x 3 channels, tol 1e-4: "
          f"{time.perf_counter() - t:.2f} s")


def main(argv: list[str] | None = None) -> int:
    a = _args(argv)

    v, f, fp, P = vfold_range_mesh(a.width, a.height)
    scene = RayScene(v, f)
    n_rays = P * a.rays
    print(f"mesh: {a.width}x{a.height} range image, {len(f)} triangles, {P} patches, "
          f"{a.rays} rays/patch = {n_rays / 1e6:.1f} M rays, {os.cpu_count()} cores")

    rng = np.random.default_rng(0)
    m = min(n_rays, 4_000_000)
    lo, hi = v.min(0), v.max(0)
    org_a = lo + rng.random((m, 3)) * (hi - lo)
    d_a = rng.normal(size=(m, 3))
    d_a /= np.linalg.norm(d_a, axis=1, keepdims=True)
    sampler = _PatchSampler(scene, fp, P, None)
    per = max(1, 1_000_000 // a.rays)

    def raw_ff_rays() -> tuple[float, float]:
        """All the form-factor rays, generated untimed in 1 M-ray batches, only first_hit timed."""
        spent, hits = 0.0, 0
        for s in range(0, P, per):
            o, d, _ = sampler.rays(np.arange(s, min(P, s + per)), a.rays, rng)
            o = o + sampler.centre          # the sampler's rays are about the scene's centre
            t = time.perf_counter()
            h = scene.first_hit(o, d)
            spent += time.perf_counter() - t
            hits += int(h.hit.sum())
        return n_rays / spent, hits / n_rays

    scene.first_hit(org_a[:1000], d_a[:1000])
    best = {"a": 0.0, "b": 0.0, "ff": 0.0}
    hit = {}
    F = None
    # interleaved repeats, best of each: other work on the machine hurts all three alike
    for rep in range(a.repeat):
        t = time.perf_counter()
        h = scene.first_hit(org_a, d_a)
        best["a"] = max(best["a"], m / (time.perf_counter() - t))
        hit["a"] = h.hit.mean()
        rate_b, hit["b"] = raw_ff_rays()
        best["b"] = max(best["b"], rate_b)
        t = time.perf_counter()
        F = patch_form_factors(scene, fp, P, a.rays, np.random.default_rng(1))
        dt = time.perf_counter() - t
        best["ff"] = max(best["ff"], n_rays / dt)
        print(f"  run {rep + 1}: whole matrix {dt:.2f} s", flush=True)
    print(f"raw embree, random rays in the box:     {best['a'] / 1e6:6.2f} M rays/s ({hit['a']:.0%} hit)")
    print(f"raw embree, the form-factor rays:       {best['b'] / 1e6:6.2f} M rays/s ({hit['b']:.0%} hit)")
    rate = best["ff"]
    print(f"patch_form_factors, whole matrix:       {rate / 1e6:6.2f} M rays/s = "
          f"{rate / best['b']:.0%} of raw (b), {rate / best['a']:.0%} of raw (a); best {n_rays / rate:.2f} s")
    _matrix_and_solve(F, P, a.lights)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

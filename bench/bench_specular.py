"""Specular fit and interpolation: accuracy on simulated objects, and speed.

Run by hand:  .venv/bin/python bench/bench_specular.py [--width 128 --height 64 --objects sphere,vase,duck]

The diffuse part is subtracted with the TRUE normals and albedo (and the
simulation has no interreflection), so the figures isolate the specular fit
and the interpolation from the rest of the pipeline.  Strong specular:
theta < 8 deg with the true normals, N.L > 0, not saturated.  Printed per
object and condition (noise-free; sensor noise with 8-bit quantization):

- pixels fitted directly (status 1) and the median / 90th percentile of
  |relative error| of sigma and Ks, for the weighted and the plain log fit;
- the same for pixels filled in the window (status 2) and by row scan (3);
- wall time of ``fit_specular`` and ``fill_specular`` at 512 x 256 with 12
  observations per pixel (synthetic arrays).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.estimation import (
    fill_specular,  # noqa: E402
    fit_specular,  # noqa: E402
)
from core.scene import direct_radiance, dot, specular_angle  # noqa: E402
from core.sim import (
    SimOptions,  # noqa: E402
    make_simulator,  # noqa: E402
)

TH2 = np.deg2rad(8.0)


def observations(sim):
    """Stacked (k, n) observations of the valid pixels, and the truth."""
    rig = sim.rig
    gt = sim.ground_truth
    valid = sim.range_scan.valid
    pts = sim.range_scan.points
    normals = gt["normals"]
    view = rig.view_vectors(pts)
    cos_r = dot(normals, view)
    obs = {key: [] for key in ("S", "theta", "d", "cos_r", "usable")}
    for light in range(rig.n_lights):
        lv, d = rig.light_vectors(pts, light)
        tex = sim.texture(light).astype(np.float64)
        diffuse = direct_radiance(normals, view, lv, d, gt["albedo"], gt["specular"], gt["roughness"],
                                  rig.light_intensity, specular=False)
        theta = specular_angle(normals, view, lv)
        strong = valid & (theta < TH2) & (dot(normals, lv) > 0) & (cos_r > 0) & (tex.max(-1) < rig.full_scale)
        obs["S"].append((tex - diffuse)[valid])
        obs["theta"].append(theta[valid])
        obs["d"].append(d[valid])
        obs["cos_r"].append(cos_r[valid])
        obs["usable"].append(strong[valid])
    return {k: np.array(v) for k, v in obs.items()}, gt, valid


def errors(est, true):
    e = np.abs(est / true - 1.0)
    e = e[np.isfinite(e)]
    if len(e) == 0:
        return "      -       -"
    return f"{np.median(e):7.2e} {np.percentile(e, 90):7.2e}"


def report(name: str, cond: str, obs, gt, valid, intensity: float) -> None:
    h, w = valid.shape
    for weighted in (True, False):
        ks, sigma, ok = fit_specular(obs["S"], obs["theta"], obs["d"], obs["cos_r"], obs["usable"], intensity,
                                     weighted=weighted)
        twice = (obs["usable"].sum(0) >= 2).sum()
        ks_true, s_true = gt["specular"][valid], gt["roughness"][valid]
        label = "weighted" if weighted else "plain   "
        print(f"{name:7s} {cond:14s} {label} direct {ok.sum():5d}/{twice:5d} of {valid.sum():5d}: "
              f"sigma {errors(sigma[ok], s_true[ok])}  Ks {errors(ks[ok], ks_true[ok])}")
        if not weighted:
            continue
        ks_img = np.full((h, w, 3), np.nan)
        s_img = np.full((h, w), np.nan)
        est = np.zeros((h, w), bool)
        ks_img[valid], s_img[valid], est[valid] = ks, sigma, ok
        fk, fs, status = fill_specular(ks_img, s_img, est, valid)
        for code, what in ((2, "window"), (3, "row scan")):
            m = status == code
            print(f"{'':7s} {'':14s} {what:8s} {m.sum():12d} pixels       : "
                  f"sigma {errors(fs[m], gt['roughness'][m])}  Ks {errors(fk[m], gt['specular'][m])}")
        print(f"{'':7s} {'':14s} not estimated {(status == 4).sum()} pixels")


def speed() -> None:
    rng = np.random.default_rng(0)
    h, w, k = 256, 512, 12
    n = h * w
    theta = rng.uniform(0, TH2, (k, n))
    d = rng.uniform(400, 600, (k, n))
    cos_r = rng.uniform(0.3, 1.0, (k, n))
    ks = rng.uniform(0.05, 0.5, (n, 3))
    sigma = rng.uniform(0.05, 0.2, n)
    S = 250000.0 / d[..., None] ** 2 * ks / cos_r[..., None] * np.exp(-theta ** 2 / (2 * sigma ** 2))[..., None]
    usable = rng.random((k, n)) < 0.3
    t = time.perf_counter()
    fks, fs, ok = fit_specular(S, theta, d, cos_r, usable, 250000.0)
    t_fit = time.perf_counter() - t
    est = (ok & (rng.random(n) < 0.5)).reshape(h, w)
    valid = rng.random((h, w)) < 0.9
    t = time.perf_counter()
    fill_specular(fks.reshape(h, w, 3), fs.reshape(h, w), est, valid)
    t_fill = time.perf_counter() - t
    print(f"speed at {w}x{h}, {k} observations: fit_specular {t_fit:.2f} s, fill_specular {t_fill:.2f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=64)
    ap.add_argument("--objects", default="sphere,vase,duck")
    ap.add_argument("--noise", type=float, default=0.003, help="sensor noise std of the noisy condition")
    ap.add_argument("--bits", type=int, default=8, help="quantization of the noisy condition")
    args = ap.parse_args()
    print("median and 90th percentile of |relative error|; all 60 lights; true normals and albedo")
    for name in args.objects.split(","):
        for cond, opts in (("noise-free", {}), (f"noise {args.noise:g}+{args.bits}b",
                                                  {"noise": args.noise, "quantize": args.bits})):
            sim = make_simulator(name, (args.width, args.height), SimOptions(interreflection=False, **opts))
            obs, gt, valid = observations(sim)
            report(name, cond, obs, gt, valid, sim.rig.light_intensity)
    speed()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

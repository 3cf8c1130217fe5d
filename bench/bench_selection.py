"""Benchmark: light selection on a 512 x 256 scan (run by hand, prints figures).

Targets (issue 3): all 60 candidates -- normals, range mesh, cast shadows and
classification -- in <= 3 s on two cores; one greedy step in <= 100 ms.

    .venv/bin/python bench/bench_selection.py [object] [W] [H]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from core.progress import run  # noqa: E402
from core.scene import (
    RangeMesh,  # noqa: E402
    choose_window,  # noqa: E402
    quadratic_normals,  # noqa: E402
)
from core.selection import predict  # noqa: E402
from core.selection.greedy import _Coverage, greedy  # noqa: E402
from core.session import Rig  # noqa: E402
from core.sim import (  # noqa: E402
    SimOptions,
    Simulator,
    load_object,  # noqa: E402
)


def best_of(fn, repeats: int = 3) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "duck"
    w = int(sys.argv[2]) if len(sys.argv) > 2 else 512
    h = int(sys.argv[3]) if len(sys.argv) > 3 else 256
    rig = Rig.load(width=w)
    pts = Simulator(load_object(name), rig, h, SimOptions(range_noise=0.2)).range_image()
    cam = rig.camera_world()
    print(f"{name} {w}x{h}, {int(np.sum(~np.isnan(pts[..., 0])))} valid pixels, {rig.n_lights} candidates, "
          f"{os.cpu_count()} cores")
    t_c, choice = best_of(lambda: choose_window(pts))
    t_n, normals = best_of(lambda: quadratic_normals(pts, cam, 5))
    t_nc, _ = best_of(lambda: quadratic_normals(pts, cam, choice.w), 1)
    t_m, mesh = best_of(lambda: RangeMesh(pts, cam))
    t_s, _ = best_of(lambda: mesh.scene() if mesh._scene is None else RangeMesh(pts, cam).scene(), 1)
    t_p, meas = best_of(lambda: run(predict(pts, normals, rig, mesh)))
    total = t_n + t_m + t_s + t_p
    print(f"normals (w=5)          {t_n * 1e3:8.1f} ms")
    print(f"auto window            {t_c * 1e3:8.1f} ms  (range noise {choice.range_noise_mm:.3f} mm -> w={choice.w}; "
          f"normals at w={choice.w}: {t_nc * 1e3:.0f} ms)")
    print(f"range mesh             {t_m * 1e3:8.1f} ms  ({mesh.n_triangles} triangles)")
    print(f"embree scene           {t_s * 1e3:8.1f} ms")
    print(f"shadows + classify x60 {t_p * 1e3:8.1f} ms  ({int(meas.measurable.sum())} measurable pixel-lights)")
    print(f"all 60 candidates      {total:8.2f} s   (target <= 3 s) {'OK' if total <= 3 else 'SLOW'}")
    auto_total = total - t_n + t_c + t_nc
    print(f"... with the auto window {auto_total:6.2f} s   (w={choice.w})")

    cov = _Coverage(meas)
    t_step, _ = best_of(lambda: (cov.best("diffuse"), cov.best("specular")), 5)
    t_sel, sel = best_of(lambda: run(greedy(meas)), 1)
    print(f"one greedy step        {t_step * 1e3:8.1f} ms  (both purposes' gains; target <= 100 ms) "
          f"{'OK' if t_step <= 0.1 else 'SLOW'}")
    print(f"whole greedy selection {t_sel * 1e3:8.1f} ms  ({len(sel.lights)} lights, plus the greedy order over "
          f"all {rig.n_lights}: {t_sel / max(1, len(sel.lights) + rig.n_lights) * 1e3:.1f} ms per step)")


if __name__ == "__main__":
    main()

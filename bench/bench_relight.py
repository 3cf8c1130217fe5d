"""Relighting speed: per-vertex shading of a 512x256 duck, and an offline render.

Run by hand: ``.venv/bin/python bench/bench_relight.py [WxH]``.  Prints the
time of one interactive frame (direct Torrance-Sparrow term with shadows and
interreflection kept from the last light update), of a light update (shadow
rays + radiosity solve), and of a 512x512 offline image.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from core.relight import Relighter, render, view_camera
from core.scene import session_geometry
from core.sim import simulate_session


def best(fn, n: int = 10) -> float:
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts) * 1000.0


def main() -> None:
    w, h = (int(x) for x in (sys.argv[1] if len(sys.argv) > 1 else "512x256").split("x"))
    with tempfile.TemporaryDirectory() as d:
        s = simulate_session(Path(d) / "duck", "duck", size=(w, h), lights="none")
        t = time.perf_counter()
        geom = session_geometry(s)
        rl = Relighter.from_session(s, "ground_truth", geometry=geom)
        t_setup = time.perf_counter() - t
        t = time.perf_counter()
        geom.form_factors()
        t_ff = time.perf_counter() - t
        cam, light = view_camera(rl, "front", (0.0, 0.0, 200.0), size=(512, 512))
        vis = rl.visible(light)
        g = rl.indirect(rl.irradiance(light, vis))
        frame = best(lambda: rl.shade(light + np.random.normal(0, 5, 3), cam.eye, visible=vis, indirect=g))
        shadows = best(lambda: rl.visible(light), 5)
        solve = best(lambda: rl.indirect(rl.irradiance(light, vis)), 3)
        image = best(lambda: render(rl, cam, light), 3)
        print(f"duck {w}x{h}: {rl.n_vertices} vertices, {rl.mesh.n_quads} patches, F nnz {geom.form_factors().nnz}")
        print(f"setup (normals, mesh, maps) {t_setup:.2f} s; form factors {t_ff:.2f} s")
        print(f"interactive frame (direct + kept shadows/interreflection): {frame:.1f} ms")
        print(f"light update: shadow rays {shadows:.1f} ms, radiosity solve {solve:.1f} ms")
        print(f"offline 512x512 render (shadows + interreflection): {image:.0f} ms")


if __name__ == "__main__":
    main()

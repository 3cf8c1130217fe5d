"""The window's relit view: one frame while the light is dragged, on the 512x256 duck.

Run by hand: ``.venv/bin/python bench/bench_live_relight.py [WxH]``.  Prints the
time of :meth:`core.relight.LiveRelight.frame` (direct Torrance-Sparrow term with
cast shadows, sRGB colours per vertex: what the view computes at every mouse
move), without shadows, and of the interreflection job run on release (form
factors cached).  Issue 15 aims at <= 50 ms per frame.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from core.progress import run
from core.relight import LiveRelight, Relighter, light_from_view
from core.scene import session_geometry
from core.sim import simulate_session


def timed(fn, n: int) -> tuple[float, float]:
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000 * min(ts), 1000 * float(np.median(ts))


def main() -> None:
    w, h = (int(x) for x in (sys.argv[1] if len(sys.argv) > 1 else "512x256").split("x"))
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as d:
        s = simulate_session(Path(d) / "duck", "duck", size=(w, h), lights="none")
        geom = session_geometry(s)
        live = LiveRelight(Relighter.from_session(s, "ground_truth", geometry=geom))
        light, eye = light_from_view(live.relighter)
        geom.form_factors()
        frame = timed(lambda: live.frame(light + rng.normal(0, 20, 3), eye), 20)
        flat = timed(lambda: live.frame(light + rng.normal(0, 20, 3), eye, shadows=False), 20)
        ir = timed(lambda: run(live.indirect_job(light + rng.normal(0, 20, 3))), 3)
        print(f"duck {w}x{h}: {live.relighter.n_vertices} vertices")
        print(f"drag frame (direct + shadows + colours): best {frame[0]:.1f} ms, median {frame[1]:.1f} ms")
        print(f"drag frame without shadows: best {flat[0]:.1f} ms, median {flat[1]:.1f} ms")
        print(f"interreflection on release (worker): best {ir[0]:.0f} ms, median {ir[1]:.0f} ms")


if __name__ == "__main__":
    main()

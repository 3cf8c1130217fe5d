"""Simulator timings: a session of 12 lights at 128x64 and at 512x256 (targets 3 s and 60 s).

Run by hand: ``.venv/bin/python bench/bench_simulator.py [OBJECT ...]``.
"""

from __future__ import annotations

import sys
import tempfile
import time

from core.progress import run
from core.sim import SimOptions, make_simulator, simulate_session_job

LIGHTS = [2, 7, 12, 17, 22, 27, 32, 37, 42, 47, 52, 57]
TARGETS = {(128, 64): 3.0, (512, 256): 60.0}


def bench(name: str, size: tuple[int, int]) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        sim = make_simulator(name, size, SimOptions())
        stages: dict[str, float] = {}
        last = [time.perf_counter(), "setup"]

        def tick(p):
            now = time.perf_counter()
            stages[last[1]] = stages.get(last[1], 0.0) + now - last[0]
            last[0], last[1] = now, p.stage.split(" light")[0]

        run(simulate_session_job(tmp, sim, LIGHTS), tick)
        total = time.perf_counter() - t0
    parts = ", ".join(f"{k} {v:.2f} s" for k, v in stages.items())
    print(f"{name:13s} {size[0]}x{size[1]}  {len(sim.obj.faces):7d} triangles  12 lights  {total:6.2f} s "
          f"(target {TARGETS[size]:.0f} s)  [{parts}]", flush=True)
    return total


if __name__ == "__main__":
    names = sys.argv[1:] or ["duck", "vfold-matte", "vase"]
    for size in TARGETS:
        for name in names:
            bench(name, size)

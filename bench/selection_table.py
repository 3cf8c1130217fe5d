"""The light selection on every sample object: the table in ``docs/selection.md``.

Simulates the range scan of each object (no textures), runs the selection with
the default thresholds and prints one Markdown row per object and size: lights
selected (how many complete the diffuse coverage, how many were dropped), the
diffuse ratio of all surface pixels and of those some candidate can measure,
the specular ratio against what all candidates reach, and the exact minimum
number of lights for the same rule (integer programming, 30 s limit).

Run by hand::

    .venv/bin/python bench/selection_table.py                 # 128x64, 256x128, 512x256, no range noise
    .venv/bin/python bench/selection_table.py --size 256x128 --range-noise 0.2 duck vase
    .venv/bin/python bench/selection_table.py --size 256x128 --range-noise 0.2 --normal-window 5 duck
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from core.progress import run
from core.selection import fewest_lights, select_session
from core.sim import simulate_session
from reflectscan.options import parse_size

OBJECTS = ["duck", "vfold-matte", "vfold-glossy", "vase", "sphere", "panel", "duck-lying"]


def row(name: str, size: tuple[int, int], range_noise: float, window: int | str) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        session = simulate_session(tmp, name, size=size, lights=[], range_noise=range_noise)
        t0 = time.perf_counter()
        result = run(select_session(session, normal_window=window))
        took = time.perf_counter() - t0
        sel, meas = result.selection, result.measurability
        used = f"{result.normal_window}" + (" (auto)" if result.window_choice is not None else "")
        measurable = meas.surface & meas.measurable.any(0)
        covered = sel.count_maps()[0] >= 1
        fewest, _ = fewest_lights(meas, time_limit_s=30.0)
        result.mesh.close()
    return (f"| {name} | {size[0]}x{size[1]} | {range_noise:g} | {used} | "
            f"{len(sel.lights)} ({sel.diffuse_complete_after}) | {len(sel.pruned)} | {100 * sel.diffuse_ratio:.2f} % | "
            f"{100 * np.count_nonzero(covered & measurable) / max(np.count_nonzero(measurable), 1):.2f} % | "
            f"{100 * sel.specular_ratio:.2f} % | {100 * sel.specular_ratio_all:.2f} % | "
            f"{sel.specular_ratio / sel.specular_ratio_all if sel.specular_ratio_all else float('nan'):.3f} | "
            f"{fewest if fewest is not None else '?'} | {took:.1f} s |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("objects", nargs="*", default=OBJECTS)
    p.add_argument("--size", action="append", type=parse_size, help="WxH (repeatable; default three sizes)")
    p.add_argument("--range-noise", type=float, default=0.0, metavar="MM")
    p.add_argument("--normal-window", default="auto", metavar="W|auto",
                   type=lambda t: t if t == "auto" else int(t))
    args = p.parse_args()
    sizes = args.size or [(128, 64), (256, 128), (512, 256)]
    print("| object | size | range noise (mm) | normal window | lights (diffuse complete after) | dropped "
          "| diffuse, all surface pixels | diffuse, measurable pixels | specular | all-60 specular | specular / all-60 "
          "| fewest (MILP) | prediction + selection |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for size in sizes:
        for name in args.objects:
            print(row(name, size, args.range_noise, args.normal_window), flush=True)


if __name__ == "__main__":
    main()

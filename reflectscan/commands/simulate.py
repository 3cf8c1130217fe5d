"""``reflectscan simulate OBJECT --out DIR``: a complete simulated session with ground truth."""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

from core.errors import InvalidInput
from core.session import MANIFEST
from core.sim import SimOptions, make_simulator, parse_lights, simulate_session_job
from reflectscan import options
from reflectscan.progress import run_with_progress

NAME = "simulate"
HELP = "simulate a scan of a sample object (or a mesh file) and write a session folder"
ORDER = 10


def parse_size(text: str) -> tuple[int, int]:
    return options.parse_size(text, minimum=(8, 4))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("object", metavar="OBJECT",
                   help="duck, duck-lying, vfold-matte, vfold-glossy, vfold-colour, vase, sphere, panel, "
                        "or an OBJ/PLY/STL file (mm)")
    p.add_argument("--out", required=True, metavar="DIR", help="session folder to write (new, or empty)")
    p.add_argument("--replace", action="store_true",
                   help="delete a simulated session already in DIR first (a captured one is never deleted)")
    p.add_argument("--size", default="512x256", metavar="WxH", help="image size (default 512x256)")
    p.add_argument("--lights", default="all", metavar="all|i,j,k", help="candidate lights to capture (default all)")
    p.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                   help="std of Gaussian sensor noise, in pixel value units (default 0)")
    p.add_argument("--quantize", type=int, default=None, metavar="BITS",
                   help="quantize to BITS over [0, the rig's sensor full scale], saturating above")
    p.add_argument("--range-noise", type=float, default=0.0, metavar="MM", help="std of range noise along the ray, mm")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--no-interreflection", action="store_true", help="direct light only")
    p.add_argument("--glossy-bounce", action="store_true",
                   help="also one glossy bounce: highlights thrown diffusely onto other parts "
                        "(specular interreflection)")
    p.add_argument("--rig", default=None, metavar="RIG", help="rig name in resources/rigs or a rig JSON file")


def clear_previous(out: Path, replace: bool) -> None:
    """Refuse to write over a session in ``out``; with ``replace``, delete it if it was simulated.

    Writing a new manifest over an old session would orphan its textures and results
    (and for a capture, lose it), so an occupied folder is an error by default.
    """
    manifest = out / MANIFEST
    if not manifest.is_file():
        return
    if not replace:
        raise InvalidInput(f"{out} already holds a session: choose another --out, or add --replace "
                           f"to delete that simulated session first")
    try:
        source = json.loads(manifest.read_text(encoding="utf-8")).get("object", {}).get("source")
    except (OSError, ValueError, AttributeError):
        source = None
    if not (isinstance(source, str) and source.startswith("simulator")):
        raise InvalidInput(f"{manifest}: not a simulated session (object source {source!r}); "
                           f"--replace deletes only simulated ones: choose another --out")
    shutil.rmtree(out)


def run(args: argparse.Namespace) -> int:
    size = parse_size(args.size)
    if args.noise < 0 or args.range_noise < 0:
        raise InvalidInput("--noise and --range-noise must be >= 0")
    if args.quantize is not None and not 1 <= args.quantize <= 32:
        raise InvalidInput("--quantize must be between 1 and 32 bits")
    opts = SimOptions(noise=args.noise, quantize=args.quantize, range_noise=args.range_noise, seed=args.seed,
                      interreflection=not args.no_interreflection, glossy_bounce=args.glossy_bounce)
    sim = make_simulator(args.object, size, opts, args.rig)
    lights = parse_lights(args.lights, sim.rig.n_lights)
    clear_previous(Path(args.out), args.replace)
    t0 = time.monotonic()
    session = run_with_progress(simulate_session_job(args.out, sim, lights))
    print(f"wrote {session.root} ({size[0]}x{size[1]}, {len(lights)} textures, "
          f"{session.valid.mean() * 100:.1f} % valid) in {time.monotonic() - t0:.1f} s")
    return 0

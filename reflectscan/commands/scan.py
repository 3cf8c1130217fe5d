"""``reflectscan scan``: acquire a session with the scanner and the light mover.

``--scanner sim:OBJECT`` (the simulator; ``--size WxH``) or ``serial:PORT``;
``--mover sim`` or ``serial:PORT`` (GRBL 1.1).  An interrupted scan leaves a
valid session holding every completed revolution; ``--resume`` captures only
what is missing.
"""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path
from typing import Any

from core.errors import InvalidInput
from core.progress import run as run_job
from core.rig import Rig
from core.session import MANIFEST
from reflectscan.commands.emulate import parse_size
from reflectscan.progress import StderrProgress
from reflectscan import options

NAME = "scan"
HELP = "acquire a session: range revolution, light selection, one texture revolution per light"
ORDER = 30


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scanner", required=True, metavar="sim:OBJECT|serial:PORT", help="the scanner head")
    p.add_argument("--mover", default="sim", metavar="sim|serial:PORT", help="the light mover (default sim)")
    p.add_argument("--out", required=True, metavar="DIR", help="session folder to write")
    p.add_argument("--size", default="128x64", metavar="WxH", help="image size of a simulated scanner")
    p.add_argument("--lights", default="auto", metavar="auto|i,j,k",
                   help="'auto' runs the light selection (default), or a list of candidate indices")
    p.add_argument("--resume", action="store_true", help="keep what DIR holds and capture only what is missing")
    p.add_argument("--seed", type=options.seed, default=0, help="simulated scanner: seed")
    p.add_argument("--column-period", type=options.non_negative, default=0.0, metavar="S",
                   help="simulated scanner: seconds per column (default 0)")
    p.add_argument("--faults", default="", metavar="PLAN", help="simulated devices: faults to inject")


def _open_devices(args: argparse.Namespace, stack: contextlib.ExitStack) -> tuple[Any, Any, Rig, dict]:
    from hardware.grbl import GrblMover
    from hardware.scanner_serial import SerialScanner
    from hardware.sim_devices import SimMover, SimScanner, make_column_source

    kind, _, target = args.scanner.partition(":")
    if kind == "sim" and target:
        source = make_column_source(target, parse_size(args.size), seed=args.seed)
        scanner = SimScanner(source, column_period_s=args.column_period, faults=args.faults)
        rig = source.rig
        obj = {"name": target, "source": "simulator (reflectscan scan --scanner sim)"}
    elif kind == "serial" and target:
        scanner = SerialScanner.open(target)
        stack.callback(scanner.close)
        info = scanner.identify()
        rig = Rig.load(width=info.width)
        obj = {"name": "object", "source": f"{info.model} {info.serial} on {target}"}
    else:
        raise InvalidInput(f"--scanner must be sim:OBJECT or serial:PORT, got {args.scanner!r}")
    stack.callback(scanner.close)
    kind, _, target = args.mover.partition(":")
    if kind == "sim" and not target:
        mover = SimMover(rig, faults=args.faults)
    elif kind == "serial" and target:
        mover = GrblMover.open(target, rig)
    else:
        raise InvalidInput(f"--mover must be sim or serial:PORT, got {args.mover!r}")
    stack.callback(mover.close)
    return scanner, mover, rig, obj


def run(args: argparse.Namespace) -> int:
    from hardware.acquisition import acquire

    out = Path(args.out)
    if (out / MANIFEST).is_file() and not args.resume:
        raise InvalidInput(f"{out} already holds a session: add --resume to complete it, or choose another --out")
    with contextlib.ExitStack() as stack:
        scanner, mover, rig, obj = _open_devices(args, stack)
        try:
            session = run_job(acquire(out, scanner, mover, rig, lights=args.lights, resume=args.resume,
                                      object_info=obj), StderrProgress())
        except BaseException as e:
            if (out / MANIFEST).is_file():
                print(f"reflectscan scan: completed revolutions are kept in {out}; "
                      "rerun with --resume to capture the rest", flush=True)
            raise e
    print(f"session {session.root}: {session.width} x {session.height}, "
          f"{len(session.lights)} light(s): {', '.join(map(str, session.lights))}")
    return 0

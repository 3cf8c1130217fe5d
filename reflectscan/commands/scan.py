"""``reflectscan scan``: acquire a session with the scanner and the light mover.

``--scanner sim[:OBJECT]`` (the simulator; ``--size WxH``) or ``serial:PORT``;
``--mover sim`` or ``serial:PORT`` (GRBL 1.1).  An interrupted scan leaves a
valid session holding every completed revolution; ``--resume`` captures only
what is missing.  ``--origin-here``: a mover without homing (``$22=0``) takes
the light's place, put at the rig origin by hand, as the origin.
"""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path
from typing import Any

from core.errors import InvalidInput, InvalidSession
from core.session import MANIFEST, Rig
from core.session.lock import SessionLock, check_unlocked
from core.session.rig import MAX_LIGHTS
from reflectscan import options
from reflectscan.progress import run_with_progress

NAME = "scan"
HELP = "acquire a session: range revolution, light selection, one texture revolution per light"
ORDER = 30


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scanner", required=True, metavar="sim[:OBJECT]|serial:PORT",
                   help="the scanner head (sim alone: the simulated head looking at the duck)")
    p.add_argument("--mover", default="sim", metavar="sim|serial:PORT", help="the light mover (default sim)")
    p.add_argument("--out", required=True, metavar="DIR", help="session folder to write")
    p.add_argument("--size", default="128x64", metavar="WxH", help="image size of a simulated scanner")
    p.add_argument("--lights", default="auto", metavar="auto|i,j,k",
                   help="'auto' runs the light selection (default), 'all' every candidate, "
                        "or a list of candidate indices")
    p.add_argument("--resume", action="store_true", help="keep what DIR holds and capture only what is missing")
    p.add_argument("--seed", type=options.seed, default=0, help="simulated scanner: seed")
    p.add_argument("--column-period", type=options.seconds, default=0.0, metavar="S",
                   help="simulated scanner: seconds per column (default 0)")
    p.add_argument("--faults", default="", metavar="PLAN", help="simulated devices: faults to inject")
    p.add_argument("--origin-here", action="store_true",
                   help="a mover without homing (GRBL $22=0): the light stands at the rig origin, put there by "
                        "hand; take its place as the origin instead of homing (also on --resume)")


def _check_origin(args: argparse.Namespace, mover: Any) -> None:
    """Homing or ``--origin-here``, as the mover allows, before anything is written (GRBL ``$22`` decides)."""
    homes = getattr(mover, "homes", True)                   # GRBL's $22; the simulated mover has switches
    where = f"--mover {args.mover}"
    if args.origin_here and homes:
        raise InvalidInput(f"--origin-here: {where} homes (its limit switches give the origin"
                           f"{', $22=1' if hasattr(mover, 'homes') else ''}): drop --origin-here")
    if not args.origin_here and not homes:
        raise InvalidInput(f"{where}: homing is disabled on the controller ($22=0): put the light at the rig "
                           f"origin by hand and add --origin-here, or fit limit switches and set $22=1")


def _open_devices(args: argparse.Namespace, stack: contextlib.ExitStack,
                  recorded: Rig | None) -> tuple[Any, Any, Rig, dict]:
    """Scanner, mover, the rig to drive them with (``recorded``, else the default) and the object info."""
    from hardware.device_spec import parse_spec
    from hardware.faults import check_columns
    from hardware.grbl import GrblMover
    from hardware.scanner_serial import SerialScanner
    from hardware.sim_devices import SimMover, SimScanner, make_column_source

    scanner_spec = parse_spec(args.scanner, "--scanner")
    mover_spec = parse_spec(args.mover, "--mover", sim_arg=False)
    _check_faults(args.faults, scanner_spec.kind == "sim", mover_spec.kind == "sim")
    if scanner_spec.kind == "sim":
        target = scanner_spec.sim_object
        source = make_column_source(target, options.sim_size(args.size), seed=args.seed, rig=recorded)
        check_columns(args.faults, source.rig.width)
        scanner = SimScanner(source, column_period_s=args.column_period, faults=args.faults)
        rig = source.rig
        obj = {"name": target, "source": "simulator (reflectscan scan --scanner sim)"}
    else:
        scanner = SerialScanner.open(scanner_spec.arg)
        stack.callback(scanner.close)
        info = scanner.identify()
        rig = recorded if recorded is not None and recorded.width == info.width else Rig.load(width=info.width)
        obj = {"name": "object", "source": f"{info.model} {info.serial} on {scanner_spec.arg}"}
    stack.callback(scanner.close)
    if mover_spec.kind == "sim":
        mover = SimMover(rig, faults=args.faults)
    else:
        mover = GrblMover.open(mover_spec.arg, rig)
    stack.callback(mover.close)
    return scanner, mover, rig, obj


def _check_faults(plan: str, sim_scanner: bool, sim_mover: bool) -> None:
    """Refuse a fault plan that no simulated device of this scan injects (it would be ignored)."""
    from hardware.faults import parse_faults
    devices = (("simulated scanner",) if sim_scanner else ()) + (("simulated mover",) if sim_mover else ())
    if plan.strip() and not devices:
        raise InvalidInput(f"--faults {plan}: only simulated devices take faults (both are serial here)")
    if devices:
        parse_faults(plan, devices)


def _recorded(args: argparse.Namespace, out: Path, locked: bool = False) -> Rig | None:
    """The rig of the session to resume (checked to be this head), or None for a new session."""
    from hardware.acquisition import open_for_resume, same_geometry

    if not locked:
        check_unlocked(out)      # a running writer is named, whatever it has written yet
    if (out / MANIFEST).exists() and not args.resume:
        raise InvalidInput(f"{out} already holds a session: add --resume to complete it, or choose another --out")
    if out.exists() and not out.is_dir():
        raise InvalidInput(f"{out}: --out must be a folder, and this is a file")
    session = open_for_resume(out) if args.resume else None
    if session is None:
        return None
    if not same_geometry(session.rig, Rig.load(width=session.width)):
        raise InvalidInput(f"{out / MANIFEST}: the session was taken with another rig (columns, camera or "
                           f"candidate lights differ); resume with the same rig or use another --out")
    return session.rig


def run(args: argparse.Namespace) -> int:
    from hardware.acquisition import acquire

    out = options.output_folder(args.out)
    lights = args.lights
    if lights.strip().lower() != "auto":
        lights = options.light_list(lights, MAX_LIGHTS)   # the syntax now, the candidates once the rig is known
    recorded = _recorded(args, out)
    with contextlib.ExitStack() as stack:
        scanner, mover, rig, obj = _open_devices(args, stack, recorded)
        _check_origin(args, mover)
        if not isinstance(lights, str):
            lights = options.light_list(args.lights, rig.n_lights)  # before anything is written ('all': the rig's)
        lock = SessionLock(out, "reflectscan scan").acquire()
        stack.callback(lock.release)
        if recorded is None:
            _recorded(args, out, locked=True)           # again, now that no other writer can start one
        try:
            session = run_with_progress(acquire(out, scanner, mover, rig, lights=lights, resume=args.resume,
                                                object_info=obj, lock=False, origin_here=args.origin_here))
        except BaseException as e:
            if (out / MANIFEST).is_file() and not isinstance(e, (InvalidInput, InvalidSession)):
                print(f"reflectscan scan: completed revolutions are kept in {out}; "
                      "rerun with --resume to capture the rest", flush=True)
            raise e
    print(f"session {session.root}: {session.width} x {session.height}, "
          f"{len(session.lights)} light(s): {', '.join(map(str, session.lights))}")
    return 0

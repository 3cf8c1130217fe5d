"""``reflectscan emulate mover|scanner``: serve a device emulator on a pseudo-terminal.

The first line on stdout is the port path (give it to ``--mover serial:PORT``
or ``--scanner serial:PORT``, or to any serial terminal); the emulator then
serves until SIGINT or SIGTERM, and registers its port for ``reflectscan ports``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any

from reflectscan import options

NAME = "emulate"
HELP = "serve a GRBL light-mover or scanner emulator on a pseudo-terminal"
ORDER = 80


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("device", choices=("mover", "scanner"), help="which device to emulate")
    p.add_argument("--faults", default="", metavar="PLAN",
                   help="faults to inject, e.g. 'alarm:1@3,silence@5' (mover: @move) or "
                        "'corrupt@2.10,disconnect@3' (scanner: @revolution.column); kinds: silence, "
                        "disconnect, alarm[:N], garbage, reset, corrupt, hold[:S] (mover: feed hold, "
                        "cycle start S s later)")
    p.add_argument("--object", default="sphere", metavar="NAME", help="scanner: simulated object (default sphere)")
    p.add_argument("--size", default="128x64", metavar="WxH", help="scanner: image size (default 128x64)")
    p.add_argument("--seed", type=options.seed, default=0, help="scanner: simulator seed")
    p.add_argument("--column-period", type=options.seconds, default=0.005, metavar="S",
                   help="scanner: seconds per column (default 0.005)")
    p.add_argument("--rate", type=options.within("rate_mm_s"), default=None, metavar="MM_S",
                   help="mover: max rate of every axis, mm/s (default: the rig's $110/$111, 100)")
    p.add_argument("--firmware-defaults", action="store_true",
                   help="mover: start from Grbl's factory settings ($22=0, $130=200...) instead of the "
                        "settings the rig file recommends")
    p.add_argument("--homing", type=options.seconds, default=1.0, metavar="S",
                   help="homing duration, s (default 1)")


def run(args: argparse.Namespace) -> int:
    from hardware.faults import check_columns, parse_faults

    parse_faults(args.faults, (f"{args.device} emulator",))  # reject a bad plan before starting anything
    server: Any
    if args.device == "mover":
        from hardware.grbl_emulator import GrblEmulator
        make = GrblEmulator if args.firmware_defaults else GrblEmulator.for_rig
        server = make(rate_mm_s=args.rate, homing_s=args.homing, faults=args.faults)
    else:
        from hardware.scanner_emulator import ScannerEmulator
        from hardware.sim_devices import make_column_source
        source = make_column_source(args.object, options.sim_size(args.size), seed=args.seed)
        check_columns(args.faults, source.rig.width, "scanner emulator")
        server = ScannerEmulator(source, column_period_s=args.column_period, homing_s=args.homing,
                                 faults=args.faults)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.start()
        server.register(args.faults)
        print(server.port, flush=True)
        print(f"reflectscan emulate: {args.device} on {server.port}"
              + (f" with faults {args.faults}" if args.faults else "") + "; Ctrl-C to stop",
              file=sys.stderr, flush=True)
        while not stop.wait(0.2):
            if not server.alive:
                print("reflectscan emulate: the emulated line was disconnected (fault); stopping",
                      file=sys.stderr)
                break
    finally:
        server.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0

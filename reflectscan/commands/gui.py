"""``reflectscan gui``: open the window (PySide6 is imported only when the command runs)."""

from __future__ import annotations

import argparse

NAME = "gui"
HELP = "open the ReflectScan window (default: the simulated rig looking at the duck)"
ORDER = 90


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scanner", default="sim:duck", metavar="SPEC",
                   help="sim[:OBJECT] (simulated head looking at a sample object) or serial:PORT (default sim:duck)")
    p.add_argument("--mover", default="sim", metavar="SPEC", help="sim or serial:PORT (default sim)")
    p.add_argument("--session", default=None, metavar="DIR", help="open this session folder")
    p.add_argument("--size", default="128x64", metavar="WxH", help="simulated scanner image size (default 128x64)")


def run(args: argparse.Namespace) -> int:
    from app.devices import parse_spec

    parse_spec(args.scanner, "--scanner")   # a bad spec is exit 2 before any window opens
    parse_spec(args.mover, "--mover")
    from app.main import main

    argv = ["--scanner", args.scanner, "--mover", args.mover, "--size", args.size]
    if args.session:
        argv += ["--session", args.session]
    return int(main(argv) or 0)

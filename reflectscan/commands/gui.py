"""``reflectscan gui``: open the window (PySide6 is imported only when the command runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from reflectscan import options

NAME = "gui"
HELP = "open the ReflectScan window (default: the simulated rig looking at the duck)"
ORDER = 90


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scanner", default="sim:duck", metavar="SPEC",
                   help="sim[:OBJECT] (simulated head looking at a sample object) or serial:PORT (default sim:duck)")
    p.add_argument("--mover", default="sim", metavar="SPEC", help="sim or serial:PORT (default sim)")
    p.add_argument("--session", default=None, metavar="DIR", help="open this session folder")
    p.add_argument("--size", default="128x64", metavar="WxH", help="simulated scanner image size (default 128x64)")
    p.add_argument("--light", default=None, metavar="X,Y,Z",
                   help="the virtual light of the relit view, mm from the object centre (default 0,0,200)")
    p.add_argument("--screenshot", default=None, metavar="FILE.png",
                   help="with --session: wait until the views have drawn (relit model with interreflection), "
                        "save the whole window as FILE.png and exit")


def run(args: argparse.Namespace) -> int:
    from hardware.device_spec import parse_spec

    parse_spec(args.scanner, "--scanner")   # a bad spec or size is exit 2 before any window opens
    parse_spec(args.mover, "--mover", sim_arg=False)
    options.sim_size(args.size)             # 'abc' was a traceback, 2x2 ignored
    if args.screenshot:                     # a bad folder, output or light is exit 2 before any window opens
        from app.screenshot import check_screenshot_args
        from core.errors import InvalidInput
        from core.session import Session, refuse_session_files
        problem = check_screenshot_args(args)
        if problem:
            raise InvalidInput(problem)
        refuse_session_files(Session.open(args.session), Path(args.screenshot), option="--screenshot",
                             what="screenshot")
    from app.launch import main

    argv = ["--scanner", args.scanner, "--mover", args.mover, "--size", args.size]
    for opt in ("session", "light", "screenshot"):
        if getattr(args, opt):
            argv += [f"--{opt}", getattr(args, opt)]
    return int(main(argv) or 0)

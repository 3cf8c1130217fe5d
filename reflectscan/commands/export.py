"""``reflectscan export DIR --format obj|ply|glb --out FILE``: a textured model for other tools."""

from __future__ import annotations

import argparse

from core.errors import InvalidInput
from core.export import build_model, check_output, write_glb, write_obj, write_ply
from core.session import Session
from reflectscan import options

NAME = "export"
HELP = "export the range mesh with its parameter maps as OBJ+MTL, PLY or glTF binary"
ORDER = 64

WRITERS = {"obj": write_obj, "ply": write_ply, "glb": write_glb}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder with estimated maps")
    p.add_argument("--format", required=True, choices=sorted(WRITERS), help="file format")
    p.add_argument("--results", type=options.results_folder, default="results", metavar="NAME",
                   help="maps folder (default results)")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="file to write (the OBJ's MTL and textures go beside it)")


def run(args: argparse.Namespace) -> int:
    check_output(args.out, "." + args.format)
    session = Session.open(args.session)
    model = build_model(session, args.results)
    try:
        files = WRITERS[args.format](model, args.out)
    except PermissionError as e:
        raise InvalidInput(f"{e.filename}: cannot write ({e.strerror})") from None
    print(f"wrote {len(files)} file(s): {', '.join(str(f) for f in files)}")
    return 0

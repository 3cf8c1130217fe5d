"""``reflectscan export DIR --format obj|ply|glb --out FILE``: a textured model for other tools."""

from __future__ import annotations

import argparse
import os

from core.errors import InvalidInput
from core.export import (
    build_model,
    check_names,
    check_output,
    export_files,
    write_glb,
    write_obj,
    write_ply,
    write_staged,
)
from core.session import Session, refuse_session_files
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
    p.add_argument("--replace", action="store_true",
                   help="write over files of an earlier export (by default existing files are never replaced)")


def refuse_existing(out: str, fmt: str) -> None:
    """Without --replace, no file the export would write may exist (the OBJ's MTL and maps included)."""
    existing = [f for f in export_files(out, fmt) if os.path.lexists(f)]
    if existing:
        more = f" (and {len(existing) - 1} more of the files it writes)" if len(existing) > 1 else ""
        raise InvalidInput(f"--out {out}: {existing[0]} already exists{more}; export never replaces files "
                           f"silently: add --replace to write over them, or choose another name")


def run(args: argparse.Namespace) -> int:
    check_output(args.out, "." + args.format, create=False)     # made once the export is known to go there
    check_names(args.out, args.format)
    if not args.replace:
        refuse_existing(args.out, args.format)
    session = Session.open(args.session)
    options.check_session_memory(session, NAME)
    refuse_session_files(session, args.out, export_files(args.out, args.format), what="export")
    options.check_results(session, args.results, NAME)
    model = build_model(session, args.results)
    try:
        files = write_staged(lambda target: WRITERS[args.format](model, target), args.out)
    except PermissionError as e:
        raise InvalidInput(f"{e.filename}: cannot write ({e.strerror})") from None
    print(f"wrote {len(files)} file(s): {', '.join(str(f) for f in files)}")
    return 0

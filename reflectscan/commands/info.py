"""``reflectscan info DIR``: validate a session folder and summarise it."""

from __future__ import annotations

import argparse

import numpy as np

from core.session import Session

NAME = "info"
HELP = "validate a scan session folder and print a summary"
ORDER = 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder")


def run(args: argparse.Namespace) -> int:
    s = Session.open(args.session)
    s.validate_pixels()
    valid = s.valid
    sel = s.selection()          # read everything before printing anything
    folders = s.result_folders()
    for name in folders:                 # each map's header and values (a refusal names the file)
        maps = s.maps(name)
        _ = maps.albedo, maps.specular, maps.roughness
    obj = s.manifest.get("object", {})
    print(f"session   {s.root}")
    if isinstance(obj, dict) and obj:
        print(f"object    {obj.get('name', '?')} ({obj.get('source', 'unknown source')})")
    elif obj:
        print(f"object    {obj}")
    print(f"size      {s.width} x {s.height} pixels")
    print(f"rig       {s.rig.n_lights} candidate lights, camera at {np.round(s.rig.camera_head, 1).tolist()} mm")
    print(f"valid     {valid.mean() * 100:.1f} % of pixels ({int(valid.sum())})")
    lights = s.lights
    print(f"captured  {len(lights)} light(s): {', '.join(map(str, lights)) if lights else 'none'}")
    print(f"selection {'lights ' + ', '.join(map(str, sel['lights'])) if sel else 'none'}")
    print(f"results   {', '.join(folders) if folders else 'none'}")
    return 0

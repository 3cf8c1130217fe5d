"""``reflectscan info DIR``: validate a session folder and summarise it."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from core.errors import InvalidSession
from core.estimation import check_summary
from core.session import Session
from core.session.provenance import InputsCheck, check_inputs
from core.session.results import CODE_MAPS, read_codes
from reflectscan.options import check_session_memory, shown

NAME = "info"
HELP = "validate a scan session folder and print a summary"
ORDER = 20
#: results folders the session format names: their maps must read (other folders are ignored when they do not)
CONTRACT_FOLDERS = ("results", "ground_truth")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder")


def run(args: argparse.Namespace) -> int:
    s = Session.open(args.session)
    check_session_memory(s, "info")      # an 8192 x 8192 session: the out-of-memory killer, without a word
    s.validate_pixels()
    valid = s.valid
    sel = s.selection()          # read everything before printing anything
    folders = checked_folders(s)
    inputs = {name: check_inputs(s, name) for name in folders if name != "ground_truth"}
    obj = s.manifest.get("object", {})
    print(f"session   {shown(s.root)}")
    if isinstance(obj, dict) and obj:
        print(f"object    {shown(obj.get('name', '?'))} ({shown(obj.get('source', 'unknown source'))})")
    elif obj:
        print(f"object    {shown(obj)}")
    print(f"size      {s.width} x {s.height} pixels")
    print(f"rig       {s.rig.n_lights} candidate lights, camera at {np.round(s.rig.camera_head, 1).tolist()} mm")
    print(f"valid     {valid.mean() * 100:.1f} % of pixels ({int(valid.sum())})")
    lights = s.lights
    print(f"captured  {len(lights)} light(s): {', '.join(map(str, lights)) if lights else 'none'}")
    missing = [x for x in sel["lights"] if x not in lights] if sel else []     # estimate refuses it: say so here
    print(f"selection {'lights ' + ', '.join(map(str, sel['lights'])) if sel else 'none'}"
          + (f" (not captured: {', '.join(map(str, missing))}; estimate refuses such a selection)" if missing else ""))
    print(f"results   {shown(', '.join(folders)) if folders else 'none'}")
    for name, check in inputs.items():
        print(shown(f"inputs    {name}: {inputs_line(check)}"))
    return 0


def inputs_line(check: InputsCheck) -> str:
    """What ``info`` says of a results folder's recorded inputs (:func:`core.session.provenance.check_inputs`)."""
    if not check.recorded:
        why = "it records no inputs" if check.file.is_file() else "no estimation.json"
        return f"not checked ({why}: an older version or another tool made these maps)"
    if check.state == "current":
        return "current (the range, rig and textures they were estimated from)"
    return check.problem()


def checked_folders(s: Session) -> list[str]:
    """The session's results folders whose maps (header and values) and code maps read, in order.

    A map (or ``estimation.json``) that does not read refuses the session (the InvalidSession names the file)
    in the folders the format names (``results``, ``ground_truth``) and in any folder our estimate wrote (it holds
    ``estimation.json``).  Any other folder is not part of the session: the format says to ignore it, so it
    is left out with one ``note:`` line on stderr (``docs/session_format.md``, "How our reader checks a folder").
    """
    checked = []
    for name in s.result_folders():
        maps = s.maps(name)
        try:
            _ = maps.albedo, maps.specular, maps.roughness
            check_summary(s, name)   # its types and values, as the window's inspector checks them
            check_inputs(s, name)    # its record of inputs, and every file that record names
            for code_map in CODE_MAPS:
                read_codes(maps.folder / code_map, s.width, s.height)
        except InvalidSession as e:
            if name in CONTRACT_FOLDERS or (s.root / name / "estimation.json").is_file():
                raise
            print(shown(f"note: {e} ({name}/ is not a folder the session format names: ignored)"), file=sys.stderr)
            continue
        checked.append(name)
    return checked

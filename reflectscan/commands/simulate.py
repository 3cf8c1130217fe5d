"""``reflectscan simulate OBJECT --out DIR``: a complete simulated session with ground truth."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from core.errors import InvalidInput, InvalidRig, InvalidSession
from core.session import MANIFEST, Rig, Session, jsonio
from core.session.capture import PENDING
from core.session.folder import texture_name
from core.session.lock import LOCK_FILE, SessionLock
from core.sim import SimOptions, make_simulator, simulate_session_job
from core.sim.simsession import derived_entries, is_simulated, remove_simulated
from reflectscan import options
from reflectscan.progress import run_with_progress

NAME = "simulate"
HELP = "simulate a scan of a sample object (or a mesh file) and write a session folder"
ORDER = 10
#: --range-noise is at most the camera's distance to the axis over this (beyond, points fall behind the camera)
RANGE_NOISE_SHARE = 10


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("object", metavar="OBJECT",
                   help="duck, duck-lying, vfold-matte, vfold-glossy, vfold-colour, vase, sphere, panel, "
                        "or an OBJ/PLY/STL file (mm)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="session folder to write (new, or empty; or with --replace a simulated session)")
    p.add_argument("--replace", action="store_true",
                   help="delete the files of a simulated session already in DIR first (nothing else is deleted; "
                        "a captured session is never touched)")
    p.add_argument("--size", default="512x256", metavar="WxH", help="image size (default 512x256)")
    p.add_argument("--lights", default="all", metavar="all|i,j,k", help="candidate lights to capture (default all)")
    p.add_argument("--noise", type=options.non_negative, default=0.0, metavar="SIGMA",
                   help="std of Gaussian sensor noise, in pixel value units (default 0)")
    p.add_argument("--quantize", type=lambda t: options.count(t, 1, 32), default=None, metavar="BITS",
                   help="quantize to BITS over [0, the rig's sensor full scale], saturating above")
    p.add_argument("--range-noise", type=options.non_negative, default=0.0, metavar="MM",
                   help="std of range noise along the ray, mm")
    p.add_argument("--seed", type=options.seed, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--no-interreflection", action="store_true", help="direct light only")
    p.add_argument("--glossy-bounce", action="store_true",
                   help="also one glossy bounce: highlights thrown diffusely onto other parts "
                        "(specular interreflection)")
    p.add_argument("--rig", default=None, metavar="RIG",
                   help="rig name in resources/rigs, a rig JSON file, or a session's session.json (its rig)")


def check_out(out: Path, replace: bool) -> dict | None:
    """Refuse an ``out`` that is not new, empty, or (with ``replace``) a simulated session.

    Returns the manifest of the simulated session to replace, or None.  A
    folder holding anything else is never written into: simulate would mix its
    files with the user's, and ``--replace`` deletes only what a simulation wrote.
    """
    if out.exists() and not out.is_dir():
        raise InvalidInput(f"{out}: --out must be a folder, and this is a file")
    entries = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE) if out.is_dir() else []
    if not entries:
        return None
    manifest_path = out / MANIFEST
    if not manifest_path.exists():
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise InvalidInput(f"{out}: --out must be a new or empty folder, and this one holds {len(entries)} "
                           f"entr{'y' if len(entries) == 1 else 'ies'} ({shown}): choose another --out")
    try:
        manifest = jsonio.load(manifest_path, "manifest")
    except InvalidSession as e:
        if not e.path.is_file():      # not the object's fault: the folder was removed or changed meanwhile
            raise
        raise InvalidInput(f"{e}; --out must be new, empty or a simulated session: choose another --out") from None
    if not is_simulated(manifest):
        raise InvalidInput(f"{manifest_path}: not a simulated session (a captured or foreign one is never "
                           f"replaced): choose another --out")
    if not replace:
        raise InvalidInput(f"{out} already holds a session: choose another --out, or add --replace "
                           f"to delete that simulated session first")
    derived = derived_entries(out)
    if derived:      # kept by --replace, they were read as the new session's (another object's maps, exit 0)
        raise InvalidInput(f"{out / derived[0]}: made from the simulated session --replace would delete (a light "
                           f"selection or an estimate), it would not match the new one and is never deleted: "
                           f"remove it first, or choose another --out")
    return manifest


def run(args: argparse.Namespace) -> int:
    size = options.sim_size(args.size)
    opts = SimOptions(noise=args.noise, quantize=args.quantize, range_noise=args.range_noise, seed=args.seed,
                      interreflection=not args.no_interreflection, glossy_bounce=args.glossy_bounce)
    sim = make_simulator(args.object, size, opts, _rig(args.rig, size[0]))
    _check_noise(args, sim.rig)
    lights = options.light_list(args.lights, sim.rig.n_lights)
    out = options.output_folder(args.out)
    with SessionLock(out, "reflectscan simulate"):
        previous = check_out(out, args.replace)
        if previous is not None:
            remove_simulated(out, previous)
        t0 = time.monotonic()
        earlier = {light for light in lights if os.path.lexists(out / texture_name(light))}
        try:
            session = run_with_progress(simulate_session_job(out, sim, lights))
            _check_written(session, args.object, f"--rig {args.rig!r}" if args.rig else "the default rig")
        except Exception:
            _remove_partial(out, [light for light in lights if light not in earlier])
            raise
    print(f"wrote {session.root} ({size[0]}x{size[1]}, {len(lights)} textures, "
          f"{session.valid.mean() * 100:.1f} % valid) in {time.monotonic() - t0:.1f} s")
    return 0


def _rig(text: str | None, width: int) -> Rig | None:
    """``--rig``: None for the default rig, else the rig it names; every refusal names the option."""
    if text is None:
        return None
    try:
        return Rig.load(text, width=width)
    except InvalidRig as e:
        said = str(e)       # the path, when the option gave it, is said once
        said = said[len(text) + 1:].lstrip() if said.startswith(f"{text}:") else said
        raise InvalidRig(f"--rig {text!r}: {said}") from None


def _check_noise(args: argparse.Namespace, rig: Rig) -> None:
    """Refuse noise that leaves nothing of the signal (1e308 wrote infinite textures, and exit 0)."""
    if args.noise > rig.full_scale:
        raise InvalidInput(f"--noise {args.noise:g}: above the sensor's full scale ({rig.full_scale:g}): "
                           f"the textures would hold noise only")
    reach = float(np.hypot(rig.camera_head[0], rig.camera_head[2])) / RANGE_NOISE_SHARE
    if args.range_noise > reach:
        raise InvalidInput(f"--range-noise {args.range_noise:g}: above {reach:g} mm, a tenth of the camera's "
                           f"distance to the axis: the range would put points behind the camera")


def _check_written(session: Session, obj: str, rig_said: str) -> None:
    """Read the written range as every later command does: a scan the reader refuses (a flat mesh seen edge-on
    spans 0.001 mm) is this object's failure, not a session left for ``info`` to refuse; textures the reader
    refuses (a rig's ``light_intensity`` of 1e14 made radiance of 1e8, over 1000 x the full scale) are the rig's."""
    try:
        _ = session.valid      # reads range.exr through every check of the reader
    except InvalidSession as e:
        if not e.path.is_file():      # not the object's fault: the folder was removed or changed meanwhile
            raise
        raise InvalidInput(f"{obj}: its simulated scan would not be a valid session ({e.path.name}: {e.problem}): "
                           f"nothing to scan at {session.width}x{session.height}") from None
    try:
        session.validate_pixels()
    except InvalidSession as e:
        if not e.path.is_file():
            raise
        rig = session.rig
        raise InvalidInput(f"{rig_said}: light_intensity {rig.light_intensity:g} and sensor_full_scale "
                           f"{rig.full_scale:g} do not fit: the simulated {e.path.name} would be refused by every "
                           f"reader ({e.problem})") from None


def _remove_partial(out: Path, new_lights: list[int]) -> None:
    """After a failure, delete what this simulation wrote (only that): the files its manifest lists and the
    textures of ``new_lights`` it wrote before the manifest could list them (a full disk)."""
    try:
        manifest = jsonio.load(out / MANIFEST, "manifest")
    except InvalidSession:
        manifest = None
    if manifest is not None and not is_simulated(manifest):
        return
    for light in new_lights:
        f = out / texture_name(light)
        if f.is_file() and not f.is_symlink():
            f.unlink()
    (out / "textures" / PENDING).unlink(missing_ok=True)     # the record of such a texture (core.session.capture)
    remove_simulated(out, manifest or {})

"""``reflectscan render DIR --light X,Y,Z --out FILE.png``: relight the object from its maps."""

from __future__ import annotations

import argparse
from pathlib import Path

from core import limits
from core.errors import InvalidInput
from core.relight import Relighter, light_inside, parse_light, parse_view, render, view_camera
from core.session import Session, check_output_file, images, refuse_session_files
from reflectscan import options

NAME = "render"
HELP = "render the object from its parameter maps under a virtual point light"
ORDER = 61


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", metavar="DIR", help="scan session folder with estimated maps")
    p.add_argument("--light", required=True, metavar="X,Y,Z",
                   help="light position, mm, in the viewer's frame centred on the object (the paper: 0,0,200)")
    p.add_argument("--view", default="front", metavar="front|left|right|DEG",
                   help="turn the object about its vertical axis (default front)")
    p.add_argument("--size", default="512x512", metavar="WxH", help="image size (default 512x512)")
    p.add_argument("--no-interreflection", action="store_true", help="direct light only")
    p.add_argument("--no-shadows", action="store_true", help="no cast shadows")
    p.add_argument("--results", type=options.results_folder, default="results", metavar="NAME",
                   help="maps folder (default results)")
    p.add_argument("--exposure", type=options.positive, default=None, metavar="K",
                   help="scale linear values by K before sRGB encoding (default: auto)")
    p.add_argument("--out", required=True, metavar="FILE.png", help="image to write (.png, or .exr for linear values)")
    p.add_argument("--replace", action="store_true",
                   help="write over an existing FILE (by default an existing file is never replaced)")


def check_exposure(exposure: float | None, full_scale: float) -> None:
    """InvalidInput naming ``--exposure`` when it shows every pixel black or white: the range of
    :func:`core.limits.exposure_range` for the rig's ``sensor_full_scale`` (textures in W/m^2/sr need 1e9)."""
    lo, hi = limits.exposure_range(full_scale)
    if exposure is not None and not lo <= exposure <= hi:
        why = limits.RANGES["exposure"].why
        rig = "" if full_scale == 2.0 else f" for this rig's sensor_full_scale {full_scale:g}"
        raise InvalidInput(f"--exposure {exposure:g}: outside {lo:g} .. {hi:g}{rig} ({why})", param="exposure")


def run(args: argparse.Namespace) -> int:
    light = parse_light(args.light)
    parse_view(args.view)
    size = options.parse_size(args.size, bytes_per_pixel=options.RENDER_BYTES_PER_PIXEL)
    out = Path(args.out)
    if out.suffix.lower() not in (".png", ".exr"):
        raise InvalidInput(f"{out}: --out must end in .png or .exr")
    check_output_file(out, replace=True)           # its folder first, before any work
    session = Session.open(args.session)
    options.check_session_memory(session, NAME, extra=size[0] * size[1] * options.RENDER_BYTES_PER_PIXEL)
    refuse_session_files(session, out)
    check_output_file(out, replace=args.replace)   # then an existing file, unless --replace
    check_exposure(args.exposure, session.rig.full_scale)
    options.check_results(session, args.results, NAME)
    rl = Relighter.from_session(session, args.results)
    camera, light_world = view_camera(rl, args.view, light, size)
    if light_inside(rl.x, rl.n, light_world):
        raise InvalidInput(f"--light {args.light}: the light is inside the object (at {light_world.round(1).tolist()} "
                           f"mm world); put it outside, e.g. 0,0,200")
    img = render(rl, camera, light_world, shadows=not args.no_shadows, interreflection=not args.no_interreflection)
    try:
        if out.suffix.lower() == ".exr":
            images.write_exr(out, img.image, ("R", "G", "B"))
        else:
            images.write_png(out, img.to_uint8(args.exposure))
    except OSError as e:
        raise InvalidInput(f"{out}: cannot write the image ({e.strerror or e})") from None
    print(f"wrote {out} ({size[0]}x{size[1]}, view {args.view}, light at {light_world.round(1).tolist()} mm world, "
          f"{img.mask.mean() * 100:.1f} % object)")
    return 0

"""Render reference scan sessions with Mitsuba 3 (an independent path tracer).

Usage (after ``bash scripts/mitsuba_setup.sh``)::

    nice -n 10 .venv/bin/python scripts/render_reference.py [NAME ...] [--size WxH] [--spp 8192]
        [--out tests/data/reference] [--seed 0] [--extra-lights 27,32] [--rig FILE]

Each NAME (default: all of ``scripts/reference/objects.py``'s catalogue; the held-out folds of
``scripts/reference/variants.py`` by name) becomes
a complete session folder ``OUT/NAME`` in the contract (docs/session_format.md):
``session.json``, ``range.exr`` (float32), ``textures/light_NN.exr`` (half),
``ground_truth/`` (albedo, specular, roughness in half; normals float32), ``selection.json``
(our ``select`` run on the rendered range scan; its lights are the ones rendered,
plus ``--extra-lights``), ``reference.json`` (object, parameters, renderer,
versions, spp, seed, noise, timings) and ``object.obj`` (the mesh, not recentred).

``--rig FILE`` renders on another rig: a rig JSON file or a session's ``session.json`` (its rig),
read by ``core.session.Rig.load`` as ``simulate --rig`` reads it, but with the rig's own columns
(a list of ``width`` angles, or ``{start, step}`` as given: descending, a half turn); without it,
``resources/rigs/cyberware3030.json`` at ``width`` columns over a full turn.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import OpenImageIO as oiio  # noqa: E402
from reference import objects, variants  # noqa: E402

from core.errors import InvalidRig  # noqa: E402
from core.progress import run as run_job  # noqa: E402
from core.selection import select_session  # noqa: E402
from core.session import (  # noqa: E402
    RGB,
    Rig,  # noqa: E402
    Session,
    images,  # noqa: E402
    is_periodic,
)
from core.session.folder import texture_name  # noqa: E402

RIG = "cyberware3030"


def write_half_exr(path: Path, image: np.ndarray, channels: tuple[str, ...]) -> None:
    """Half-float OpenEXR, ZIP-compressed, written to a temporary name then renamed.

    Parameters
    ----------
    image : (H, W, C) or (H, W) float.
    """
    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w, c = img.shape
    spec = oiio.ImageSpec(w, h, c, oiio.HALF)
    spec.channelnames = tuple(channels)
    spec.attribute("compression", "zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{path.name}")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec) or not out.write_image(np.ascontiguousarray(img)):
        raise OSError(f"{path}: cannot write ({oiio.geterror()})")
    out.close()
    tmp.replace(path)


def write_ground_truth(session: Session, obj, scan: dict) -> None:
    """ground_truth/albedo.exr, specular.exr, roughness.exr (as our simulator) and normals.exr."""
    valid = scan["valid"]
    h, w = valid.shape
    rho, ks, sig = np.full((h, w, 3), np.nan), np.full((h, w, 3), np.nan), np.full((h, w), np.nan)
    if obj.seen_material is None:
        rho[valid], ks[valid], sig[valid] = obj.material(scan["points"][valid])
    else:                                              # each side of a sheet its own albedo
        rho[valid], ks[valid], sig[valid] = obj.seen_material(scan["points"][valid], scan["dirs"][valid])
    gt = session.root / "ground_truth"
    write_half_exr(gt / "albedo.exr", rho, RGB)
    write_half_exr(gt / "specular.exr", ks, RGB)
    write_half_exr(gt / "roughness.exr", sig, ("Y",))
    # normals in float32: half (5e-4) would move a sigma = 0.1 highlight by ~0.5 %
    images.write_exr(gt / "normals.exr", scan["normals"], ("X", "Y", "Z"))


def choose_lights(session: Session, extra: list[int]) -> tuple[list[int], dict]:
    """Our own ``select`` on the rendered range scan; returns the lights to render and the selection."""
    result = run_job(select_session(session))
    sel = result.to_json()
    result.mesh.close()
    lights = sorted(set(sel["lights"]) | set(extra))
    return lights, sel


def add_texture(session: Session, light: int, image: np.ndarray) -> None:
    rel = texture_name(light)
    write_half_exr(session.root / rel, image, RGB)
    entries = [e for e in session.manifest["textures"] if int(e["light"]) != light]
    entries.append({"light": int(light), "file": rel})
    session.manifest["textures"] = sorted(entries, key=lambda e: e["light"])
    session.save_manifest()


def _objects() -> dict:
    """Every object the script renders by name: the committed catalogue and the held-out folds."""
    return {**objects.catalogue(), **variants.catalogue()}


def load_rig(text: str | None, width: int, extra: list[int]) -> Rig:
    """The rig to render on: ``--rig`` (its own columns) or the default rig over a full turn.

    Raises
    ------
    InvalidRig naming ``--rig`` (or ``--extra-lights``, a light the rig lacks).
    """
    if text is None:
        rig = Rig.load(RIG, width=width)
    else:
        try:
            rig = Rig.load(text, width=width, keep_columns=True)
        except InvalidRig as e:
            said = str(e)       # the path, when the option gave it, is said once (as simulate --rig)
            said = said[len(text) + 1:].lstrip() if said.startswith(f"{text}:") else said
            raise InvalidRig(f"--rig {text!r}: {said}") from None
    bad = [i for i in extra if not 0 <= i < rig.n_lights]
    if bad:
        raise InvalidRig(f"--extra-lights {bad[0]}: not a candidate of the rig (0..{rig.n_lights - 1})")
    return rig


def render_object(name: str, out: Path, size: tuple[int, int], spp: int, seed: int, extra: list[int],
                  rig_file: str | None = None) -> dict:
    """Render one reference session into ``out / name`` on the rig ``rig_file`` (None: the default rig);
    returns its reference.json content."""
    from reference import mitsuba_render as mr
    t0 = time.time()
    obj = _objects()[name]()
    width, height = size
    rig = load_rig(rig_file, width, extra)
    folder = out / name
    if folder.exists():
        shutil.rmtree(folder)
    scene = mr.build_scene(obj, rig.light_intensity)
    scan = mr.range_scan(scene, rig, height)
    session = Session.create(folder, rig, width, height,
                             {"name": name, "source": "mitsuba reference renderer (scripts/render_reference.py)"},
                             reference="reference.json")
    points = scan["points"].astype(np.float32)
    session.write_range(points)                       # float32: range needs sub-0.1 mm precision
    write_ground_truth(session, obj, scan)
    v, f = obj.merged()
    objects.write_obj(folder / "object.obj", v, f)
    lights, sel = choose_lights(session, extra)
    t_setup = time.time() - t0
    times, noise = {}, {}
    for light in lights:
        t = time.time()
        img, err = mr.render_texture(scene, rig, light, scan, spp, seed)
        add_texture(session, light, img)
        times[light] = round(time.time() - t, 1)
        lit = scan["valid"] & (img[..., 1] > 1e-3)
        noise[light] = float(np.median(err[lit][:, 1] / img[lit][:, 1])) if lit.any() else None
        print(f"{name}: light {light:02d} in {times[light]:.1f} s, median relative noise "
              f"{100 * (noise[light] or 0):.2f} %", flush=True)
    session.write_selection({**sel, "rendered_lights": lights})
    ref = {"object": {"name": name, **obj.description,
                      "bbox_centre_mm": [float(x) for x in (v.min(0) + v.max(0)) / 2],
                      "mesh_file": "object.obj", "mesh_triangles": int(len(f))},
           "renderer": {**mr.versions(), "spp": spp, "seed": seed,
                        "camera_rays": "range_rows_mm fan of every column, one fixed ray per pixel (no jitter)",
                        "light": "point emitter, radiant intensity = rig light_intensity, moved per column"},
           "size": [width, height], "rig": RIG if rig_file is None else str(rig_file),
           "lights": lights, "selected_lights": sel["lights"],
           "extra_lights": sorted(set(extra) - set(sel["lights"])),
           "noise": {"definition": "median over pixels with G > 1e-3 of stderr / value (G channel)",
                     "per_light": {str(k): v for k, v in noise.items()}},
           "timing_s": {"setup_and_select": round(t_setup, 1), "per_light": {str(k): v for k, v in times.items()},
                        "total": round(time.time() - t0, 1)}}
    (folder / "reference.json").write_text(json.dumps(ref, indent=1) + "\n", encoding="utf-8")
    return ref


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", metavar="NAME", help="objects to render (default all)")
    p.add_argument("--out", default=str(ROOT / "tests" / "data" / "reference"), metavar="DIR")
    p.add_argument("--size", default=None, metavar="WxH",
                   help="image size (default: the object's own, objects.SIZES, else 256x96)")
    p.add_argument("--spp", type=int, default=8192, help="paths per pixel and light (default 8192)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--extra-lights", default="27,32", metavar="i,j",
                   help="lights rendered besides the selection, e.g. held out to check relighting (default 27,32)")
    p.add_argument("--rig", default=None, metavar="FILE",
                   help="a rig JSON file or a session.json (its rig), its own columns (default: cyberware3030, "
                        "a full turn)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    cat = _objects()
    names = args.names or list(objects.catalogue())
    bad = [n for n in names if n not in cat]
    if bad:
        print(f"render_reference: unknown object(s) {', '.join(bad)} (known: {', '.join(cat)})", file=sys.stderr)
        return 2
    try:
        size = None if args.size is None else tuple(int(x) for x in args.size.lower().split("x"))
        extra = [int(x) for x in args.extra_lights.split(",") if x.strip()]
        if size is not None and len(size) != 2:
            raise ValueError(args.size)
    except ValueError:
        print(f"render_reference: bad --size {args.size!r} or --extra-lights {args.extra_lights!r}", file=sys.stderr)
        return 2
    sizes = {name: size or objects.SIZES.get(name, objects.DEFAULT_SIZE) for name in names}
    try:
        for wh in set(sizes.values()):
            rig = load_rig(args.rig, wh[0], extra)
            if not is_periodic(rig):      # a step meant for another width reads as part of a turn: say so
                a = rig.column_angles_deg
                print(f"render_reference: note: --rig {args.rig} at {wh[0]} columns spans {a[0]:g} to {a[-1]:g} "
                      f"degrees, not a full turn (an open image)", flush=True)
    except InvalidRig as e:
        print(f"render_reference: {e}", file=sys.stderr)
        return 2
    for name in names:
        wh = sizes[name]
        ref = render_object(name, Path(args.out), (wh[0], wh[1]), args.spp, args.seed, extra, args.rig)
        print(f"{name}: {len(ref['lights'])} lights, {ref['timing_s']['total']} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

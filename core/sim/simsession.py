"""Writing a complete simulated session folder, texture by texture."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Generator, Sequence
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.progress import Progress
from core.session import Rig, Session, images
from core.sim.objects import SampleObject, load_object
from core.sim.simulator import SimOptions, Simulator, default_edge_mm


def make_simulator(obj: str | Path | SampleObject, size: tuple[int, int], options: SimOptions | None = None,
                   rig: Rig | str | Path | None = None, edge_mm: float | None = None) -> Simulator:
    """A simulator for ``obj`` (a catalogue name, a mesh file or an object) at ``size`` = (W, H)."""
    width, height = size
    if rig is None or isinstance(rig, (str, Path)):
        rig = Rig.load(rig or "cyberware3030", width=width)
    elif rig.width != width:
        rig = rig.with_width(width)
    if not isinstance(obj, SampleObject):
        obj = load_object(obj, edge_mm=edge_mm or default_edge_mm(height, rig))
    check_fits(obj, rig)
    sim = Simulator(obj, rig, height, options or SimOptions())
    if not sim.range_scan.valid.any():
        raise InvalidInput(f"{_named(obj)}: the camera sees no surface of it at {width}x{height} (smaller than "
                           f"a pixel, or flat: no area): nothing to scan")
    return sim


def check_fits(obj: SampleObject, rig: Rig) -> None:
    """Refuse an object that reaches the circle the head's camera and lights turn on (it would run through them).

    The scene would be rendered from inside the object (a 5 m box: every pixel valid, every light inside it).
    """
    v = np.asarray(obj.vertices, dtype=np.float64)
    reach = float(np.max(np.hypot(v[:, 0], v[:, 2]))) if np.isfinite(v).all() else np.inf
    heads = np.vstack([rig.camera_head[None], rig.lights_head])
    radius = float(np.min(np.hypot(heads[:, 0], heads[:, 2])))
    if not reach < radius:
        raise InvalidInput(f"{_named(obj)}: reaches {reach:.4g} mm from the rotation axis, but the camera or a "
                           f"light of the rig turns at {radius:.4g} mm: the object must fit inside the head")


def _named(obj: SampleObject) -> str:
    return obj.source if obj.source != "procedural" else obj.name


def simulate_session_job(out: str | Path, sim: Simulator, lights: Sequence[int]) -> Generator[Progress, None, Session]:
    """Job: write range, ground truth and one texture per light into ``out``.

    Each texture is written (atomically) and recorded in the manifest as soon
    as it is rendered, so an interrupted run leaves a valid session.
    """
    o = sim.options
    session = Session.create(out, sim.rig, sim.width, sim.height,
                             {"name": sim.obj.name, "source": "simulator"},
                             simulation={"noise": o.noise, "quantize": o.quantize, "range_noise_mm": o.range_noise,
                                         "seed": o.seed, "interreflection": o.interreflection,
                                         "glossy_bounce": o.glossy_bounce,
                                         "mesh_triangles": int(len(sim.obj.faces)), "mesh_source": sim.obj.source})
    yield Progress("range scan", 0, 1)
    session.write_range(sim.range_image())
    gt = sim.ground_truth
    nan = ~sim.range_scan.valid
    gt_dir = session.root / "ground_truth"
    maps = session.maps("ground_truth")
    maps.write(albedo=gt["albedo"], specular=gt["specular"], roughness=gt["roughness"])
    normals = gt["normals"].copy()
    normals[nan] = np.nan
    images.write_exr(gt_dir / "normals.exr", normals, ("X", "Y", "Z"))
    yield Progress("range scan", 1, 1)
    for i, light in enumerate(lights):
        yield Progress("textures", i, len(lights))
        img = yield from sim.texture_job(light)
        session.add_texture(light, img)
    yield Progress("textures", len(lights), len(lights))
    return session


def simulate_session(out: str | Path, obj: str | Path | SampleObject, *, size: tuple[int, int] = (128, 64),
                     lights: Sequence[int] | str = "all", rig: Rig | str | None = None, **options) -> Session:
    """Simulate and write a session (blocking). ``options`` are :class:`SimOptions` fields."""
    from core.progress import run
    from core.sim.lights import parse_lights
    sim = make_simulator(obj, size, SimOptions(**options), rig)
    return run(simulate_session_job(out, sim, parse_lights(lights, sim.rig.n_lights)))


#: files of the ground truth folder, as :func:`simulate_session_job` writes them
GROUND_TRUTH_FILES = ("albedo.exr", "specular.exr", "roughness.exr", "normals.exr")


def is_simulated(manifest: object) -> bool:
    """True when a parsed manifest was written by :func:`simulate_session_job` (not by an acquisition)."""
    if not isinstance(manifest, dict) or not isinstance(manifest.get("simulation"), dict):
        return False
    obj = manifest.get("object")
    return isinstance(obj, dict) and obj.get("source") == "simulator"


def simulated_files(root: str | Path, manifest: dict) -> list[Path]:
    """The files a simulation wrote in ``root``, as named by its manifest: nothing else.

    Only names the simulator uses are returned (``range.exr``,
    ``textures/light_NN.exr``, the ground-truth maps, ``session.json``), so
    a hand-edited manifest cannot make a user's file look simulated.
    """
    from core.session import MANIFEST
    from core.session.folder import texture_name
    root = Path(root)
    files = [root / "ground_truth" / f for f in GROUND_TRUTH_FILES]
    if manifest.get("range") == "range.exr":
        files.append(root / "range.exr")
    for e in manifest.get("textures", []) if isinstance(manifest.get("textures"), list) else []:
        light = e.get("light") if isinstance(e, dict) else None
        if isinstance(light, int) and not isinstance(light, bool) and light >= 0 \
                and e.get("file") == texture_name(light):
            files.append(root / texture_name(light))
    files.append(root / MANIFEST)
    return [f for f in files if f.is_file() and not f.is_symlink()]


def remove_simulated(root: str | Path, manifest: dict) -> list[Path]:
    """Delete what a simulation wrote in ``root`` (see :func:`simulated_files`) and its emptied folders."""
    root = Path(root)
    removed = simulated_files(root, manifest)
    for f in removed:
        f.unlink()
    for d in (root / "textures", root / "ground_truth"):
        with contextlib.suppress(OSError):
            d.rmdir()     # only when empty: a user's file in it keeps it
    return removed


def derived_entries(root: str | Path) -> list[str]:
    """What later steps made from the session in ``root`` (sorted names): ``selection.json``, ``selection/`` and
    every results folder (one holding ``estimation.json`` or a parameter map, ``ground_truth/`` aside).

    ``simulate --replace`` deletes only what the simulation wrote, so these stayed beside the new session:
    of another size every reader refused the folder, of the same size the old object's maps were rendered,
    exported and compared with the new one's, exit 0.
    """
    from core.session.folder import RESULT_MAPS
    root = Path(root)
    names = [n for n in ("selection.json", "selection") if (root / n).exists() or (root / n).is_symlink()]
    for p in root.iterdir():
        if (p.is_dir() and not p.name.startswith(".") and p.name != "ground_truth"
                and any(os.path.lexists(p / f) for f in ["estimation.json", *(f for f, _ in RESULT_MAPS.values())])):
            names.append(p.name)
    return sorted(names)

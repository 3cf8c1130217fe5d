"""One object of the report: simulate (or copy a reference session), select, estimate, compare, render.

:func:`simulated_object` and :func:`reference_object` return an
:class:`ObjectRun` holding every number and picture the report shows for that
object; the computation is core's (selection, estimation, evaluation,
relighting), this module only strings it together and times the stages.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput
from core.estimation import DEFAULT_METHOD, crease_band, error_table, estimate_job, regions
from core.progress import run
from core.relight import Relighter, render, view_camera
from core.scene import SessionGeometry
from core.selection import Measurability, select_session
from core.session import Session, is_periodic
from core.sim import SimOptions, make_simulator, simulate_session_job
from reflectscan.options import shown

#: the views of Fig. 12 (object turned about its vertical axis), and the render size (pixels)
VIEWS = ("left", "front", "right")
RENDER_SIZE = (256, 256)


@dataclass
class ObjectRun:
    """Everything the report shows for one object.

    selection : ``selection.json`` as written (lights, steps, ratios, all-60 ratios).
    curves : diffuse / specular ratio after 1..n lights, of the selection (``selected_*``)
        and of the greedy order over all 60 (``all_*``).
    counts : (H, W) int maps: lights that measure each pixel diffusely / strongly
        specularly, selected and all 60.
    maps : per folder (``ground_truth``, ``results``, ``conventional``) the
        maps ``albedo`` (H, W, 3), ``specular`` (H, W, 3), ``roughness`` (H, W).
    errors : rows of :func:`core.estimation.error_table` with ``method`` added.
    renders : per folder, the Fig. 12 images (h, w, 3) uint8 by view.
    """

    name: str
    source: str
    size: tuple[int, int]
    folder: Path
    selection: dict[str, Any]
    curves: dict[str, list[float]]
    counts: dict[str, np.ndarray]
    valid: np.ndarray
    points: np.ndarray
    status: np.ndarray
    near_crease: np.ndarray
    maps: dict[str, dict[str, np.ndarray | None]]
    errors: list[dict]
    renders: dict[str, dict[str, np.ndarray]]
    summary: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)
    measurability: Measurability | None = field(default=None, repr=False)
    note: str = ""


class _Clock:
    def __init__(self) -> None:
        self.times: dict[str, float] = {}

    def __call__(self, stage: str, fn: Callable[[], Any]) -> Any:
        t = time.perf_counter()
        out = fn()
        self.times[stage] = self.times.get(stage, 0.0) + time.perf_counter() - t
        return out


def object_name(session: Session) -> str:
    """The manifest's object name for the report's titles, as one printable line, else the folder's name.

    ``object`` is free-form (``docs/session_format.md``): a string (``"object": "duck"``) was an AttributeError,
    a name that is no string (``{"name": {...}}``) a TypeError when the report made its names unique, and a
    carriage return in one a matplotlib warning on stderr."""
    obj = session.manifest.get("object")
    name = obj.get("name") if isinstance(obj, dict) else obj
    return shown(name) if isinstance(name, str) and name.strip() else session.root.name


def simulated_object(name: str, size: tuple[int, int], out: Path, seed: int = 0,
                     options: dict | None = None) -> ObjectRun:
    """Simulate catalogue object ``name`` at ``size`` = (W, H), select, simulate the selected lights, estimate."""
    clock = _Clock()
    folder = out / name
    if folder.exists():
        shutil.rmtree(folder)
    sim = make_simulator(name, size, SimOptions(seed=seed, **(options or {})))
    session = clock("simulation", lambda: run(simulate_session_job(folder, sim, [])))
    chosen = clock("selection", lambda: run(select_session(session)))
    session.write_selection(chosen.to_json())
    for light in chosen.selection.lights:
        img = clock("simulation", lambda light=light: run(sim.texture_job(light)))
        session.add_texture(light, img)
    return _analyse(Session.open(folder), chosen, "simulated", clock, seed)


def reference_object(src: Path, out: Path, seed: int = 0, folder_name: str | None = None) -> ObjectRun:
    """A reference session (rendered elsewhere, with ``ground_truth/``) copied into ``out`` and analysed.

    The copy is ``out/folder_name`` (default ``ref-`` + the folder's name; the report gives two references of
    one name distinct ones).

    Raises InvalidInput when the folder has no ``ground_truth/`` maps or no texture.
    """
    clock = _Clock()
    src = Path(src)
    session = Session.open(src)
    if not session.maps("ground_truth").exists() or session.maps("ground_truth").albedo is None:
        raise InvalidInput(f"{src}: a reference session needs ground_truth/albedo.exr")
    if not session.lights:
        raise InvalidInput(f"{src}: a reference session needs rendered textures")
    folder = out / (folder_name or f"ref-{src.name}")
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(src, folder, ignore=_not_copied(src))
    session = Session.open(folder)
    chosen = clock("selection", lambda: run(select_session(session)))
    sel = chosen.to_json()
    note = ""
    missing = [x for x in sel["lights"] if x not in session.lights]
    if missing:
        note = (f"the selection wants lights {missing} the reference did not render: estimated from "
                f"all {len(session.lights)} rendered lights instead")
        sel = {**sel, "lights": list(session.lights)}
    session.write_selection(sel)
    run_ = _analyse(Session.open(folder), chosen, f"reference {src}", clock, seed)
    run_.note = note
    return run_


def _not_copied(root: Path) -> Callable[[str, list[str]], set[str]]:
    """copytree's ``ignore`` for a copy of the reference ``root``: earlier results and the cache, and whatever is
    no file or folder of it.  A link that leads nowhere (copytree stopped at it), a FIFO (copytree refused the
    whole reference with a Python list for a message, though the format says other files are ignored), a socket
    or device (a link to /dev/zero was copied for ever), a link out of the folder (a link to / copied the disk)
    and one to a folder above it (copied into itself until the names grew too long): none of them is a file of
    the session, whose manifest's paths stay inside it (:meth:`Session.open`)."""
    inside = os.path.realpath(root)

    def ignore(folder: str, names: list[str]) -> set[str]:
        skipped = {"cache", "results", "conventional"} if os.path.realpath(folder) == inside else set()
        out = set()
        for n in names:
            p = os.path.join(folder, n)
            real = os.path.realpath(p)
            if (n in skipped or not (os.path.isfile(p) or os.path.isdir(p)) or (os.path.islink(p) and (
                    os.path.commonpath([inside, real]) != inside           # out of the reference
                    or os.path.commonpath([real, os.path.realpath(folder)]) == real))):  # to a folder above: a loop
                out.add(n)
        return out
    return ignore


def _maps(session: Session, folder: str) -> dict[str, np.ndarray | None]:
    m = session.maps(folder)
    return {"albedo": m.albedo, "specular": m.specular, "roughness": m.roughness}


def _counts(chosen) -> dict[str, np.ndarray]:
    sel = chosen.selection
    d_sel, s_sel = sel.count_maps()
    return {"diffuse selected": d_sel, "specular selected": s_sel,
            "diffuse all": sel.diffuse_count_all, "specular all": sel.specular_count_all}


def _curves(sel_json: dict, chosen) -> dict[str, list[float]]:
    steps = sel_json["steps"]
    _, d_all, s_all = chosen.selection.greedy_all
    return {"selected_diffuse": [s["diffuse_ratio"] for s in steps],
            "selected_specular": [s["specular_ratio"] for s in steps],
            "all_diffuse": list(d_all), "all_specular": list(s_all)}


def _analyse(session: Session, chosen, source: str, clock: _Clock, seed: int) -> ObjectRun:
    """Estimate (proposed and conventional), compare with ground truth and render."""
    geom = SessionGeometry(session, seed=seed, normal_window=chosen.normal_window)
    try:
        est = clock("estimation (proposed)", lambda: run(estimate_job(session, DEFAULT_METHOD, "results",
                                                                          geometry=geom, seed=seed)))
        clock("estimation (conventional)", lambda: run(estimate_job(session, "conventional", "conventional",
                                                                        geometry=geom, seed=seed)))
        maps = {k: _maps(session, k) for k in ("ground_truth", "results", "conventional")}
        gt_normals = _gt_normals(session)
        near = crease_band(gt_normals if gt_normals is not None else geom.normals, session.points, geom.valid,
                           wrap=is_periodic(session.rig))
        masks = regions(geom.valid, est.status, near)
        errors = []
        for method in ("results", "conventional"):
            for row in error_table(maps[method], maps["ground_truth"], masks):
                errors.append({"method": "proposed" if method == "results" else "conventional", **row})
        renders = clock("renders (Fig. 12)", lambda: _renders(session, geom))
    finally:
        geom.close()
    sel_json = session.selection() or chosen.to_json()
    timings = dict(clock.times)
    for k, v in est.summary.get("timings_s", {}).items():
        if k != "total":
            timings[f"  proposed: {k}"] = float(v)
    return ObjectRun(object_name(session), source,
                     (session.width, session.height), session.root, sel_json, _curves(sel_json, chosen),
                     _counts(chosen), geom.valid, session.points, est.status, near, maps, errors, renders,
                     est.summary, timings, chosen.measurability)


def _gt_normals(session: Session) -> np.ndarray | None:
    path = session.root / "ground_truth" / "normals.exr"
    if not path.is_file():
        return None
    from core.session import read_channels
    return read_channels(path, ("X", "Y", "Z"))


def _renders(session: Session, geom: SessionGeometry) -> dict[str, dict[str, np.ndarray]]:
    """Fig. 12: each view under the light at (0, 0, 200) mm, estimated and true maps, one exposure per view."""
    out: dict[str, dict[str, np.ndarray]] = {"results": {}, "ground_truth": {}}
    rls = {k: Relighter.from_session(session, k, geometry=geom) for k in out}
    for view in VIEWS:
        cam, light = view_camera(rls["ground_truth"], view, (0.0, 0.0, 200.0), size=RENDER_SIZE)
        imgs = {k: render(rl, cam, light) for k, rl in rls.items()}
        vals = imgs["ground_truth"].image[imgs["ground_truth"].mask]
        top = float(np.percentile(vals.max(axis=1), 99.5)) if vals.size else 0.0
        exposure = 1.0 / top if top > 0 else 1.0
        for k, r in imgs.items():
            out[k][view] = r.to_uint8(exposure)
    return out

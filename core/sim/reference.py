"""The object of a reference session folder (``object.obj`` and ``reference.json``), for our simulator.

Reference sessions (``tests/data/reference``, ``docs/reference_renderer.md``) carry the mesh the
independent renderer drew and its description; this rebuilds it as a :class:`SampleObject`, and
names a fold's or an arc's regions (by distance from the crease, concave and convex side) in
which the tests and the benchmark tables measure the estimate.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from core.session import images
from core.sim.objects import SampleObject, load_object

#: a fold's concave-side pixels within this distance (mm) of a face's plane (not a board's rim)
ON_PLANE_MM = 0.5 / np.sqrt(2.0)


def reference_object(folder: str | Path) -> SampleObject:
    """The reference session's object: its OBJ moved to ``bbox_centre_mm`` (mm), its albedo.

    A board (``thickness_mm`` > 0) is a closed solid (its OBJ's T-junctions would read as open
    edges); a fold coloured by side (``albedo_x_below_0`` / ``albedo_x_above_0``) gets that material.
    """
    folder = Path(folder)
    ref = json.loads((folder / "reference.json").read_text(encoding="utf-8"))["object"]
    obj = load_object(folder / "object.obj", albedo=tuple(ref.get("albedo", (0.8, 0.8, 0.8))))
    obj = dataclasses.replace(obj, vertices=obj.vertices + np.array(ref["bbox_centre_mm"]))
    if ref.get("thickness_mm", 0.0) > 0:
        obj = dataclasses.replace(obj, sheet=False)
    if "albedo_x_below_0" in ref:
        a0, a1 = np.array(ref["albedo_x_below_0"]), np.array(ref["albedo_x_above_0"])

        def material(p: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return np.where(p[:, :1] < 0, a0, a1), np.zeros((len(p), 3)), np.full(len(p), 0.3)
        obj = dataclasses.replace(obj, material=material)
    return obj


def fold_regions(session, ref: dict, on_plane_mm: float = ON_PLANE_MM) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A reference fold's distance to the crease (H, W) mm, its concave-side pixels on the faces'
    planes (H, W) bool and its convex-side pixels (H, W) bool.

    ``ref`` is ``reference.json``'s ``object``: ``crease_z_mm``, optionally ``x0_mm``, ``phi_deg``
    (the fold turned about the axis) and ``fold_angle_deg`` (default 90).  The sides come from
    the ground truth normals.
    """
    c, x0 = ref["crease_z_mm"], ref.get("x0_mm", 0.0)
    ph, a = np.radians(ref.get("phi_deg", 0.0)), np.radians(ref.get("fold_angle_deg", 90.0) / 2)
    p = session.points
    x, z = p[..., 0] - x0, p[..., 2]
    xr, zr = np.cos(ph) * x - np.sin(ph) * z, np.sin(ph) * x + np.cos(ph) * z     # the unturned fold's frame
    n = images.read_channels(session.root / "ground_truth" / "normals.exr", ("X", "Y", "Z"))
    nz = np.sin(ph) * n[..., 0] + np.cos(ph) * n[..., 2]
    on_plane = np.abs((zr - c) * np.sin(a) - np.abs(xr) * np.cos(a)) < on_plane_mm
    return np.hypot(xr, zr - c), session.valid & (nz > 0.3) & on_plane, session.valid & (nz < -0.3)


def arc_regions(session, ref: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A reference arc about the axis (``radius_mm``, ``centre_deg``, ``span_deg``): the distance along
    it from its nearer free side (H, W) mm, its concave-side pixels (the normal towards the axis)
    and its convex-side pixels, (H, W) bool each."""
    p = session.points
    n = images.read_channels(session.root / "ground_truth" / "normals.exr", ("X", "Y", "Z"))
    inward = -(n[..., 0] * p[..., 0] + n[..., 2] * p[..., 2]) / np.hypot(p[..., 0], p[..., 2])
    off = np.angle(np.exp(1j * (np.arctan2(p[..., 0], p[..., 2]) - np.radians(ref["centre_deg"]))))
    dist = ref["radius_mm"] * (np.radians(ref["span_deg"]) / 2 - np.abs(off))
    return dist, session.valid & (inward > 0.3), session.valid & (inward < -0.3)

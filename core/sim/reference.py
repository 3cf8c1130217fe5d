"""The object of a reference session folder (``object.obj`` and ``reference.json``), for our simulator.

Reference sessions (``tests/data/reference``, ``docs/reference_renderer.md``) carry the mesh the
independent renderer drew and its description; this rebuilds it as a :class:`SampleObject`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from core.sim.objects import SampleObject, load_object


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

"""Round 16's held-out kinds: a sheet with its own albedo on each side, a fold moved past the image's rows,
dark / saturated / near-white albedos, sharper and coloured lobes (docs/reference_renderer.md, "Round 16 kinds").

The sessions' sizes and sample counts are given on the command line (``--size``, ``--spp``); these are
the objects only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from reference.objects import FOLD_EDGE_MM, HEIGHT_MM, Part, RefObject, _panel, glossy_vase
from reference.variants import fold, glossy_sphere, rolled


def sided_fold(name: str, inner, outer, crease_z: float = 25.0, angle: float = 90.0) -> RefObject:
    """The sheet fold of 100 mm faces (``variants.fold``'s, unturned) whose concave side has albedo ``inner``
    (RGB) and whose convex side ``outer``: Mitsuba's ``twosided`` with a BSDF for each side."""
    a = np.radians(angle / 2)
    left = np.array([-100.0 * np.sin(a), crease_z + 100.0 * np.cos(a)])
    crease, right = np.array([0.0, crease_z]), np.array([100.0 * np.sin(a), crease_z + 100.0 * np.cos(a)])
    n_in = {-1: np.array([np.cos(a), 0.0, np.sin(a)]), 1: np.array([-np.cos(a), 0.0, np.sin(a)])}  # into the V
    parts = []
    for p0, p1, side in ((left, crease, -1), (crease, right, 1)):
        v, f = _panel(p0, p1, FOLD_EDGE_MM)
        n = np.cross(v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]])     # the winding's front side
        front, back = (inner, outer) if n @ n_in[side] > 0 else (outer, inner)
        parts.append(Part(v, f, None, tuple(front), twosided=True, rho_back=tuple(back)))
    r_in, r_out = np.asarray(inner, float), np.asarray(outer, float)

    def seen(points: np.ndarray, dirs: np.ndarray):
        normal = np.where(points[:, :1] < 0, n_in[-1], n_in[1])
        inside = np.einsum("nc,nc->n", dirs, normal) < 0                 # the ray meets the side into the V
        m = len(points)
        return np.where(inside[:, None], r_in, r_out), np.zeros((m, 3)), np.full(m, 0.3)

    def material(points: np.ndarray):         # no side to tell: the concave side's
        m = len(points)
        return np.tile(r_in, (m, 1)), np.zeros((m, 3)), np.full(m, 0.3)
    desc = {"kind": "held-out V-fold sheet, an albedo on each side", "crease_z_mm": crease_z, "face_mm": 100.0,
            "fold_angle_deg": angle, "phi_deg": 0.0, "board_mm": 0.0, "x0_mm": 0.0, "albedo_inner": list(inner),
            "albedo_outer": list(outer), "albedo_x_below_0": list(inner), "albedo_x_above_0": list(inner),
            "height_mm": HEIGHT_MM, "bsdf": "twosided(diffuse inner, diffuse outer)"}
    return RefObject(name, parts, material, desc, seen_material=seen)


def lifted(obj: RefObject, dy: float) -> RefObject:
    """``obj`` moved ``dy`` mm up the axis (a fold 100 mm tall lifted 120 mm has its top 20 mm above the
    range rows' 150 mm: cut off by the image)."""
    up = np.array([0.0, dy, 0.0])
    parts = [dataclasses.replace(p, vertices=p.vertices + up) for p in obj.parts]
    seen, mesh = obj.seen_material, obj.obj_mesh
    return RefObject(obj.name, parts, lambda points: obj.material(points - up),
                     {**obj.description, "lifted_mm": dy}, None if mesh is None else (mesh[0] + up, mesh[1]),
                     None if seen is None else lambda points, dirs: seen(points - up, dirs))


GREY = (0.8, 0.8, 0.8)


def catalogue() -> dict[str, Callable[[], RefObject]]:
    """Session name -> object builder, for round 16's kinds."""
    out: dict[str, Callable[[], RefObject]] = {
        "heldout-sheet-sides": lambda: sided_fold("heldout-sheet-sides", GREY, (0.3, 0.3, 0.3)),
        "heldout-sheet-sides-colour": lambda: sided_fold("heldout-sheet-sides-colour", (0.8, 0.5, 0.3),
                                                         (0.2, 0.4, 0.7)),
        "heldout-sheet-sides-behind": lambda: sided_fold("heldout-sheet-sides-behind", GREY, (0.3, 0.3, 0.3),
                                                         crease_z=-25.0),
        "heldout-sheet-sides-colour-behind": lambda: sided_fold("heldout-sheet-sides-colour-behind",
                                                                (0.8, 0.5, 0.3), (0.2, 0.4, 0.7), crease_z=-25.0),
        "heldout-sheet-sides-outer-white": lambda: sided_fold("heldout-sheet-sides-outer-white", (0.3, 0.3, 0.3),
                                                              GREY, crease_z=-25.0),
        "heldout-sheet-dark": lambda: fold("heldout-sheet-dark", rho=(0.05, 0.05, 0.05)),
        "heldout-sheet-red": lambda: fold("heldout-sheet-red", rho=(0.9, 0.05, 0.05)),
        "heldout-sheet-rho99": lambda: fold("heldout-sheet-rho99", rho=(0.99, 0.99, 0.99)),
        "heldout-board1-dark": lambda: fold("heldout-board1-dark", board=1.0, rho=(0.05, 0.05, 0.05)),
        "heldout-sheet-roll20": lambda: rolled(fold("heldout-sheet-roll20"), 20.0),
        "heldout-sheet-cut-top": lambda: lifted(fold("heldout-sheet-cut-top"), 120.0),
        "heldout-board1-cut-top": lambda: lifted(fold("heldout-board1-cut-top", board=1.0), 120.0),
        "heldout-vase-sharp": lambda: glossy_vase("heldout-vase-sharp", (0.5, 0.5, 0.5), (0.5, 0.5, 0.5), 0.05),
        "heldout-vase-ks-colour": lambda: glossy_vase("heldout-vase-ks-colour", (0.4, 0.5, 0.6), (0.3, 0.12, 0.04),
                                                      0.12),
        "heldout-sphere-glossy": lambda: glossy_sphere("heldout-sphere-glossy", (0.6, 0.4, 0.3), (0.2, 0.2, 0.2),
                                                       0.1),
    }
    return out

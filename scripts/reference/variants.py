"""Held-out folds for the reference renderer: other angles, sizes, placements, boards, an arc.

Not committed as sessions: they check that the estimator's rules hold beyond the five
committed folds (docs/reference_renderer.md, "Held-out folds").  Each is a fold of two
faces ``face`` mm wide and 100 mm tall meeting at ``angle`` degrees, the crease vertical
at (``x0``, ``crease_z``) before the fold is turned by ``phi`` degrees about the
vertical axis (the concave side towards +Z at phi 0); a sheet (two-sided, zero
thickness) or, with ``board`` > 0, a closed prism that thick behind the inner V.  And
:func:`arc`, a sheet bent about the axis, its concave side facing it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from reference.objects import FOLD_EDGE_MM, HEIGHT_MM, Part, RefObject, _panel

from core.sim import meshgen


def _turn(xz: np.ndarray, phi: float) -> np.ndarray:
    """(..., 2) points in the xz plane turned by ``phi`` radians about the vertical axis."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * xz[..., 0] + s * xz[..., 1], -s * xz[..., 0] + c * xz[..., 1]], -1)


def fold(name: str, crease_z: float = 25.0, face: float = 100.0, angle: float = 90.0, phi: float = 0.0,
         board: float = 0.0, rho=(0.8, 0.8, 0.8), rho2=None, x0: float = 0.0, ks=(0.0, 0.0, 0.0),
         sigma: float = 0.3) -> RefObject:
    """The held-out fold (mm, degrees); ``rho`` on the face at x < 0 of the unturned fold, ``rho2`` (default rho)
    on the other; a board may have the contract's specular lobe ``ks``, ``sigma`` (radians)."""
    rho2 = rho if rho2 is None else rho2
    a, ph = np.radians(angle / 2), np.radians(phi)
    left = np.array([-face * np.sin(a), crease_z + face * np.cos(a)])
    crease = np.array([0.0, crease_z])
    right = np.array([face * np.sin(a), crease_z + face * np.cos(a)])
    place = lambda p: _turn(np.asarray(p, float), ph) + np.array([x0, 0.0])  # noqa: E731
    if board == 0:
        parts = []
        for p0, p1, r in ((left, crease, rho), (crease, right, rho2)):
            v, f = _panel(place(p0), place(p1), FOLD_EDGE_MM)
            parts.append(Part(v, f, None, tuple(r), twosided=True))
    else:
        n_left, n_right = np.array([np.cos(a), np.sin(a)]), np.array([-np.cos(a), np.sin(a)])  # into the V
        outline = [left, crease, right, right - board * n_right, crease - [0.0, board / np.sin(a)],
                   left - board * n_left]
        v, f, _ = meshgen.prism(np.array([place(p) for p in outline]), HEIGHT_MM / 2, -HEIGHT_MM / 2, FOLD_EDGE_MM)
        parts = [Part(v, f, None, tuple(rho), tuple(ks), sigma)]
    r1, r2 = np.asarray(rho, float), np.asarray(rho2, float)

    def material(points: np.ndarray):
        xz = _turn(points[:, [0, 2]] - np.array([x0, 0.0]), -ph)
        n = len(points)
        return np.where(xz[:, :1] < 0, r1, r2), np.tile(np.asarray(ks, float), (n, 1)), np.full(n, sigma)
    desc = {"kind": "held-out V-fold", "crease_z_mm": crease_z, "face_mm": face, "fold_angle_deg": angle,
            "phi_deg": phi, "board_mm": board, "x0_mm": x0, "albedo_x_below_0": list(rho),
            "albedo_x_above_0": list(rho2), "ks": list(ks), "sigma_rad": sigma, "height_mm": HEIGHT_MM}
    return RefObject(name, parts, material, desc)


def arc(name: str, radius: float = 80.0, span: float = 120.0, centre_deg: float = 180.0,
        rho=(0.8, 0.8, 0.8)) -> RefObject:
    """A two-sided sheet bent to a cylinder section about the scanner's axis (mm, degrees): its
    concave side faces the axis, seen head-on by the columns opposite it, ``span`` degrees of arc
    centred on the head angle ``centre_deg``, 100 mm tall."""
    n_s = int(np.ceil(np.radians(span) * radius / FOLD_EDGE_MM)) + 1
    n_y = int(np.ceil(HEIGHT_MM / FOLD_EDGE_MM)) + 1
    t = np.radians(centre_deg) + np.radians(span) * np.linspace(-0.5, 0.5, n_s)
    ys = np.linspace(HEIGHT_MM / 2, -HEIGHT_MM / 2, n_y)
    y, k = np.meshgrid(ys, np.arange(n_s), indexing="ij")
    v = np.stack([radius * np.sin(t[k]), y, radius * np.cos(t[k])], -1).reshape(-1, 3)
    part = Part(v, meshgen.grid_faces(n_y, n_s), None, tuple(rho), twosided=True)
    r = np.asarray(rho, float)

    def material(points: np.ndarray):
        n = len(points)
        return np.tile(r, (n, 1)), np.zeros((n, 3)), np.full(n, 0.3)
    desc = {"kind": "held-out arc sheet", "radius_mm": radius, "span_deg": span, "centre_deg": centre_deg,
            "albedo": list(rho), "height_mm": HEIGHT_MM}
    return RefObject(name, [part], material, desc)


def striped_sheet(name: str, crease_z: float = 25.0, bands=(0.8, 0.3, 0.6, 0.2, 0.9)) -> RefObject:
    """The 90 degree sheet fold of 100 mm faces in grey bands of 100 / len(bands) mm along each face
    (from the crease out), each band its own Mitsuba shape: a non-uniform albedo."""
    s2 = 1.0 / np.sqrt(2.0)
    edges = np.linspace(0.0, 100.0, len(bands) + 1)
    parts = []
    for sign in (-1.0, 1.0):
        for a, b, r in zip(edges[:-1], edges[1:], bands, strict=True):
            p0, p1 = np.array([sign * a * s2, crease_z + a * s2]), np.array([sign * b * s2, crease_z + b * s2])
            v, f = _panel(p0, p1, FOLD_EDGE_MM)
            parts.append(Part(v, f, None, (r, r, r), twosided=True))
    band_w = 100.0 / len(bands)
    grey = np.asarray(bands, float)

    def material(points: np.ndarray):
        along = np.hypot(points[:, 0], points[:, 2] - crease_z)
        rho = grey[np.clip((along // band_w).astype(int), 0, len(bands) - 1)]
        n = len(points)
        return np.repeat(rho[:, None], 3, axis=1), np.zeros((n, 3)), np.full(n, 0.3)
    desc = {"kind": "held-out striped V-fold sheet", "crease_z_mm": crease_z, "face_mm": 100.0,
            "fold_angle_deg": 90.0, "bands": list(bands), "height_mm": HEIGHT_MM}
    return RefObject(name, parts, material, desc)


#: name -> the fold's parameters
VARIANTS: dict[str, dict] = {
    "heldout-sheet-face90": {"face": 90.0},
    "heldout-sheet-face80-x10": {"face": 80.0, "x0": 10.0},
    "heldout-sheet-a60": {"angle": 60.0},
    "heldout-sheet-a120": {"angle": 120.0},
    "heldout-sheet-turned25": {"phi": 25.0},
    "heldout-sheet-colour-a70": {"angle": 70.0, "rho": (0.7, 0.4, 0.2), "rho2": (0.2, 0.6, 0.4)},
    "heldout-board3-front": {"board": 3.0},
    "heldout-board1-turned25": {"board": 1.0, "phi": 25.0},
    "heldout-board1-behind": {"board": 1.0, "crease_z": -25.0},
    "heldout-sheet-rho95": {"rho": (0.95, 0.95, 0.95)},
    "heldout-board1-glossy": {"board": 1.0, "rho": (0.6, 0.6, 0.6), "ks": (0.1, 0.1, 0.1), "sigma": 0.2},
    "heldout-board1-glossy-a140": {"board": 1.0, "angle": 140.0, "rho": (0.6, 0.6, 0.6), "ks": (0.1, 0.1, 0.1),
                                   "sigma": 0.2},
}


def catalogue() -> dict[str, Callable[[], RefObject]]:
    """Session name -> object builder, for every held-out fold."""
    out = {k: (lambda k=k, p=p: fold(k, **p)) for k, p in VARIANTS.items()}
    out["heldout-arc120"] = lambda: arc("heldout-arc120")
    out["heldout-sheet-stripes"] = lambda: striped_sheet("heldout-sheet-stripes")
    return out

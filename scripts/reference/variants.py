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

import dataclasses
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


def _sheet_path(points_xz, rho) -> list[Part]:
    """A two-sided sheet along the polyline ``points_xz`` (mm) over the fold height, one part a segment."""
    pts = np.asarray(points_xz, float)
    return [Part(*_panel(a, b, FOLD_EDGE_MM), None, tuple(rho), twosided=True)
            for a, b in zip(pts[:-1], pts[1:], strict=True)]


def _by_x(x_split: float, rho_lo, rho_hi):
    """The material: ``rho_lo`` at x < x_split, ``rho_hi`` elsewhere (no specular)."""
    lo, hi = np.asarray(rho_lo, float), np.asarray(rho_hi, float)

    def material(points: np.ndarray):
        n = len(points)
        return np.where(points[:, :1] < x_split, lo, hi), np.zeros((n, 3)), np.full(n, 0.3)
    return material


def sheet_path(name: str, points_xz, rho=(0.8, 0.8, 0.8), kind: str = "held-out sheet polyline") -> RefObject:
    """A two-sided sheet along a polyline in plan (a U-channel, a staircase), 100 mm tall, uniform."""
    desc = {"kind": kind, "polyline_xz_mm": np.asarray(points_xz, float).tolist(), "albedo": list(rho),
            "height_mm": HEIGHT_MM}
    return RefObject(name, _sheet_path(points_xz, rho), _by_x(0.0, rho, rho), desc)


def solid(name: str, kind: str, rho=(0.8, 0.8, 0.8), turn: float = 20.0, size: float = 70.0) -> RefObject:
    """A convex solid alone: a sphere of diameter ``size`` (smooth normals) or a square prism of side
    ``size`` turned ``turn`` degrees, 100 mm tall, centred on the axis."""
    if kind == "sphere":
        v, f, n = meshgen.ellipsoid((0.0, 0.0, 0.0), (size / 2,) * 3, 1.5)
    else:
        sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * size / 2
        v, f, n = meshgen.prism(_turn(sq, np.radians(turn)), HEIGHT_MM / 2, -HEIGHT_MM / 2, FOLD_EDGE_MM)
        n = None
    desc = {"kind": f"held-out convex {kind}", "size_mm": size, "turn_deg": turn, "albedo": list(rho)}
    return RefObject(name, [Part(v, f, n, tuple(rho))], _by_x(0.0, rho, rho), desc)


def glossy_sphere(name: str, rho, ks, sigma: float, size: float = 90.0) -> RefObject:
    """A sphere of diameter ``size`` (smooth normals) on the axis, diffuse + contract Torrance-Sparrow."""
    from reference.objects import _uniform
    v, f, n = meshgen.ellipsoid((0.0, 0.0, 0.0), (size / 2,) * 3, 1.5)
    desc = {"kind": "held-out glossy sphere", "size_mm": size, "albedo": list(rho), "ks": list(ks),
            "sigma_rad": sigma, "bsdf": "contract_ts (Python mi.BSDF)"}
    return RefObject(name, [Part(v, f, n, tuple(rho), tuple(ks), sigma)], _uniform(rho, ks, sigma), desc)


def box_and_wall(name: str, rho_box=(0.7, 0.5, 0.3), rho_wall=(0.8, 0.8, 0.8), gap: float = 20.0) -> RefObject:
    """A closed 50 mm square box (x in [-60, -10]) and, ``gap`` mm to its +x side, a flat two-sided wall
    at x = gap - 10 from z = -60 to 60: two separate objects lighting each other."""
    sq = np.array([[-60, -25], [-10, -25], [-10, 25], [-60, 25]], float)
    v, f, _ = meshgen.prism(sq, HEIGHT_MM / 2, -HEIGHT_MM / 2, FOLD_EDGE_MM)
    xw = gap - 10.0
    parts = [Part(v, f, None, tuple(rho_box))] + _sheet_path([(xw, -60.0), (xw, 60.0)], rho_wall)
    desc = {"kind": "held-out box beside a wall", "box_xz_mm": sq.tolist(), "wall_x_mm": xw,
            "albedo_box": list(rho_box), "albedo_wall": list(rho_wall), "height_mm": HEIGHT_MM}
    return RefObject(name, parts, _by_x(xw - 1.0, rho_box, rho_wall), desc)


def cylinder_in_pipe(name: str, rho=(0.8, 0.8, 0.8), radius: float = 20.0, z: float = -30.0) -> RefObject:
    """A closed vertical cylinder (smooth normals) at (0, ``z``) in front of a half-pipe: a two-sided
    sheet of 160 degrees of a cylinder of 80 mm about the axis, concave side to the axis (like :func:`arc`)."""
    pipe = arc(name, span=160.0, rho=rho)
    v, f, n = meshgen.cylinder((0.0, -HEIGHT_MM / 2, z), radius, HEIGHT_MM, 1.5)
    parts = pipe.parts + [Part(v, f, n, tuple(rho))]
    desc = {"kind": "held-out cylinder in front of a half-pipe", "cylinder_xz_mm": [0.0, z],
            "cylinder_radius_mm": radius, "pipe_radius_mm": 80.0, "pipe_span_deg": 160.0, "pipe_centre_deg": 180.0,
            "albedo": list(rho), "height_mm": HEIGHT_MM}
    return RefObject(name, parts, pipe.material, desc)


def tube(name: str, radius: float = 40.0, span: float = 160.0, centre_z: float = 20.0,
         rho=(0.8, 0.8, 0.8)) -> RefObject:
    """A two-sided sheet bent to ``span`` degrees of a vertical cylinder of ``radius`` mm about the line
    x = 0, z = ``centre_z``, its concave side towards +Z (off the scanner's axis, unlike :func:`arc`)."""
    n_s = int(np.ceil(np.radians(span) * radius / FOLD_EDGE_MM)) + 1
    t = np.pi + np.radians(span) * np.linspace(-0.5, 0.5, n_s)
    pts = np.stack([radius * np.sin(t), centre_z + radius * np.cos(t)], -1)
    desc = {"kind": "held-out tube sheet", "radius_mm": radius, "span_deg": span, "centre_z_mm": centre_z,
            "albedo": list(rho), "height_mm": HEIGHT_MM}
    return RefObject(name, _sheet_path(pts, rho), _by_x(0.0, rho, rho), desc)


def wave(name: str, amplitude: float = 12.0, period: float = 80.0, half_width: float = 70.0, z0: float = 35.0,
         rho=(0.8, 0.8, 0.8)) -> RefObject:
    """A two-sided sheet along z = ``z0`` + ``amplitude`` sin(2 pi x / ``period``) (mm), 100 mm tall:
    concave and convex in turn (clear of the axis: a sheet across it is sampled there by every column)."""
    x = np.linspace(-half_width, half_width, int(np.ceil(2 * half_width / FOLD_EDGE_MM)) + 1)
    pts = np.stack([x, z0 + amplitude * np.sin(2 * np.pi * x / period)], -1)
    desc = {"kind": "held-out wave sheet", "amplitude_mm": amplitude, "period_mm": period, "z0_mm": z0,
            "half_width_mm": half_width, "albedo": list(rho), "height_mm": HEIGHT_MM}
    return RefObject(name, _sheet_path(pts, rho), _by_x(0.0, rho, rho), desc)


def rolled(obj: RefObject, deg: float) -> RefObject:
    """``obj`` turned by ``deg`` degrees about the Z axis (towards the camera at head angle 0): a fold's
    vertical crease becomes slanted, horizontal at 90 (the concavity then runs along the rows)."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    parts = [dataclasses.replace(p, vertices=p.vertices @ rot.T,
                                 normals=None if p.normals is None else p.normals @ rot.T) for p in obj.parts]
    seen = obj.seen_material
    return RefObject(obj.name, parts, lambda points: obj.material(points @ rot),
                     {**obj.description, "rolled_about_z_deg": deg},
                     seen_material=None if seen is None else lambda points, dirs: seen(points @ rot, dirs @ rot))


def bowl(name: str, radius: float = 70.0, span: float = 100.0, z: float = 40.0, rho=(0.8, 0.8, 0.8)) -> RefObject:
    """A two-sided spherical cap of ``radius`` mm, ``span`` degrees across, its concave side towards +Z
    (the camera at head angle 0), its centre of curvature at (0, 0, ``z``)."""
    n = int(np.ceil(np.radians(span) * radius / FOLD_EDGE_MM)) + 1
    a = np.radians(span / 2) * np.linspace(-1.0, 1.0, n)
    u, w = np.meshgrid(a, a, indexing="ij")
    d = np.stack([np.tan(w), np.tan(u), -np.ones_like(u)], -1)           # gnomonic grid over the cap
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    keep_r = np.hypot(u, w) <= np.radians(span / 2) + 1e-9
    v = (np.array([0.0, 0.0, z]) + radius * d).reshape(-1, 3)
    f = meshgen.grid_faces(n, n)
    f = f[keep_r.ravel()[f].all(axis=1)]
    used, f = np.unique(f, return_inverse=True)           # no vertex outside the cap (the OBJ's bbox)
    v, f = v[used], f.reshape(-1, 3)
    desc = {"kind": "held-out bowl sheet", "radius_mm": radius, "span_deg": span, "centre_z_mm": z,
            "albedo": list(rho)}
    return RefObject(name, [Part(v, f, None, tuple(rho), twosided=True)], _by_x(0.0, rho, rho), desc)


def two_spheres(name: str, rho_a=(0.8, 0.8, 0.8), rho_b=(0.7, 0.5, 0.3), size: float = 50.0,
                gap: float = 6.0) -> RefObject:
    """Two closed spheres of diameter ``size`` mm side by side along X, ``gap`` mm apart, the one at x < 0
    ``rho_a``: separate objects that light and shadow each other."""
    x = (size + gap) / 2
    parts = []
    for cx, rho in ((-x, rho_a), (x, rho_b)):
        v, f, nrm = meshgen.ellipsoid((cx, 0.0, 0.0), (size / 2,) * 3, 1.5)
        parts.append(Part(v, f, nrm, tuple(rho)))
    desc = {"kind": "held-out two spheres", "size_mm": size, "gap_mm": gap, "albedo_x_below_0": list(rho_a),
            "albedo_x_above_0": list(rho_b)}
    return RefObject(name, parts, _by_x(0.0, rho_a, rho_b), desc)


#: name -> the polyline (xz, mm) of a held-out sheet; no edge lies on the axis (every column's rays
#: cross it there, and a ray through a mesh edge passes between its triangles)
SHEETS: dict[str, list[tuple[float, float]]] = {
    "heldout-u-open-out": [(-40.0, 63.0), (-40.0, 3.0), (40.0, 3.0), (40.0, 63.0)],
    "heldout-u-open-axis": [(-40.0, 10.0), (-40.0, 70.0), (40.0, 70.0), (40.0, 10.0)],
    "heldout-stairs": [(-53.0, -34.0), (-23.0, -34.0), (-23.0, -4.0), (7.0, -4.0), (7.0, 26.0), (37.0, 26.0),
                       (37.0, 56.0)],
    "heldout-stairs-off": [(-33.0, -54.0), (-3.0, -54.0), (-3.0, -24.0), (27.0, -24.0), (27.0, 6.0), (57.0, 6.0),
                           (57.0, 36.0)],
}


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
    "heldout-board1-colour": {"board": 1.0, "rho": (0.3, 0.6, 0.9)},
    "heldout-board1-glossy-a140": {"board": 1.0, "angle": 140.0, "rho": (0.6, 0.6, 0.6), "ks": (0.1, 0.1, 0.1),
                                   "sigma": 0.2},
    "heldout-sheet-colour-behind": {"crease_z": -25.0, "rho": (0.7, 0.4, 0.2), "rho2": (0.2, 0.6, 0.4)},
    "heldout-board1-colour-behind": {"board": 1.0, "crease_z": -25.0, "rho": (0.3, 0.6, 0.9)},
    "heldout-sheet-behind10": {"crease_z": -10.0},
    "heldout-sheet-front40": {"crease_z": 40.0},
    "heldout-sheet-face120": {"face": 120.0},
}


#: the banded vase's materials (rho RGB, Ks RGB, sigma rad): the committed glossy vase's, a weak broad lobe, matte,
#: a sharp coloured lobe
VASE_MATERIALS = (((0.7, 0.5, 0.3), (0.2, 0.2, 0.2), 0.1), ((0.3, 0.6, 0.8), (0.05, 0.05, 0.05), 0.25),
                  ((0.8, 0.8, 0.8), (0.0, 0.0, 0.0), 0.3), ((0.5, 0.2, 0.2), (0.4, 0.3, 0.2), 0.06))
#: heights (mm) where the banded vase's bands meet, top first
VASE_BANDS_Y = (65.0, 5.0, -60.0)


def vase_cell(points: np.ndarray) -> np.ndarray:
    """(n,) index into :data:`VASE_MATERIALS` of points (n, 3) mm: height band plus azimuth quadrant, mod 4."""
    band = np.searchsorted(-np.asarray(VASE_BANDS_Y), -points[:, 1])
    quad = np.floor((np.arctan2(points[:, 0], points[:, 2]) % (2 * np.pi)) / (np.pi / 2)).astype(int) % 4
    return (band + quad) % 4


def checker_cell(points: np.ndarray) -> np.ndarray:
    """(n,) 0 (glossy) or 2 (matte), indices into :data:`VASE_MATERIALS`: 32 azimuth sectors x 30 mm bands."""
    sector = np.floor((np.arctan2(points[:, 0], points[:, 2]) % (2 * np.pi)) / (np.pi / 16)).astype(int)
    band = np.floor((points[:, 1] + 200.0) / 30.0).astype(int)
    return 2 * ((sector + band) % 2)


def banded_vase(name: str, cells: Callable[[np.ndarray], np.ndarray] | None = None) -> RefObject:
    """The glossy vase's shape in 4 height bands x 4 azimuth quadrants of :data:`VASE_MATERIALS` (a dense
    non-uniform reflectance: each pixel's lobe is its own); one Mitsuba shape per material."""
    from reference.objects import VASE_EDGE_MM, VASE_OBJ_EDGE_MM, VASE_R, VASE_Y
    v, f, n = meshgen.revolution(np.array(VASE_Y, float), np.array(VASE_R, float), VASE_EDGE_MM)
    cells = cells or vase_cell
    cell = cells(v[f].mean(axis=1))
    parts = [Part(v, f[cell == i], n, rho, ks, sigma) for i, (rho, ks, sigma) in enumerate(VASE_MATERIALS)
             if np.any(cell == i)]

    def material(points: np.ndarray):
        c = cells(points)
        rho = np.array([m[0] for m in VASE_MATERIALS])[c]
        ks = np.array([m[1] for m in VASE_MATERIALS])[c]
        return rho, ks, np.array([m[2] for m in VASE_MATERIALS])[c]
    vo, fo, _ = meshgen.revolution(np.array(VASE_Y, float), np.array(VASE_R, float), VASE_OBJ_EDGE_MM)
    desc = {"kind": "turned vase in bands x quadrants of four materials", "profile_y_mm": VASE_Y,
            "profile_r_mm": VASE_R, "materials": [list(map(list, m[:2])) + [m[2]] for m in VASE_MATERIALS],
            "bands_y_mm": list(VASE_BANDS_Y), "cell": "(band + floor(azimuth / 90 deg)) % 4, azimuth atan2(x, z)",
            "bsdf": "contract_ts (Python mi.BSDF)"}
    return RefObject(name, parts, material, desc, obj_mesh=(vo, fo))


def catalogue() -> dict[str, Callable[[], RefObject]]:
    """Session name -> object builder, for every held-out fold."""
    out = {k: (lambda k=k, p=p: fold(k, **p)) for k, p in VARIANTS.items()}
    out["heldout-arc120"] = lambda: arc("heldout-arc120")
    out["heldout-sheet-stripes"] = lambda: striped_sheet("heldout-sheet-stripes")
    out |= {k: (lambda k=k, p=p: sheet_path(k, p)) for k, p in SHEETS.items()}
    out["heldout-sphere"] = lambda: solid("heldout-sphere", "sphere", (0.7, 0.5, 0.3))
    out["heldout-cube"] = lambda: solid("heldout-cube", "cube", (0.8, 0.8, 0.8))
    out["heldout-box-wall"] = lambda: box_and_wall("heldout-box-wall")
    out["heldout-cylinder-pipe"] = lambda: cylinder_in_pipe("heldout-cylinder-pipe")
    out["heldout-sheet-level"] = lambda: rolled(fold("heldout-sheet-level"), 90.0)
    out["heldout-board1-level"] = lambda: rolled(fold("heldout-board1-level", board=1.0), 90.0)
    out["heldout-sheet-roll45"] = lambda: rolled(fold("heldout-sheet-roll45", face=80.0), 45.0)
    out["heldout-sheet-colour-level"] = lambda: rolled(fold("heldout-sheet-colour-level", rho=(0.7, 0.4, 0.2),
                                                            rho2=(0.2, 0.6, 0.4)), 90.0)
    out["heldout-bowl"] = lambda: bowl("heldout-bowl")
    out["heldout-two-spheres"] = lambda: two_spheres("heldout-two-spheres")
    out["heldout-tube"] = lambda: tube("heldout-tube")
    out["heldout-tube-colour-level"] = lambda: rolled(tube("heldout-tube-colour-level", rho=(0.7, 0.4, 0.2)), 90.0)
    out["heldout-wave"] = lambda: wave("heldout-wave")
    out["heldout-bowl-small"] = lambda: bowl("heldout-bowl-small", radius=35.0, span=120.0, z=10.0,
                                             rho=(0.3, 0.6, 0.9))
    out["heldout-vase-banded"] = lambda: banded_vase("heldout-vase-banded")
    out["heldout-vase-checker"] = lambda: banded_vase("heldout-vase-checker", checker_cell)
    from reference.objects import glossy_vase
    out["heldout-sphere-broad"] = lambda: glossy_sphere("heldout-sphere-broad", (0.6, 0.4, 0.3), (0.1, 0.1, 0.1), 0.22)
    out["heldout-vase-broad"] = lambda: glossy_vase("heldout-vase-broad", (0.5, 0.6, 0.7), (0.12, 0.12, 0.12), 0.18)
    out["heldout-vase-broad-colour"] = lambda: glossy_vase("heldout-vase-broad-colour", (0.8, 0.5, 0.3),
                                                           (0.12, 0.09, 0.06), 0.3)
    from reference.kinds import catalogue as kinds
    return out | kinds()

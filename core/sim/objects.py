"""Sample objects: triangle meshes with ground-truth reflectance per surface point.

Each object is a triangle mesh (mm, world frame, centred on the rotation axis; closed, but for
the sheet) with a material function giving diffuse albedo rho (RGB), Ks (RGB) and roughness
sigma (radians) at any surface point; the V-folds are 1 mm thick boards.  The catalogue
(``OBJECTS``): ``duck``, ``duck-lying``, ``vfold-matte``, ``vfold-glossy``, ``vfold-colour``,
``vfold-sheet``, ``vase``, ``sphere`` and ``panel``; :func:`load_object` also reads OBJ, PLY and
STL files.  docs/simulator.md, "Sample objects".
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.sim import meshgen
from core.sim.meshfile import read_mesh_object
from core.sim.sample import Material, SampleObject


def _uniform(albedo, ks, sigma) -> Material:
    a, k = np.asarray(albedo, float), np.asarray(ks, float)

    def mat(points: np.ndarray, faces: np.ndarray):
        n = len(points)
        return np.tile(a, (n, 1)), np.tile(k, (n, 1)), np.full(n, float(sigma))
    return mat


def _by_part(part_of_face: np.ndarray, materials: list[Material]) -> Material:
    def mat(points: np.ndarray, faces: np.ndarray):
        n = len(points)
        alb, ks, sig = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
        part = part_of_face[faces]
        for i, m in enumerate(materials):
            sel = part == i
            if np.any(sel):
                alb[sel], ks[sel], sig[sel] = m(points[sel], faces[sel])
        return alb, ks, sig
    return mat


def _drop_inside(v, f, n, parts, inside_tests):
    """Remove faces of each part that lie wholly (all three corners) inside another part.

    Faces straddling the intersection curve stay on both parts, so the union's
    surface has no crack there (dropping by centroid left slits along the seams
    through which camera rays reached the inside of the far side); the parts
    of them inside the other solid are enclosed by its surface and never seen.
    """
    corners = v[f].reshape(-1, 3)
    keep = np.ones(len(f), bool)
    for i, inside in enumerate(inside_tests):
        keep &= ~((parts != i) & inside(corners).reshape(-1, 3).all(axis=1))
    return f[keep], parts[keep]


# ------------------------------------------------------------------ catalogue
def sphere(edge_mm: float = 2.0) -> SampleObject:
    v, f, n = meshgen.ellipsoid((0, 0, 0), (60, 60, 60), edge_mm)
    return SampleObject("sphere", v, f, n, _uniform((0.7, 0.5, 0.3), (0.3, 0.3, 0.3), 0.12),
                        normal_fn=lambda p: p / np.linalg.norm(p, axis=1, keepdims=True))


def panel(edge_mm: float = 2.0) -> SampleObject:
    """A flat 160 x 200 mm matte board facing +Z, 30 mm in front of the axis."""
    poly = np.array([[-80, 30], [80, 30], [80, 26], [-80, 26]], float)
    v, f, n = meshgen.prism(poly, 100, -100, edge_mm)
    return SampleObject("panel", v, f, n, _uniform((0.6, 0.6, 0.6), (0, 0, 0), 0.3))


#: z (mm) of the V-fold's crease before its 10 degree lean (on x = 0)
VFOLD_CREASE_Z = 25.0
#: lean of the V-fold about the X axis, degrees
VFOLD_TILT_DEG = 10.0


def _vfold_geometry(edge_mm: float):
    """Two 100 x 200 mm boards meeting at a 90 degree concave crease, leaning back 10 degrees.

    The crease stands 25 mm in front of the axis, the V opening towards +Z:
    every camera ray passes through the axis, so only then does the camera
    see each inner face over its whole width (with the crease behind the
    axis, inner points beyond ~33 mm from the crease are never scanned).
    """
    s = 100 / np.sqrt(2)
    t = 1.0  # board thickness, mm
    c = VFOLD_CREASE_Z
    inner = [(-s, c + s), (0.0, c), (s, c + s)]
    outer = [(s + t / np.sqrt(2), c + s - t / np.sqrt(2)), (0.0, c - t * np.sqrt(2)),
             (-s - t / np.sqrt(2), c + s - t / np.sqrt(2))]
    v, f, n = meshgen.prism(np.array(inner + outer), 100, -100, edge_mm)
    tilt = np.deg2rad(VFOLD_TILT_DEG)  # lean back about X: obliquely placed
    rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    return v @ rx.T, f, n @ rx.T


def vfold(kind: str, edge_mm: float = 2.0) -> SampleObject:
    v, f, n = _vfold_geometry(edge_mm)
    if kind == "matte":
        mat = _uniform((0.8, 0.8, 0.8), (0, 0, 0), 0.3)
    elif kind == "glossy":
        mat = _uniform((0.75, 0.75, 0.75), (0.25, 0.25, 0.25), 0.1)
    elif kind == "colour":
        red = _uniform((0.8, 0.15, 0.1), (0, 0, 0), 0.3)
        white = _uniform((0.85, 0.85, 0.85), (0, 0, 0), 0.3)
        part = (v[f].mean(1)[:, 0] > 0).astype(int)
        mat = _by_part(part, [red, white])
    else:
        raise InvalidInput(f"unknown V-fold kind {kind!r}")
    return SampleObject(f"vfold-{kind}", v, f, n, mat)


def vfold_sheet(edge_mm: float = 2.0, *, crease_z: float = VFOLD_CREASE_Z, tilt_deg: float = VFOLD_TILT_DEG,
                albedo=((0.8, 0.8, 0.8), (0.8, 0.8, 0.8)), height_mm: float = 200.0,
                face_mm: float = 100.0) -> SampleObject:
    """The V-fold as a folded sheet of zero thickness: two open panels, seen from both sides.

    Each panel runs from the crease ``(0, y, crease_z)`` to ``(-+s, y, crease_z + s)``,
    ``s = face_mm / sqrt 2`` (the catalogue boards' inner faces when
    ``crease_z = 25``), ``|y| <= height_mm / 2``, the whole leaning back
    ``tilt_deg`` about X; ``albedo`` gives the panel at x < 0, then at x > 0.
    Vertices are not shared across the crease (sharp normals).
    """
    s = face_mm / np.sqrt(2)
    n_y = max(2, int(np.ceil(height_mm / edge_mm)) + 1)
    n_s = max(2, int(np.ceil(face_mm / edge_mm)) + 1)
    t, y = np.meshgrid(np.linspace(0.0, 1.0, n_s), np.linspace(height_mm / 2, -height_mm / 2, n_y), indexing="ij")
    verts: list[np.ndarray] = []
    norms: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    for side in (-1.0, 1.0):
        v = np.stack([side * s * t, y, crease_z + s * t], -1).reshape(-1, 3)
        f = meshgen.grid_faces(n_s, n_y, offset=len(verts) * len(v))
        inward = np.array([-side, 0.0, 1.0]) / np.sqrt(2)   # the concave side's normal
        verts.append(v)
        norms.append(np.tile(inward, (len(v), 1)))
        faces.append(meshgen._orient_by_normals(np.concatenate(verts), f, np.concatenate(norms)))
    tilt = np.deg2rad(tilt_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    v, f, n = np.concatenate(verts) @ rx.T, np.concatenate(faces), np.concatenate(norms) @ rx.T
    part = (np.arange(len(f)) >= len(faces[0])).astype(int)
    mat = _by_part(part, [_uniform(albedo[0], (0, 0, 0), 0.3), _uniform(albedo[1], (0, 0, 0), 0.3)])
    return SampleObject("vfold-sheet", v, f, n, mat, sheet=True)


def _printed(band_y: float, eyes: list[tuple[float, float, float]]) -> Material:
    """Yellow plastic with a printed pattern of blue dots, a red band at ``band_y`` and black eyes."""
    def mat(points: np.ndarray, faces: np.ndarray):
        m = len(points)
        p = points
        alb = np.tile([0.85, 0.72, 0.18], (m, 1))
        ang = np.arctan2(p[:, 0], p[:, 2])
        dots = (np.sin(ang * 9) * np.sin(p[:, 1] * 0.25)) > 0.55
        alb[dots] = [0.15, 0.3, 0.75]
        band = np.abs(p[:, 1] - band_y) < 4.0
        alb[band] = [0.75, 0.12, 0.1]
        for eye in eyes:
            alb[np.linalg.norm(p - eye, axis=1) < 6.0] = [0.04, 0.04, 0.04]
        return alb, np.full((m, 3), 0.04), np.full(m, 0.25)
    return mat


def duck(edge_mm: float = 2.0) -> SampleObject:
    """A standing toy duck, upright on the axis like the paper's object A.

    Body and head are one turned shape (a surface of revolution about the
    axis, 110 mm across, with a concave neck), printed matte; a glossy beak
    sticks out 20 mm in front of the head and two glossy legs carry it, each
    meeting the body in a concave joint.  Its surfaces face sideways, as the
    paper's objects did, so most of its normals lie near the view plane of
    their column (``docs/selection.md``).
    """
    prof_y = np.array([116, 110, 95, 72, 52, 40, 28, 5, -30, -62, -86, -96], float)
    prof_r = np.array([4, 17, 30, 34, 28, 22, 28, 47, 55, 49, 32, 16], float)
    beak_c, beak_r = np.array([0, 68, 32.0]), np.array([11, 7, 20])
    legs = [(np.array([x, -132, 0.0]), 7.0, 45.0) for x in (-18.0, 18.0)]
    body = meshgen.revolution(prof_y, prof_r, edge_mm)
    meshes = [body, meshgen.ellipsoid(beak_c, beak_r, edge_mm)] + [meshgen.cylinder(c, r, h, edge_mm)
                                                                   for c, r, h in legs]
    v, f, n, parts = meshgen.merge(*meshes)
    # the body's radius at each height, from its own profile vertices
    bv = body[0][:-2]
    order = np.argsort(bv[:, 1])
    by, br = bv[order, 1], np.hypot(bv[order, 0], bv[order, 2])

    def in_body(p):
        return (p[:, 1] > by[0]) & (p[:, 1] < by[-1]) & (np.hypot(p[:, 0], p[:, 2]) < np.interp(p[:, 1], by, br))

    def ell(c, r):
        return lambda p: np.sum(((p - c) / r) ** 2, axis=1) < 1.0

    def cyl(c, r, h):
        return lambda p: (np.hypot(p[:, 0] - c[0], p[:, 2] - c[2]) < r) & (p[:, 1] > c[1]) & (p[:, 1] < c[1] + h)

    f, parts = _drop_inside(v, f, n, parts, [in_body, ell(beak_c, beak_r)] + [cyl(*leg) for leg in legs])
    printed = _printed(band_y=36.0, eyes=[(-15.0, 80.0, 28.5), (15.0, 80.0, 28.5)])
    beak = _uniform((0.9, 0.4, 0.05), (0.35, 0.3, 0.25), 0.08)
    leg = _uniform((0.85, 0.35, 0.05), (0.25, 0.22, 0.2), 0.12)
    return SampleObject("duck", v, f, n, _by_part(parts, [printed, beak, leg, leg]))


def duck_lying(edge_mm: float = 2.0) -> SampleObject:
    """A squat toy duck: a long body (stacked ellipsoids), head off the axis, glossy beak and legs.

    The hard case for light selection: its normals turn sideways from the
    view plane by up to 40 degrees, so its mirror directions fill the whole
    panel (``docs/selection.md``).
    """
    body_c, body_r = np.array([0, -25, -5.0]), np.array([52, 42, 68])
    head_c, head_r = np.array([0, 42, 28.0]), np.array([30, 30, 30])
    beak_c, beak_r = np.array([0, 38, 62.0]), np.array([13, 7, 20])
    legs = [(np.array([x, -110, 5.0]), 8.0, 50.0) for x in (-22.0, 22.0)]
    meshes = [meshgen.ellipsoid(body_c, body_r, edge_mm), meshgen.ellipsoid(head_c, head_r, edge_mm),
              meshgen.ellipsoid(beak_c, beak_r, edge_mm)] + [meshgen.cylinder(c, r, h, edge_mm) for c, r, h in legs]
    v, f, n, parts = meshgen.merge(*meshes)

    def ell(c, r):
        return lambda p: np.sum(((p - c) / r) ** 2, axis=1) < 1.0

    def cyl(c, r, h):
        return lambda p: (np.hypot(p[:, 0] - c[0], p[:, 2] - c[2]) < r) & (p[:, 1] > c[1]) & (p[:, 1] < c[1] + h)

    f, parts = _drop_inside(v, f, n, parts, [ell(body_c, body_r), ell(head_c, head_r), ell(beak_c, beak_r)]
                            + [cyl(*leg) for leg in legs])

    printed = _printed(band_y=10.0, eyes=[(-17.0, 52.0, 48.0), (17.0, 52.0, 48.0)])

    beak = _uniform((0.9, 0.4, 0.05), (0.35, 0.3, 0.25), 0.08)
    leg = _uniform((0.85, 0.35, 0.05), (0.25, 0.22, 0.2), 0.12)
    mat = _by_part(parts, [printed, printed, beak, leg, leg])
    return SampleObject("duck-lying", v, f, n, mat)


def vase(edge_mm: float = 2.0) -> SampleObject:
    """A glazed vase with a concave neck and waist and a painted band pattern."""
    y = np.array([125, 122, 100, 85, 55, 20, -20, -60, -95, -112, -120])
    r = np.array([34, 35, 24, 22, 40, 62, 68, 55, 38, 40, 42])
    v, f, n = meshgen.revolution(y, r, edge_mm)

    def painted(points: np.ndarray, faces: np.ndarray):
        m = len(points)
        ang = np.arctan2(points[:, 0], points[:, 2])
        yy = points[:, 1]
        alb = np.tile([0.82, 0.8, 0.72], (m, 1))        # cream glaze
        ks = np.tile([0.2, 0.2, 0.2], (m, 1))
        sig = np.full(m, 0.09)
        zig = np.abs(yy - (10 + 12 * np.sin(ang * 6))) < 6
        alb[zig] = [0.1, 0.2, 0.6]                       # cobalt zigzag
        ks[zig] = 0.12
        sig[zig] = 0.14
        bands = (np.abs(yy + 70) < 5) | (np.abs(yy - 70) < 4)
        alb[bands] = [0.6, 0.15, 0.08]                   # red bands
        ks[bands] = 0.3
        sig[bands] = 0.07
        return alb, ks, sig
    return SampleObject("vase", v, f, n, painted)


OBJECTS: dict[str, Callable[..., SampleObject]] = {
    "duck": duck,
    "duck-lying": duck_lying,
    "vfold-matte": lambda edge_mm=2.0: vfold("matte", edge_mm),
    "vfold-glossy": lambda edge_mm=2.0: vfold("glossy", edge_mm),
    "vfold-colour": lambda edge_mm=2.0: vfold("colour", edge_mm),
    "vfold-sheet": lambda edge_mm=2.0: vfold_sheet(edge_mm),
    "vase": vase,
    "sphere": sphere,
    "panel": panel,
}


def load_object(name: str | Path, edge_mm: float = 2.0, *, albedo=(0.7, 0.7, 0.7), ks=(0.0, 0.0, 0.0),
                sigma: float = 0.2) -> SampleObject:
    """A catalogue object by name, or a mesh file (OBJ, PLY, STL) in mm.

    A file's mesh is moved so that its bounding box is centred on the axis;
    its material is the uniform (albedo, ks, sigma) given, or its per-vertex
    colours as albedo when it has them, or its texture (UV + image) when it
    has one.

    Raises
    ------
    InvalidInput for an unknown name or an unreadable file.
    """
    key = str(name)
    if key in OBJECTS:
        return OBJECTS[key](edge_mm=edge_mm)
    path = Path(key)
    if path.suffix.lower() not in {".obj", ".ply", ".stl"}:
        raise InvalidInput(f"unknown object {key!r}: use one of {', '.join(OBJECTS)} or an OBJ, PLY or STL file")
    if not path.is_file():   # a folder or a FIFO exists but is no mesh file ("not found" misled)
        problem = ("is a folder, not a mesh file" if path.is_dir() else
                   "is not a regular file (a FIFO, socket or device), expected a mesh file" if path.exists() else
                   "mesh file not found")
        raise InvalidInput(f"{path}: {problem}")
    return read_mesh_object(path, albedo=albedo, ks=ks, sigma=sigma)

"""The reference objects: meshes (mm, world frame at head angle 0) and their materials.

Every object is a plain triangle mesh plus a material rule that gives the
contract's parameters (diffuse albedo rho RGB, Ks RGB, sigma radians) at any
surface point, so the ground truth maps and the Mitsuba scene come from the
same description.  Shapes are built with ``core.sim.meshgen`` (geometry only),
the same generators our simulator's catalogue uses.

V-folds: two 100 x 100 mm faces meeting at a 90 degree crease along the
vertical line x = 0, z = ``crease_z``, the V opening towards +Z (the camera
at head angle 0 looks into the concave side); no lean (unlike the
catalogue's ``vfold-*``, which lean back 10 degrees and are 200 mm tall).
A *sheet* is the two faces alone (zero thickness, seen from both sides); a
*board* is the catalogue's closed prism (1 mm thick, the inner V at
``crease_z``, the thickness behind it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.sim import meshgen

FACE_MM = 100.0        # width of each face of a fold (from the crease), mm
HEIGHT_MM = 100.0      # height of a fold, mm
BOARD_MM = 1.0         # thickness of a board fold, mm
FOLD_EDGE_MM = 4.0     # tessellation of the folds (flat: the geometry is exact at any edge)
VASE_EDGE_MM = 1.5     # tessellation the vase is rendered with
VASE_OBJ_EDGE_MM = 6.0  # coarser copy saved in the session as object.obj (smaller file)
#: the catalogue vase's profile (core.sim.objects.vase): heights top first, radii, mm
VASE_Y = [125, 122, 100, 85, 55, 20, -20, -60, -95, -112, -120]
VASE_R = [34, 35, 24, 22, 40, 62, 68, 55, 38, 40, 42]


@dataclass
class Part:
    """One Mitsuba shape: a mesh and one material.

    Attributes
    ----------
    vertices : (V, 3) float64 mm;  faces : (F, 3) int64 (outward for closed meshes).
    normals : (V, 3) float64 unit vertex normals, or None for flat faces.
    rho, ks : (3,) float; sigma : float radians.
    twosided : a zero-thickness sheet (Lambertian on both sides).
    rho_back : (3,) albedo of a sheet's back side (the side its faces' winding turns away from), None: ``rho``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    rho: tuple[float, float, float]
    ks: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sigma: float = 0.3
    twosided: bool = False
    rho_back: tuple[float, float, float] | None = None


@dataclass
class RefObject:
    """A reference object.

    Attributes
    ----------
    name : session name.
    parts : the shapes rendered.
    material : ``material(points (n, 3)) -> (rho (n, 3), ks (n, 3), sigma (n,))``.
    description : parameters recorded in ``reference.json``.
    obj_mesh : (vertices, faces) saved as ``object.obj`` (None: the parts merged).
    seen_material : ``seen_material(points (n, 3), dirs (n, 3))``, the material of the side a ray along
        ``dirs`` meets (a sheet with a different albedo on each side); None: ``material``.
    """

    name: str
    parts: list[Part]
    material: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    description: dict[str, Any] = field(default_factory=dict)
    obj_mesh: tuple[np.ndarray, np.ndarray] | None = None
    seen_material: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    def merged(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3), (F, 3): every part in one mesh."""
        if self.obj_mesh is not None:
            return self.obj_mesh
        vs, fs, off = [], [], 0
        for p in self.parts:
            vs.append(p.vertices)
            fs.append(p.faces + off)
            off += len(p.vertices)
        return np.concatenate(vs), np.concatenate(fs)


def _uniform(rho, ks=(0.0, 0.0, 0.0), sigma=0.3):
    def mat(points: np.ndarray):
        n = len(points)
        return np.tile(np.asarray(rho, float), (n, 1)), np.tile(np.asarray(ks, float), (n, 1)), np.full(n, sigma)
    return mat


def _panel(a_xz, b_xz, edge: float) -> tuple[np.ndarray, np.ndarray]:
    """A vertical rectangle from a to b (xz) over the fold height: (V, 3), (F, 3)."""
    a, b = np.asarray(a_xz, float), np.asarray(b_xz, float)
    n_s = int(np.ceil(np.linalg.norm(b - a) / edge)) + 1
    n_y = int(np.ceil(HEIGHT_MM / edge)) + 1
    t = np.linspace(0.0, 1.0, n_s)
    ys = np.linspace(HEIGHT_MM / 2, -HEIGHT_MM / 2, n_y)
    xz = a + t[:, None] * (b - a)
    y, k = np.meshgrid(ys, np.arange(n_s), indexing="ij")
    v = np.stack([xz[k, 0], y, xz[k, 1]], -1).reshape(-1, 3)
    return v, meshgen.grid_faces(n_y, n_s)


def _fold_corners(crease_z: float) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    s = FACE_MM / np.sqrt(2.0)
    return (-s, crease_z + s), (0.0, crease_z), (s, crease_z + s)


def fold_sheet(name: str, crease_z: float, rho_left=(0.8, 0.8, 0.8), rho_right=(0.8, 0.8, 0.8)) -> RefObject:
    """The V-fold as a two-sided sheet of zero thickness; the face at x < 0 has ``rho_left``."""
    left, crease, right = _fold_corners(crease_z)
    parts = []
    for a, b, rho in ((left, crease, rho_left), (crease, right, rho_right)):
        v, f = _panel(a, b, FOLD_EDGE_MM)
        parts.append(Part(v, f, None, tuple(rho), twosided=True))
    rl, rr = np.asarray(rho_left, float), np.asarray(rho_right, float)

    def mat(points: np.ndarray):
        n = len(points)
        rho = np.where(points[:, :1] < 0, rl, rr)
        return rho, np.zeros((n, 3)), np.full(n, 0.3)
    desc = {"kind": "V-fold sheet", "crease_z_mm": crease_z, "fold_angle_deg": 90.0, "face_mm": FACE_MM,
            "height_mm": HEIGHT_MM, "thickness_mm": 0.0, "albedo_x_below_0": list(rho_left),
            "albedo_x_above_0": list(rho_right), "bsdf": "twosided(diffuse)",
            "geometry": "faces from the crease (0, y, crease_z) to (-+70.71, y, crease_z + 70.71), y in [-50, 50]; "
                        "concave side towards +Z (the camera at head angle 0)"}
    return RefObject(name, parts, mat, desc)


def fold_board(name: str, crease_z: float, rho=(0.8, 0.8, 0.8)) -> RefObject:
    """The V-fold as the catalogue's closed 1 mm board (an extruded chevron), without lean."""
    s, t, c = FACE_MM / np.sqrt(2.0), BOARD_MM, crease_z
    inner = [(-s, c + s), (0.0, c), (s, c + s)]
    outer = [(s + t / np.sqrt(2), c + s - t / np.sqrt(2)), (0.0, c - t * np.sqrt(2)),
             (-s - t / np.sqrt(2), c + s - t / np.sqrt(2))]
    v, f, _ = meshgen.prism(np.array(inner + outer), HEIGHT_MM / 2, -HEIGHT_MM / 2, FOLD_EDGE_MM)
    desc = {"kind": "V-fold board (closed prism)", "crease_z_mm": crease_z, "fold_angle_deg": 90.0,
            "face_mm": FACE_MM, "height_mm": HEIGHT_MM, "thickness_mm": BOARD_MM, "albedo": list(rho),
            "bsdf": "diffuse (one-sided, closed mesh)",
            "geometry": "core.sim.meshgen.prism of the chevron inner V (-70.71, c+70.71), (0, c), (70.71, c+70.71) "
                        "with the 1 mm thickness behind it, y in [-50, 50], c = crease_z"}
    return RefObject(name, [Part(v, f, None, tuple(rho))], _uniform(rho), desc)


def glossy_vase(name: str, rho=(0.7, 0.5, 0.3), ks=(0.2, 0.2, 0.2), sigma=0.1) -> RefObject:
    """The catalogue vase's turned shape, uniform diffuse + contract Torrance-Sparrow specular."""
    v, f, n = meshgen.revolution(np.array(VASE_Y, float), np.array(VASE_R, float), VASE_EDGE_MM)
    vo, fo, _ = meshgen.revolution(np.array(VASE_Y, float), np.array(VASE_R, float), VASE_OBJ_EDGE_MM)
    desc = {"kind": "turned vase (closed surface of revolution)", "profile_y_mm": VASE_Y, "profile_r_mm": VASE_R,
            "albedo": list(rho), "ks": list(ks), "sigma_rad": sigma, "bsdf": "contract_ts (Python mi.BSDF)",
            "render_mesh": f"core.sim.meshgen.revolution(profile_y_mm, profile_r_mm, {VASE_EDGE_MM}) with its exact "
                           "profile normals interpolated (smooth shading)",
            "object_obj": f"the same generator at edge {VASE_OBJ_EDGE_MM} mm (smaller file)"}
    return RefObject(name, [Part(v, f, n, tuple(rho), tuple(ks), sigma)], _uniform(rho, ks, sigma), desc,
                     obj_mesh=(vo, fo))


#: image size of a session (W, H) unless the object's entry in SIZES says otherwise
DEFAULT_SIZE = (256, 96)
#: the folds again at the scanner's 512 columns (the free edges' unsampled gaps halve)
SIZES = {"fold-sheet-front-512": (512, 192), "fold-board-front-512": (512, 192),
         "fold-sheet-colour-front-512": (512, 192)}


def catalogue() -> dict[str, Callable[[], RefObject]]:
    """Session name -> object builder."""
    white = (0.8, 0.8, 0.8)
    return {
        "fold-sheet-front": lambda: fold_sheet("fold-sheet-front", 25.0, white, white),
        "fold-board-front": lambda: fold_board("fold-board-front", 25.0, white),
        "fold-sheet-colour-front": lambda: fold_sheet("fold-sheet-colour-front", 25.0, (0.8, 0.5, 0.3),
                                                      (0.3, 0.5, 0.8)),
        "fold-sheet-behind": lambda: fold_sheet("fold-sheet-behind", -25.0, white, white),
        "fold-sheet-near": lambda: fold_sheet("fold-sheet-near", 5.0, white, white),
        "fold-sheet-front-512": lambda: fold_sheet("fold-sheet-front-512", 25.0, white, white),
        "fold-board-front-512": lambda: fold_board("fold-board-front-512", 25.0, white),
        "fold-sheet-colour-front-512": lambda: fold_sheet("fold-sheet-colour-front-512", 25.0, (0.8, 0.5, 0.3),
                                                          (0.3, 0.5, 0.8)),
        "glossy": lambda: glossy_vase("glossy"),
    }


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """A plain Wavefront OBJ (mm, 1-based faces), written as is (no recentring)."""
    lines = ["# ReflectScan reference object, millimetres, world frame at head angle 0"]
    lines += [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")

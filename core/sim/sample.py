"""A sample object: a triangle mesh with ground-truth reflectance at every surface point."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def boundary_edges(faces: np.ndarray) -> int:
    """Number of edges used by one triangle only (0 for a closed mesh)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    return int(np.count_nonzero(count == 1))

Material = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class SampleObject:
    """A mesh with ground truth.

    Attributes
    ----------
    name : catalogue name or file stem.
    vertices : (V, 3) float64 mm.
    faces : (F, 3) int64, counter-clockwise seen from outside.
    vertex_normals : (V, 3) float64 unit shading normals (interpolated across a face).
    material : ``material(points (n, 3), face_ids (n,)) -> (albedo (n, 3), ks (n, 3), sigma (n,))``.
    source : where it came from (``procedural`` or a file path).
    normal_fn : optional closed-form normals ``normal_fn(points (n, 3)) -> (n, 3)``.
    sheet : the mesh is a surface of zero thickness seen from both sides (an open
        mesh: panels, a folded sheet) rather than the boundary of a solid; the
        simulator renders it through :meth:`two_sided`.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    material: Material
    source: str = "procedural"
    normal_fn: Callable[[np.ndarray], np.ndarray] | None = None
    sheet: bool = False

    def two_sided(self) -> SampleObject:
        """The sheet as a closed solid of zero thickness: every triangle twice, facing both ways.

        Faces ``F .. 2F-1`` are faces ``0 .. F-1`` reversed on their own copy of
        the vertices (normals negated), with the same material; a ray takes
        the side that faces it (:mod:`core.scene.raycast`), so each side
        receives, reflects and shadows as the side of a thin board, which is
        how a path tracer's two-sided diffuse sheet behaves.
        """
        nv, nf = len(self.vertices), len(self.faces)
        mat = self.material

        def material(points: np.ndarray, face_ids: np.ndarray):
            return mat(points, np.asarray(face_ids) % nf)

        return SampleObject(self.name, np.concatenate([self.vertices, self.vertices]),
                            np.concatenate([self.faces, self.faces[:, ::-1] + nv]),
                            np.concatenate([self.vertex_normals, -self.vertex_normals]), material,
                            source=self.source, normal_fn=None, sheet=False)

    def shading_normals(self, face_ids: np.ndarray, u: np.ndarray, v: np.ndarray,
                        points: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) unit shading normals at barycentric (u, v) on ``face_ids``.

        Analytic (``normal_fn(points)``) where the object has a closed form,
        else the vertex normals interpolated across the face.
        """
        if self.normal_fn is not None and points is not None:
            return self.normal_fn(points)
        n = self.vertex_normals[self.faces[face_ids]]
        out = (1 - u - v)[:, None] * n[:, 0] + u[:, None] * n[:, 1] + v[:, None] * n[:, 2]
        return out / np.linalg.norm(out, axis=1, keepdims=True)

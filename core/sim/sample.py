"""A sample object: a triangle mesh with ground-truth reflectance at every surface point."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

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
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    material: Material
    source: str = "procedural"
    normal_fn: Callable[[np.ndarray], np.ndarray] | None = None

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

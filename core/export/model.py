"""What every mesh exporter writes: the atlas mesh, vertex normals and the filled maps."""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.export.maps import ExportMaps
from core.export.texture import AtlasMesh, atlas_mesh
from core.scene import RangeMesh, session_geometry
from core.session import Session, parent_problem


@dataclass
class ExportModel:
    """A textured model ready to write.

    Attributes
    ----------
    atlas : positions (mm), UVs and faces (seam vertices duplicated).
    normals : (V', 3) float64 unit vertex normals (estimated; towards the scan camera).
    maps : the filled parameter maps.
    name : object name (for material names).
    """

    atlas: AtlasMesh
    normals: np.ndarray
    maps: ExportMaps
    name: str

    def vertex_values(self, image: np.ndarray) -> np.ndarray:
        """(V', C) values of an (H, W, C) or (H, W) map at each vertex's pixel."""
        a = np.asarray(image)
        flat = a.reshape(a.shape[0] * a.shape[1], -1)
        return flat[self.atlas.pixel]


def build_model(session: Session, results: str = "results", *, normals: np.ndarray | None = None,
                mesh: RangeMesh | None = None) -> ExportModel:
    """The model of a session's range mesh and its ``results`` maps.

    Raises
    ------
    InvalidInput when there are no maps or no surface mesh.
    """
    maps = ExportMaps.from_session(session, results)
    if mesh is None or normals is None:
        g = session_geometry(session)
        mesh, normals = g.mesh, g.normals
    atlas = atlas_mesh(mesh)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)[atlas.pixel]
    bad = ~np.isfinite(n).all(axis=1)
    n[bad] = 0.0
    if atlas.faces.shape[0] == 0:
        raise InvalidInput(f"{session.root}: the range image holds no surface mesh to export")
    return ExportModel(atlas, n, maps, model_name(session.manifest.get("object")))


def model_name(obj: object) -> str:
    """The manifest's ``object.name`` as the model's name on one line (OBJ ``o``, PLY ``comment``, glTF names),
    else ``object``: control characters and line breaks become ``_`` (a name ``"cup\\nend_header"`` ended the
    PLY header there, and a newline in an OBJ's ``o`` line made its rest a statement)."""
    name = str(obj.get("name", "")) if isinstance(obj, dict) else ""
    name = "".join("_" if unicodedata.category(ch) in ("Cc", "Zl", "Zp") else ch for ch in name).strip()
    return name or "object"


def file_stem(obj: object) -> str:
    """A file name offered for the export of the manifest's ``object``: :func:`model_name` with path separators
    made ``_`` and at most 100 characters, ``model`` when it has no name."""
    name = model_name(obj).replace("/", "_").replace("\\", "_")[:100].strip()
    return "model" if name in ("object", "", ".", "..") else name


def check_output(path: str | Path, suffix: str, *, create: bool = True) -> Path:
    """The output path, its folder created (with ``create``; else only checked: the export that
    ``refuse_session_files`` then refused left the folder, ``results/new/``, and the next estimate refused the
    results folder for it); :class:`InvalidInput` if it cannot be written."""
    import os
    p = Path(path)
    if p.suffix.lower() != suffix:
        raise InvalidInput(f"{str(p)!r}: the output file must end in {suffix}", param="out")
    problem = parent_problem(p)
    if problem:
        raise InvalidInput(f"{p}: {problem}", param="out")
    try:
        if create:
            p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InvalidInput(f"{p}: cannot create the output folder {p.parent} ({e.strerror})", param="out") from None
    if p.is_dir():
        raise InvalidInput(f"{p}: is a folder, not a file", param="out")
    up = next(q for q in [p.parent, *p.parent.parents] if q.is_dir())
    if not os.access(up, os.W_OK):
        raise InvalidInput(f"{p}: the output folder {up} is not writable", param="out")
    return p

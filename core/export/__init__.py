"""Export of the virtualized object: textured meshes (OBJ, PLY, glTF) and parameter maps.

- :mod:`core.export.texture`: the cylindrical atlas (UVs, seam vertices).
- :mod:`core.export.maps`: parameter maps as EXR, TIFF and PNG textures.
- :mod:`core.export.obj`, :mod:`core.export.ply`, :mod:`core.export.gltf`: the
  three mesh formats.

See ``docs/relighting_export.md`` for the layout of every file written.
"""

from core.export.gltf import write_glb
from core.export.job import FORMATS, check_names, export_files, export_job, export_target, write_staged
from core.export.maps import ExportMaps, write_maps
from core.export.model import ExportModel, build_model, check_output, file_stem
from core.export.obj import write_obj
from core.export.ply import write_ply

__all__ = ["FORMATS", "ExportMaps", "ExportModel", "build_model", "check_names", "check_output", "export_files",
           "export_job", "export_target", "file_stem", "write_glb", "write_maps", "write_obj", "write_ply",
           "write_staged"]

"""Export of the virtualized object: textured meshes (OBJ, PLY, glTF) and parameter maps.

- :mod:`core.export.texture`: the cylindrical atlas (UVs, seam vertices), hole
  filling and the mask, sRGB encoding.
- :mod:`core.export.maps`: parameter maps as EXR, TIFF and PNG textures.
- :mod:`core.export.obj`, :mod:`core.export.ply`, :mod:`core.export.gltf`: the
  three mesh formats.

See ``docs/relighting_export.md`` for the layout of every file written.
"""

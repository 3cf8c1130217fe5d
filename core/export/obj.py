"""Wavefront OBJ + MTL with texture images.

``NAME.obj`` holds ``v`` (mm), ``vt`` (OBJ convention, v up), ``vn`` and
``f v/vt/vn`` with one texture coordinate and one normal per vertex (seam
vertices duplicated, see :mod:`core.export.texture`).  ``NAME.mtl`` names the
albedo as ``map_Kd`` (8-bit sRGB PNG), the specular map as ``map_Ks`` and the
roughness as ``map_Pr`` (the PBR extension of MTL); the 16-bit albedo, the
mask and the EXR/TIFF originals are written beside them
(:func:`core.export.maps.write_maps`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.export.maps import KS_PNG_FULL_SCALE, SIGMA_PNG_FULL_SCALE, write_maps
from core.export.model import ExportModel, check_output
from core.session import atomic


def _block(prefix: str, a: np.ndarray, fmt: str) -> str:
    rows = np.char.mod(fmt, a) if a.size else np.zeros((0, a.shape[1]), str)
    return "".join(f"{prefix} {' '.join(r)}\n" for r in rows)


def write_obj(model: ExportModel, path: str | Path) -> list[Path]:
    """Write ``path`` (.obj), its .mtl and the texture images beside it.

    Returns
    -------
    Every file written.
    """
    path = check_output(path, ".obj")
    stem = path.stem
    files = write_maps(model.maps, path.parent, stem)
    a = model.atlas
    mtl = path.with_suffix(".mtl")
    mat = f"{model.name}_material".replace(" ", "_")
    atomic.write_bytes(mtl, (
        f"# ReflectScan material: diffuse albedo, Torrance-Sparrow Ks and sigma (see docs/relighting_export.md)\n"
        f"# {files['specular_png'].name}: Ks / {KS_PNG_FULL_SCALE:g}, linear; {files['roughness_png'].name}: "
        f"sigma / {SIGMA_PNG_FULL_SCALE:g} rad, linear; full values in the .exr / .tif maps\n"
        f"newmtl {mat}\nKa 0 0 0\nKd 1 1 1\nKs 1 1 1\nNs 10\nillum 2\n"
        f"map_Kd {files['albedo_png'].name}\nmap_Ks {files['specular_png'].name}\n"
        f"map_Pr {files['roughness_png'].name}\n").encode("utf-8", "surrogateescape"))
    f = a.faces + 1
    idx = np.repeat(f, 3, axis=1).reshape(-1, 9)
    body = (f"# ReflectScan range mesh: {a.positions.shape[0]} vertices (mm), {f.shape[0]} triangles\n"
            f"mtllib {mtl.name}\no {model.name}\n"
            + _block("v", a.positions, "%.5f") + _block("vt", a.uv_obj(), "%.7f")
            + _block("vn", model.normals, "%.6f") + f"usemtl {mat}\n"
            + "".join(f"f {r[0]}/{r[1]}/{r[2]} {r[3]}/{r[4]}/{r[5]} {r[6]}/{r[7]}/{r[8]}\n" for r in idx))
    atomic.write_bytes(path, body.encode("utf-8", "surrogateescape"))   # a name's bytes as the locale left them
    return [path, mtl, *files.values()]

"""Binary little-endian PLY with per-vertex reflectance.

One vertex per range pixel that belongs to a quad (no seam duplicates); the vertex properties
(:data:`VERTEX_DTYPE`: position mm, normal, s t, 8-bit sRGB colour, linear albedo, Ks, sigma
radians, estimate mask, range pixel row and column) and their order are listed in
docs/relighting_export.md, "Export"; faces are ``property list uchar int vertex_indices``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.export.model import ExportModel, check_output
from core.session import atomic, srgb_encode, to_uint8

VERTEX_DTYPE = np.dtype([
    ("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4"),
    ("s", "<f4"), ("t", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
    ("albedo_r", "<f4"), ("albedo_g", "<f4"), ("albedo_b", "<f4"),
    ("ks_r", "<f4"), ("ks_g", "<f4"), ("ks_b", "<f4"), ("sigma", "<f4"), ("estimate", "u1"),
    ("row", "<i4"), ("column", "<i4")])
_PLY_TYPES = {"<f4": "float", "u1": "uchar", "|u1": "uchar", "<i4": "int"}


def write_ply(model: ExportModel, path: str | Path) -> list[Path]:
    """Write ``path`` (.ply); returns ``[path]``."""
    path = check_output(path, ".ply")
    a = model.atlas
    n = a.n_original
    src = np.searchsorted(a.pixel[:n], a.pixel)          # seam duplicate -> its original vertex
    faces = src[a.faces]
    h, w = model.maps.albedo.shape[:2]
    v = np.zeros(n, VERTEX_DTYPE)
    pos, nrm, uv = a.positions[:n], model.normals[:n], a.uv_obj()[:n]
    for i, c in enumerate("xyz"):
        v[c] = pos[:, i]
        v["n" + c] = nrm[:, i]
    v["s"], v["t"] = uv[:, 0], uv[:, 1]
    alb = model.vertex_values(model.maps.albedo)[:n]
    srgb = to_uint8(srgb_encode(alb))
    ks = model.vertex_values(model.maps.specular)[:n]
    for i, c in enumerate("rgb"):
        v[f"albedo_{c}"] = alb[:, i]
        v[f"ks_{c}"] = ks[:, i]
    v["red"], v["green"], v["blue"] = srgb[:, 0], srgb[:, 1], srgb[:, 2]
    v["sigma"] = model.vertex_values(model.maps.roughness)[:n, 0]
    v["estimate"] = model.vertex_values(model.maps.mask)[:n, 0]
    v["row"], v["column"] = np.divmod(a.pixel[:n], w)
    fdt = np.dtype([("n", "u1"), ("i", "<i4", (3,))])
    f = np.zeros(faces.shape[0], fdt)
    f["n"] = 3
    f["i"] = faces
    props = "".join(f"property {_PLY_TYPES[VERTEX_DTYPE[k].str]} {k}\n" for k in VERTEX_DTYPE.names or ())
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"comment ReflectScan export of {model.name}: range mesh in mm, {h}x{w} cylindrical maps\n"
              "comment albedo_* linear diffuse albedo; ks_* Torrance-Sparrow Ks; sigma roughness in radians\n"
              "comment estimate 255 = estimated, 128 = filled from the nearest estimate\n"
              f"element vertex {n}\n{props}element face {faces.shape[0]}\n"
              "property list uchar int vertex_indices\nend_header\n")
    atomic.write_bytes(path, header.encode("ascii") + v.tobytes() + f.tobytes())
    return [path]

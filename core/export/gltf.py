"""Binary glTF 2.0 (.glb) of the reflectance model, written with json and struct.

One mesh, one primitive: ``POSITION`` in metres (the session's mm / 1000), ``NORMAL``,
``TEXCOORD_0`` (v down from the image's top) and uint32 indices; no node transform, Y up in
both frames.  The material approximates the Torrance-Sparrow maps: ``baseColorTexture`` albedo
(sRGB); ``metallicFactor`` 0 and roughness ``sqrt(sigma / sqrt(2))`` in the G channel;
``KHR_materials_specular`` with ``F0 ~ 2 pi sigma^2 Ks`` clipped to 1 (texture ``F0 / F0_max``,
factor ``F0_max / 0.04``); single-sided, each scanned side facing where it was seen (a sheet's
two sides are two coincident surfaces).  docs/relighting_export.md, "glTF mapping".
"""

from __future__ import annotations

import json
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from core.export.model import ExportModel, check_output
from core.session import atomic, images, srgb_encode, to_uint8

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
#: glTF's dielectric F0 for ior 1.5
F0_DIELECTRIC = 0.04
REPEAT, CLAMP, LINEAR = 10497, 33071, 9729


def gltf_roughness(sigma: np.ndarray) -> np.ndarray:
    """glTF perceptual roughness from the Torrance-Sparrow sigma (radians), in [0, 1]."""
    return np.clip(np.sqrt(np.maximum(np.asarray(sigma, float), 0.0) / np.sqrt(2.0)), 0.0, 1.0)


def specular_f0(ks: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Approximate F0 of the lobe: ``2 pi sigma^2 Ks``, clipped to [0, 1] (shape of ``ks``)."""
    s = np.asarray(sigma, float)
    return np.clip(2.0 * np.pi * np.square(s)[..., None] * np.asarray(ks, float), 0.0, 1.0)


def _png_bytes(image: np.ndarray, folder: Path) -> bytes:
    """``image`` encoded as PNG, through a file in ``folder`` (the export's own: the system's temporary folder
    may be missing, full or of a name OpenImageIO cannot open, and an error would name a file of it)."""
    with tempfile.TemporaryDirectory(prefix=".tmp-png-", dir=folder) as d:
        p = Path(d) / "t.png"
        images.write_png(p, image)
        return p.read_bytes()


class _Buffer:
    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []

    def add(self, blob: bytes, target: int | None = None) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(blob)}
        if target is not None:
            view["target"] = target
        self.data.extend(blob)
        self.views.append(view)
        return len(self.views) - 1


def write_glb(model: ExportModel, path: str | Path) -> list[Path]:
    """Write ``path`` (.glb); returns ``[path]``."""
    path = check_output(path, ".glb")
    a = model.atlas
    m = model.maps
    buf = _Buffer()
    pos = (a.positions / 1000.0).astype("<f4")
    nrm = model.normals.astype("<f4")
    uv = a.uv.astype("<f4")
    idx = a.faces.astype("<u4").ravel()
    accessors = []
    for arr, typ in ((pos, "VEC3"), (nrm, "VEC3"), (uv, "VEC2")):
        acc = {"bufferView": buf.add(arr.tobytes(), 34962), "componentType": 5126, "count": int(arr.shape[0]),
               "type": typ}
        if typ == "VEC3" and arr is pos:
            acc["min"], acc["max"] = pos.min(0).tolist(), pos.max(0).tolist()
        accessors.append(acc)
    accessors.append({"bufferView": buf.add(idx.tobytes(), 34963), "componentType": 5125,
                      "count": int(idx.shape[0]), "type": "SCALAR"})
    rough = to_uint8(gltf_roughness(m.roughness))
    mr = np.stack([np.full_like(rough, 255), rough, np.zeros_like(rough)], axis=-1)
    f0 = specular_f0(m.specular, m.roughness)
    f0_max = float(max(f0.max(), 1e-6))
    pngs = [_png_bytes(img, path.parent) for img in (m.albedo_srgb8(), mr, to_uint8(srgb_encode(f0 / f0_max)))]
    gl_images = [{"bufferView": buf.add(b), "mimeType": "image/png"} for b in pngs]
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "ReflectScan"},
        "extensionsUsed": ["KHR_materials_specular"],
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": model.name}],
        "meshes": [{"name": model.name, "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3, "material": 0}]}],
        "materials": [{
            "name": f"{model.name}_material", "doubleSided": False,
            "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0,
                                     "roughnessFactor": 1.0, "metallicRoughnessTexture": {"index": 1}},
            "extensions": {"KHR_materials_specular": {
                "specularFactor": 1.0, "specularColorFactor": [f0_max / F0_DIELECTRIC] * 3,
                "specularColorTexture": {"index": 2}}},
            "extras": {"reflectscan": {"roughness": "sqrt(sigma / sqrt(2))", "f0": "2 pi sigma^2 Ks",
                                       "f0_max": f0_max, "units": "positions in metres (session mm / 1000)"}}}],
        "samplers": [{"magFilter": LINEAR, "minFilter": LINEAR, "wrapS": REPEAT, "wrapT": CLAMP}],
        "textures": [{"sampler": 0, "source": i} for i in range(3)],
        "images": gl_images,
        "accessors": accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": len(buf.data)}],
    }
    while len(buf.data) % 4:
        buf.data.append(0)
    doc["buffers"][0]["byteLength"] = len(buf.data)
    js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(buf.data)
    blob = (struct.pack("<III", GLB_MAGIC, 2, total) + struct.pack("<II", len(js), CHUNK_JSON) + js
            + struct.pack("<II", len(buf.data), CHUNK_BIN) + bytes(buf.data))
    atomic.write_bytes(path, blob)
    return [path]

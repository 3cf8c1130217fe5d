"""User mesh files (OBJ, PLY, STL) as sample objects, read with trimesh."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import InvalidInput
from core.session.atomic import path_kind
from core.sim.sample import SampleObject, boundary_edges


def read_mesh_object(path: Path, *, albedo, ks, sigma: float):
    """Read a mesh file as a :class:`core.sim.objects.SampleObject` (units: mm).

    Material: per-vertex colours (sRGB, converted to linear) as albedo when
    present; else a UV texture image when present; else the uniform ``albedo``.
    ``ks`` and ``sigma`` are uniform.  An open mesh (an edge used by one
    triangle only: panels, a folded sheet) is a sheet of zero thickness seen
    from both sides (``SampleObject.sheet``), its winding made consistent; a
    closed one is wound consistently with its normals outward (a triangle
    exported the wrong way round would render black).
    """
    import trimesh


    textured = _check_references(path)
    try:
        mesh = trimesh.load(str(path), force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds
        raise InvalidInput(f"{path}: cannot read mesh ({e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidInput(f"{path}: holds no triangles")
    sheet = _repair_winding(mesh)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    v = v - (lo + hi) / 2.0
    f = np.asarray(mesh.faces, dtype=np.int64)
    vn = np.asarray(mesh.vertex_normals, dtype=np.float64)
    ks_a = np.asarray(ks, float)
    vertex_albedo = None
    uv_tex = None
    vis: Any = mesh.visual                # ColorVisuals or TextureVisuals, told apart by kind
    if getattr(vis, "kind", None) == "vertex":
        vertex_albedo = _srgb_to_linear(np.asarray(vis.vertex_colors)[:, :3] / 255.0)
    elif textured:
        uv_tex = _uv_texture(vis, path)

    def material(points: np.ndarray, faces: np.ndarray):
        n = len(points)
        if vertex_albedo is None and uv_tex is None:
            alb = np.tile(np.asarray(albedo, float), (n, 1))
        else:
            tri = v[f[faces]]
            w = _barycentric(points, tri)
            if vertex_albedo is not None:
                alb = np.einsum("nk,nkc->nc", w, vertex_albedo[f[faces]])
            else:
                assert uv_tex is not None           # the test above
                uv, image = uv_tex
                st = np.einsum("nk,nkc->nc", w, uv[f[faces]])
                h, wd = image.shape[:2]
                col = np.clip((st[:, 0] % 1.0) * wd, 0, wd - 1).astype(int)
                row = np.clip((1 - st[:, 1] % 1.0) * h, 0, h - 1).astype(int)
                alb = image[row, col]
        return alb, np.tile(ks_a, (n, 1)), np.full(n, float(sigma))

    return SampleObject(path.stem, v, f, vn, material, source=str(path), sheet=sheet)


def _uv_texture(vis: Any, path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(UV (N, 2), linear RGB image) of a textured trimesh visual, else None; InvalidInput naming ``path`` for
    texture coordinates that are not finite (``vt nan 1`` was an IndexError traceback when sampled)."""
    if getattr(vis, "kind", None) != "texture" or getattr(vis, "uv", None) is None:
        return None
    img = getattr(getattr(vis, "material", None), "image", None)
    if img is None:
        return None
    uv = np.asarray(vis.uv, float)
    if not np.isfinite(uv).all():
        raise InvalidInput(f"{path}: holds texture coordinates (vt) that are not finite numbers")
    return uv, _srgb_to_linear(np.asarray(img.convert("RGB"), float) / 255.0)


def _check_references(path: Path) -> bool:
    """The texture files a mesh file names must exist and read; returns whether its texture image is to be used.

    trimesh went on without them: an OBJ's missing .mtl gave its 2 x 2 placeholder image as the albedo (0.127
    everywhere), a missing or unreadable ``map_Kd`` the uniform albedo, and a PLY's missing ``TextureFile``
    the placeholder again, its traceback logged on stderr and exit 0, with no word of it.  A texture image is
    used when the file names one (with texture coordinates and none named, trimesh's placeholder gave 0.127).
    """
    suffix = path.suffix.lower()
    if suffix == ".ply":
        return _check_ply_texture(path)
    return _check_obj_references(path) if suffix == ".obj" else False


def _check_ply_texture(path: Path) -> bool:
    """A PLY's ``comment TextureFile NAME`` (the last, as trimesh reads it) must be a readable image."""
    with open(path, "rb") as f:
        head = f.read(1 << 20)
    head = head[:head.find(b"end_header")] if b"end_header" in head else head
    names = [ln[ln.lower().index("texturefile") + 11:].strip()
             for ln in head.decode("utf-8", "replace").splitlines() if "texturefile" in ln.lower()]
    if not names:
        return False
    _check_texture_image(path, names[-1])
    return True


def _check_obj_references(path: Path) -> bool:
    """An OBJ's material libraries (``mtllib``) and their texture images (``map_Kd``) must exist and read;
    returns whether one names a texture image."""
    textured = False
    text = _lines(path)
    for line in re.findall(r"^[ \t]*mtllib[ \t]+(.+?)[ \t]*$", text, re.M):
        names = [line] if os.path.lexists(path.parent / line) else line.split()
        for name in names:
            mtl = path.parent / name
            if not mtl.exists():
                raise InvalidInput(f"{path}: its material library {name!r} is missing ({mtl}); put it beside "
                                   f"the OBJ, or remove the mtllib line for a uniform albedo")
            if not mtl.is_file():
                raise InvalidInput(f"{path}: its material library {name!r} is {path_kind(mtl)}, not a file")
            maps = re.findall(r"^[ \t]*map_Kd[ \t]+(?:.*[ \t])?(\S+)[ \t]*$", _lines(mtl), re.M)
            for image in maps:
                _check_texture_image(mtl, image)
                textured = True
    return textured


def _lines(path: Path) -> str:
    """The text of an OBJ or MTL, its Windows (CR LF) and old Mac (CR) line ends made LF: another lab's
    ``map_Kd red.png`` ended in CR LF matched no line, and the texture was left out (the uniform albedo, exit 0).
    InvalidInput naming ``path`` when it starts with a byte order mark: the mesh reader lost its first line (an
    OBJ's ``mtllib``: the uniform albedo; an MTL's ``newmtl``: the 2 x 2 placeholder image, 0.127)."""
    text = path.read_bytes().decode("utf-8", "replace")
    if text.startswith("\ufeff"):
        first = text[1:].splitlines()[0] if text[1:] else ""
        raise InvalidInput(f"{path}: starts with a byte order mark (U+FEFF), and the mesh reader would lose its "
                           f"first line ({first[:40]!r}); save it as UTF-8 without one")
    return text.replace("\r\n", "\n").replace("\r", "\n")


#: most pixels of a mesh's texture image (PIL's own decompression-bomb limit): it is read as float64 RGB,
#: 24 bytes a pixel, so 89 million pixels already take 2 GB
MAX_TEXTURE_PIXELS = 89_478_485


def _check_texture_image(mtl: Path, image: str) -> None:
    """InvalidInput naming ``mtl`` (an OBJ's .mtl, a PLY) and its texture ``image`` unless that is a readable
    image of at most :data:`MAX_TEXTURE_PIXELS`: a FIFO there blocked PIL's open for ever, and a small PNG declaring
    20000 x 20000 pixels raised PIL's DecompressionBombError, a traceback."""
    import warnings

    from PIL import Image
    p = mtl.parent / image
    if p.exists() and not p.is_file():
        raise InvalidInput(f"{mtl}: its texture image {image!r} is {path_kind(p)}, not a file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(p) as im:
                if im.width * im.height > MAX_TEXTURE_PIXELS:
                    raise Image.DecompressionBombError(f"{im.width} x {im.height}")
                im.load()
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise InvalidInput(f"{mtl}: its texture image {image!r} has more than {MAX_TEXTURE_PIXELS} pixels "
                           f"(too large to read as a texture; scale it down)") from None
    except (OSError, ValueError) as e:
        raise InvalidInput(f"{mtl}: its texture image {image!r} cannot be read "
                           f"({getattr(e, 'strerror', None) or e})") from None


def _repair_winding(mesh: Any) -> bool:
    """Make a trimesh's winding consistent in place; return whether it is open (a sheet).

    An open mesh only gets one winding (it has no inside); a closed one also gets each body's
    normals outward (a triangle exported the wrong way round would render black).
    """
    import trimesh
    sheet = boundary_edges(np.asarray(mesh.faces)) > 0
    if sheet:
        trimesh.repair.fix_winding(mesh)
    else:
        trimesh.repair.fix_normals(mesh, multibody=True)
    return bool(sheet)


def _barycentric(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    den = np.where(den == 0, 1.0, den)
    wv = (d11 * d20 - d01 * d21) / den
    ww = (d00 * d21 - d01 * d20) / den
    return np.stack([1 - wv - ww, wv, ww], axis=1)


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)

"""Parameter maps for export: filled float maps (EXR, TIFF) and PNG textures.

:class:`ExportMaps` gathers a results folder's maps with every missing pixel
filled from the nearest estimated one (:func:`core.session.pixels.fill_nearest`)
and the mask of what was filled; :func:`write_maps` writes them beside a mesh.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import InvalidInput
from core.session import Session, estimate_mask, fill_nearest, images, known_pixels, srgb_encode, to_uint8, to_uint16
from core.session.provenance import require_inputs
from core.session.results import absent_map, read_together
from core.textlist import names

#: roughness (radians) that maps to 1.0 in the 8-bit roughness texture
SIGMA_PNG_FULL_SCALE = 1.0
#: Ks that maps to 1.0 in the 8-bit specular texture (larger values clip; the EXR keeps them)
KS_PNG_FULL_SCALE = 1.0


@dataclass
class ExportMaps:
    """Filled maps of one results folder.

    Attributes
    ----------
    albedo, specular : (H, W, 3) float32, finite everywhere.
    roughness : (H, W) float32 radians, finite everywhere.
    mask : (H, W) uint8, see :func:`core.session.pixels.estimate_mask`.
    valid : (H, W) bool surface pixels.
    """

    albedo: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    mask: np.ndarray
    valid: np.ndarray

    @classmethod
    def from_session(cls, session: Session, results: str = "results") -> ExportMaps:
        """Read and fill the maps of ``results``; missing specular maps become Ks = 0.

        Raises
        ------
        InvalidInput when the folder has no albedo map; ResultsMismatch when the maps are of other geometry
        (:func:`core.session.provenance.require_inputs`).
        """
        require_inputs(session, results)
        maps = read_together(session.maps(results))        # all three now, from one and the same folder
        if maps.albedo is None:
            raise InvalidInput(f"{maps.folder}: {absent_map(maps.folder)} (run the estimation first, or name another "
                               f"results folder: "
                               f"one of {names(session.result_folders())})")
        valid = session.valid
        k_alb = known_pixels(maps.albedo, valid)
        alb = fill_nearest(maps.albedo, k_alb, what=f"albedo map {maps.folder / 'albedo.exr'}")
        if maps.specular is not None and maps.roughness is not None:
            k_sp = known_pixels(maps.specular, valid) & known_pixels(maps.roughness, valid)
            if k_sp.any():
                ks = fill_nearest(maps.specular, k_sp)
                sig = fill_nearest(maps.roughness, k_sp)
            else:
                ks, sig = np.zeros_like(alb), np.full(valid.shape, 0.2, np.float32)
        else:
            k_sp = np.zeros_like(valid)
            ks, sig = np.zeros_like(alb), np.full(valid.shape, 0.2, np.float32)
        return cls(alb, ks, sig, estimate_mask(valid, k_alb, k_sp), valid)

    def albedo_srgb8(self) -> np.ndarray:
        return to_uint8(srgb_encode(self.albedo))

    def albedo_srgb16(self) -> np.ndarray:
        return to_uint16(srgb_encode(self.albedo))

    def specular8(self) -> np.ndarray:
        """Ks / :data:`KS_PNG_FULL_SCALE`, linear, 8-bit."""
        return to_uint8(self.specular / KS_PNG_FULL_SCALE)

    def roughness8(self) -> np.ndarray:
        """sigma / :data:`SIGMA_PNG_FULL_SCALE`, linear, 8-bit, one channel."""
        return to_uint8(self.roughness / SIGMA_PNG_FULL_SCALE)[..., None]


def write_tiff(path: str | Path, image: np.ndarray) -> None:
    """A float32 TIFF (any channel count) written atomically with OpenImageIO."""
    images.write_float(path, image)


#: the files :func:`write_maps` writes, ``STEM_<name>``
MAP_FILES = ("albedo.png", "albedo16.png", "specular.png", "roughness.png", "mask.png", "albedo.exr", "albedo.tif",
             "specular.exr", "specular.tif", "roughness.exr", "roughness.tif")


def map_files(folder: str | Path, stem: str) -> list[Path]:
    """Every file :func:`write_maps` writes for ``stem`` in ``folder`` (written or not)."""
    return [Path(folder) / f"{stem}_{name}" for name in MAP_FILES]


def write_maps(maps: ExportMaps, folder: str | Path, stem: str) -> dict[str, Path]:
    """Write every map beside a mesh: ``STEM_<map>.{png,exr,tif}`` and ``STEM_mask.png``.

    Returns
    -------
    {key: path} for ``albedo_png``, ``albedo16_png``, ``specular_png``,
    ``roughness_png``, ``mask_png`` and ``<map>_exr``, ``<map>_tif``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}

    def p(name: str) -> Path:
        return folder / f"{stem}_{name}"

    out["albedo_png"] = p("albedo.png")
    images.write_png(out["albedo_png"], maps.albedo_srgb8())
    out["albedo16_png"] = p("albedo16.png")
    images.write_png16(out["albedo16_png"], maps.albedo_srgb16())
    out["specular_png"] = p("specular.png")
    images.write_png(out["specular_png"], maps.specular8())
    out["roughness_png"] = p("roughness.png")
    images.write_png(out["roughness_png"], maps.roughness8())
    out["mask_png"] = p("mask.png")
    images.write_png(out["mask_png"], maps.mask)
    for key, arr, ch in (("albedo", maps.albedo, ("R", "G", "B")), ("specular", maps.specular, ("R", "G", "B")),
                         ("roughness", maps.roughness, ("Y",))):
        out[f"{key}_exr"] = p(f"{key}.exr")
        images.write_exr(out[f"{key}_exr"], arr, ch)
        out[f"{key}_tif"] = p(f"{key}.tif")
        write_tiff(out[f"{key}_tif"], arr)
    return out

"""Per-vertex colours for an interactive 3-D view: captured textures and the relit model.

A view draws the range mesh (:class:`core.scene.RangeMesh`, one vertex per valid range pixel)
with one sRGB colour per vertex; this module computes those colours, ``(V, 3)`` uint8
``to_uint8(srgb_encode(exposure * linear))``, so a view only hands them to its renderer.
:func:`texture_colours` (one light's captured texture), :class:`LiveRelight` (the relit model
under a moving light: direct term with cast shadows at every move, interreflection solved
apart, e.g. once the light is released, and kept), :func:`light_from_view` (the paper's Fig. 12
light and eye), :func:`method_folders` (which results folder holds which method).
docs/gui.md, "Relight and export".
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from core.errors import InvalidSession
from core.progress import Progress, run
from core.relight.camera import FIG12_LIGHT_MM, object_centre, view_camera
from core.relight.relighter import Relighter, _unit
from core.scene import RangeMesh, SessionGeometry, direct_radiance, session_geometry
from core.session import Session, read_summary, srgb_encode, to_uint8

#: share of the object's vertices left below full white by :func:`exposure_for`, percent
EXPOSURE_PERCENTILE = 99.5


def exposure_for(values: np.ndarray) -> float:
    """Scale that maps the 99.5th percentile of the per-vertex maximum channel to 1 (1.0 if all dark).

    ``values`` : (V, 3) float linear values; NaN ignored.
    """
    v = np.asarray(values, dtype=np.float64)
    m = np.nanmax(v, axis=1) if v.size else np.zeros(0)
    m = m[np.isfinite(m)]
    top = float(np.percentile(m, EXPOSURE_PERCENTILE)) if m.size else 0.0
    return 1.0 / top if top > 0 else 1.0


#: bins of [0, 1] of the lookup table of :func:`srgb8`
_SRGB_BINS = 1 << 16


def _srgb_table() -> tuple[np.ndarray, np.ndarray]:
    """The 8-bit sRGB code at the lower edge of each bin, and whether the code steps inside the bin."""
    edges = np.arange(_SRGB_BINS + 1) / _SRGB_BINS
    code = to_uint8(srgb_encode(edges))
    return code[:-1], code[:-1] != code[1:]


_SRGB_CODE, _SRGB_STEP = _srgb_table()


def srgb8(values: np.ndarray, exposure: float) -> np.ndarray:
    """(V, 3) uint8 sRGB of linear ``values`` scaled by ``exposure`` (NaN -> 0).

    Equal to ``to_uint8(srgb_encode(x))``: a lookup table, with the exact
    formula only for the few values in a bin where the code steps (no power
    function per value).
    """
    x = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64) * exposure), 0.0, 1.0)
    i = np.minimum((x * _SRGB_BINS).astype(np.int64), _SRGB_BINS - 1)
    out = _SRGB_CODE[i]
    step = _SRGB_STEP[i]
    if step.any():
        out[step] = to_uint8(srgb_encode(x[step]))
    return out


def texture_colours(session: Session, light: int, mesh: RangeMesh,
                    exposure: float | None = None) -> tuple[np.ndarray, float]:
    """The captured texture of candidate ``light`` at the mesh's vertices.

    Returns
    -------
    colours : (V, 3) uint8 sRGB.
    exposure : the scale used (default :func:`exposure_for` of the texture's vertices).
    """
    tex = session.texture(light)
    vals = tex.reshape(-1, 3)[mesh.pixel_of_vertex].astype(np.float64)
    k = exposure_for(vals) if exposure is None else float(exposure)
    return srgb8(vals, k), k


def texture_job(session: Session, light: int) -> Generator[Progress, None, int]:
    """Job: read the captured texture of candidate ``light`` into the session's cache (returns the light).

    The first read of a texture is the slow part of showing it (an EXR from disk, validated against
    the range); :func:`texture_colours` then takes it from the cache.
    """
    yield Progress("texture", 0, 1)
    session.texture(light)
    yield Progress("texture", 1, 1)
    return int(light)


def light_from_view(relighter: Relighter, view: str | float = "front",
                    light_mm=FIG12_LIGHT_MM) -> tuple[np.ndarray, np.ndarray]:
    """World-frame light and eye (both (3,) mm) of :func:`core.relight.view_camera` for ``view``.

    ``light_mm`` is relative to the object centre in the viewer's frame (the paper: (0, 0, 200)).
    """
    cam, light = view_camera(relighter, view, light_mm, size=(512, 512))
    return np.asarray(light, float), np.asarray(cam.eye, float)


def relative_light(relighter: Relighter, light_mm) -> np.ndarray:
    """(3,) world-frame mm of a light given relative to the object centre (world axes)."""
    return object_centre(relighter) + np.asarray(light_mm, dtype=np.float64)


@dataclass
class Shading:
    """One frame of the relit model: linear values (V, 3) float64 and colours (V, 3) uint8."""

    values: np.ndarray
    colours: np.ndarray
    with_indirect: bool


class LiveRelight:
    """The relit model for an interactive view.

    The direct term (Torrance-Sparrow, cast shadows) is evaluated at every
    :meth:`frame`; the interreflection term ``rho / pi * G`` is added only
    when :meth:`solve_indirect` was run for that same light (it is slow:
    a radiosity solve), so a view may call it in a worker once the light
    stops moving.

    Parameters
    ----------
    relighter : the object's vertices and maps.
    exposure : colour scale; default from the paper's light in the front view
        (direct term), fixed afterwards so that moving the light changes the brightness.
    """

    def __init__(self, relighter: Relighter, exposure: float | None = None):
        self.relighter = relighter
        if exposure is None:
            light, eye = light_from_view(relighter)
            exposure = exposure_for(relighter.shade(light, eye, interreflection=False))
        self.exposure = float(exposure)
        self._indirect: tuple[tuple[float, ...], bool, np.ndarray] | None = None
        self._eye: tuple[tuple[float, ...], np.ndarray] | None = None

    def _view_vectors(self, eye_mm: np.ndarray) -> np.ndarray:
        """(V, 3) unit vectors to the eye, kept while the eye stays (the light moves, the viewer does not)."""
        eye = tuple(np.asarray(eye_mm, dtype=np.float64).reshape(3).tolist())
        if self._eye is None or self._eye[0] != eye:
            self._eye = (eye, _unit(np.asarray(eye) - self.relighter.x)[0])
        return self._eye[1]

    def direct(self, light_mm: np.ndarray, eye_mm: np.ndarray, *, shadows: bool = True) -> np.ndarray:
        """(V, 3) float64 direct term (0 where shadowed or facing away from the light or the eye)."""
        r = self.relighter
        lv, d = r.light_vectors(light_mm)
        out = direct_radiance(r.n, self._view_vectors(eye_mm), lv, d, r.rho, r.ks, r.sigma, r.intensity)
        if shadows:
            out *= r.visible(light_mm)[:, None]
        return out

    def solve_indirect(self, light_mm: np.ndarray, *, shadows: bool = True) -> np.ndarray:
        """(V, 3) G for this light (kept for :meth:`frame`), see :meth:`core.relight.Relighter.indirect`."""
        light, sh, g = run(self.indirect_job(light_mm, shadows=shadows))
        self.set_indirect(light, sh, g)
        return g

    def indirect_job(self, light_mm: np.ndarray, *, shadows: bool = True
                     ) -> Generator[Progress, None, tuple[np.ndarray, bool, np.ndarray]]:
        """Job: solve G for this light without keeping it; returns (light, shadows, G) for :meth:`set_indirect`."""
        light = np.asarray(light_mm, dtype=np.float64).copy()
        yield Progress("interreflection", 0, 1)
        r = self.relighter
        if shadows:
            vis = r.visible(light)
        else:
            lv, _ = r.light_vectors(light)
            vis = np.einsum("ij,ij->i", r.n, lv) > 0
        g = r.indirect(r.irradiance(light, vis), sides=r.side_irradiance(light, shadows=shadows))
        yield Progress("interreflection", 1, 1)
        return light, shadows, g

    def set_indirect(self, light_mm: np.ndarray, shadows: bool, g: np.ndarray) -> None:
        """Keep a G solved elsewhere (a worker) for ``light_mm``."""
        self._indirect = (tuple(np.asarray(light_mm, float).tolist()), bool(shadows), np.asarray(g))

    def indirect_for(self, light_mm: np.ndarray, shadows: bool) -> np.ndarray | None:
        """The kept G if it was solved for this light and shadow setting, else None."""
        if self._indirect is None:
            return None
        light, sh, g = self._indirect
        return g if sh == shadows and light == tuple(np.asarray(light_mm, float).tolist()) else None

    def frame(self, light_mm: np.ndarray, eye_mm: np.ndarray, *, shadows: bool = True,
              interreflection: bool = False) -> Shading:
        """Values and colours under ``light_mm`` seen from ``eye_mm`` (world mm).

        With ``interreflection`` the kept G is added when it belongs to this
        light (``with_indirect`` tells whether it was); it is never solved here.
        """
        r = self.relighter
        val = self.direct(light_mm, eye_mm, shadows=shadows)
        g = self.indirect_for(light_mm, shadows) if interreflection else None
        if g is not None:
            vv = self._view_vectors(eye_mm)
            facing = np.einsum("ij,ij->i", r.n, vv) > 0
            val = val + np.where(facing[:, None], r.rho / np.pi * g, 0.0)
        return Shading(val, srgb8(val, self.exposure), g is not None)


def method_folders(session: Session) -> dict[str, str]:
    """{results folder: estimation method} of the session's folders with maps.

    The method is ``estimation.json``'s ``method`` ("radiosity", "conventional",
    "refined"), or "" when the folder has no readable estimation.json
    (e.g. ``ground_truth``).
    """
    out: dict[str, str] = {}
    for name in session.result_folders():
        try:
            method = (read_summary(session.root / name) or {}).get("method", "")
        except InvalidSession:          # unreadable: no method to show (the maps themselves are checked on use)
            method = ""
        out[name] = method or ""
    return out


@dataclass
class LiveModel:
    """What a 3-D view draws for a session: the mesh, and the relit model when maps exist.

    Attributes
    ----------
    geometry : the session's geometry (normals, mesh, form factors; reuse it for another results folder).
    mesh : the range mesh (vertices, faces, ``pixel_of_vertex``).
    results : the maps folder of ``live``, or None.
    live : the relit model, or None (no maps in ``results``).
    """

    geometry: SessionGeometry
    mesh: RangeMesh
    results: str | None
    live: LiveRelight | None


def live_model_job(session: Session, results: str | None, geometry: SessionGeometry | None = None
                   ) -> Generator[Progress, None, LiveModel]:
    """Job: the session's mesh and, when ``results`` names a maps folder, its relit model.

    Raises
    ------
    InvalidInput when the range image holds no mesh, or ``results`` has no albedo map.
    """
    yield Progress("relight model", 0, 2)
    geometry = geometry or session_geometry(session)
    mesh = geometry.mesh
    yield Progress("relight model", 1, 2)
    live = None
    if results is not None:
        live = LiveRelight(Relighter.from_session(session, results, geometry=geometry))
    yield Progress("relight model", 2, 2)
    return LiveModel(geometry, mesh, results, live)

"""Mitsuba 3 side of the reference renderer: scene, range scan and textures.

Only Mitsuba casts rays and transports light here: the range points are
``scene.ray_intersect`` of the rig's camera rays, and every texture pixel is
the mean of ``spp`` paths of Mitsuba's ``path`` integrator (max_depth 16,
rr_depth 16) started on that pixel's camera ray, with the point light moved
(``mi.traverse``) to the column's world position before each column.  The
rig geometry (head rotation, camera and light positions) comes from
``core.session.rig.Rig``, the contract's calibration; nothing of core's simulator,
ray casting or shading is used.

Radiometry: Mitsuba's radiance with a ``point`` emitter of radiant intensity
I (scene units mm) is ``(rho / pi) I cos / d^2`` on a diffuse surface, the
contract's texture value.  The glossy object's BSDF is ``contract_ts``
(:class:`ContractBSDF`), the contract's formula in Python.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
LLVM_DEFAULT = ROOT / ".cache" / "libllvm19" / "usr" / "lib" / "x86_64-linux-gnu" / "libLLVM.so.19.1"
VARIANT = "llvm_ad_rgb"
MAX_DEPTH = 16
RR_DEPTH = 16

if "DRJIT_LIBLLVM_PATH" not in os.environ and LLVM_DEFAULT.exists():
    os.environ["DRJIT_LIBLLVM_PATH"] = str(LLVM_DEFAULT)

import drjit as dr  # noqa: E402
import mitsuba as mi  # noqa: E402

mi.set_variant(VARIANT)


class ContractBSDF(mi.BSDF):
    """The contract's reflectance: ``f cos_o = rho/pi cos_o + Ks / cos_r * exp(-theta^2 / (2 sigma^2))``.

    ``wi`` is the view direction V (towards the camera or the previous path
    vertex), ``wo`` the light direction L; ``cos_r = wi.z``, ``theta`` the
    angle between ``wo`` and the mirror of ``wi`` (the same as between V and
    the mirror of L).  Zero where wi or wo is below the surface.  Sampling:
    with probability ``p_glossy`` a direction around the mirror of ``wi``
    (Rayleigh-distributed angle, the lobe's own shape), else cosine-weighted.
    """

    def __init__(self, props: mi.Properties):
        mi.BSDF.__init__(self, props)
        self.rho = mi.Color3f(props.get("rho", mi.ScalarColor3f(0.5)))
        self.ks = mi.Color3f(props.get("ks", mi.ScalarColor3f(0.0)))
        self.sigma = mi.Float(props.get("sigma", 0.1))
        self.p_glossy = float(props.get("p_glossy", 0.3))
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy

    def _theta(self, wi, wo):
        r = mi.Vector3f(-wi.x, -wi.y, wi.z)
        chord = dr.norm(wo - r)
        theta = 2.0 * dr.safe_asin(dr.minimum(chord * 0.5, 1.0))
        return theta, r

    def _eval_pdf(self, si, wo, active):
        wi = si.wi
        cos_r, cos_o = mi.Frame3f.cos_theta(wi), mi.Frame3f.cos_theta(wo)
        ok = active & (cos_r > 0) & (cos_o > 0)
        theta, r = self._theta(wi, wo)
        lobe = dr.exp(-theta * theta / (2.0 * self.sigma * self.sigma))
        value = self.rho * dr.inv_pi * cos_o + self.ks * lobe / dr.maximum(cos_r, 1e-6)
        sin_t = dr.norm(dr.cross(wo, r))
        ratio = dr.select(sin_t > 1e-5, theta / dr.maximum(sin_t, 1e-8), 1.0)   # theta / sin(theta)
        pdf_g = lobe * ratio / (dr.two_pi * self.sigma * self.sigma)
        pdf = (1.0 - self.p_glossy) * cos_o * dr.inv_pi + self.p_glossy * pdf_g
        return dr.select(ok, value, 0.0), dr.select(ok, pdf, 0.0)

    def sample(self, ctx, si, sample1, sample2, active=True):
        wi = si.wi
        _, r = self._theta(wi, wi)
        u = dr.minimum(sample2.x, 1.0 - 1e-7)
        theta = self.sigma * dr.sqrt(-2.0 * dr.log(1.0 - u))
        phi = dr.two_pi * sample2.y
        local = mi.Vector3f(dr.sin(theta) * dr.cos(phi), dr.sin(theta) * dr.sin(phi), dr.cos(theta))
        wo_g = mi.Frame3f(r).to_world(local)
        wo_d = mi.warp.square_to_cosine_hemisphere(sample2)
        use_g = sample1 < self.p_glossy
        wo = dr.select(use_g, wo_g, wo_d)
        value, pdf = self._eval_pdf(si, wo, active)
        bs = mi.BSDFSample3f()
        bs.wo = wo
        bs.pdf = pdf
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(dr.select(use_g, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                              mi.UInt32(+mi.BSDFFlags.DiffuseReflection)))
        bs.sampled_component = dr.select(use_g, mi.UInt32(1), mi.UInt32(0))
        weight = dr.select(pdf > 0, value / dr.maximum(pdf, 1e-20), 0.0)
        return bs, weight

    def eval(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)[0]

    def pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)[1]

    def eval_pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)

    def traverse(self, callback):
        pass

    def to_string(self):
        return "ContractBSDF[]"


mi.register_bsdf("contract_ts", lambda props: ContractBSDF(props))


def _bsdf_dict(part, p_glossy: float = 0.3) -> dict:
    """Mitsuba's ``diffuse`` for matte parts, ``contract_ts`` with a specular term; ``twosided`` for sheets."""
    if any(part.ks):
        bsdf = {"type": "contract_ts", "rho": mi.ScalarColor3f(*part.rho), "ks": mi.ScalarColor3f(*part.ks),
                "sigma": float(part.sigma), "p_glossy": float(p_glossy)}
    else:
        bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(part.rho)}}
    if part.twosided and part.rho_back is not None:       # the first nested BSDF is the front side's
        back = {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(part.rho_back)}}
        return {"type": "twosided", "a_front": bsdf, "b_back": back}
    return {"type": "twosided", "bsdf": bsdf} if part.twosided else bsdf


def _mesh(name: str, part, p_glossy: float = 0.3) -> mi.Mesh:
    """A Mitsuba mesh from a part (vertex normals only when the part has them)."""
    has_n = part.normals is not None
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(_bsdf_dict(part, p_glossy))
    mesh = mi.Mesh(name, len(part.vertices), len(part.faces), has_vertex_normals=has_n, props=props)
    params = mi.traverse(mesh)
    params["vertex_positions"] = dr.ravel(mi.Point3f(*np.asarray(part.vertices, np.float32).T))
    params["faces"] = dr.ravel(mi.Vector3u(*np.asarray(part.faces, np.uint32).T))
    if has_n:
        params["vertex_normals"] = dr.ravel(mi.Normal3f(*np.asarray(part.normals, np.float32).T))
    params.update()
    return mesh


def build_scene(obj, intensity: float, p_glossy: float = 0.3) -> mi.Scene:
    """The object's shapes and one point light (moved per column by :func:`render_texture`).

    ``p_glossy``: probability that ``contract_ts`` samples its specular lobe (the rest cosine).
    """
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": MAX_DEPTH, "rr_depth": RR_DEPTH},
         "light": {"type": "point", "position": [0.0, 0.0, 500.0],
                   "intensity": {"type": "rgb", "value": [float(intensity)] * 3}}}
    for i, part in enumerate(obj.parts):
        d[f"part{i}"] = _mesh(f"part{i}", part, p_glossy)
    return mi.load_dict(d)


def camera_rays(rig, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(W, 3) camera positions and (H, W, 3) unit directions of the range camera's rays.

    Each column's fan aims at the axis: row h at the height ``top - (h + 0.5) (top - bottom) / H``
    of the rig's ``range_rows_mm`` (default 150, -150), row 0 the highest.
    """
    rows = rig.extra.get("range_rows_mm", {"top": 150.0, "bottom": -150.0})
    top, bottom = float(rows["top"]), float(rows["bottom"])
    y = top - (np.arange(height) + 0.5) * (top - bottom) / height
    cam = rig.camera_world()
    target = np.zeros((height, 1, 3))
    target[:, 0, 1] = y
    d = target - cam[None]
    return cam, d / np.linalg.norm(d, axis=-1, keepdims=True)


def range_scan(scene, rig, height: int) -> dict[str, np.ndarray]:
    """First hits of the camera rays by Mitsuba.

    Returns
    -------
    ``points`` (H, W, 3) float64 mm (NaN on a miss), ``normals`` (H, W, 3) unit shading
    normals turned towards the camera, ``valid`` (H, W) bool, ``dirs`` (H, W, 3).
    """
    cam, dirs = camera_rays(rig, height)
    h, w = dirs.shape[:2]
    o = np.broadcast_to(cam[None], dirs.shape).reshape(-1, 3)
    dd = dirs.reshape(-1, 3)
    ray = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(*dd.T.astype(np.float32)))
    si = scene.ray_intersect(ray)
    valid = np.array(si.is_valid()).reshape(h, w)
    p = np.array(si.p).T.reshape(h, w, 3).astype(np.float64)
    n = np.array(si.sh_frame.n).T.reshape(h, w, 3).astype(np.float64)
    flip = np.einsum("hwc,hwc->hw", n, dirs) > 0
    n[flip] *= -1
    p[~valid] = np.nan
    n[~valid] = np.nan
    return {"points": p, "normals": n, "valid": valid, "dirs": dirs}


def render_texture(scene, rig, light: int, scan: dict, spp: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The texture of candidate ``light``: per pixel the mean of ``spp`` path samples.

    Returns
    -------
    value : (H, W, 3) float64 (NaN where invalid).
    stderr : (H, W, 3) float64, standard error of each mean.
    """
    params = mi.traverse(scene)
    integ = scene.integrator()
    sampler = mi.load_dict({"type": "independent"})
    lights = rig.light_world(light)
    cam = rig.camera_world()
    valid, dirs = scan["valid"], scan["dirs"]
    h, w = valid.shape
    value = np.full((h, w, 3), np.nan)
    err = np.full((h, w, 3), np.nan)
    for k in range(w):
        rows = np.nonzero(valid[:, k])[0]
        if len(rows) == 0:
            continue
        params["light.position"] = mi.Point3f(*(float(x) for x in lights[k]))
        params.update()
        n = len(rows) * spp
        d = np.repeat(dirs[rows, k], spp, axis=0).astype(np.float32)
        o = np.broadcast_to(cam[k].astype(np.float32), d.shape)
        sampler.seed(seed * 1_000_003 + light * 4099 + k, n)
        ray = mi.RayDifferential3f(o=mi.Point3f(*o.T), d=mi.Vector3f(*d.T))
        val, _, _ = integ.sample(scene, sampler, ray)
        v = np.array(val, dtype=np.float64).reshape(3, len(rows), spp)
        value[rows, k] = v.mean(-1).T
        err[rows, k] = (v.std(-1, ddof=1) / np.sqrt(spp)).T
    return value, err


def versions() -> dict[str, str]:
    return {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": VARIANT,
            "integrator": f"path (max_depth {MAX_DEPTH}, rr_depth {RR_DEPTH})", "sampler": "independent"}

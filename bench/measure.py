"""The measurements of ``bench/run.py``, each run in a fresh child process (spawn).

Every function takes plain arguments and returns a plain dict (seconds, rays
per second, MB), so that ``run.py`` can call it through a one-process pool and
read that process's own peak memory (``resource.getrusage`` ``ru_maxrss``).
"""

from __future__ import annotations

import os
import resource
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from core.parallel import thread_count
from core.progress import run
from core.scene import SessionGeometry
from core.scene import formfactors as ff
from core.session import Session

#: the 12 lights of the issue's 512 x 256 duck
LIGHTS = [26, 50, 51, 55, 58, 42, 47, 24, 29, 44, 54, 59]


def peak_mb() -> float:
    """Peak resident memory of this process so far, MB (Linux ru_maxrss is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def simulate(size: tuple[int, int], folder: str) -> dict:
    """Simulate the duck with :data:`LIGHTS` into ``folder`` (reused when its manifest lists them)."""
    from core.sim import simulate_session
    path = Path(folder)
    if (path / "session.json").is_file():
        try:
            if sorted(Session.open(path).lights) == sorted(LIGHTS):
                return {"seconds": None, "reused": True}
        except Exception:  # noqa: BLE001 - a broken cache is simulated again
            pass
    t = time.perf_counter()
    simulate_session(path, "duck", size=size, lights=LIGHTS)
    return {"seconds": time.perf_counter() - t, "reused": False}


def raw_form_factor_rays(geom: SessionGeometry, share: int = 4) -> dict:
    """Embree alone on the form-factor rays (every ``share``-th batch), and their generation time.

    The rays are those :func:`core.scene.patch_form_factors_job` casts (same
    sampler, same seeds per batch, same batch size and thread count, the job's
    own query ``RayScene.first_prim``); generation is timed apart from casting.
    """
    scene = geom.scene
    sampler = ff._PatchSampler(scene, geom.mesh.face_quad, geom.n_patches, geom.patch_normals)
    todo = np.nonzero(sampler.area > 0)[0]
    per = max(1, ff._BATCH_RAYS // geom.rays_per_patch)
    batches = [todo[s:s + per] for s in range(0, todo.shape[0], per)]
    seeds = np.random.default_rng(geom.seed).spawn(len(batches))
    picked = list(zip(batches, seeds, strict=True))[::share]
    t = time.perf_counter()
    rays = [sampler.rays(b, geom.rays_per_patch, g)[:2] for b, g in picked]
    t_gen = time.perf_counter() - t
    n = sum(o.shape[0] for o, _ in rays)
    t = time.perf_counter()
    with ThreadPoolExecutor(thread_count()) as pool:
        list(pool.map(lambda od: scene.first_prim(*od, centred=True), rays))
    t_cast = time.perf_counter() - t
    return {"rays_per_s": n / t_cast, "generation_s_per_ray": t_gen / n, "cast_s_per_ray": t_cast / n}


def shadow_rays(geom: SessionGeometry, lights: list[int]) -> dict:
    """Rays/s of the estimation's shadow test (``patch_irradiance``) beside embree's ``occluded`` on its rays."""
    n, t_stage, t_raw = 0, 0.0, 0.0
    lift = geom.shadow_lift_mm
    for light in lights:
        pos = geom.patch_light_positions(light)
        t = time.perf_counter()
        e = geom.patch_irradiance(pos)
        t_stage += time.perf_counter() - t
        x, nrm = geom.patch_centroids, geom.patch_normals
        to = pos - x
        cos = np.einsum("ij,ij->i", nrm, to)
        lit = np.nonzero(cos > 0)[0]
        origin = x[lit] + lift * nrm[lit]
        seg = to[lit] - lift * nrm[lit]
        dist = np.linalg.norm(seg, axis=1)
        dirs = seg / dist[:, None]
        t = time.perf_counter()
        geom.scene.occluded(origin, dirs, dist)
        t_raw += time.perf_counter() - t
        n += lit.size
        assert e.shape[0] == geom.n_patches
    return {"rays": n, "stage_rays_per_s": n / t_stage, "raw_rays_per_s": n / t_raw}


def estimate(folder: str, size: tuple[int, int]) -> dict:
    """The whole estimation (the default method, no cache) of the session, with its peak memory and ray rates."""
    from core.estimation import DEFAULT_METHOD, estimate_job
    from core.estimation.summary import FF_CAST
    s = Session.open(folder)
    load0 = os.getloadavg()[0]
    c = time.process_time()
    t = time.perf_counter()
    res = run(estimate_job(s, DEFAULT_METHOD, use_cache=False))
    total = time.perf_counter() - t
    cpu = time.process_time() - c
    peak = peak_mb()
    load1 = os.getloadavg()[0]
    geom = SessionGeometry(s, use_cache=False)
    stages = dict(res.summary["timings_s"])
    stages.pop("total", None)
    stages.pop(FF_CAST, None)          # beside the stages: their own time, ff_s
    ff_t = res.summary["timings_s"][FF_CAST]    # their own time: the stage overlaps the classification
    rays = geom.rays_per_patch * int(np.count_nonzero(geom.patch_areas > 0))
    raw = raw_form_factor_rays(geom)
    shadow = shadow_rays(geom, LIGHTS)
    geom.close()
    return {"size": list(size), "pixels": size[0] * size[1], "total_s": total, "cpu_s": cpu, "stages_s": stages,
            "peak_mb": peak, "load": [load0, load1], "ff_rays": rays, "ff_s": ff_t,
            "ff_rays_per_s": rays / ff_t if ff_t else float("nan"), "raw": raw, "shadow": shadow}


def _best_ms(fn, n: int, clock=time.perf_counter) -> float:
    """Best of ``n`` calls of ``fn``, ms, on ``clock`` (wall time, or ``time.thread_time``: this thread's CPU)."""
    ts = []
    for _ in range(n):
        t = clock()
        fn()
        ts.append(clock() - t)
    return 1000.0 * min(ts)


def relight(folder: str, repeats: int = 10) -> dict:
    """The relit view's light move on the session's ground-truth maps: direct term with cached visibility.

    ``Relighter.shade(light, eye, visible=..., indirect=...)`` for a light moved
    by a few mm (shadows and interreflection kept from the last update, as an
    interactive view does between updates), beside the update itself.
    """
    from core.relight import Relighter, view_camera
    from core.scene import session_geometry
    s = Session.open(folder)
    geom = session_geometry(s)
    rl = Relighter.from_session(s, "ground_truth", geometry=geom)
    cam, light = view_camera(rl, "front", (0.0, 0.0, 200.0), size=(512, 512))
    vis = rl.visible(light)
    g = rl.indirect(rl.irradiance(light, vis))
    rng = np.random.default_rng(0)
    move = lambda: rl.shade(light + rng.normal(0, 5, 3), cam.eye, visible=vis, indirect=g)  # noqa: E731
    frame = _best_ms(move, repeats)
    frame_cpu = _best_ms(move, repeats, time.thread_time)   # numpy's direct term runs on this thread alone
    shadows = _best_ms(lambda: rl.visible(light + rng.normal(0, 5, 3)), max(3, repeats // 3))
    solve = _best_ms(lambda: rl.indirect(rl.irradiance(light, vis)), 2)
    out = {"vertices": rl.n_vertices, "direct_ms": frame, "direct_cpu_ms": frame_cpu, "shadow_ms": shadows,
           "indirect_ms": solve}
    geom.close()
    return out


def select(folder: str) -> dict:
    """Light selection of the session (all 60 candidates' prediction and the greedy), seconds."""
    from core.selection import select_session
    s = Session.open(folder)
    t = time.perf_counter()
    res = run(select_session(s, normal_window=5))
    took = time.perf_counter() - t
    res.mesh.close()
    return {"seconds": took, "lights": len(res.selection.lights)}

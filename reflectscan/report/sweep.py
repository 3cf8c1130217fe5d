"""Why our specular coverage differs from the paper's: thresholds and panel against coverage, lights and error.

Three sweeps, none of which changes a default:

- :func:`threshold_sweep`: th2 (8-25 deg) and th1 on every object's own prediction (no ray cast
  again, :meth:`core.selection.Measurability.with_thresholds`): lights selected, diffuse and
  specular coverage, all-60 specular coverage.
- :func:`threshold_cost`: the same on one object with all 60 lights simulated once: the
  selection's lights estimated with those thresholds, and the Ks and sigma error.
- :func:`panel_sweep`: camera distance, tall or wide panel and pitch
  (:func:`core.selection.panel_variant`): coverage, lights and, for the cost object, the error.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

from core.estimation import DEFAULT_METHOD, estimate_job, map_errors
from core.progress import run
from core.scene import SessionGeometry
from core.selection import TH1_DEG, TH2_DEG, Measurability, Panel, greedy, panel_variant, select_session
from core.session import Rig, Session
from core.sim import SimOptions, make_simulator, simulate_session_job

#: (th1, th2) pairs swept, degrees: th2 with th1 = max(20, th2 + 5), then th1 with th2 = 8
TH2_VALUES = (8.0, 10.0, 12.0, 15.0, 18.0, 21.0, 25.0)
TH1_VALUES = (12.0, 15.0, 20.0, 25.0, 30.0)
PANELS = (Panel(), Panel(orientation="wide"), Panel(camera_mm=400.0), Panel(camera_mm=330.0),
          Panel(pitch_mm=35.0), Panel(pitch_mm=70.0))


def threshold_pairs() -> list[tuple[float, float, str]]:
    """(th1, th2, which) for the th2 sweep and the th1 sweep; the default pair is in both."""
    pairs = [(max(TH1_DEG, th2 + 5.0), th2, "th2") for th2 in TH2_VALUES]
    pairs += [(th1, TH2_DEG, "th1") for th1 in TH1_VALUES]
    return pairs


def _select(meas: Measurability) -> dict:
    job = greedy(meas)
    while True:
        try:
            next(job)
        except StopIteration as stop:
            sel = stop.value
            break
    return {"lights": sel.lights, "n_lights": len(sel.lights), "diffuse_complete_after": sel.diffuse_complete_after,
            "diffuse_ratio": sel.diffuse_ratio, "specular_ratio": sel.specular_ratio,
            "specular_ratio_all": sel.specular_ratio_all}


def threshold_sweep(objects: dict[str, Measurability]) -> list[dict]:
    """One row per object and threshold pair: the greedy selection's lights and ratios."""
    rows = []
    for name, meas in objects.items():
        for th1, th2, which in threshold_pairs():
            rows.append({"object": name, "sweep": which, "th1": th1, "th2": th2,
                         **_select(meas.with_thresholds(th1, th2))})
    return rows


def _spec_errors(session: Session, est) -> dict:
    gt = session.maps("ground_truth")
    valid = est.status > 0
    direct = est.status == 1
    ks, sg = map_errors(est.specular, gt.specular, valid), map_errors(est.roughness, gt.roughness, valid)
    ks_d, sg_d = map_errors(est.specular, gt.specular, direct), map_errors(est.roughness, gt.roughness, direct)
    return {"ks_rel_median": ks["rel_median"], "sigma_rel_median": sg["rel_median"],
            "ks_rel_median_direct": ks_d["rel_median"], "sigma_rel_median_direct": sg_d["rel_median"],
            "specular_estimated_ratio": float(direct.sum() / max(valid.sum(), 1))}


def _estimate(session: Session, geom: SessionGeometry, lights: list[int], th1: float, th2: float,
              seed: int) -> dict:
    session.write_selection({"lights": [int(x) for x in lights], "normal_window": int(geom.normal_window)})
    est = run(estimate_job(session, DEFAULT_METHOD, "sweep", geometry=geom, th1_deg=th1, th2_deg=th2, seed=seed))
    return _spec_errors(session, est)


def threshold_cost(name: str, size: tuple[int, int], out: Path, seed: int = 0) -> list[dict]:
    """All 60 lights of ``name`` simulated once; per threshold pair the selection estimated with those thresholds."""
    folder = out / f"sweep-{name}"
    if folder.exists():
        shutil.rmtree(folder)
    sim = make_simulator(name, size, SimOptions(seed=seed))
    session = run(simulate_session_job(folder, sim, range(sim.rig.n_lights)))
    chosen = run(select_session(session, normal_window=5))
    geom = SessionGeometry(session, seed=seed, normal_window=chosen.normal_window)
    rows = []
    try:
        for th1, th2, which in threshold_pairs():
            t = time.perf_counter()
            sel = _select(chosen.measurability.with_thresholds(th1, th2))
            errs = _estimate(session, geom, sel["lights"], th1, th2, seed)
            rows.append({"object": name, "sweep": which, "th1": th1, "th2": th2, **sel, **errs,
                         "seconds": time.perf_counter() - t})
    finally:
        geom.close()
        chosen.mesh.close()
    return rows


def panel_sweep(names: list[str], cost_object: str, size: tuple[int, int], out: Path, seed: int = 0) -> list[dict]:
    """Per panel set-up and object: range scan with that rig, selection; Ks / sigma error for ``cost_object``."""
    base = Rig.load(width=size[0])
    rows = []
    for i, panel in enumerate(PANELS):
        rig = panel_variant(base, panel)
        for name in names:
            folder = out / f"panel{i}-{name}"
            if folder.exists():
                shutil.rmtree(folder)
            sim = make_simulator(name, size, SimOptions(seed=seed), rig)
            session = run(simulate_session_job(folder, sim, []))
            chosen = run(select_session(session))
            sel = chosen.selection
            row = {"panel": panel.label, "object": name, "n_lights": len(sel.lights),
                   "diffuse_complete_after": sel.diffuse_complete_after, "diffuse_ratio": sel.diffuse_ratio,
                   "specular_ratio": sel.specular_ratio, "specular_ratio_all": sel.specular_ratio_all}
            chosen.mesh.close()
            if name == cost_object:
                for light in sel.lights:
                    session.add_texture(light, run(sim.texture_job(light)))
                geom = SessionGeometry(session, seed=seed, normal_window=chosen.normal_window)
                try:
                    row.update(_estimate(session, geom, sel.lights, TH1_DEG, TH2_DEG, seed))
                finally:
                    geom.close()
            rows.append(row)
    return rows


def summary_numbers(rows: list[dict], key: str) -> np.ndarray:
    """A column of sweep rows as a float array (NaN where missing)."""
    return np.array([float(r.get(key, np.nan)) for r in rows])

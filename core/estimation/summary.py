"""What ``estimation.json`` says of one estimation run: settings, coverage, counts, timings, geometry.

docs/session_format.md, "estimation.json".
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from core.estimation.classify import Classification
from core.estimation.diffuse import SRC_CONVENTIONAL, SRC_PATCH, DiffuseResult
from core.scene import SessionGeometry
from core.session import Session

#: the stages timed, in the order they end ("form factors": the wait for them once the classification,
#: which they overlap, is done)
STAGES = ("classification", "form factors", "diffuse", "specular residuals", "specular fit", "interpolation",
          "specular removal", "writing")
#: the timing of the form factors' own wall time, beside the stages (not one of them)
FF_CAST = "form factors cast"


def _ratio(a: int, n: int) -> float:
    return round(a / n, 6) if n else 0.0


def run_summary(session: Session, cfg: Any, lights: list[int], cls: Classification, diff: DiffuseResult,
                status: np.ndarray, geom: SessionGeometry, F, times: dict[str, float], start: float) -> dict[str, Any]:
    """``estimation.json`` of one run but its inputs and texture noise (``cfg``: its EstimateSettings; ``times``:
    seconds per stage so far, ``start``: ``time.perf_counter()`` at its start)."""
    n = int(geom.valid.sum())
    src = diff.source[geom.valid]
    counts = {s: int(np.count_nonzero(status == code)) for s, code in
              (("estimated", 1), ("window", 2), ("row_scan", 3), ("not_estimated", 4))}
    out: dict[str, Any] = {
        "method": cfg.method,
        "combine": cfg.combine,
        "lights": lights,
        "thresholds": {"th1_deg": cfg.th1_deg, "th2_deg": cfg.th2_deg},
        "interpolation_window": cfg.interpolation_window,
        "pixels": n,
        "coverage": {
            "diffuse_ratio": _ratio(int(np.count_nonzero(src != 0)), n),
            "albedo_from_patches_ratio": _ratio(int(np.count_nonzero(src == SRC_PATCH)), n),
            "albedo_conventional_fallback_ratio": _ratio(int(np.count_nonzero(src == SRC_CONVENTIONAL)), n),
            "specular_ratio": _ratio(counts["estimated"], n),
            "specular_filled_ratio": _ratio(counts["estimated"] + counts["window"] + counts["row_scan"], n),
        },
        "counts": {**cls.counts(), "specular_status": counts,
                   "albedo_not_estimated": int(np.count_nonzero(src == 0)),
                   "unseen_shadows": int(diff.info.get("unseen_shadows", 0)),
                   "lobes_settled": int(diff.info.get("lobes_settled", 0))},
        "timings_s": {k: round(times[k], 4) for k in STAGES if k in times},
    }
    if F is not None and geom.form_factor_source == "computed":    # their own time: they overlap the classification
        out["timings_s"][FF_CAST] = round(geom.form_factor_seconds, 4)
    if F is not None:
        out["form_factors"] = {"patches": int(F.shape[0]), "entries": int(F.nnz),
                               "rays_per_patch": geom.rays_per_patch, "source": geom.form_factor_source,
                               "converted_entries": diff.entries}
    if cfg.method == "refined":
        out["refined_iterations"] = diff.iterations
    if cfg.method != "conventional":
        done = diff.completed if diff.completed is not None else np.zeros(geom.shape, bool)
        out["completed_geometry"] = {"back_sides": int(diff.info.get("completed_sides", 0)),
                                     "strip_patches": int(diff.info.get("strip_patches", 0)),
                                     "patches": int(diff.info.get("completed_patches", 0)),
                                     "pixels": int(np.count_nonzero(done & geom.valid)),
                                     "pixels_ratio": _ratio(int(np.count_nonzero(done & geom.valid)), n)}
    out["timings_s"]["total"] = round(time.perf_counter() - start, 4)
    out["specular_fit_below_deg"] = float(cfg.fit_below)
    out["specular_passes"] = int(cfg.specular_passes)
    out["normal_window"] = int(geom.normal_window)
    fit = geom.range_fit       # the range noise, and how far the points moved along their rays (core.scene.range_fit)
    moved = fit.shift_mm[geom.valid]
    out["range_noise"] = {"mm": round(fit.noise_mm, 6), "smoothed": fit.smoothed,
                          "median_shift_mm": round(float(np.median(np.abs(moved))) if moved.size else 0.0, 6),
                          "ambiguous_normals": int(np.count_nonzero(fit.ambiguous & geom.valid))}
    return out

"""Reflectance estimation: classification, diffuse albedo (radiosity), Torrance-Sparrow fit, interpolation.

:func:`estimate_job` runs the whole pipeline on a session; ``docs/estimation.md``
gives the method and its figures.
"""

from core.estimation.classify import Classification, classify
from core.estimation.diffuse import COMBINES, DEFAULT_METHOD, METHODS, DiffuseResult, estimate_diffuse
from core.estimation.evaluation import crease_band, error_table, fold_profile, map_errors, regions
from core.estimation.inspect import Inspection, PixelObservations, check_summary, fitted_curve, inspection_job
from core.estimation.interpolation import ESTIMATED, NO_SURFACE, NOT_ESTIMATED, ROW_SCAN, WINDOW, fill_specular
from core.estimation.maps import (
    BASE_MAPS,
    STATUS_COLOURS,
    STATUS_NAMES,
    albedo_difference,
    checked_maps_job,
    display_range,
    maps_job,
    partial_maps,
    result_maps,
    value_at,
)
from core.estimation.pipeline import MAX_SPECULAR_PASSES, EstimateSettings, Estimation, estimate_job
from core.estimation.specular import fit_specular

__all__ = ["BASE_MAPS", "COMBINES", "DEFAULT_METHOD", "ESTIMATED", "MAX_SPECULAR_PASSES", "METHODS", "NOT_ESTIMATED",
           "NO_SURFACE", "ROW_SCAN", "STATUS_COLOURS", "STATUS_NAMES", "WINDOW",
           "Classification", "DiffuseResult", "EstimateSettings", "Estimation", "Inspection", "PixelObservations",
           "albedo_difference", "check_summary", "checked_maps_job", "classify", "crease_band", "display_range",
           "error_table", "estimate_diffuse", "estimate_job", "fill_specular", "fit_specular", "fitted_curve",
           "fold_profile", "inspection_job",
           "map_errors", "maps_job", "partial_maps", "regions", "result_maps", "value_at"]

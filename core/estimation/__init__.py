"""Reflectance estimation: classification, diffuse albedo (radiosity), Torrance-Sparrow fit, interpolation.

:func:`estimate_job` runs the whole pipeline on a session; ``docs/estimation.md``
gives the method and its figures.
"""

from core.estimation.classify import Classification, classify
from core.estimation.diffuse import COMBINES, METHODS, DiffuseResult, estimate_diffuse
from core.estimation.evaluation import crease_band, error_table, fold_profile, map_errors, regions
from core.estimation.interpolation import ESTIMATED, NO_SURFACE, NOT_ESTIMATED, ROW_SCAN, WINDOW, fill_specular
from core.estimation.pipeline import EstimateSettings, Estimation, estimate_job
from core.estimation.specular import fit_specular

__all__ = ["COMBINES", "ESTIMATED", "METHODS", "NOT_ESTIMATED", "NO_SURFACE", "ROW_SCAN", "WINDOW",
           "Classification", "DiffuseResult", "EstimateSettings", "Estimation", "classify", "estimate_diffuse",
           "crease_band", "error_table", "estimate_job", "fill_specular", "fit_specular", "fold_profile", "map_errors",
           "regions"]

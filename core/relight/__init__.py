"""Relighting the virtualized object: the relighter, offline renders, re-render residuals.

``docs/relighting_export.md`` describes the model.
"""

from core.relight.camera import (
    FIG12_LIGHT_MM,
    MAX_LIGHT_MM,
    VIEWS,
    PinholeCamera,
    check_light,
    light_inside,
    object_centre,
    parse_light,
    parse_view,
    view_camera,
)
from core.relight.live import (
    LiveModel,
    LiveRelight,
    Shading,
    exposure_for,
    light_from_view,
    live_model_job,
    method_folders,
    relative_light,
    srgb8,
    texture_colours,
    texture_job,
)
from core.relight.relighter import Relighter
from core.relight.render import Rendering, render
from core.relight.residuals import (
    DEFAULT_ANGLE_SAMPLES,
    Residuals,
    compare,
    indirect_per_column,
    predict_texture,
    session_residuals,
    write_residuals,
)

__all__ = ["DEFAULT_ANGLE_SAMPLES", "FIG12_LIGHT_MM", "MAX_LIGHT_MM", "VIEWS", "LiveModel", "LiveRelight",
           "PinholeCamera", "Relighter", "Rendering", "Residuals", "Shading", "check_light", "compare", "exposure_for",
           "indirect_per_column", "light_from_view", "live_model_job", "method_folders", "object_centre", "parse_light",
           "parse_view", "predict_texture",
           "light_inside", "relative_light", "render", "session_residuals", "srgb8", "texture_colours", "texture_job",
           "view_camera",
           "write_residuals"]

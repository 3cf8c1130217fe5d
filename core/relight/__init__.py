"""Relighting the virtualized object: the relighter, offline renders, re-render residuals.

``docs/relighting_export.md`` describes the model.
"""

from core.relight.camera import FIG12_LIGHT_MM, VIEWS, PinholeCamera, object_centre, parse_view, view_camera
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

__all__ = ["DEFAULT_ANGLE_SAMPLES", "FIG12_LIGHT_MM", "VIEWS", "PinholeCamera", "Relighter", "Rendering",
           "Residuals", "compare", "indirect_per_column", "object_centre", "parse_view", "predict_texture",
           "render", "session_residuals", "view_camera", "write_residuals"]

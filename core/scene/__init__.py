"""The scanned scene: range mesh, ray casting, normals, form factors, radiosity, shading.

Everything that depends on the range scan's geometry alone, shared by the
selection, the estimation, relighting and the simulator.  Every embree call is
in :mod:`core.scene.raycast`.
"""

from core.scene.formfactors import (
                                    DEFAULT_RAYS_PER_PATCH,
                                    patch_areas,
                                    patch_form_factors,
                                    patch_form_factors_job,
                                    stratified_unit_square,
)
from core.scene.geometry import SessionGeometry, session_geometry
from core.scene.normal_window import TARGET_DEG, WindowChoice, choose_window
from core.scene.normals import angular_error_deg, quadratic_normals
from core.scene.radiosity import NotConverged, gather_irradiance, solve, total_power
from core.scene.rangemesh import RangeMesh, display_mesh_job
from core.scene.raycast import RayScene, cosine_hemisphere, face_normals
from core.scene.shading import direct_radiance, dot, specular_angle

__all__ = ["DEFAULT_RAYS_PER_PATCH", "NotConverged", "RangeMesh", "RayScene", "SessionGeometry", "TARGET_DEG",
           "WindowChoice", "angular_error_deg", "choose_window", "cosine_hemisphere", "direct_radiance",
           "display_mesh_job", "dot",
           "face_normals", "gather_irradiance", "patch_areas", "patch_form_factors", "patch_form_factors_job",
           "quadratic_normals", "session_geometry", "solve", "specular_angle", "stratified_unit_square", "total_power"]

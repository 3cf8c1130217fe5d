"""Light selection from the range scan alone: measurability, the greedy, the exact minimum, pictures.

``docs/selection.md`` describes the rule and its figures.
"""

from core.selection.coverage_plots import COLOURS, count_map_image
from core.selection.greedy import (
                                   TR,
                                   TR_DIFFUSE,
                                   Selection,
                                   Step,
                                   check_thresholds,
                                   coverage_curve,
                                   greedy,
                                   greedy_order,
                                   subset_ratios,
)
from core.selection.job import NORMAL_WINDOW, SessionSelection, check_normal_window, select_session
from core.selection.measurability import (
                                   TH1_DEG,
                                   TH2_DEG,
                                   Measurability,
                                   check_angles,
                                   check_classes,
                                   predict,
                                   predict_lights,
)
from core.selection.milp import fewest_lights
from core.selection.panels import Panel, panel_variant

__all__ = ["COLOURS", "NORMAL_WINDOW", "TH1_DEG", "TH2_DEG", "TR", "TR_DIFFUSE", "Measurability", "Panel", "Selection",
           "SessionSelection", "Step", "check_angles", "check_classes", "check_normal_window", "check_thresholds",
           "count_map_image", "coverage_curve", "fewest_lights", "greedy", "greedy_order", "panel_variant", "predict",
           "predict_lights", "select_session", "subset_ratios"]

"""What an estimation's summary tells the operator beyond its figures: one sentence per remark.

The command line prints them and the window logs them, each with its own pointer to more
(``docs/estimation.md``, the pixel inspector).
"""

from __future__ import annotations

from typing import Any

from core.estimation.specular import MIN_LOBE_SHARE


def remarks(summary: dict[str, Any]) -> dict[str, str]:
    """``estimation.json``'s content -> {kind: sentence}, kinds ``unseen_shadows`` and ``texture_noise``."""
    out = {}
    unseen = summary.get("counts", {}).get("unseen_shadows", 0)
    if unseen:
        out["unseen_shadows"] = (f"left out {unseen} observation(s) in shadows of surfaces the scan never saw: "
                                 f"far darker than under lights as bright")
    noise = summary.get("texture_noise", {})
    if noise.get("lobe_share", 0.0) > MIN_LOBE_SHARE:
        out["texture_noise"] = (f"the textures are noisy ({100 * noise['relative']:.1f} % per observation): a specular "
                                f"lobe must reach {100 * noise['lobe_share']:.0f} % of the diffuse value to count")
    return out

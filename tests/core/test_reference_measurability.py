"""The light selection's prediction from the range alone against textures rendered by Mitsuba 3.

What each candidate shows is predicted from the range scan (normals, shadows against the range mesh,
``core.selection.predict``); the textures come from an independent path tracer (tests/data/reference,
tests/data/heldout; docs/reference_renderer.md).  A pixel's direct diffuse value is the contract's formula
with the renderer's own ground truth (albedo, shading normals), not with anything the prediction computed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.progress import run
from core.scene import direct_radiance
from core.selection import select_session
from core.session import Session, images

DATA = Path(__file__).resolve().parents[1] / "data"


def _predicted(name: str) -> tuple[Session, object, dict[int, np.ndarray]]:
    """The session, its predicted measurability and, per captured light, the (H, W) channel sum of the
    unshadowed direct diffuse value from the renderer's ground truth (NaN where there is no surface)."""
    s = Session.open(next(DATA.glob(f"*/{name}")))
    meas = run(select_session(s)).measurability
    gt = s.root / "ground_truth"
    normals = images.read_channels(gt / "normals.exr", ("X", "Y", "Z"))
    albedo = images.read_channels(gt / "albedo.exr", ("R", "G", "B"))
    lam = {}
    for light in s.lights:
        lv, d = s.rig.light_vectors(s.points, light)
        zero = np.zeros_like(albedo)
        lam[light] = direct_radiance(normals, s.rig.view_vectors(s.points), lv, d, albedo, zero, zero[..., 0] + 0.1,
                                     s.rig.light_intensity, specular=False).sum(-1)
    return s, meas, lam


def test_highlights_fall_where_predicted_on_the_glossy_vase() -> None:
    """The vase (Ks 0.2, sigma 0.1 rad): every pixel predicted strongly specular (theta < 8 degrees) reads at
    least 1.4 times its diffuse value, and the pixels predicted diffuse-only (theta > 20 degrees) read it (the
    lobe there is under 0.3 % of it; what is left is interreflection and the facets' normals)."""
    s, meas, lam = _predicted("glossy")
    n_spec = 0
    for light in s.lights:
        tex = s.texture(light).sum(-1)
        spec, diff = meas.specular[light], meas.diffuse[light]
        n_spec += int(spec.sum())
        ratio = tex / lam[light]
        assert np.nanmin(ratio[spec]) > 1.4, light
        off = np.abs(ratio[diff] - 1.0)
        assert np.nanmedian(off) < 0.02 and np.nanpercentile(off, 90) < 0.08, (light, np.nanpercentile(off, [50, 90]))
    assert n_spec > 15000


@pytest.mark.parametrize("name, missed", [("fold-sheet-behind", 0.005), ("heldout-u-open-out", 0.01),
                                          ("heldout-bowl", 0.005), ("heldout-cylinder-pipe", 0.03)])
def test_predicted_shadows_are_dark_in_the_independent_render(name: str, missed: float) -> None:
    """Every pixel predicted in a cast shadow, where the surface faces the light, reads under half its direct
    value (only interreflected light reaches it); of the pixels predicted lit, few read so dark.  The cylinder
    in the half-pipe casts shadows from sides the scanner never sees (docs/estimation.md, "Shadows the mesh
    does not cast"), hence its larger share."""
    s, meas, lam = _predicted(name)
    shadowed = dark_shadowed = lit = dark_lit = 0
    for light in s.lights:
        tex = s.texture(light).sum(-1)
        faces = lam[light] > 0
        dark = tex < 0.5 * lam[light]
        sh = meas.shadowed[light] & faces
        on = meas.measurable[light] & faces
        shadowed, dark_shadowed = shadowed + int(sh.sum()), dark_shadowed + int((sh & dark).sum())
        lit, dark_lit = lit + int(on.sum()), dark_lit + int((on & dark).sum())
    assert shadowed > 500 and dark_shadowed >= 0.99 * shadowed, (shadowed, dark_shadowed)
    assert dark_lit < missed * lit, (dark_lit, lit)

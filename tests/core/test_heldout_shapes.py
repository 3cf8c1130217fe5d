"""Completed geometry behind completed geometry: a U-channel rendered by Mitsuba 3 (tests/data/heldout).

``heldout-u-open-out`` (scripts/reference/variants.py, docs/reference_renderer.md, "Held-out
shapes"): a two-sided sheet, a back 80 mm wide 3 mm in front of the axis and two 60 mm walls
towards +Z, 100 mm tall, albedo 0.8, 256 x 96 at 4096 spp.  The scanner sees only a 4 mm strip
of the inside (its rays cross the axis); the walls' inner sides are the back sides of their
scanned outsides, and what those see of the channel's back is the back of its scanned outside,
which no scanned patch sees (docs/estimation.md, "Sheets, open meshes and unseen surfaces").
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from core.estimation import estimate_job
from core.progress import run
from core.relight import Relighter, predict_texture
from core.scene import SessionGeometry
from core.scene.completion import completion
from core.session import Session, images

DATA = Path(__file__).resolve().parents[1] / "data" / "heldout" / "heldout-u-open-out"


@pytest.fixture(scope="module")
def channel(tmp_path_factory):
    dst = tmp_path_factory.mktemp("heldout") / DATA.name
    shutil.copytree(DATA, dst)
    s = Session.open(dst)
    n = images.read_channels(s.root / "ground_truth" / "normals.exr", ("X", "Y", "Z"))
    inside = s.valid & (n[..., 2] > 0.7) & (np.abs(s.points[..., 2] - 3.0) < 0.5)
    assert inside.sum() > 1000
    return s, inside


def _median_error(root: Path, inside: np.ndarray, method: str) -> float:
    """The median relative albedo error inside of ``method`` estimated on a copy of the session."""
    shutil.copytree(DATA, root / method)
    s = Session.open(root / method)
    e = run(estimate_job(s, method))
    return float(np.median((e.albedo / s.maps("ground_truth").albedo - 1)[inside]))


def test_the_channel_back_behind_its_scanned_outside_is_completed(channel):
    """The back of the channel's scanned outside (facing -Z, the walls' inner sides see it) is completed
    where the captured lights reach it: measured 93.5 % of its area (61 % of the patches) between the
    walls (none before, and none without lights)."""
    s, _ = channel
    geom = SessionGeometry(s, use_cache=False)
    everywhere = np.arange(geom.n_patches)
    comp = completion(geom, geom.form_factors(), deep_light_rows=[(light, everywhere) for light in s.lights])
    c, nrm = geom.patch_centroids, geom.patch_normals
    outside = np.nonzero((nrm[:, 2] < -0.7) & (np.abs(c[:, 2] - 3.0) < 1.0) & (np.abs(c[:, 0]) < 35.0))[0]
    assert outside.shape[0] > 1000
    area = geom.patch_areas[outside]
    done = np.isin(outside, comp.sides)
    print(f"completed: {area[done].sum() / area.sum():.3f} of the area, {done.mean():.3f} of the patches")
    assert area[done].sum() > 0.9 * area.sum()     # the patches near the axis are tiny: few rays find them
    # without lights nothing tells which sides behind sides light reaches: none is completed
    assert not np.isin(outside, completion(geom, geom.form_factors()).sides).any()
    geom.close()


def test_inside_albedo_within_1_percent(channel, tmp_path):
    """Refined measured -0.12 % inside (+5.09 % before: the walls' inner sides lit by nothing but the strip);
    conventional +11.53 % (the interreflection to remove)."""
    _, inside = channel
    assert _median_error(tmp_path, inside, "conventional") > 0.08
    assert abs(_median_error(tmp_path, inside, "refined")) < 0.01


def test_inside_rerendered_with_the_true_maps_within_1_percent(channel):
    """Every light's texture re-rendered with the true maps, inside: measured -0.47 % (-5.43 % before)."""
    s, inside = channel
    geom = SessionGeometry(s, use_cache=False)
    rl = Relighter.from_session(s, "ground_truth", geometry=geom)
    rel = []
    for light in s.lights[::3]:
        tex = s.texture(light)
        m = inside & (tex[..., 1] > 0.05 * np.nanmax(tex[..., 1]))
        rel.append(float(np.median(predict_texture(rl, s.rig, light)[m] / tex[m] - 1)))
    geom.close()
    assert np.max(np.abs(rel)) < 0.01

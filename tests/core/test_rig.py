"""The cylindrical head: rotation convention, world positions, view and light vectors."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from core.errors import InvalidRig
from core.session import Rig, rotation_y


def small_rig(angles, camera=(0.0, 0.0, 500.0), lights=((-25.0, 75.0, 480.0), (125.0, -225.0, 480.0))):
    return Rig.from_dict({"type": "cylindrical", "column_angles_deg": list(angles),
                          "camera_head_mm": list(camera), "lights_head_mm": [list(p) for p in lights],
                          "light_intensity": 1000.0}, len(angles))


def contract_rotate(p, phi_deg):
    """The contract's rotation, written out scalar by scalar."""
    x, y, z = p
    c, s = math.cos(math.radians(phi_deg)), math.sin(math.radians(phi_deg))
    return (x * c + z * s, y, -x * s + z * c)


# -------------------------------------------------------------- rotation
def test_rotation_follows_the_contract():
    rng = np.random.default_rng(3)
    phi = rng.uniform(-400, 400, 50)
    pts = rng.uniform(-500, 500, (50, 3))
    got = np.einsum("nij,nj->ni", rotation_y(np.deg2rad(phi)), pts)
    want = np.array([contract_rotate(p, a) for p, a in zip(pts, phi, strict=True)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_rotation_is_right_handed_about_plus_y():
    r = rotation_y(np.deg2rad([90.0]))[0]
    np.testing.assert_allclose(r @ [0, 0, 1], [1, 0, 0], atol=1e-15)    # +Z turns towards +X
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 0, -1], atol=1e-15)   # +X towards -Z
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 1, 0], atol=1e-15)    # the axis stays
    # a proper rotation: orthonormal with determinant +1
    rs = rotation_y(np.linspace(0, 7, 11))
    np.testing.assert_allclose(rs @ rs.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rs.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rs), 1.0, atol=1e-12)


# ------------------------------------------------------ world positions
def test_camera_and_lights_per_column():
    angles = [0.0, 90.0, 180.0, 270.0, 33.0]
    rig = small_rig(angles)
    cam = rig.camera_world()
    assert cam.shape == (5, 3)
    np.testing.assert_allclose(cam[:4], [[0, 0, 500], [500, 0, 0], [0, 0, -500], [-500, 0, 0]], atol=1e-9)
    for light in range(rig.n_lights):
        lw = rig.light_world(light)
        want = [contract_rotate(rig.lights_head[light], a) for a in angles]
        np.testing.assert_allclose(lw, want, atol=1e-9)
        # the light moves with the head: same distance from the axis and same height everywhere
        np.testing.assert_allclose(np.hypot(lw[:, 0], lw[:, 2]), np.hypot(*rig.lights_head[light][[0, 2]]))
        np.testing.assert_allclose(lw[:, 1], rig.lights_head[light][1])
    np.testing.assert_allclose(rig.lights_world(), np.stack([rig.light_world(i) for i in range(2)]), atol=1e-12)


def test_view_and_light_vectors_against_a_hand_computation():
    angles = [0.0, 45.0, 200.0]
    rig = small_rig(angles)
    rng = np.random.default_rng(4)
    pts = rng.uniform(-100, 100, (2, 3, 3))
    pts[1, 2] = np.nan
    v = rig.view_vectors(pts)
    lv, d = rig.light_vectors(pts, 1)
    assert v.shape == (2, 3, 3) and lv.shape == (2, 3, 3) and d.shape == (2, 3)
    for h, k in itertools.product(range(2), range(3)):
        if h == 1 and k == 2:
            assert np.isnan(v[h, k]).all() and np.isnan(lv[h, k]).all() and np.isnan(d[h, k])
            continue
        x = pts[h, k]
        c = np.array(contract_rotate(rig.camera_head, angles[k]))
        p = np.array(contract_rotate(rig.lights_head[1], angles[k]))
        dist = math.sqrt(sum((p[i] - x[i]) ** 2 for i in range(3)))
        np.testing.assert_allclose(v[h, k], (c - x) / np.linalg.norm(c - x), atol=1e-12)
        np.testing.assert_allclose(lv[h, k], (p - x) / dist, atol=1e-12)
        assert d[h, k] == pytest.approx(dist, rel=1e-12)


def test_a_point_on_the_axis_sees_the_camera_straight_out():
    """A point on the axis at height 0: V is the head's +Z turned by phi_k."""
    rig = small_rig([0.0, 30.0, 120.0])
    v = rig.view_vectors(np.zeros((1, 3, 3)))
    phi = np.deg2rad([0.0, 30.0, 120.0])
    np.testing.assert_allclose(v[0], np.stack([np.sin(phi), 0 * phi, np.cos(phi)], -1), atol=1e-12)


# -------------------------------------------------------- column angles
def test_column_angles_as_list_or_start_step():
    base = small_rig([0.0]).to_dict()
    w = 8
    a = Rig.from_dict({**base, "column_angles_deg": {"start": 10.0, "step": 45.0}}, w)
    b = Rig.from_dict({**base, "column_angles_deg": [10.0 + 45.0 * k for k in range(w)]}, w)
    np.testing.assert_array_equal(a.column_angles_deg, b.column_angles_deg)
    assert a.column_angles_deg[-1] == 10.0 + 45.0 * 7
    np.testing.assert_allclose(a.camera_world(), b.camera_world())
    # a rewrite keeps the form it was given in
    assert a.to_dict()["column_angles_deg"] == {"start": 10.0, "step": 45.0}
    assert b.to_dict()["column_angles_deg"] == [10.0 + 45.0 * k for k in range(w)]
    # irregular angles are allowed as a list
    irregular = [0.0, 1.0, 5.0, 6.0]
    np.testing.assert_array_equal(Rig.from_dict({**base, "column_angles_deg": irregular}, 4).column_angles_deg,
                                  irregular)


def test_with_width_spans_a_full_turn():
    rig = Rig.load(width=512).with_width(100)
    assert rig.width == 100
    np.testing.assert_allclose(np.diff(rig.column_angles_deg), 3.6)
    assert rig.to_dict()["column_angles_deg"] == {"start": 0.0, "step": 3.6}


def test_load_keeps_a_rigs_way_round_its_listed_columns_and_a_sessions_own(tmp_path):
    """``simulate --rig`` turned every rig into an ascending full turn (gui16): a rig turning the other way was
    mirrored, a list of uneven angles spread evenly, another lab's half-turn session.json closed into a full turn."""
    rigs = Path(__file__).parents[2] / "scripts" / "reference" / "rigs"
    down = Rig.load(rigs / "descending.json", width=128)
    assert down.column_angles_deg[0] == 90.0 and np.allclose(np.diff(down.column_angles_deg), -360.0 / 128)
    listed = json.loads((rigs / "uneven.json").read_text())["column_angles_deg"]
    np.testing.assert_array_equal(Rig.load(rigs / "uneven.json", width=len(listed)).column_angles_deg, listed)
    half = Rig.load(rigs / "halfturn.json", width=64, keep_columns=True)
    manifest = tmp_path / "session.json"
    manifest.write_text(json.dumps({"version": 1, "width": 64, "height": 8, "rig": half.to_dict()}))
    np.testing.assert_array_equal(Rig.load(manifest, width=64).column_angles_deg, half.column_angles_deg)
    spread = Rig.load(manifest, width=32)                  # another width: a full turn from its start, as before
    assert spread.column_angles_deg[0] == -90.0 and np.allclose(np.diff(spread.column_angles_deg), 360.0 / 32)
    assert np.allclose(np.diff(Rig.load(width=64).column_angles_deg), 360.0 / 64)   # the default, unchanged


def test_to_dict_round_trip_keeps_extra_keys():
    rig = Rig.load(width=16)
    d = json.loads(json.dumps(rig.to_dict()))
    again = Rig.from_dict(d, 16)
    np.testing.assert_array_equal(again.column_angles_deg, rig.column_angles_deg)
    np.testing.assert_array_equal(again.lights_head, rig.lights_head)
    assert again.extra == rig.extra
    assert {"range_rows_mm", "sensor_full_scale", "panel", "mover_xy_mm", "name"} <= set(again.extra)


# ------------------------------------------------------------ bad rigs
GOOD = {"type": "cylindrical", "column_angles_deg": {"start": 0.0, "step": 90.0},
        "camera_head_mm": [0, 0, 500], "lights_head_mm": [[0, 0, 480]], "light_intensity": 1.0}

BAD = [
    ("not-a-dict", [], r"JSON object"),
    ("other-type", {**GOOD, "type": "linear"}, r"type 'linear'"),
    *[(f"no-{k}", {kk: v for kk, v in GOOD.items() if kk != k}, f"no '{k}'")
      for k in ("column_angles_deg", "camera_head_mm", "lights_head_mm", "light_intensity")],
    ("angles-length", {**GOOD, "column_angles_deg": [0, 90, 180]}, r"3 angles for width 4"),
    ("angles-no-step", {**GOOD, "column_angles_deg": {"start": 0}}, r"'start' and 'step'"),
    ("angles-text", {**GOOD, "column_angles_deg": "0:90"}, r"start, step"),
    ("angles-nan", {**GOOD, "column_angles_deg": [0, 90, float("nan"), 270]}, r"non-finite"),
    ("camera-2d", {**GOOD, "camera_head_mm": [0, 500]}, r"camera_head_mm must have shape \(3,\)"),
    ("camera-text", {**GOOD, "camera_head_mm": ["a", 0, 0]}, r"camera_head_mm must hold numbers"),
    ("lights-empty", {**GOOD, "lights_head_mm": []}, r"at least one"),
    ("lights-flat", {**GOOD, "lights_head_mm": [0, 0, 480]}, r"lights_head_mm must have shape \(3, 3\)"),
    ("lights-ragged", {**GOOD, "lights_head_mm": [[0, 0, 480], [1, 2]]}, r"lights_head_mm must hold numbers"),
    ("intensity-zero", {**GOOD, "light_intensity": 0}, r"positive"),
    ("intensity-inf", {**GOOD, "light_intensity": float("inf")}, r"positive"),
    ("intensity-text", {**GOOD, "light_intensity": "bright"}, r"must be a number"),
]


@pytest.mark.parametrize("d, problem", [pytest.param(d, p, id=i) for i, d, p in BAD])
def test_invalid_rigs_are_refused_with_the_key(d, problem):
    with pytest.raises(InvalidRig, match=problem) as e:
        Rig.from_dict(d, 4, source="my-rig.json")
    assert str(e.value).startswith("my-rig.json: ")
    assert "\n" not in str(e.value)


def test_the_good_rig_of_the_bad_list_is_fine():
    rig = Rig.from_dict(GOOD, 4)
    assert rig.n_lights == 1 and rig.width == 4 and rig.full_scale == 2.0


def test_rig_files_and_indices(tmp_path):
    with pytest.raises(InvalidRig, match="rig file not found"):
        Rig.load(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InvalidRig, match=r"bad\.json: is not valid JSON"):
        Rig.load(tmp_path / "bad.json")
    (tmp_path / "mine.json").write_text(json.dumps(GOOD))
    assert Rig.load(tmp_path / "mine.json", width=6).width == 6
    rig = Rig.from_dict(GOOD, 4)
    for light in (-1, 1):
        with pytest.raises(InvalidRig, match=r"0\.\.0"):
            rig.light_world(light)
    with pytest.raises(InvalidRig, match="mover_xy_mm"):
        rig.mover_xy(0)


# ---------------------------------------------------------- default rig
def test_default_rig_has_60_candidates_on_a_50_mm_grid_in_one_plane():
    rig = Rig.load(width=512)
    lights = rig.lights_head
    assert rig.n_lights == 60 and lights.shape == (60, 3)
    np.testing.assert_array_equal(lights[:, 2], 480.0)                 # one plane, z = 480
    np.testing.assert_array_equal(rig.camera_head, [0, 0, 500])
    assert rig.light_intensity == 250000.0
    np.testing.assert_allclose(rig.column_angles_deg[1], 360 / 512)
    # every candidate's nearest neighbour is exactly 50 mm away, and the grid is 6 x 10
    dist = np.linalg.norm(lights[:, None] - lights[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    np.testing.assert_allclose(dist.min(axis=1), 50.0)
    xs, ys = np.unique(lights[:, 0]), np.unique(lights[:, 1])
    assert len(xs) == 6 and len(ys) == 10
    np.testing.assert_allclose(np.diff(xs), 50.0)
    np.testing.assert_allclose(np.diff(ys), 50.0)
    assert len({(x, y) for x, y, _ in lights}) == 60
    # row-major, row 0 at the top (+Y), column 0 at -X, as the rig's "panel" says
    panel = rig.extra["panel"]
    assert (panel["columns"], panel["rows"], panel["pitch_mm"], panel["plane_z_mm"]) == (6, 10, 50.0, 480.0)
    idx = np.arange(60)
    np.testing.assert_array_equal(lights[:, 0], xs[idx % 6])
    np.testing.assert_array_equal(lights[:, 1], ys[::-1][idx // 6])
    # the panel is centred on the camera axis
    np.testing.assert_allclose(lights[:, :2].mean(axis=0), [0, 0])


def test_mover_table_is_a_copy_of_the_panel_grid():
    """The light mover's XY table is the panel grid up to a shift (and Y flipped): distances match."""
    rig = Rig.load(width=8)
    mover = np.array([rig.mover_xy(i) for i in range(60)])
    head = rig.lights_head[:, :2]
    dm = np.linalg.norm(mover[:, None] - mover[None], axis=-1)
    dh = np.linalg.norm(head[:, None] - head[None], axis=-1)
    np.testing.assert_allclose(dm, dh)
    assert mover.min() >= 0.0


def test_integers_beyond_int64_are_numbers_like_any_other():
    """JSON integers past int64 (hypothesis drew -2**63 - 1 for column_angles_deg.start) went into a numpy
    object array and a TypeError traceback; they are read as floats, or refused in one line."""
    base = Rig.load().to_dict()
    a = Rig.from_dict({**base, "column_angles_deg": {"start": -2**63 - 1, "step": 45.0}}, 8)
    assert np.all(np.isfinite(a.column_angles_deg)) and np.all(np.abs(a.column_angles_deg) < 360.0)
    with pytest.raises(InvalidRig, match="light_intensity must be positive"):
        Rig.from_dict({**base, "light_intensity": -2**70}, 8)


def test_load_keeps_the_rigs_own_columns_when_asked(tmp_path):
    """``Rig.load`` spreads ``width`` columns over a full turn; ``keep_columns`` reads the rig's own (a descending
    turn, a half turn, a list), as ``scripts/render_reference.py --rig`` renders on them."""
    half = {**GOOD, "column_angles_deg": {"start": -90.0, "step": 45.0}}
    (tmp_path / "half.json").write_text(json.dumps(half))
    np.testing.assert_allclose(Rig.load(tmp_path / "half.json", width=4).column_angles_deg, [-90, 0, 90, 180])
    rig = Rig.load(tmp_path / "half.json", width=4, keep_columns=True)
    np.testing.assert_allclose(rig.column_angles_deg, [-90, -45, 0, 45])
    assert rig.to_dict()["column_angles_deg"] == {"start": -90.0, "step": 45.0}
    listed = {**GOOD, "column_angles_deg": [350.0, 260.0, 170.0, 80.0]}
    (tmp_path / "down.json").write_text(json.dumps(listed))
    np.testing.assert_allclose(Rig.load(tmp_path / "down.json", width=4, keep_columns=True).column_angles_deg,
                               [350, 260, 170, 80])
    with pytest.raises(InvalidRig, match="lists 4 angles for width 5"):
        Rig.load(tmp_path / "down.json", width=5, keep_columns=True)

"""The cylindrical scanner head: column angles, camera and candidate lights.

Geometry follows the session contract (``docs/session_format.md``): world frame in millimetres, +Y up along the
rotation axis; a point ``p`` fixed on the head is at ``R(phi) p`` when the head is at angle ``phi``, with ``R`` the
right-handed rotation about +Y.  Column ``k`` of every image was taken at ``phi_k``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from core import limits
from core.errors import InvalidRig, InvalidSession
from core.session import candidates, jsonio

RIGS_DIR = Path(__file__).resolve().parents[2] / "resources" / "rigs"
DEFAULT_RIG = "cyberware3030"
#: most candidate lights a rig may list
MAX_LIGHTS = 4096
#: the camera must sit at least this far (mm) from the rotation axis it looks at
MIN_CAMERA_RADIUS_MM = 1.0
#: the farthest a camera, light or mover target may be from the scan volume's centre, mm (1e300 mm lit nothing)
MAX_HEAD_MM = limits.RANGES["head_mm"].hi
#: ``range_rows_mm`` when a rig does not give it
DEFAULT_ROWS_MM = {"top": 150.0, "bottom": -150.0}

def rotation_y(phi_rad: np.ndarray) -> np.ndarray:
    """Rotation matrices about +Y.

    Parameters
    ----------
    phi_rad : (n,) float, radians.

    Returns
    -------
    (n, 3, 3) float64, with ``x' = x cos + z sin``, ``z' = -x sin + z cos``.
    """
    phi = np.asarray(phi_rad, dtype=np.float64)
    c, s = np.cos(phi), np.sin(phi)
    r = np.zeros(phi.shape + (3, 3))
    r[..., 0, 0] = c
    r[..., 0, 2] = s
    r[..., 1, 1] = 1.0
    r[..., 2, 0] = -s
    r[..., 2, 2] = c
    return r


def _normalize(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n[..., None], n


@dataclass
class Rig:
    """A calibrated cylindrical head.

    Attributes
    ----------
    column_angles_deg : (W,) float64, degrees, head angle of every column.
    camera_head : (3,) float64, mm, camera position in the head frame.
    lights_head : (n_lights, 3) float64, mm, candidate light positions.
    light_intensity : float, light strength times camera gain (contract units).
    extra : every other key of the rig JSON, kept verbatim on rewrite
        (for example ``range_rows_mm``, ``sensor_full_scale``, ``mover_xy_mm``).
    column_spec : how the angles were given (``{"start", "step"}`` or a list),
        so that a rewrite keeps the form.
    """

    column_angles_deg: np.ndarray
    camera_head: np.ndarray
    lights_head: np.ndarray
    light_intensity: float
    extra: dict[str, Any] = field(default_factory=dict)
    column_spec: Any = None

    # ------------------------------------------------------------------ I/O
    @classmethod
    def from_dict(cls, d: Any, width: int, *, source: str = "rig") -> Rig:
        """Build a rig from the ``rig`` object of a manifest or a rig file.

        Raises
        ------
        InvalidRig naming ``source`` and the faulty key.
        """
        if not isinstance(d, dict):
            raise InvalidRig(f"{source}: 'rig' must be a JSON object")
        if d.get("type", "cylindrical") != "cylindrical":
            raise InvalidRig(f"{source}: rig type {d.get('type')!r} is not supported (only 'cylindrical')")
        for key in ("column_angles_deg", "camera_head_mm", "lights_head_mm", "light_intensity"):
            if key not in d:
                raise InvalidRig(f"{source}: no '{key}'")
        spec = d["column_angles_deg"]
        angles = _column_angles(spec, width, source)
        camera = _position(d["camera_head_mm"], f"{source}: camera_head_mm")
        if np.hypot(camera[0], camera[2]) < MIN_CAMERA_RADIUS_MM:
            raise InvalidRig(f"{source}: camera_head_mm {camera.tolist()} lies on the rotation axis: "
                             f"the camera must be at least {MIN_CAMERA_RADIUS_MM:g} mm from it")
        lights_raw = d["lights_head_mm"]
        if not isinstance(lights_raw, list) or not 0 < len(lights_raw) <= MAX_LIGHTS:
            raise InvalidRig(f"{source}: lights_head_mm must list at least one candidate light (at most {MAX_LIGHTS})")
        lights = _float_array(lights_raw, (len(lights_raw), 3), f"{source}: lights_head_mm", finite=False)
        for i, p in enumerate(lights):
            _position(p, f"{source}: lights_head_mm[{i}] (candidate light {i})")
        candidates.check_distinct(lights, "lights_head_mm", source)
        raw = d["light_intensity"]
        if not _is_number(raw):
            raise InvalidRig(f"{source}: light_intensity must be a number, got {raw!r}")
        intensity = _finite(raw)
        if intensity is None or intensity <= 0:
            raise InvalidRig(f"{source}: light_intensity must be positive and finite, got {raw!r}")
        _within("light_intensity", intensity, f"{source}: light_intensity")
        _check_extras(d, len(lights_raw), source)
        known = {"type", "column_angles_deg", "camera_head_mm", "lights_head_mm", "light_intensity"}
        extra = {k: v for k, v in d.items() if k not in known}
        return cls(angles, camera, lights, intensity, extra, spec)

    def to_dict(self) -> dict[str, Any]:
        """The rig as the manifest's ``rig`` object (unknown keys kept)."""
        spec = self.column_spec
        if spec is None:
            spec = [float(a) for a in self.column_angles_deg]
        return {
            "type": "cylindrical",
            "column_angles_deg": spec,
            "camera_head_mm": [float(x) for x in self.camera_head],
            "lights_head_mm": [[float(x) for x in p] for p in self.lights_head],
            "light_intensity": float(self.light_intensity),
            **self.extra,
        }

    @classmethod
    def load(cls, name_or_path: str | Path = DEFAULT_RIG, width: int = 512, *, keep_columns: bool = False) -> Rig:
        """Load a rig: a name in ``resources/rigs``, a rig JSON file or a ``session.json``; its columns ``width`` steps
        over a full turn its way round, or its own (``keep_columns``; a list, a session's of this ``width``)."""
        text = str(name_or_path)
        if not text.strip():
            raise InvalidRig("no rig given: name one in resources/rigs or give a rig JSON file")
        p = Path(name_or_path)
        if not p.suffix and "/" not in text:   # a name: resources/rigs/NAME.json
            p = RIGS_DIR / f"{name_or_path}.json"
        if not os.path.lexists(p) or p.is_dir():
            raise InvalidRig(f"{p}: " + ("is a folder, not a rig file" if p.is_dir() else "rig file not found"))
        try:
            d = jsonio.load(p, "rig file")
        except InvalidSession as e:
            raise InvalidRig(str(e)) from None
        if isinstance(d, dict) and isinstance(d.get("rig"), dict) and "lights_head_mm" not in d:
            keep_columns |= d.get("width") == width     # a session's session.json: the rig it records, its columns
            d = d["rig"]
        rig = cls.from_dict(d, width, source=str(p))
        return rig if keep_columns or isinstance(rig.column_spec, list) else rig.with_width(width)

    def with_width(self, width: int) -> Rig:
        """The same head sampled with ``width`` equal steps over 360 degrees from its first column, its way round."""
        start = float(self.column_angles_deg[0]) if self.width else 0.0
        down = self.width > 1 and (float(self.column_angles_deg[1]) - start + 180.0) % 360.0 - 180.0 < 0  # is_periodic
        step = (-360.0 if down else 360.0) / width
        return Rig(start + step * np.arange(width, dtype=np.float64), self.camera_head.copy(), self.lights_head.copy(),
                   self.light_intensity, dict(self.extra), {"start": start, "step": step})

    # ------------------------------------------------------------ geometry
    @property
    def width(self) -> int:
        return int(self.column_angles_deg.shape[0])

    @property
    def n_lights(self) -> int:
        return int(self.lights_head.shape[0])

    @property
    def full_scale(self) -> float:
        """Sensor saturation level in contract units (``sensor_full_scale``, default 2)."""
        return float(self.extra.get("sensor_full_scale", 2.0))

    def rotations(self) -> np.ndarray:
        """(W, 3, 3) float64: head-to-world rotation of every column."""
        return rotation_y(np.deg2rad(self.column_angles_deg))

    def head_to_world(self, p_head: np.ndarray) -> np.ndarray:
        """World position of a head-fixed point in every column.

        Parameters
        ----------
        p_head : (3,) mm.

        Returns
        -------
        (W, 3) float64, mm.
        """
        return self.rotations() @ np.asarray(p_head, dtype=np.float64)

    def row_heights(self, height: int) -> np.ndarray:
        """(height,) mm: where on the axis each row's camera ray aims (top row first; ``range_rows_mm``)."""
        rows = self.extra.get("range_rows_mm", DEFAULT_ROWS_MM)
        top, bottom = float(rows["top"]), float(rows["bottom"])
        return top - (np.arange(height) + 0.5) * (top - bottom) / height

    def camera_rays(self, height: int) -> tuple[np.ndarray, np.ndarray]:
        """Origins (height, W, 3) mm (a read-only broadcast of each column's camera) and unit directions
        (height, W, 3) of every pixel's camera ray: column k's camera towards (0, y_h, 0) on the axis,
        y from :meth:`row_heights`."""
        cam = self.camera_world()
        target = np.zeros((height, 1, 3))
        target[:, 0, 1] = self.row_heights(height)
        d = target - cam[None]
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return np.broadcast_to(cam[None], d.shape), d

    def camera_world(self) -> np.ndarray:
        """(W, 3) float64 mm: the camera in every column."""
        return self.head_to_world(self.camera_head)

    def light_world(self, light: int) -> np.ndarray:
        """(W, 3) float64 mm: candidate ``light`` in every column."""
        self.check_light(light)
        return self.head_to_world(self.lights_head[light])

    def lights_world(self) -> np.ndarray:
        """(n_lights, W, 3) float64 mm: every candidate in every column."""
        return np.einsum("wij,lj->lwi", self.rotations(), self.lights_head)

    def view_vectors(self, points: np.ndarray) -> np.ndarray:
        """Unit vectors from surface points to the camera of their column.

        Parameters
        ----------
        points : (H, W, 3) mm, world frame; NaN where invalid.

        Returns
        -------
        (H, W, 3) float64, unit; NaN where ``points`` is NaN.
        """
        v, _ = _normalize(self.camera_world()[None, :, :] - points)
        return v

    def light_vectors(self, points: np.ndarray, light: int) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors to light ``light`` and distances, per pixel.

        Parameters
        ----------
        points : (H, W, 3) mm, world frame.

        Returns
        -------
        L : (H, W, 3) float64, unit.
        d : (H, W) float64, mm.
        """
        return _normalize(self.light_world(light)[None, :, :] - points)

    def check_light(self, light: int) -> None:
        if not (0 <= int(light) < self.n_lights):
            raise InvalidRig(f"light {light} is not a candidate (this rig has 0..{self.n_lights - 1})")

    def mover_xy(self, light: int) -> tuple[float, float]:
        """Light-mover XY (mm) of a candidate, from the rig's ``mover_xy_mm`` table."""
        self.check_light(light)
        table = self.extra.get("mover_xy_mm")
        if table is None:
            raise InvalidRig("rig has no 'mover_xy_mm' table: the light mover cannot be driven")
        x, y = table[int(light)]
        return float(x), float(y)


def _is_number(x: Any) -> TypeGuard[int | float]:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _finite(value: Any) -> float | None:
    """A JSON number (not a bool, not a string) as a finite float; None for anything else, an integer
    beyond float64 (10**400) included."""
    if not _is_number(value):
        return None
    try:
        f = float(value)
    except OverflowError:
        return None
    return f if np.isfinite(f) else None


def _number(value: Any, what: str) -> float:
    """A finite JSON number (not a bool, not a string), or InvalidRig naming ``what``."""
    f = _finite(value)
    if f is None:
        raise InvalidRig(f"{what} must be a finite number, got {value!r}")
    return f


def _column_angles(spec: Any, width: int, source: str) -> np.ndarray:
    """(width,) degrees from the rig's ``column_angles_deg``: ``{start, step}`` or a list."""
    if isinstance(spec, dict):
        start, step = spec.get("start"), spec.get("step")
        first, pitch = _finite(start), _finite(step)
        if first is None or pitch is None:
            raise InvalidRig(f"{source}: column_angles_deg needs numeric 'start' and 'step' (finite), "
                             f"got {start!r} and {step!r}")
        start, step = _turn(first), _turn(pitch)
        if step == 0:
            raise InvalidRig(f"{source}: column_angles_deg.step must be non-zero modulo 360 (got {spec['step']!r}: "
                             "every column at the same angle)")
        turn = abs(step) % 360.0          # 359.99999 is a step of -1e-5
        _within("column_step_deg", min(turn, 360.0 - turn), f"{source}: column_angles_deg.step {spec['step']!r}: by")
        return start + step * np.arange(width, dtype=np.float64)
    elif isinstance(spec, list):
        if len(spec) != width:
            raise InvalidRig(f"{source}: column_angles_deg lists {len(spec)} angles for width {width}")
        a = _float_array(spec, (width,), f"{source}: column_angles_deg")
        return np.where(np.abs(a) >= 360.0, np.fmod(a, 360.0), a)
    raise InvalidRig(f"{source}: column_angles_deg must be {{start, step}} or a list of {width} numbers")


def _within(name: str, value: Any, what: str) -> float:
    """``value``, a number in its physical range (:data:`core.limits.RANGES`), or InvalidRig saying ``what``."""
    why = limits.problem(name, v := _number(value, what))
    if why is not None:
        raise InvalidRig(f"{what} {why}")
    return v


def _turn(deg: float) -> float:
    """``deg`` modulo 360, exactly (``math.fmod``; sign kept), when it is a turn or more: angles are read
    modulo 360, and 1e300 degrees times a column index or in radians would be all rounding error."""
    return math.fmod(deg, 360.0) if abs(deg) >= 360.0 else deg


def _position(value: Any, what: str) -> np.ndarray:
    """(3,) mm of a camera or light on the head: finite numbers within :data:`MAX_HEAD_MM`, or InvalidRig."""
    v = value if isinstance(value, np.ndarray) else _float_array(value, (3,), what, finite=False)
    if not np.all(np.isfinite(v)):
        raise InvalidRig(f"{what} holds a non-finite number ({float(v[~np.isfinite(v)][0])})")
    if np.abs(v).max() > MAX_HEAD_MM:
        raise InvalidRig(f"{what} {[float(f'{x:.6g}') for x in v]} mm: more than {MAX_HEAD_MM:g} mm (100 m) from "
                         f"the centre of the scan volume, not a place on the scanner head (positions are in mm)")
    return v


def _float_array(value: Any, shape: tuple[int, ...], what: str, *, finite: bool = True) -> np.ndarray:
    """Nested JSON lists of numbers in ``shape`` as float64 (bools and strings refused; non-finite ones too,
    unless ``finite`` is False: the caller names the row)."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, list):
            stack.extend(v)
        elif not _is_number(v):
            raise InvalidRig(f"{what} must hold numbers in shape {shape}, found {v!r}")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InvalidRig(f"{what} must hold numbers in shape {shape}") from None
    if a.shape != shape:
        raise InvalidRig(f"{what} must have shape {shape}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise InvalidRig(f"{what} holds a non-finite number ({float(a[~np.isfinite(a)].flat[0])})")
    return a


def is_periodic(rig: Rig) -> bool:
    """Whether the columns cover 360 degrees, so the image wraps around.

    Angles are compared modulo 360: each column-to-column step is taken in
    (-180, 180], so a list that passes 360 -> 0 (a turn started at 28
    degrees, written modulo 360) spans the same turn as its ``{start, step}``
    form.  Periodic when every step turns the same way and the W steps of
    the mean size make one full turn, within half a step.
    """
    a = np.asarray(rig.column_angles_deg, dtype=np.float64)
    if len(a) < 2:
        return False
    steps = (np.diff(a) + 180.0) % 360.0 - 180.0
    if not (np.all(steps > 0) or np.all(steps < 0)):
        return False
    step = abs(float(steps.sum())) / (len(a) - 1)
    return bool(abs(step * len(a) - 360.0) < 0.5 * step)


def _check_extras(d: dict[str, Any], n_lights: int, source: str) -> None:
    """The optional keys the product reads: sensor_full_scale, range_rows_mm, mover_xy_mm."""
    if "sensor_full_scale" in d:       # positive, then within its range
        _within("sensor_full_scale", d["sensor_full_scale"], f"{source}: sensor_full_scale")
    if "range_rows_mm" in d:
        rows = d["range_rows_mm"]
        if not isinstance(rows, dict):
            raise InvalidRig(f"{source}: range_rows_mm must be {{\"top\": mm, \"bottom\": mm}}")
        top, bottom = (_within("head_mm", rows.get(k), f"{source}: range_rows_mm.{k}") for k in ("top", "bottom"))
        if top <= bottom:
            raise InvalidRig(f"{source}: range_rows_mm.top must be above range_rows_mm.bottom")
    if "mover_xy_mm" in d:
        if not isinstance(d["mover_xy_mm"], list):
            raise InvalidRig(f"{source}: mover_xy_mm must list one [x, y] per candidate light")
        xy = np.abs(_float_array(d["mover_xy_mm"], (n_lights, 2), f"{source}: mover_xy_mm"))
        _within("head_mm", float(xy.max()), f"{source}: mover_xy_mm of light {int(xy.max(axis=1).argmax())} reaches")
        candidates.check_distinct(np.asarray(d["mover_xy_mm"], dtype=np.float64), "mover_xy_mm", source)

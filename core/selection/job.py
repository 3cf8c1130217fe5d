"""Light selection of a session folder: normals, range mesh, measurability, greedy.

:func:`select_session` runs the chain of ``docs/selection.md`` on a session
and returns a :class:`SessionSelection` whose ``to_json()`` is ``selection.json``.
"""

from __future__ import annotations

from collections.abc import Generator, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.errors import InvalidInput
from core.progress import Progress
from core.scene import TARGET_DEG, RangeMesh, WindowChoice, choose_window, quadratic_normals
from core.selection.greedy import TR, TR_DIFFUSE, Selection, Step, check_thresholds, greedy
from core.selection.measurability import TH1_DEG, TH2_DEG, Measurability, predict
from core.session import Session, is_periodic
from core.session.values import is_normal_window

#: window (pixels) of the quadratic normal fit: ``"auto"`` picks it from the scan's range noise,
#: docs/method.md's 5 unless the scan is noisy (:mod:`core.scene.normal_window`)
NORMAL_WINDOW: int | str = "auto"

def check_normal_window(w: int | str, *, auto: bool = True) -> None:
    """Raise :class:`InvalidInput` unless ``w`` is an odd integer from 3 to 15 (or ``"auto"``)."""
    if auto and w == "auto":
        return
    if not is_normal_window(w):
        raise InvalidInput(f"the normal window must be an odd number of pixels from 3 to 15"
                           f"{' or auto' if auto else ''}, got {w!r}", param="normal_window")



@dataclass
class SessionSelection:
    """Everything :func:`select_session` computed (kept for pictures and the GUI)."""

    selection: Selection
    measurability: Measurability
    normals: np.ndarray
    mesh: RangeMesh
    normal_window: int = 5
    window_choice: WindowChoice | None = None
    excluded: tuple[int, ...] = ()

    def to_json(self) -> dict[str, Any]:
        d = self.selection.to_json()
        if self.excluded:
            d["excluded"] = sorted(self.excluded)
        d["normal_window"] = int(self.normal_window)
        if self.window_choice is not None:
            c = self.window_choice
            d["normal_window_auto"] = {"range_noise_mm": round(c.range_noise_mm, 4),
                                       "normal_noise_deg": round(c.normal_noise_deg, 3), "target_deg": TARGET_DEG}
        d["pixels"] = int(self.measurability.surface.sum())
        d["pixels_without_normal"] = int(np.count_nonzero(self.measurability.surface
                                                          & np.isnan(self.normals[..., 0])))
        return d


def select_session(session: Session, th1_deg: float = TH1_DEG, th2_deg: float = TH2_DEG, tr: float = TR,
                   *, tr_diffuse: float = TR_DIFFUSE, normal_window: int | str = NORMAL_WINDOW, prune: bool = True,
                   exclude: Iterable[int] = ()) -> Generator[Progress | Step, None, SessionSelection]:
    """Normals, range mesh, measurability and greedy selection for a session folder.

    ``normal_window`` is the window of the quadratic normal fit (pixels, odd, 3 - 15), or
    ``"auto"``: the smallest from 5 up whose normals the scan's own range
    noise scatters by less than ``TARGET_DEG`` (:func:`core.scene.normal_window.choose_window`;
    a noisy scan otherwise needs many more lights, ``docs/selection.md``).  ``exclude``: candidates never
    chosen (a light mover cannot reach them), written as ``excluded``.  The window used is written to
    ``selection.json`` (``normal_window``) so that the estimation fits its normals with the same window
    (crease-aware there, and from points smoothed along their rays on a noisy scan: they differ at creases).

    Yields
    ------
    Progress (stages ``normals``, ``mesh``, ``shadows``, ``selection``) and
    each :class:`Step` as it is chosen.

    Returns
    -------
    SessionSelection; ``to_json()`` gives ``selection.json``.

    Raises
    ------
    InvalidInput for thresholds out of range, a rig without candidates or a
    range image without any surface.
    """
    check_thresholds(th1_deg, th2_deg, tr, tr_diffuse)
    check_normal_window(normal_window)
    rig = session.rig
    if rig.n_lights == 0:
        raise InvalidInput(f"{session.root}: the rig has no candidate light positions to select from")
    points = session.points
    range_file = session.path_of(session.manifest["range"])
    if not np.any(session.valid):
        raise InvalidInput(f"{range_file}: no valid range pixel (scan the object first)")
    wrap = is_periodic(rig)
    cam = rig.camera_world()
    yield Progress("normals", 0, 1)
    choice = choose_window(points, wrap=wrap) if normal_window == "auto" else None
    w = choice.w if choice is not None else int(normal_window)
    normals = quadratic_normals(points, cam, w, wrap=wrap)
    yield Progress("normals", 1, 1)
    mesh = RangeMesh(points, cam, wrap=wrap)
    if mesh.n_triangles == 0:
        raise InvalidInput(f"{range_file}: no four neighbouring valid pixels, so no surface mesh for shadows")
    yield Progress("mesh", 1, 1)
    meas = yield from predict(points, normals, rig, mesh, th1_deg, th2_deg)
    excluded = tuple(sorted({int(x) for x in exclude}))
    job = greedy(meas.without(excluded), tr, tr_diffuse=tr_diffuse, prune=prune)
    while True:
        try:
            step = next(job)
        except StopIteration as stop:
            selection = stop.value
            break
        yield step
        yield Progress("selection", step.number, rig.n_lights)
    yield Progress("selection", len(selection.steps), len(selection.steps))
    return SessionSelection(selection, meas, normals, mesh, w, choice, excluded)

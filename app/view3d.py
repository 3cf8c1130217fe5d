"""The 3-D view: the range mesh as it is scanned, the camera, and the candidate lights.

A pyvistaqt ``QtInteractor`` embedded in our widget (never subclassed, closed by
:meth:`SceneView.close_interactor` from the window's ``closeEvent``).  The mesh is
:class:`core.scene.RangeMesh` of the points received so far, rebuilt at most every
``refresh_ms``; every redraw goes through one coalescing timer (:meth:`SceneView.refresh`),
never straight from a slot.  Candidates are drawn at their head-frame positions (head at angle
0): grey-blue, excluded dark red, selected yellow and numbered, the mover's current light green;
those outside the mover's travel dark grey (orange if a saved selection names one), said in a legend.
:func:`frame_camera` frames object, camera and panel from :data:`VIEW_FROM` (when a scan or a
session starts or ends, the rig changes, or on a resize until the operator turns the view).
docs/gui.md, "Workflow".
"""

from __future__ import annotations

import os
from collections.abc import Sequence

os.environ.setdefault("QT_API", "pyside6")

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402
from PySide6.QtCore import QTimer  # noqa: E402
from PySide6.QtGui import QResizeEvent  # noqa: E402
from PySide6.QtWidgets import QVBoxLayout, QWidget  # noqa: E402
from pyvistaqt import QtInteractor  # noqa: E402

from app.rig_controller import RigController  # noqa: E402
from app.selection_controller import SelectionController  # noqa: E402
from core.scene import display_mesh_job  # noqa: E402
from core.textlist import names  # noqa: E402

#: RGB 0..255 of the markers (flat, unlit: a screenshot shows exactly these)
CANDIDATE = (90, 110, 160)
EXCLUDED = (120, 20, 20)
SELECTED = (255, 210, 0)
CURRENT = (40, 220, 60)
#: outside the light mover's travel (``mover.unreachable``): never chosen, never captured
UNREACHABLE = (72, 72, 78)
#: a saved selection's light outside the travel: Capture selected refuses it
SELECTED_UNREACHABLE = (255, 120, 0)
#: what the legend (3-D view and candidate panel) says of :data:`UNREACHABLE` candidates
UNREACHABLE_TEXT = "outside the mover's travel"
CAMERA = (230, 230, 230)
MESH = (200, 170, 140)
BACKGROUND = (30, 30, 40)

#: head-frame direction from the scene towards the eye of the default view: in front of the camera
#: (-z, where it looks), above it (+y) and to the side (+x) far enough that the object is not drawn
#: over the panel
VIEW_FROM = (0.4, 0.55, -1.0)
VIEW_UP = (0.0, 1.0, 0.0)
#: smallest width of the 3-D view, px
MIN_WIDTH = 280
#: vertical field of view of the default view, degrees (wider than VTK's 30: the eye comes closer,
#: so the object, nearer than the panel, is drawn larger)
VIEW_ANGLE = 45.0
#: before anything is scanned the view keeps a cube about the axis of this half-side in sight,
#: as a share of the camera's distance from the axis
OBJECT_SHARE = 0.25


def frame_camera(points: np.ndarray, view_from: Sequence[float], view_up: Sequence[float], view_angle_deg: float,
                 aspect: float, margin: float = 0.04) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A perspective camera looking along ``-view_from`` that fits ``points`` tightly.

    Parameters
    ----------
    points : (N, 3) float, mm; what must be in view.
    view_from : (3,) direction from the scene towards the eye (any length).
    view_up : (3,) rough up direction of the picture (not parallel to ``view_from``).
    view_angle_deg : vertical field of view, degrees (VTK's view angle).
    aspect : width / height of the view, > 0.
    margin : share of the half-width and half-height left empty around the points.

    Returns
    -------
    position, focal_point, up : (3,) float each, mm (``up`` orthogonal to the view direction).
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    d = np.asarray(view_from, float)
    d = d / np.linalg.norm(d)
    r = np.cross(np.asarray(view_up, float), d)
    r = r / np.linalg.norm(r)
    u = np.cross(d, r)
    ty = np.tan(np.radians(view_angle_deg) / 2) * (1 - margin)
    tx = ty * aspect
    f = 0.5 * (pts.min(axis=0) + pts.max(axis=0))

    def distance(f: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        q = pts - f
        x, y, z = q @ r, q @ u, q @ d
        return float(np.max(np.maximum(z + np.abs(x) / tx, z + np.abs(y) / ty))), x, y, z

    for _ in range(4):                  # centre the picture of the points (perspective shifts it)
        dist, x, y, z = distance(f)
        depth = np.maximum(dist - z, 1e-9 * dist)
        sx, sy = x / depth, y / depth
        f = f + r * dist * 0.5 * (sx.max() + sx.min()) + u * dist * 0.5 * (sy.max() + sy.min())
    dist = distance(f)[0]
    return f + d * dist, f, u


def unreachable_legend(out: frozenset[int], saved_out: list[int]) -> str:
    """The legend of the candidates outside the mover's travel ``out``; "" when there is none."""
    if not out:
        return ""
    text = f"dark grey: {len(out)} candidate(s) {UNREACHABLE_TEXT}"
    if saved_out:
        text += f"\norange: the saved selection's light(s) {names(saved_out)}, which Capture selected refuses"
    return text


class SceneView(QWidget):
    """The central 3-D view of the window.

    Every change (a range column, a new session, a selection step, a moved
    light) only marks the view dirty; one single-shot timer then rebuilds
    what changed and renders once, so a burst of signals costs one render and
    no slot renders synchronously (the event loop keeps answering).

    Parameters
    ----------
    rig : the rig controller (scan points, rig, current light).
    selection : the selection controller (chosen and excluded lights).
    refresh_ms : shortest time between two redraws while columns or steps arrive.
    """

    def __init__(self, rig: RigController, selection: SelectionController, parent: QWidget | None = None,
                 *, refresh_ms: int = 100):
        super().__init__(parent)
        self.rig = rig
        self.selection = selection
        self.refresh_ms = refresh_ms
        # no auto_update: pyvistaqt would re-render every 200 ms; we render when something changed
        self.plotter = QtInteractor(self, auto_update=False)
        self.plotter.set_background([c / 255 for c in BACKGROUND])
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.plotter.interactor)
        self.setMinimumWidth(MIN_WIDTH)
        self._framed: tuple[tuple[float, ...], ...] | None = None   # the camera the last fit set
        self._framed_rig: object = None
        self.n_triangles = 0
        self.n_renders = 0
        self.range_shown = True         # False while another layer draws the session's model
        self._mesh_again = False        # the mesh is asked for again while one is being built
        self._mesh_gen = 0              # counts the clears: a mesh built before one is not drawn
        self._closed = False
        self._dirty: set[str] = set()
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self.refresh)
        rig.scan_updated.connect(self._scan_updated)
        for sig in (rig.devices_changed, rig.session_changed, rig.light_moved, selection.step,
                    selection.steps_replaced, selection.reference, selection.excluded_changed,
                    selection.unreachable_changed):
            sig.connect(self._markers_changed)
        for sig in (rig.devices_changed, rig.session_changed):
            sig.connect(self._rig_maybe_changed)
        self._dirty = {"markers", "fit"}
        self.refresh()

    # ---------------------------------------------------------- refresh
    def _request(self, what: str, delay_ms: int) -> None:
        """Mark ``what`` ("mesh", "markers", "fit") dirty; redraw within ``delay_ms``."""
        if self._closed:
            return
        self._dirty.add(what)
        if not self._timer.isActive() or self._timer.remainingTime() > delay_ms:
            self._timer.start(delay_ms)

    def request_render(self) -> None:
        """Render at the next turn of the event loop, together with whatever else is dirty (one render)."""
        self._request("render", 0)

    def _scan_updated(self, k: int) -> None:
        if k < 0:                       # a new scan or another session: rebuild and fit at the next turn
            self._request("mesh", 0)
            self._request("fit", 0)
        else:                           # one more column: at most one rebuild per refresh_ms
            self._request("mesh", self.refresh_ms)

    def _markers_changed(self, *_: object) -> None:
        self._request("markers", self.refresh_ms)

    def _rig_maybe_changed(self, *_: object) -> None:
        if self.rig.rig is not self._framed_rig:      # another scanner or session: other geometry
            self._request("fit", 0)

    def drop_pending_fit(self) -> None:
        """An explicit camera (a preset view) is about to be set: a fit still pending must not replace it."""
        self._dirty.discard("fit")

    def camera_untouched(self) -> bool:
        """True while the camera is the one the last fit set (the operator has not moved it)."""
        c = self.plotter.camera
        now = (tuple(c.position), tuple(c.focal_point), tuple(c.up))
        return self._framed is not None and bool(np.allclose(np.array(now), np.array(self._framed)))

    def resizeEvent(self, e: QResizeEvent) -> None:
        """Refit on a resize (the aspect changed) unless the operator has moved the camera."""
        super().resizeEvent(e)
        if self.camera_untouched():
            self._request("fit", 0)

    def refresh(self) -> None:
        """Rebuild what is dirty and render once (no-op once closed)."""
        if self._closed:
            return
        dirty, self._dirty = self._dirty, set()
        self._timer.stop()
        if "mesh" in dirty:
            self._build_mesh()
        if "markers" in dirty:
            self._build_markers()
        if "fit" in dirty:
            self._fit()
        if dirty:
            self.plotter.renderer.ResetCameraClippingRange()   # actors added since the camera was set stay in depth
            self.plotter.render()
            self.n_renders += 1

    # -------------------------------------------------------------- mesh
    def update_mesh(self) -> None:
        """Rebuild the mesh from the points received so far and render."""
        self._dirty.add("mesh")
        self.refresh()

    def show_range(self, on: bool) -> None:
        """Draw the plain range mesh (True), or leave it to a layer that draws the textured model (False).

        The camera's cone is hidden with the range mesh: the model's front view looks from where the scanner's
        camera is.
        """
        if on != self.range_shown:
            self.range_shown = on
            self._request("mesh", 0)
            self._request("markers", 0)

    def _build_mesh(self) -> None:
        """Start building the mesh of the points received so far in a worker (``range_mesh`` job).

        Built in the GUI thread it held the event loop 0.5-1.2 s on a 512 x 256 session; a request
        while one builds is built once that one ends (the newest points).
        """
        pts = self.rig.scan_points
        if not self.range_shown or pts is None or not np.any(~np.isnan(pts[..., 0])):
            self._mesh_again = False
            self._mesh_gen += 1                       # a mesh still being built is not drawn
            self.rig.jobs.cancel("range_mesh")
            self.plotter.remove_actor("range", render=False)
            if self.range_shown:
                self.n_triangles = 0
            return
        jobs = self.rig.jobs
        if jobs.busy("range_mesh"):
            self._mesh_again = True
            return
        self._mesh_again = False
        gen = self._mesh_gen
        jobs.start("range_mesh", display_mesh_job, pts.copy(), self.rig.rig.camera_world(),
                   on_result=lambda mesh: self._mesh_ready(mesh, gen), on_end=self._mesh_ended,
                   on_error=lambda e: self.rig.notifier.report(e, once=True))

    def _mesh_ready(self, mesh: tuple[np.ndarray, np.ndarray], gen: int) -> None:
        vertices, faces = mesh          # drawn even when newer points wait: it is newer than the one shown
        if self._closed or gen != self._mesh_gen or not self.range_shown:
            return
        self.n_triangles = len(faces) // 4
        if self.n_triangles == 0:
            self.plotter.add_mesh(pv.PolyData(vertices), name="range", color=[c / 255 for c in MESH], point_size=3,
                                  render=False)
        else:
            self.plotter.add_mesh(pv.PolyData(vertices, faces), name="range", color=[c / 255 for c in MESH],
                                  smooth_shading=False, render=False)
        self.request_render()

    def _mesh_ended(self) -> None:
        if self._mesh_again and not self._closed:
            self._request("mesh", 0)

    def fit_view(self) -> None:
        """Frame the object, the camera and the light panel (see :func:`frame_camera`) and render."""
        self._dirty.add("fit")
        self.refresh()

    def framed_points(self) -> np.ndarray:
        """(N, 3) float, mm, head frame: what the default view keeps in sight.

        The corners of the mesh's bounding box (of the points scanned so far; before any, a cube about
        the axis of half-side :data:`OBJECT_SHARE` of the camera's distance), the candidates (with
        room for their numbers above them) and the head's camera.
        """
        rig = self.rig.rig
        lights = np.asarray(rig.lights_head, float)
        camera = np.asarray(rig.camera_head, float)
        pts = self.rig.scan_points
        p = np.empty((0, 3)) if pts is None else pts.reshape(-1, 3)
        p = p[~np.isnan(p[:, 0])]
        if len(p):
            lo, hi = p.min(axis=0), p.max(axis=0)
        else:
            hi = np.full(3, OBJECT_SHARE * float(np.linalg.norm(camera)))
            lo = -hi
        corners = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)], float)
        return np.vstack([lights, lights + [0.0, 30.0, 0.0], camera[None], corners])

    def _fit(self) -> None:
        w, h = self.plotter.interactor.width(), self.plotter.interactor.height()
        cam = self.plotter.camera
        cam.view_angle = VIEW_ANGLE
        pos, focal, up = frame_camera(self.framed_points(), VIEW_FROM, VIEW_UP, VIEW_ANGLE,
                                      w / h if w > 0 and h > 0 else 1.0)
        cam.position, cam.focal_point, cam.up = tuple(pos), tuple(focal), tuple(up)
        self.plotter.renderer.ResetCameraClippingRange()
        self._framed = (tuple(cam.position), tuple(cam.focal_point), tuple(cam.up))
        self._framed_rig = self.rig.rig

    # ----------------------------------------------------------- markers
    def marker_colours(self) -> np.ndarray:
        """(n_lights, 3) uint8 colour of every candidate marker in the current state."""
        n = self.rig.rig.n_lights
        col = np.tile(np.array(CANDIDATE, np.uint8), (n, 1))
        out = self.selection.unreachable
        col[sorted(i for i in self.selection.excluded if i < n)] = EXCLUDED
        col[sorted(i for i in out if 0 <= i < n)] = UNREACHABLE
        col[[i for i in self.selection.lights if i < n]] = SELECTED
        col[[i for i in self.selection.lights if i < n and i in out]] = SELECTED_UNREACHABLE
        if self.rig.light is not None:
            col[self.rig.light] = CURRENT
        return col

    def update_markers(self) -> None:
        """Draw the camera and the candidates (selected ones numbered in selection order) and render."""
        self._dirty.add("markers")
        self.refresh()

    def _build_markers(self) -> None:
        rig = self.rig.rig
        lights = pv.PolyData(np.asarray(rig.lights_head, float))
        lights["rgb"] = self.marker_colours()
        self.plotter.add_mesh(lights, name="lights", scalars="rgb", rgb=True, render_points_as_spheres=True,
                              point_size=16, lighting=False, render=False)
        if self.range_shown:
            cam = pv.Cone(center=tuple(rig.camera_head), direction=tuple(-rig.camera_head), height=60, radius=25)
            self.plotter.add_mesh(cam, name="camera", color=[c / 255 for c in CAMERA], lighting=False, render=False)
        else:
            self.plotter.remove_actor("camera", render=False)
        chosen = self.selection.lights
        if chosen:
            self.plotter.add_point_labels(np.asarray(rig.lights_head[chosen], float) + [0.0, 18.0, 0.0],
                                          [str(i + 1) for i in range(len(chosen))], name="numbers",
                                          font_size=14, text_color="white", shape=None, show_points=False,
                                          always_visible=True, render=False)
        else:
            self.plotter.remove_actor("numbers", render=False)
        if (text := unreachable_legend(self.selection.unreachable, self.selection.saved_unreachable())):
            self.plotter.add_text(text, position="lower_left", font_size=10, color=[c / 255 for c in CAMERA],
                                  name="legend", render=False)
        else:
            self.plotter.remove_actor("legend", render=False)

    def close_interactor(self) -> None:
        """Close the QtInteractor (call from the window's closeEvent)."""
        if not self._closed:
            self._closed = True
            self._timer.stop()
            self._dirty.clear()
            self.plotter.close()

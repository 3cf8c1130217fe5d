"""The 3-D view: the range mesh as it is scanned, the camera, and the candidate lights.

A pyvistaqt ``QtInteractor`` embedded in our widget (never subclassed, closed
by :meth:`SceneView.close_interactor` from the window's ``closeEvent``).
The mesh is :class:`core.rangemesh.RangeMesh` of the points received so far,
rebuilt at most every ``refresh_ms`` while columns arrive; every redraw goes
through one coalescing timer (:meth:`SceneView.refresh`), never straight
from a slot.  Candidates are drawn at their head-frame positions (the head
at angle 0), flat-coloured: candidates grey-blue, excluded dark red,
selected yellow and numbered in selection order, the mover's current light
green.
"""

from __future__ import annotations

import os

os.environ.setdefault("QT_API", "pyside6")

import numpy as np  # noqa: E402
import pyvista as pv  # noqa: E402
from PySide6.QtCore import QTimer  # noqa: E402
from PySide6.QtWidgets import QVBoxLayout, QWidget  # noqa: E402
from pyvistaqt import QtInteractor  # noqa: E402

from core.rangemesh import RangeMesh  # noqa: E402

from app.rig_controller import RigController  # noqa: E402
from app.selection_controller import SelectionController  # noqa: E402

#: RGB 0..255 of the markers (flat, unlit: a screenshot shows exactly these)
CANDIDATE = (90, 110, 160)
EXCLUDED = (120, 20, 20)
SELECTED = (255, 210, 0)
CURRENT = (40, 220, 60)
CAMERA = (230, 230, 230)
MESH = (200, 170, 140)
BACKGROUND = (30, 30, 40)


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
        self.n_triangles = 0
        self.n_renders = 0
        self._closed = False
        self._dirty: set[str] = set()
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self.refresh)
        rig.scan_updated.connect(self._scan_updated)
        for sig in (rig.devices_changed, rig.session_changed, rig.light_moved, selection.step,
                    selection.reference, selection.excluded_changed):
            sig.connect(self._markers_changed)
        self._dirty = {"markers", "fit"}
        self.refresh()

    # ---------------------------------------------------------- refresh
    def _request(self, what: str, delay_ms: int) -> None:
        """Mark ``what`` ("mesh", "markers", "fit") dirty; redraw within ``delay_ms``."""
        if self._closed:
            return
        self._dirty.add(what)
        if not self._timer.isActive():
            self._timer.start(delay_ms)
        elif self._timer.remainingTime() > delay_ms:
            self._timer.start(delay_ms)

    def _scan_updated(self, k: int) -> None:
        if k < 0:                       # a new scan or another session: rebuild and fit at the next turn
            self._request("mesh", 0)
            self._request("fit", 0)
        else:                           # one more column: at most one rebuild per refresh_ms
            self._request("mesh", self.refresh_ms)

    def _markers_changed(self, *_: object) -> None:
        self._request("markers", self.refresh_ms)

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
            self.plotter.view_vector((1.0, 0.45, 0.35), viewup=(0.0, 1.0, 0.0), render=False)
            self.plotter.renderer.reset_camera(render=False)  # Plotter.reset_camera always renders
        if dirty:
            self.plotter.render()
            self.n_renders += 1

    # -------------------------------------------------------------- mesh
    def update_mesh(self) -> None:
        """Rebuild the mesh from the points received so far and render."""
        self._dirty.add("mesh")
        self.refresh()

    def _build_mesh(self) -> None:
        pts = self.rig.scan_points
        if pts is None or not np.any(~np.isnan(pts[..., 0])):
            self.plotter.remove_actor("range", render=False)
            self.n_triangles = 0
            return
        mesh = RangeMesh(pts, self.rig.rig.camera_world(), wrap=False)
        self.n_triangles = mesh.n_triangles
        if mesh.n_triangles == 0:
            poly = pv.PolyData(mesh.vertices)
            self.plotter.add_mesh(poly, name="range", color=[c / 255 for c in MESH], point_size=3,
                                  render=False)
        else:
            faces = np.hstack([np.full((mesh.n_triangles, 1), 3), mesh.faces]).ravel()
            poly = pv.PolyData(mesh.vertices, faces)
            self.plotter.add_mesh(poly, name="range", color=[c / 255 for c in MESH], smooth_shading=False,
                                  render=False)

    def fit_view(self) -> None:
        """Look at the object from the side, the light panel at the edge of the view, and render."""
        self._dirty.add("fit")
        self.refresh()

    # ----------------------------------------------------------- markers
    def marker_colours(self) -> np.ndarray:
        """(n_lights, 3) uint8 colour of every candidate marker in the current state."""
        n = self.rig.rig.n_lights
        col = np.tile(np.array(CANDIDATE, np.uint8), (n, 1))
        col[sorted(i for i in self.selection.excluded if i < n)] = EXCLUDED
        col[[i for i in self.selection.lights if i < n]] = SELECTED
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
        cam = pv.Cone(center=tuple(rig.camera_head), direction=tuple(-rig.camera_head), height=60, radius=25)
        self.plotter.add_mesh(cam, name="camera", color=[c / 255 for c in CAMERA], lighting=False, render=False)
        chosen = self.selection.lights
        if chosen:
            self.plotter.add_point_labels(np.asarray(rig.lights_head[chosen], float) + [0.0, 18.0, 0.0],
                                          [str(i + 1) for i in range(len(chosen))], name="numbers",
                                          font_size=14, text_color="white", shape=None, show_points=False,
                                          always_visible=True, render=False)
        else:
            self.plotter.remove_actor("numbers", render=False)

    def close_interactor(self) -> None:
        """Close the QtInteractor (call from the window's closeEvent)."""
        if not self._closed:
            self._closed = True
            self._timer.stop()
            self._dirty.clear()
            self.plotter.close()

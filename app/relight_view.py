"""The textured / relit model in the 3-D view, its draggable light, and the panel that drives them.

:class:`ModelLayer` draws :class:`app.relight_controller.RelightController`'s
per-vertex colours on the range mesh in the :class:`app.view3d.SceneView`
(unlit by VTK: the colours are the model's own shading) and, in relit mode,
the virtual light as a pyvista sphere widget: dragging it moves the light
(the direct term follows at every mouse move, the interreflection once it is
released).  :class:`RelightPanel` holds the typed light position, the
presets, the toggles and the choice of texture or maps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyvista as pv
from PySide6.QtCore import QObject, QSignalBlocker, QTimer
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from app.relight_controller import RelightController
from app.view3d import SceneView

#: RGB 0..1 of the light's sphere
LIGHT_COLOUR = (1.0, 0.95, 0.55)
#: the back of a scanned surface (its unscanned side), drawn where no coincident front hides it
BACK_COLOUR = (0.32, 0.32, 0.34)
#: depth push (polygon-offset factor and units) of the back faces behind a coincident front
BACK_DEPTH_PUSH = (2.0, 4.0)
#: radius of the light's sphere as a share of the object's bounding radius
LIGHT_RADIUS_SHARE = 0.05
#: the eye of the shading follows the camera once it has not moved for this long, ms
EYE_SETTLE_MS = 150
#: vertical field of view of the preset views, degrees (as core.relight.view_camera's)
PRESET_VIEW_ANGLE = 30.0


class ModelLayer(QObject):
    """Draws the controller's model into a SceneView's plotter (actor ``"model"``).

    Attributes
    ----------
    poly : the drawn PolyData (point array ``"rgb"``: (V, 3) uint8), or None.
    widget : the light's vtkSphereWidget, or None.
    n_drawn : :attr:`RelightController.n_frames` of the frame last rendered.
    """

    def __init__(self, view: SceneView, controller: RelightController, parent: QObject | None = None):
        super().__init__(parent)
        self.view, self.c = view, controller
        self.plotter = view.plotter
        self.poly: pv.PolyData | None = None
        self.widget: Any = None
        self.n_drawn = -1
        self.dragging = False
        self._widget_wanted: bool | None = None   # a widget change waiting for its own event-loop turn
        self._asked: tuple[int, int] | None = None     # (frame, view renders) of the last render request
        controller.model_changed.connect(self._rebuild)
        controller.shading_changed.connect(self._recolour)
        controller.light_changed.connect(self._move_widget)
        controller.camera_requested.connect(self.look)
        # the specular term follows the eye once the camera stops moving (mouse, wheel, keys, presets)
        self._eye_timer = QTimer(self)
        self._eye_timer.setSingleShot(True)
        self._eye_timer.setInterval(EYE_SETTLE_MS)
        self._eye_timer.timeout.connect(self._camera_moved)
        self.plotter.camera.AddObserver("ModifiedEvent", lambda *_: self._eye_timer.start())

    @property
    def up_to_date(self) -> bool:
        """The last frame the controller made has been rendered."""
        if self._asked is not None and self.view.n_renders > self._asked[1]:
            self.n_drawn, self._asked = self._asked[0], None
        if self._eye_timer.isActive():
            return False
        return self._widget_wanted is None and (self.c.colours is None or self.n_drawn == self.c.n_frames)

    def _schedule(self) -> None:
        """Render through the view's coalescing refresh (one render for the view's and our changes)."""
        self._asked = (self.c.n_frames, self.view.n_renders)
        self.view.request_render()

    def _remove_model(self) -> None:
        self.plotter.remove_actor("model", render=False)
        self.plotter.remove_actor("model_back", render=False)
        self.poly = None

    def _rebuild(self) -> None:
        self._remove_model()
        self._recolour()

    def _recolour(self) -> None:
        if self.view._closed:
            return
        c, m = self.c, self.c.model
        if m is None or c.colours is None:
            self._remove_model()
            self._want_widget(False)
            self.view.show_range(True)
            self._schedule()
            return
        if self.poly is None:
            mesh = m.mesh
            faces = np.hstack([np.full((mesh.n_triangles, 1), 3), mesh.faces]).ravel()
            poly = pv.PolyData(np.asarray(mesh.vertices, float), faces)
            poly.point_data["rgb"] = c.colours
            actor = self.plotter.add_mesh(poly, name="model", scalars="rgb", rgb=True, lighting=False,
                                          show_scalar_bar=False, culling="back", render=False)
            self.poly = actor.mapper.dataset          # add_mesh may copy the mesh
            self._add_back(pv.PolyData(poly.points, poly.faces))
            self.view.show_range(False)
        else:
            self.poly.point_data["rgb"] = c.colours
        self._want_widget(c.mode == "relit")
        if self.dragging:               # the sphere widget renders right after its callback
            self.n_drawn = c.n_frames
        else:
            self._schedule()

    def _add_back(self, poly: pv.PolyData) -> None:
        """The model's back faces, uniform :data:`BACK_COLOUR`, pushed behind coincident front faces.

        Each scanned side of the mesh faces where it was seen from; a sheet scanned from both
        sides holds two coincident surfaces facing apart, which drawn alike fight in the depth
        buffer (shards of the dark far side through the lit near one).  Fronts carry the relit
        colours, backs this grey, and a back loses every depth tie, as a ray takes the side that
        faces it (:mod:`core.scene.raycast`); a back with no front over it (the inside of an open
        scan) still hides what lies behind it.
        """
        actor = self.plotter.add_mesh(poly, name="model_back", color=BACK_COLOUR, lighting=False,
                                      culling="front", render=False)
        mapper = actor.GetMapper()
        mapper.SetResolveCoincidentTopologyToPolygonOffset()
        mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(*BACK_DEPTH_PUSH)

    # -------------------------------------------------------------- light
    def _want_widget(self, on: bool) -> None:
        """Show or hide the light's sphere at the next turn of the event loop (enabling it renders once)."""
        if on == (self.widget is not None):
            self._widget_wanted = None
            return
        if self._widget_wanted is None:
            QTimer.singleShot(0, self._apply_widget)
        self._widget_wanted = on

    def _apply_widget(self) -> None:
        on, self._widget_wanted = self._widget_wanted, None
        if on is not None and not self.view._closed:
            self._set_widget(on and self.c.mode == "relit" and self.c.model is not None
                             and self.c.model.live is not None)

    def _set_widget(self, on: bool) -> None:
        if on and self.widget is None:
            live = self.c.model.live
            x = live.relighter.x
            radius = LIGHT_RADIUS_SHARE * float(np.max(np.linalg.norm(x - self.c.centre(), axis=1)))
            iren = self.plotter.iren.interactor
            iren.EnableRenderOff()          # enabling a widget renders; render once, with the view's refresh
            try:
                self.widget = self.plotter.add_sphere_widget(self._dragged, center=tuple(self.c.light),
                                                             radius=radius, color=LIGHT_COLOUR,
                                                             interaction_event="always", test_callback=False)
            finally:
                iren.EnableRenderOn()
            self._schedule()
            self.widget.ScaleOff()
            self.widget.AddObserver("StartInteractionEvent", self._pressed)
            self.widget.AddObserver("EndInteractionEvent", self._released)
        elif not on and self.widget is not None:
            self.plotter.clear_sphere_widgets()
            self.widget = None
            self._schedule()

    def _move_widget(self, light: np.ndarray) -> None:
        if self.widget is not None and not self.dragging:
            self.widget.SetCenter(tuple(float(v) for v in light))

    def _pressed(self, *_: Any) -> None:
        self.dragging = True

    def _dragged(self, centre: Any) -> None:
        self.c.set_light(np.asarray(centre, float), final=False)

    def _released(self, *_: Any) -> None:
        self.dragging = False
        self.c.set_light(np.asarray(self.widget.GetCenter(), float), final=True)

    def drag_to(self, points: list[Any]) -> None:
        """Move the light along ``points`` as a drag would (the widget's own events), then release it."""
        self._pressed()
        for p in points:
            self.widget.SetCenter(tuple(float(v) for v in p))
            self.widget.InvokeEvent("InteractionEvent")
            self.plotter.render()       # as the widget does after each mouse move
        self.widget.InvokeEvent("EndInteractionEvent")

    # ------------------------------------------------------------- camera
    def look(self, eye: np.ndarray, focal: np.ndarray) -> None:
        """Look from ``eye`` at ``focal`` (mm), +Y up, with the preset views' field of view."""
        self.view.drop_pending_fit()
        cam = self.plotter.camera
        cam.view_angle = PRESET_VIEW_ANGLE
        cam.position, cam.focal_point, cam.up = tuple(eye), tuple(focal), (0.0, 1.0, 0.0)
        self.plotter.renderer.ResetCameraClippingRange()
        self._schedule()

    def _camera_moved(self, *_: Any) -> None:
        if not self.dragging:
            self.c.set_eye(np.asarray(self.plotter.camera.position, float))


class RelightPanel(QWidget):
    """Texture or relit model, maps folder, the light (typed, presets), shadows and interreflection."""

    def __init__(self, controller: RelightController, parent: QWidget | None = None):
        super().__init__(parent)
        self.c = controller
        lay = QVBoxLayout(self)
        form = QFormLayout()
        self.mode = QComboBox()
        self.mode.addItem("Captured texture", "texture")
        self.mode.addItem("Relit model", "relit")
        self.texture = QComboBox()
        self.results = QComboBox()
        self.conventional = QCheckBox("Conventional maps (no interreflection removal)")
        form.addRow("Show", self.mode)
        form.addRow("Texture of light", self.texture)
        form.addRow("Maps", self.results)
        lay.addLayout(form)
        lay.addWidget(self.conventional)
        grid = QGridLayout()
        self.xyz = []
        for i, name in enumerate("XYZ"):
            s = QDoubleSpinBox()
            s.setRange(-5000.0, 5000.0)
            s.setDecimals(1)
            s.setKeyboardTracking(False)
            s.valueChanged.connect(self._typed)
            grid.addWidget(QLabel(name), 0, 2 * i)
            grid.addWidget(s, 0, 2 * i + 1)
            self.xyz.append(s)
        lay.addWidget(QLabel("Light, mm from the object centre:"))   # the unit here: three suffixes did not fit
        lay.addLayout(grid)
        row = QHBoxLayout()
        self.presets = {"paper": QPushButton("(0, 0, 200)"), "front": QPushButton("Front"),
                        "left": QPushButton("Left"), "right": QPushButton("Right")}
        for key, b in self.presets.items():
            row.addWidget(b)
            b.setMinimumWidth(b.fontMetrics().horizontalAdvance(b.text()) + 16)   # not the style's 80 px
            b.clicked.connect(lambda _=False, k=key: self._preset(k))
        lay.addLayout(row)
        self.shadows = QCheckBox("Cast shadows")
        self.shadows.setChecked(controller.shadows)
        self.interreflection = QCheckBox("Interreflection (solved when the light stops)")
        self.interreflection.setChecked(controller.interreflection)
        lay.addWidget(self.shadows)
        lay.addWidget(self.interreflection)
        self.status = QLabel()
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        lay.addStretch(1)
        self.mode.activated.connect(lambda i: controller.set_mode(self.mode.itemData(i)))
        self.texture.activated.connect(lambda i: controller.set_texture_light(int(self.texture.itemData(i))))
        self.results.activated.connect(lambda i: controller.set_results(self.results.itemData(i)))
        self.conventional.toggled.connect(controller.show_conventional)
        self.shadows.toggled.connect(controller.set_shadows)
        self.interreflection.toggled.connect(controller.set_interreflection)
        controller.folders_changed.connect(self._fill)
        controller.model_changed.connect(self._fill)
        controller.shading_changed.connect(self._shown)
        controller.light_changed.connect(self._light_moved)
        controller.jobs.running.connect(lambda k, on: self._shown() if k == "interreflection" else None)
        self._fill()

    def _preset(self, key: str) -> None:
        if key == "paper":
            self.c.set_light_relative((0.0, 0.0, 200.0))
        else:
            self.c.preset(key)

    def _typed(self, *_: Any) -> None:
        """A box's value was typed: the light goes to the three boxes' position.  One inside the object is said
        once and the boxes keep what was typed (X, Y, Z are typed one at a time, and a way from one outside
        position to another may cross the object); the light stays until the boxes name a position outside."""
        rel = [s.value() for s in self.xyz]
        problem = self.c.light_problem(self.c.centre() + rel)
        if problem is not None:
            self.c.notifier.report(problem)
            return
        self.c.set_light_relative(rel)

    def _light_moved(self, *_: Any) -> None:
        rel = self.c.light_relative()
        for s, v in zip(self.xyz, rel, strict=True):
            with QSignalBlocker(s):
                s.setValue(float(v))

    def _fill(self) -> None:
        c = self.c
        with QSignalBlocker(self.texture):
            self.texture.clear()
            for light in (c.session.lights if c.session is not None else []):
                self.texture.addItem(f"{light}", light)
            if c.texture_light is not None:
                self.texture.setCurrentIndex(max(0, self.texture.findData(c.texture_light)))
        with QSignalBlocker(self.results):
            self.results.clear()
            self.results.addItem("(none: texture only)", None)
            for f, m in c.folders.items():
                self.results.addItem(f"{f} ({m})" if m else f, f)
            self.results.setCurrentIndex(max(0, self.results.findData(c.results)))
        with QSignalBlocker(self.conventional):
            both = c.proposed_folder() is not None and c.conventional_folder() is not None
            self.conventional.setEnabled(both)
            self.conventional.setChecked(both and c.results == c.conventional_folder())
        self._shown()

    def _shown(self) -> None:
        c = self.c
        relit = c.model is not None and c.model.live is not None
        with QSignalBlocker(self.mode):
            self.mode.setCurrentIndex(max(0, self.mode.findData(c.mode)))
        for w in (*self.xyz, *self.presets.values(), self.shadows, self.interreflection):
            w.setEnabled(relit)
        if c.mode == "relit":
            ir = ("solving..." if c.jobs.busy("interreflection") else "included" if c.with_indirect else "off") \
                if c.interreflection else "off"
            self.status.setText(f"Relit with {c.results}: direct term {c.frame_ms:.0f} ms per frame; "
                                f"interreflection {ir}.")
        elif c.mode == "texture":
            self.status.setText(f"Captured texture of light {c.texture_light}.")
        else:
            self.status.setText("No captured texture or maps yet.")

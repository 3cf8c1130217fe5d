"""What the 3-D view shows of a captured or estimated session: its texture, or the model relit.

:class:`RelightController` holds the state (session, results folder, mode,
light, eye, toggles) and asks ``core.relight`` for per-vertex colours
(:class:`core.relight.LiveRelight`, :func:`core.relight.texture_colours`);
it draws nothing (:mod:`app.relight_view` does), so it is tested without a
window.  The mesh and the relighter are built in a worker (``relight_model``
job); the direct term is shaded in the GUI thread on every light move; the
interreflection term is solved in a worker (``interreflection`` job) once the
light is released, and a newer request cancels an older one.  Where the light and the eye are (typed,
dragged, presets) is :class:`app.virtual_light.VirtualLight`'s.  docs/gui.md, "Relight and export".
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.jobs import Jobs
from app.notify import Notifier
from app.virtual_light import VirtualLight
from core.errors import Cancelled, ReflectScanError
from core.relight import FIG12_LIGHT_MM, LiveModel, live_model_job, method_folders, texture_colours, texture_job

log = logging.getLogger("reflectscan.app")

#: estimation methods that are "the proposed" maps (against "conventional")
PROPOSED = ("radiosity", "refined")


class RelightController(VirtualLight, QObject):
    """The relit / textured model of the current session.

    Signals
    -------
    model_changed() : a new mesh (or none): redraw it whole.
    shading_changed() : :attr:`colours` changed.
    light_changed(object) : the light moved, (3,) world mm.
    camera_requested(object, object) : a preset asks the view to look from eye (3,) at focal (3,), mm.
    folders_changed() : the session's results folders (or the chosen one) changed.

    Attributes
    ----------
    mode : "" (nothing to show), "texture" (a captured texture) or "relit".
    colours : (V, 3) uint8 sRGB per vertex of ``model.mesh``, or None.
    light, eye : (3,) float world mm of the virtual light and the viewer.
    frame_ms : time of the last direct frame, ms.
    """

    model_changed = Signal()
    shading_changed = Signal()
    light_changed = Signal(object)
    camera_requested = Signal(object, object)
    folders_changed = Signal()

    def __init__(self, jobs: Jobs, notifier: Notifier, parent: QObject | None = None):
        super().__init__(parent)
        self.jobs, self.notifier = jobs, notifier
        self.session: Any = None
        self.model: LiveModel | None = None
        self.folders: dict[str, str] = {}
        self.results: str | None = None
        self.mode = ""
        self.texture_light: int | None = None
        self.colours: np.ndarray | None = None
        self.with_indirect = False
        self.light = np.array(FIG12_LIGHT_MM, float)
        #: the light's last final position: where a drag ending inside the object puts it back
        self._settled = self.light.copy()
        self.eye = np.array([0.0, 0.0, 1000.0])
        self.shadows = True
        self.interreflection = False
        self.frame_ms = 0.0
        self.n_frames = 0
        self._exposure: float | None = None
        self._start_light: np.ndarray | None = None
        self._placed_for: Any = None           # the mesh the view and light were last placed for
        self._pending: dict[str, Callable[[], None]] = {}
        #: problems of this session's textures already reported (each is said once, not at every redraw)
        self._reported: set[str] = set()
        #: the session's textures read so far (in a worker, :func:`core.relight.texture_job`): light ->
        #: None, or the error that refused it
        self._read: dict[int, ReflectScanError | None] = {}
        jobs.running.connect(self._job_running)

    # ------------------------------------------------------------ jobs
    def _start_latest(self, kind: str, start: Callable[[], None]) -> None:
        """Start a job of ``kind`` now, or once the running one (cancelled now) has ended."""
        if self.jobs.busy(kind):
            self._pending[kind] = start
            self.jobs.cancel(kind)
        else:
            self._pending.pop(kind, None)
            start()

    def _job_running(self, kind: str, on: bool) -> None:
        if not on and kind in self._pending:
            self._pending.pop(kind)()

    def _model_failed(self, exc: BaseException) -> None:
        """Unreadable maps: show the captured texture instead (the estimation view reports the folder once)."""
        if isinstance(exc, ReflectScanError) and self.results is not None and self.session is not None:
            log.warning("relit view: %s; showing the captured texture", exc)
            self.results = None
            self.folders_changed.emit()
            self._build(None)
            return
        self._failed(exc)

    def _failed(self, exc: BaseException) -> None:
        """A job of the view (model, interreflection) or its texture failed: said once (``report(once=True)``)."""
        if not isinstance(exc, Cancelled):
            self.notifier.report(exc, once=True)

    @property
    def busy(self) -> bool:
        """A model or interreflection job is running or queued."""
        return bool(self._pending) or any(self.jobs.busy(k) for k in ("relight_model", "interreflection", "texture"))

    @property
    def ready(self) -> bool:
        """Everything asked for is computed: the model, and the interreflection when it is on."""
        if self.busy or self.session is None:
            return False
        if self.mode == "relit" and self.interreflection:
            return self.with_indirect
        return self.mode == "" or self.colours is not None

    # --------------------------------------------------------- session
    def clear(self) -> None:
        """Show nothing (a new scan started, or no session)."""
        self.session, self.model, self.folders, self.results, self.mode = None, None, {}, None, ""
        self.colours, self.texture_light, self._exposure, self._placed_for = None, None, None, None
        self.folders_changed.emit()
        self.model_changed.emit()

    def set_session(self, session: Any) -> None:
        """Build the model of ``session`` (its proposed maps if any, else its first texture) in a worker."""
        if session is None:
            self.clear()
            return
        same = self.session is not None and self.session.root == session.root and self.model is not None
        if session is not self.session:
            self._reported, self._read = set(), {}
        self.session = session
        self.folders = method_folders(session)
        if self.results not in self.folders:
            self.results = self.default_results()
        lights = session.lights
        if self.texture_light not in lights:
            self.texture_light = lights[0] if lights else None
        self.folders_changed.emit()
        self._build(self.model.geometry if same else None)

    def refresh(self) -> None:
        """Read the session's results folders again and rebuild (e.g. after an estimation wrote new maps)."""
        if self.session is not None:
            self.set_session(self.session)

    def default_results(self) -> str | None:
        """"results" if estimated, else the first folder of an estimation (None: only ground truth or none)."""
        estimated = [f for f, m in self.folders.items() if m]
        return "results" if "results" in estimated else (estimated[0] if estimated else None)

    def set_results(self, folder: str | None) -> None:
        """Relight with the maps of ``folder`` (None: show the captured texture)."""
        if folder == self.results or (folder is not None and folder not in self.folders):
            return
        self.results = folder
        self.folders_changed.emit()
        if self.session is not None:
            self._build(self.model.geometry if self.model is not None else None)

    def _build(self, geometry: Any) -> None:
        session, results = self.session, self.results

        def start() -> None:
            self.jobs.start("relight_model", live_model_job, session, results, geometry,
                            on_result=self._model_ready, on_error=self._model_failed)
        self._start_latest("relight_model", start)

    def _model_ready(self, model: LiveModel) -> None:
        if self.session is None or model.geometry.session.root != self.session.root:
            return                                           # a session closed or replaced meanwhile
        self.model = model
        self._exposure = None
        self.mode = "relit" if model.live is not None else ("texture" if self.texture_light is not None else "")
        # the first relit model of a mesh (an opened session's, or the first maps an estimation wrote for a session
        # shown with its texture) gets the paper's view and light; the light had stayed at the world's (0, 0, 200)
        if model.live is not None and self._placed_for is not model.mesh:
            self._placed_for = model.mesh
            self._apply_view("front")
            if self._start_light is not None:
                self.light = self.centre() + self._start_light
                self._settled = self.light.copy()
                self.light_changed.emit(self.light)
        self.model_changed.emit()
        self.update_colours()

    # ----------------------------------------------------- conventional
    def proposed_folder(self) -> str | None:
        """The results folder shown as "proposed" (the chosen one if it is), or None."""
        if self.folders.get(self.results or "") in PROPOSED:
            return self.results
        return next((f for f, m in self.folders.items() if m in PROPOSED), None)

    def conventional_folder(self) -> str | None:
        return next((f for f, m in self.folders.items() if m == "conventional"), None)

    def show_conventional(self, on: bool) -> None:
        """Relight with the conventional maps (True) or the proposed ones (False), if the session has them."""
        target = self.conventional_folder() if on else self.proposed_folder()
        if target is not None:
            self.set_results(target)

    # ------------------------------------------------------------ shading
    def set_texture_light(self, light: int) -> None:
        """Show the captured texture of candidate ``light`` (switches to texture mode)."""
        if self.session is None or light not in self.session.lights:
            return
        self.texture_light = light
        self.mode = "texture"
        self.update_colours()

    def set_mode(self, mode: str) -> None:
        """"texture" or "relit" (when available)."""
        if mode == "relit" and (self.model is None or self.model.live is None):
            return
        if mode == "texture" and self.texture_light is None:
            return
        self.mode = mode
        self.update_colours()

    def update_colours(self, *, final: bool = True) -> None:
        """Recompute :attr:`colours` for the mode, and ask for the interreflection when ``final``."""
        m = self.model
        if m is None or self.mode == "":
            self.colours = None
        elif self.mode == "texture":
            if self.texture_light not in self._read:
                self._read_texture()                # shown once read; the current picture stays meanwhile
                return
            try:
                refused = self._read[self.texture_light]
                if refused is not None:
                    raise refused
                self.colours, self._exposure = texture_colours(self.session, self.texture_light, m.mesh,
                                                               self._exposure)
            except ReflectScanError as e:          # pixels that break the contract: found when first read
                self.colours = None
                if str(e) not in self._reported:
                    self._reported.add(str(e))
                    self._failed(e)
            self.with_indirect = False
        else:
            t = time.perf_counter()
            f = m.live.frame(self.light, self.eye, shadows=self.shadows, interreflection=self.interreflection)
            self.frame_ms = 1000 * (time.perf_counter() - t)
            self.colours, self.with_indirect = f.colours, f.with_indirect
            if final and self.interreflection and not f.with_indirect:
                self._solve_indirect()
        self.n_frames += 1
        self.shading_changed.emit()

    def _read_texture(self) -> None:
        session, light = self.session, self.texture_light

        def read(refused: ReflectScanError | None) -> None:
            if session is self.session and light is not None:
                self._read[light] = refused
                if self.mode == "texture" and self.texture_light == light:
                    self.update_colours()

        def failed(exc: BaseException) -> None:
            if isinstance(exc, ReflectScanError):
                read(exc)                           # said once, by update_colours
            else:
                self._failed(exc)

        def start() -> None:
            self.jobs.start("texture", texture_job, session, light, on_result=lambda _: read(None), on_error=failed)
        self._start_latest("texture", start)

    def _solve_indirect(self) -> None:
        live, light, shadows = self.model.live, self.light.copy(), self.shadows

        def start() -> None:
            self.jobs.start("interreflection", live.indirect_job, light, shadows=shadows,
                            on_result=lambda r: self._indirect_ready(live, r), on_error=self._failed)
        self._start_latest("interreflection", start)

    def _indirect_ready(self, live: Any, result: tuple[np.ndarray, bool, np.ndarray]) -> None:
        live.set_indirect(*result)
        if self.model is not None and self.model.live is live and self.mode == "relit":
            self.update_colours(final=False)

    def set_shadows(self, on: bool) -> None:
        self.shadows = bool(on)
        self.update_colours()

    def set_interreflection(self, on: bool) -> None:
        self.interreflection = bool(on)
        self.update_colours()

"""Where the relit view's virtual light and eye are: typed, dragged, or set by a preset of the paper's Fig. 12.

:class:`VirtualLight` is a mixin of :class:`app.relight_controller.RelightController` (its model, mode,
notifier and signals): a light the product refuses (not finite, beyond 1 km, inside the object) is one
message and the light goes back where it last settled; the eye follows the view's camera.
docs/gui.md, "Relight and export".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.notify import Notifier
from core.errors import InvalidInput
from core.relight import LiveModel, check_light, light_from_view, light_inside, object_centre
from core.textlist import names


class VirtualLight:
    """The light and eye of a RelightController (which provides the attributes)."""

    notifier: Notifier
    model: LiveModel | None
    mode: str
    light: np.ndarray
    eye: np.ndarray
    _settled: np.ndarray
    _start_light: np.ndarray | None
    light_changed: Any
    camera_requested: Any
    update_colours: Callable[..., None]

    def light_problem(self, light_mm: Any, *, inside: bool = True) -> InvalidInput | None:
        """Why the light cannot go to ``light_mm`` (3,) world mm: one :func:`core.relight.check_light` refuses (not
        finite, beyond 1 km), or (``inside``) one inside the object, as 'reflectscan render' refuses it; else None."""
        light = np.asarray(light_mm, float).reshape(3)
        try:
            check_light(light - self.centre(), "light")
            if inside and self.model is not None and self.model.live is not None:
                rl = self.model.live.relighter
                if light_inside(rl.x, rl.n, light):
                    at = names(np.round(light - self.centre(), 1).tolist())
                    raise InvalidInput(f"light at {at} mm from the object centre: the light is inside the object; "
                                       "put it outside, e.g. 0, 0, 200")
        except InvalidInput as e:
            return e
        return None

    def set_light(self, light_mm: Any, *, final: bool = True) -> None:
        """Move the light to ``light_mm`` (3,) world mm; ``final`` False while it is being dragged.

        A light :meth:`light_problem` refuses (inside the object only when ``final``: a drag may pass through it)
        gives one message and the light stays where it last settled: a drag ending inside goes back to its start.
        """
        light = np.asarray(light_mm, float).reshape(3)
        problem = self.light_problem(light, inside=final)
        if problem is not None:
            self.notifier.report(problem)
            if final and not np.array_equal(self.light, self._settled):
                self.light = self._settled.copy()
                if self.mode == "relit":
                    self.update_colours(final=True)
            self.light_changed.emit(self.light)
            return
        self.light = light.copy()
        if final:
            self._settled = light.copy()
        self.light_changed.emit(self.light)
        if self.mode == "relit":
            self.update_colours(final=final)

    def centre(self) -> np.ndarray:
        """(3,) mm, the object centre (origin of the typed light positions); 0 without a model."""
        if self.model is None or self.model.live is None:
            return np.zeros(3)
        return object_centre(self.model.live.relighter)

    def set_start_light(self, rel_mm: Any) -> None:
        """The light (from the object centre, mm) of the next model drawn, instead of the paper's."""
        self._start_light = None if rel_mm is None else np.asarray(rel_mm, float).reshape(3)

    def set_light_relative(self, rel_mm: Any) -> None:
        """Move the light to the object centre + ``rel_mm`` (world axes, mm)."""
        self.set_light(self.centre() + np.asarray(rel_mm, float))

    def light_relative(self) -> np.ndarray:
        return self.light - self.centre()

    def set_eye(self, eye_mm: Any) -> None:
        """The viewer moved (the specular term depends on it)."""
        eye = np.asarray(eye_mm, float).reshape(3)
        if not np.allclose(eye, self.eye):
            self.eye = eye.copy()
            if self.mode == "relit":
                self.update_colours(final=False)

    def _apply_view(self, view: str) -> None:
        light, eye = light_from_view(self.model.live.relighter, view)
        self.eye = eye
        self.light = light
        self._settled = light.copy()
        self.light_changed.emit(self.light)
        self.camera_requested.emit(eye, self.centre())

    def preset(self, view: str) -> None:
        """The paper's Fig. 12 set-up for ``view`` ("front", "left", "right"): light (0, 0, 200) and camera."""
        if self.model is None or self.model.live is None:
            return
        self._apply_view(view)
        self.mode = "relit"
        self.update_colours()

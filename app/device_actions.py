"""The rig controller's device actions: homing, moving the light, and the checks before a device job.

:class:`DeviceActions` is a mixin of :class:`app.rig_controller.RigController` (its devices, jobs, notifier and
signals): ``home`` and ``move_to`` run as jobs of kind ``"home"`` and ``"move"``, each refused in one message
when a device is missing or another device job runs.
"""

from __future__ import annotations

import logging
from collections.abc import Collection, Generator
from typing import Any

from app.jobs import VIEW_KINDS, Jobs
from app.notify import Notifier
from core.errors import InvalidInput
from core.progress import Progress
from core.session import Rig
from hardware.polling import status_job
from hardware.protocols import LightMover, Scanner

log = logging.getLogger("reflectscan.app")

#: s a homing or a light move of the window's device actions may take
DEVICE_TIMEOUT_S = 120.0
#: jobs that drive a device.  A homing or a light move waits for these only: the others compute or write
#: session files, which neither touches, so the light moves while a selection or an estimation runs
DEVICE_JOBS = ("home", "move", "range", "capture")
#: jobs that drive a device and write no file: Save as does not wait for them (docs/gui.md, "Workflow")
MOVES = ("home", "move")


def running(jobs: Jobs, waits: Collection[str] | None = None, ignore: Collection[str] = ()) -> list[str]:
    """The running jobs an action waits for: every one but the views' (:data:`app.jobs.VIEW_KINDS`), or only
    those of ``waits``, less those of ``ignore``."""
    return [k for k in jobs.kinds()
            if k not in VIEW_KINDS and (waits is None or k in waits) and k not in ignore]


class DeviceActions:
    """Homing and light moves of a :class:`app.rig_controller.RigController` (which provides the attributes)."""

    jobs: Jobs
    notifier: Notifier
    scanner: Scanner | None
    mover: LightMover | None
    rig: Rig
    light: int | None
    devices_changed: Any
    light_moved: Any

    def _need(self, *which: str) -> bool:
        for w in which:
            if getattr(self, w) is None:
                self.notifier.report(InvalidInput(f"no {'light mover' if w == 'mover' else w} is connected: "
                                                  "connect one in the device panel"))
                return False
        return True

    def _idle(self, action: str, waits: Collection[str] | None = None, ignore: Collection[str] = ()) -> bool:
        """True when no job ``action`` waits for runs (:func:`running`); otherwise tell the operator, once, why."""
        kinds = running(self.jobs, waits, ignore)
        if not kinds:
            return True
        self.notifier.report(InvalidInput(f"cannot {action} now: the {' and '.join(kinds)} job is "
                                          "still running; wait for it or cancel it"))
        return False

    def home(self) -> None:
        """Home the scanner and the mover (a job of kind ``"home"``); a mover without homing (``$22=0``) takes
        its present place as the rig origin instead (the operator put the light there)."""
        if not self._need("scanner", "mover") or not self._idle("home the devices", DEVICE_JOBS):
            return

        by_hand = not getattr(self.mover, "homes", True)           # Grbl $22=0: no homing cycle
        if by_hand:
            log.info("the light mover has no homing ($22=0): its present place is taken as the rig origin "
                     "(put the light there by hand before Home)")

        def job() -> Generator[Progress, None, None]:
            sts = [(self.scanner.home(), "homing scanner"),
                   (self.mover.set_origin_here(), "light mover: origin here") if by_hand
                   else (self.mover.home(), "homing light mover")]
            for st, name in sts:
                yield from status_job(st, name, timeout=DEVICE_TIMEOUT_S, complete=True)

        self.jobs.start("home", job, on_result=lambda _: self._homed(), on_error=self._failed_device,
                        on_cancel=self._stop_devices)

    def _homed(self) -> None:
        log.info("scanner and light mover homed")
        self.light = None
        self.devices_changed.emit()

    def move_to(self, light: int) -> None:
        """Move the light to candidate ``light`` (a job of kind ``"move"``)."""
        if not self._need("mover") or not self._idle("move the light", DEVICE_JOBS):
            return
        self.rig.check_light(light)
        self.jobs.start("move", lambda: status_job(self.mover.move_to_candidate(light), f"moving to light {light}",
                                                   timeout=DEVICE_TIMEOUT_S, complete=True),
                        on_result=lambda _: self._moved(light), on_error=self._failed_device,
                        on_cancel=self._stop_devices)

    def _moved(self, light: int) -> None:
        self.light = light
        log.info("light at candidate %d", light)
        self.light_moved.emit(light)
        self.devices_changed.emit()

    def _stop_devices(self) -> None:
        if self.scanner is not None:
            self.scanner.abort()
        if self.mover is not None:
            self.mover.stop()

    def _failed_device(self, exc: BaseException) -> None:
        self.notifier.report(exc)
        self.devices_changed.emit()

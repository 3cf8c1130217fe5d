"""Device errors: what went wrong on which device, and what to do next.

Every error raised by a driver, an emulator client or a simulated device is a
:class:`DeviceError` (itself a :class:`core.errors.ReflectScanError`, so the
CLI turns it into a one-line message and exit code 2).  Messages name the
device (port path or ``sim``) and end with the next step for the operator:
reconnect, re-home, resume.
"""

from __future__ import annotations

from core.errors import ReflectScanError


class DeviceError(ReflectScanError):
    """Base of every device failure.

    Parameters
    ----------
    device : who failed, e.g. ``"light mover on /dev/pts/4"``.
    problem : what happened, one sentence without a final full stop.
    action : what the operator should do next.
    """

    default_action = "check the device, reconnect and resume"

    def __init__(self, device: str, problem: str, action: str | None = None):
        self.device = device
        self.problem = problem
        self.action = action or self.default_action
        super().__init__(f"{device}: {problem}; {self.action}")


class DeviceTimeout(DeviceError):
    """The device did not answer, or an operation did not finish, in time."""

    default_action = "check power and cable, reconnect, re-home and resume"


class Disconnected(DeviceError):
    """The serial line went away (cable pulled, device powered off, port closed)."""

    default_action = "reconnect the cable or restart the device, then reconnect and resume"


class DeviceAlarm(DeviceError):
    """The device stopped in an alarm state.

    Attributes
    ----------
    code : the device's alarm number (GRBL ``ALARM:N``).
    position_lost : True when the device no longer knows where it is.
    """

    default_action = "clear the cause, re-home the device and resume"

    def __init__(self, device: str, code: int, problem: str, action: str | None = None, *,
                 position_lost: bool = True):
        self.code = int(code)
        self.position_lost = position_lost
        super().__init__(device, problem, action)


class ProtocolError(DeviceError):
    """The conversation broke the protocol: a corrupted frame, an unexpected reply."""

    default_action = "check the cable (noise?), reconnect and rerun the revolution; completed ones are kept"


class CommandRefused(ProtocolError):
    """The device understood the line but refused it (GRBL ``error:N``, scanner ``ERR``).

    Attributes
    ----------
    code : the device's error number.
    command : the refused command line.
    """

    default_action = "this is a driver or settings problem: report it with the device log"

    def __init__(self, device: str, code: int, command: str, problem: str, action: str | None = None):
        self.code = int(code)
        self.command = command
        super().__init__(device, problem, action)


class NeedsHoming(DeviceError):
    """The device does not know its position (power-up, reset, alarm): home it first."""

    default_action = "home the device, then resume"


class SettingsMismatch(DeviceError):
    """The controller's settings do not fit the rig (travel, homing, units): change one setting.

    Attributes
    ----------
    setting : the controller setting to change (GRBL ``$N`` number), or None.
    """

    default_action = "change that setting on the controller (or the rig file), reconnect and resume"

    def __init__(self, device: str, setting: int | None, problem: str, action: str | None = None):
        self.setting = setting
        super().__init__(device, problem, action)


class OutsideTravel(DeviceError):
    """A target lies outside the mover's travel: refused before anything was sent."""

    default_action = "choose a target inside the travel (nothing was sent; the mover did not move)"

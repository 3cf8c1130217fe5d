"""Device errors: what went wrong on which device, and what to do next.

Every error raised by a driver, an emulator client or a simulated device is a
:class:`DeviceError` (itself a :class:`core.errors.ReflectScanError`, so the
CLI turns it into a one-line message and exit code 2).  Messages name the
device (port path or ``sim``) and end with the next step for the operator:
reconnect, re-home, resume.
"""

from __future__ import annotations

from core.errors import ReflectScanError

#: GRBL 1.1 alarm codes (gnea/grbl doc/csv/alarm_codes_en_US.csv)
GRBL_ALARMS: dict[int, str] = {
    1: "hard limit triggered; machine position is likely lost",
    2: "soft limit: motion target exceeds machine travel; position retained",
    3: "reset while in motion; machine position is likely lost",
    4: "probe fail: probe not in the expected initial state",
    5: "probe fail: probe did not contact the workpiece",
    6: "homing fail: the active homing cycle was reset",
    7: "homing fail: safety door was opened during homing",
    8: "homing fail: pull-off travel failed to clear the limit switch",
    9: "homing fail: could not find the limit switch within search distance",
}

#: GRBL alarms after which the controller still knows where it is
GRBL_ALARMS_KEEP_POSITION = frozenset({2, 4, 5})

#: GRBL 1.1 error codes used by the driver and the emulator
#: (gnea/grbl doc/csv/error_codes_en_US.csv)
GRBL_ERRORS: dict[int, str] = {
    1: "expected command letter",
    2: "bad number format",
    3: "'$' system command not recognized or supported",
    5: "homing is not enabled in the settings ($22)",
    8: "'$' command only valid when Idle",
    9: "G-code locked out during alarm or jog state",
    11: "line overflow",
    20: "unsupported or invalid g-code command",
    22: "undefined feed rate",
    26: "no axis words found in block",
}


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

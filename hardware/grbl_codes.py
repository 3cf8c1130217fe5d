"""Grbl 1.1 tables: alarm and error codes, the ``$`` settings and their factory defaults.

Codes from gnea/grbl ``doc/csv/alarm_codes_en_US.csv`` and
``doc/csv/error_codes_en_US.csv``; settings from ``doc/markdown/settings.md``
(``$$`` lists 34 of them; :data:`FIRMWARE_SETTINGS` holds Grbl's ``DEFAULTS_GENERIC``,
what a freshly flashed Grbl 1.1h answers).  Shared by the driver
(:mod:`hardware.grbl`) and the emulator (:mod:`hardware.grbl_emulator`).
"""

from __future__ import annotations

#: alarm codes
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

#: alarms after which the controller still knows where it is
GRBL_ALARMS_KEEP_POSITION = frozenset({2, 4, 5})
#: critical alarms: Grbl ignores everything but a soft reset (0x18) afterwards
GRBL_ALARMS_CRITICAL = frozenset({1, 2})
#: failed homing cycles after which Grbl sends a stray ``ok`` for ``$H`` and resets itself
#: (limits.c limits_go_home(): mc_reset() for the door, 7, as for the switches, 8 and 9)
GRBL_ALARMS_HOMING_SELF_RESET = frozenset({7, 8, 9})

#: error codes
GRBL_ERRORS: dict[int, str] = {
    1: "expected command letter",
    2: "bad number format",
    3: "'$' system command not recognized or supported",
    4: "negative value for an expected positive value",
    5: "homing is not enabled in the settings ($22)",
    6: "minimum step pulse time must be greater than 3 usec",
    7: "EEPROM read failed; defaults restored",
    8: "'$' command only valid when Idle",
    9: "G-code locked out during alarm or jog state",
    10: "soft limits cannot be enabled without homing also enabled",
    11: "line overflow (80 characters or more once spaces and comments are dropped)",
    12: "setting value exceeds the maximum step rate",
    13: "safety door detected as opened",
    14: "build info or startup line too long",
    15: "jog target exceeds machine travel",
    16: "invalid jog command",
    17: "laser mode requires PWM output",
    20: "unsupported or invalid g-code command",
    21: "more than one g-code command from the same modal group",
    22: "undefined feed rate",
    23: "g-code command requires an integer value",
    24: "more than one g-code command that requires axis words",
    25: "repeated g-code word",
    26: "no axis words found in block",
    27: "line number value is invalid",
    28: "g-code command is missing a required value word",
    29: "G59.x work coordinate systems are not supported",
    30: "G53 only allowed with G0 and G1 motion modes",
    31: "axis words found in block when no command uses them",
    32: "G2/G3 arcs require at least one in-plane axis word",
    33: "motion command target is invalid",
    34: "arc radius value is invalid",
    35: "G2/G3 arcs require at least one in-plane offset word",
    36: "unused value words found in block",
    37: "G43.1 offset not assigned to the tool length axis",
    38: "tool number greater than the maximum supported value",
}

#: what the operator does about an ``error:N`` that is not the driver's own doing (the others: report it)
ERROR_ACTIONS: dict[int, str] = {
    8: "the controller is busy (not Idle): wait until it stands still, or stop() it, then retry",
    13: "close the safety door (the controller's door switch), then retry",
    5: "homing was disabled on the controller since connecting ($22=0): set $22=1 and reconnect",
    7: "the controller's EEPROM failed a read and Grbl restored its defaults: check $$ and $#, set them again, "
       "reconnect and home",
    20: "the controller's firmware does not know this command: flash Grbl 1.1h",
}

#: ``$N`` settings as a freshly flashed Grbl 1.1h lists them with ``$$``
FIRMWARE_SETTINGS: dict[int, float] = {
    0: 10, 1: 25, 2: 0, 3: 0, 4: 0, 5: 0, 6: 0,
    10: 1, 11: 0.010, 12: 0.002, 13: 0,
    20: 0, 21: 0, 22: 0, 23: 0, 24: 25.0, 25: 500.0, 26: 250, 27: 1.0,
    30: 1000, 31: 0, 32: 0,
    100: 250.0, 101: 250.0, 102: 250.0,
    110: 500.0, 111: 500.0, 112: 500.0,
    120: 10.0, 121: 10.0, 122: 10.0,
    130: 200.0, 131: 200.0, 132: 200.0,
}

#: settings printed with three decimals (the others are integers)
FLOAT_SETTINGS = frozenset({11, 12, 24, 25, 27} | set(range(100, 103)) | set(range(110, 113))
                           | set(range(120, 123)) | set(range(130, 133)))

#: what a setting is, for messages
SETTING_NAMES: dict[int, str] = {
    10: "status report mask", 13: "report inches", 20: "soft limits", 21: "hard limits",
    22: "homing cycle", 23: "homing direction invert mask", 27: "homing pull-off, mm",
    110: "X max rate, mm/min", 111: "Y max rate, mm/min", 120: "X acceleration, mm/s^2",
    121: "Y acceleration, mm/s^2", 130: "X max travel, mm", 131: "Y max travel, mm", 132: "Z max travel, mm",
}


def format_setting(number: int, value: float) -> str:
    """One ``$$`` line, e.g. ``$110=500.000`` or ``$22=1``."""
    if number in FLOAT_SETTINGS:
        return f"${number}={value:.3f}"
    return f"${number}={int(round(value))}"


def describe_setting(number: int) -> str:
    """``$130 (X max travel, mm)`` for messages."""
    name = SETTING_NAMES.get(number)
    return f"${number} ({name})" if name else f"${number}"


def alarm_action(code: int) -> str:
    """What the operator does after ``ALARM:code`` (used in :class:`DeviceAlarm` messages)."""
    if code == 2:
        return "call unlock() (soft reset, then $X: the position is kept) and resume"
    if code in (4, 5):
        return "clear the cause, then unlock ($X) and resume"
    if code == 7:
        return "close the safety door; the controller resets itself; then home again"
    if code in (8, 9):
        return ("check the limit switches and their wiring, $23 (homing direction: the switches' end) and $3 "
                "(direction invert: a motor turning the wrong way searches away from its switch), $130-$132 "
                "(search distance: 1.5 x the max travel) and $27 (pull-off); the controller resets itself; "
                "then home again")
    return "clear the cause (limit switch, obstacle), re-home the mover and resume"

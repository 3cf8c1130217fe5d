"""One device-spec syntax for the command line and the window."""

from __future__ import annotations

import pytest

from core.errors import InvalidInput
from hardware.device_spec import DeviceSpec, parse_spec


def test_sim_alone_is_the_duck_and_an_object_or_port_is_kept():
    assert parse_spec("sim", "--scanner") == DeviceSpec("sim", "")
    assert parse_spec("sim", "--scanner").sim_object == "duck"
    assert parse_spec(" sim:vase ", "--scanner").sim_object == "vase"
    assert parse_spec("serial:/dev/ttyUSB0", "--mover", sim_arg=False) == DeviceSpec("serial", "/dev/ttyUSB0")
    assert str(parse_spec("serial:/dev/pts/3", "--scanner")) == "serial:/dev/pts/3"


@pytest.mark.parametrize(("text", "sim_arg"), [("", True), ("serial", True), ("serial:", True), ("usb:x", True),
                                               ("sim:duck", False)])
def test_a_bad_spec_names_the_option(text, sim_arg):
    with pytest.raises(InvalidInput, match="^--mover "):
        parse_spec(text, "--mover", sim_arg=sim_arg)

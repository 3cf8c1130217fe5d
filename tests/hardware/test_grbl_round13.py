"""The real driver with the settings a lab really changes, on Grbl 1.1h's own code run on the host (round 13).

Each test quotes the host build's transcript (gnea/grbl 1.1h built for Linux, /work/grblsim; the driver runs
in /work/grblsim/r13/*.out, made by r13/drv13.py with the rig's EEPROM r11/rig11.bin and one setting or
state changed; docs/hardware.md, "Checked against the real firmware (round 13)") and checks the same on the
emulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.errors import Cancelled
from hardware.errors import CommandRefused, NeedsHoming


def test_without_homing_every_lost_position_says_set_origin_here_not_home(grbl_emulator, grbl_mover) -> None:
    """r13/nohome.out ($20=0, $22=0): home() is refused ('homing is disabled on the controller ($22=0)'), yet
    a move said 'home the device, then resume', M8 in Alarm 'home the mover (home()) first', and after a stop
    in motion (r13/origin.out) 'ALARM:3 ... re-home the mover before the next move': advice that cannot be
    followed.  Now each says to put the light at the origin by hand and call set_origin_here()."""
    emu = grbl_emulator(settings={20: 0, 22: 0}, rate_mm_s=1000.0)     # candidate 59: 0.5 s away
    m = grbl_mover(emu)
    with pytest.raises(NeedsHoming, match=r"homing is disabled \(\$22=0\).*set_origin_here\(\), then resume"):
        m.move_to_candidate(0).wait(2.0)
    m.set_origin_here(0.0, 0.0).wait(2.0)
    m.move_to_xy(5.0, 5.0).wait(2.0)
    st = m.move_to_candidate(59)
    time.sleep(0.15)
    m.stop()
    with pytest.raises(Cancelled, match=r"ALARM:3.*light is off; homing is disabled .*set_origin_here\(\) before"):
        st.wait(2.0)
    with pytest.raises(NeedsHoming, match=r"ALARM:3.*set_origin_here\(\)") as e:
        m.move_to_candidate(1).wait(2.0)
    assert "home()" not in str(e.value)
    with pytest.raises(CommandRefused, match=r"error:9.*set_origin_here\(\)"):
        m.light_on().wait(2.0)
    with pytest.raises(NeedsHoming, match=r"unlocking is not safe.*set_origin_here\(\) instead"):
        m.unlock().wait(2.0)
    m.set_origin_here(0.0, 0.0).wait(2.0)            # r13/origin.out: then the mover works again
    assert np.allclose(m.move_to_candidate(1).wait(2.0), m.rig.mover_xy(1), atol=0.02)

"""``reflectscan scan --origin-here``: a light mover without homing (Grbl's factory ``$22=0``) could not capture.

``acquire`` homed the mover before anything, and with homing disabled the driver refused (``$22=0``: "call
set_origin_here()"), which neither the command line nor the window offered: such a controller gave no session at
all (round 16's sweep, ``nohome``).  Now the operator puts the light at the rig origin and passes
``--origin-here``; the scan takes that place as the origin instead of homing.  Without it the refusal comes before
anything is written and names the option.  The emulated Grbl over a real pty, the driver as in the field.
"""

from __future__ import annotations

from pathlib import Path

from reflectscan.cli import main


def _scan(emu, out: Path, *extra: str) -> int:
    return main(["scan", "--scanner", "sim", "--mover", f"serial:{emu.port}", "--out", str(out), "--size", "32x16",
                 "--lights", "3,10", *extra])


def test_without_homing_the_scan_takes_the_origin_here_and_captures(grbl_emulator, tmp_path, capfd) -> None:
    emu = grbl_emulator(settings={22: 0, 20: 0})             # as "$22=0" leaves it: soft limits off too
    out = tmp_path / "s"
    assert _scan(emu, out) == 2
    said = capfd.readouterr().err.strip().splitlines()
    err = [line for line in said if "error" in line]            # after the connect's warning of $22=0
    assert len(err) == 1 and err == said[-1:] and err[0].startswith("reflectscan scan: error: --mover serial:"), said
    assert "$22=0" in err[0] and "--origin-here" in err[0] and not out.exists()
    assert _scan(emu, out, "--origin-here") == 0, capfd.readouterr().err
    said = capfd.readouterr()
    assert "light(s): 3, 10" in said.out, said
    assert "origin set by hand" in said.err                  # the driver's warning: positions rest on the placement
    assert sorted(p.name for p in (out / "textures").iterdir()) == ["light_03.exr", "light_10.exr"]


def test_origin_here_on_a_mover_that_homes_is_refused_before_anything(grbl_emulator, tmp_path, capfd) -> None:
    emu = grbl_emulator()                                   # the rig's controller: $22=1
    out = tmp_path / "s"
    assert _scan(emu, out, "--origin-here") == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("reflectscan scan: error: --origin-here:") and "$22=1" in err[0], err
    assert not out.exists()
    assert main(["scan", "--scanner", "sim", "--out", str(out), "--size", "32x16", "--lights", "3",
                 "--origin-here"]) == 2                     # the simulated mover has switches too
    assert "drop --origin-here" in capfd.readouterr().err

"""``reflectscan emulate`` and ``reflectscan ports`` as the operator runs them (real processes)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hardware.grbl import GrblMover


def _cli(*args: str, env: dict, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "reflectscan", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=Path(__file__).parents[2], **kw)


@pytest.fixture
def env(tmp_path: Path) -> dict:
    return {**os.environ, "REFLECTSCAN_EMULATOR_DIR": str(tmp_path / "emulators")}


def test_emulate_mover_prints_port_serves_a_driver_and_is_listed(env, rig, tmp_path) -> None:
    proc = _cli("emulate", "mover", "--rate", "20000", "--homing", "0.05", env=env)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/pts/")
        listed = subprocess.run([sys.executable, "-m", "reflectscan", "ports"], capture_output=True, text=True,
                                env=env, cwd=Path(__file__).parents[2], timeout=30)
        assert listed.returncode == 0
        assert any(line.startswith(port) and "mover emulator" in line for line in listed.stdout.splitlines())
        with GrblMover.open(port, rig, poll_hz=100.0, reply_timeout=1.0, banner_timeout=1.0) as m:
            m.home().wait(3.0)
            assert np.allclose(m.move_to_candidate(9).wait(3.0), rig.mover_xy(9), atol=1e-3)
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert list((tmp_path / "emulators").glob("*.json")) == []     # registry file removed on exit
    after = subprocess.run([sys.executable, "-m", "reflectscan", "ports", "--emulators-only"],
                           capture_output=True, text=True, env=env, cwd=Path(__file__).parents[2], timeout=30)
    assert port not in after.stdout


@pytest.mark.parametrize("device, plan, says", [
    ("mover", "meteor@2", "unknown kind 'meteor'"),
    # a kind the device does not inject was ignored: the operator waited for a fault that never came
    ("scanner", "hold@1", "the scanner emulator cannot inject 'hold'"),
    ("mover", "corrupt@1.5", "the mover emulator cannot inject 'corrupt'"),
    ("mover", "hold:-1@1", "a hold lasts 0 or more seconds")])
def test_emulate_rejects_a_bad_fault_plan(env, device, plan, says) -> None:
    proc = _cli("emulate", device, "--faults", plan, env=env)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and says in err and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_emulate_scanner_serves_the_simulator_until_sigint(env) -> None:
    from hardware.scanner_serial import SerialScanner
    proc = _cli("emulate", "scanner", "--object", "vase", "--size", "16x8", "--column-period", "0",
                "--homing", "0.01", env=env)
    try:
        port = proc.stdout.readline().strip()
        with SerialScanner.open(port, reply_timeout=2.0) as sc:
            info = sc.identify()
            assert (info.width, info.height) == (16, 8)
            sc.home().wait(2.0)
            img = sc.range_revolution().wait(5.0)
            assert img.shape == (8, 16, 3) and np.isfinite(img).any()
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err

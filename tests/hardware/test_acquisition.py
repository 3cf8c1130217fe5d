"""The acquisition procedure: serial devices over ptys equal the in-process simulation; faults, resume, SIGKILL."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from core.progress import run
from core.session import Session
from hardware.acquisition import acquire
from hardware.errors import DeviceAlarm, DeviceError, DeviceTimeout, Disconnected, ProtocolError
from hardware.sim_devices import SimMover, SimScanner

LIGHTS = [3, 10, 27]
ROOT = Path(__file__).parents[2]


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def _same(a: Session, b: Session) -> None:
    assert a.lights == b.lights
    assert np.array_equal(_bits(a.points), _bits(b.points))
    for light in a.lights:
        assert np.array_equal(_bits(a.texture(light)), _bits(b.texture(light)))


@pytest.fixture
def reference(tmp_path, source) -> Session:
    sc, mv = SimScanner(source), SimMover(source.rig)
    try:
        return run(acquire(tmp_path / "reference", sc, mv, source.rig, lights=LIGHTS))
    finally:
        sc.close()
        mv.close()


def test_serial_acquisition_with_auto_selection_equals_in_process(tmp_path, source, scanner_emulator,
                                                                  serial_scanner, grbl_emulator, grbl_mover) -> None:
    sc, mv = SimScanner(source), SimMover(source.rig)
    try:
        want = run(acquire(tmp_path / "sim", sc, mv, source.rig, lights="auto"))
    finally:
        sc.close()
        mv.close()
    assert len(want.lights) >= 2 and want.selection()["lights"]
    memu = grbl_emulator()
    got = run(acquire(tmp_path / "serial", serial_scanner(scanner_emulator()), grbl_mover(memu),
                      source.rig, lights="auto"))
    _same(got, want)
    assert got.selection()["lights"] == want.selection()["lights"]
    assert np.allclose(memu.wpos[:2], source.rig.mover_xy(want.selection()["lights"][-1]))


@pytest.mark.parametrize("device, plan, error", [
    ("scanner", "silence@3", DeviceTimeout),
    ("scanner", "disconnect@3", Disconnected),
    ("scanner", "corrupt@3.7", ProtocolError),
    ("mover", "alarm:1@2", DeviceAlarm),
    ("mover", "reset@2", DeviceError),
    ("mover", "silence@2", DeviceTimeout),
    ("mover", "disconnect@2", Disconnected),
])
def test_each_fault_ends_clearly_keeps_completed_work_and_resume_completes(
        tmp_path, source, reference, scanner_emulator, serial_scanner, grbl_emulator, grbl_mover,
        device, plan, error) -> None:
    out = tmp_path / "scan"
    semu = scanner_emulator(faults=plan if device == "scanner" else None)
    memu = grbl_emulator(faults=plan if device == "mover" else None)
    sc, mv = serial_scanner(semu), grbl_mover(memu, reply_timeout=0.3)
    t0 = time.monotonic()
    with pytest.raises(error):
        run(acquire(out, sc, mv, source.rig, lights=LIGHTS))
    assert time.monotonic() - t0 < 3.0
    if device == "scanner":               # the revolution failed with the light on: it is switched off
        deadline = time.monotonic() + 2.0
        while memu.light and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not memu.light
    partial = Session.open(out)           # a valid session with the completed revolutions
    partial.validate_pixels()
    assert partial.lights == [LIGHTS[0]]  # revolution 3 / move 2 failed: range and light 3 kept
    sc.close()
    mv.close()
    # reconnect to fresh (fault-free) devices and resume
    sc2, mv2 = serial_scanner(scanner_emulator()), grbl_mover(grbl_emulator())
    done = run(acquire(out, sc2, mv2, source.rig, lights=LIGHTS, resume=True))
    _same(done, reference)
    info = subprocess.run([sys.executable, "-m", "reflectscan", "info", str(out)], capture_output=True,
                          text=True, cwd=ROOT, timeout=60)
    assert info.returncode == 0, info.stderr


def test_garbage_does_not_stop_an_acquisition(tmp_path, source, reference, scanner_emulator, serial_scanner,
                                              grbl_emulator, grbl_mover) -> None:
    sc = serial_scanner(scanner_emulator(faults="garbage@2.5,garbage@4.60"))
    mv = grbl_mover(grbl_emulator(faults="garbage@1,garbage@3"))
    _same(run(acquire(tmp_path / "g", sc, mv, source.rig, lights=LIGHTS)), reference)


def test_cancel_aborts_the_revolution_and_keeps_a_valid_session(tmp_path, source, scanner_emulator,
                                                                serial_scanner, grbl_emulator, grbl_mover) -> None:
    from core.errors import Cancelled
    semu = scanner_emulator(column_period_s=0.005)
    sc, mv = serial_scanner(semu), grbl_mover(grbl_emulator())
    seen: list[str] = []

    def should_stop() -> bool:
        return any(s.startswith("texture of light 10") for s in seen)

    with pytest.raises(Cancelled):
        run(acquire(tmp_path / "c", sc, mv, source.rig, lights=LIGHTS), lambda p: seen.append(p.stage), should_stop)
    assert Session.open(tmp_path / "c").lights == [3]
    time.sleep(0.05)
    assert "ABORT" in semu.commands


def test_sigkill_leaves_a_resumable_session(tmp_path) -> None:
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "reflectscan", "scan", "--scanner", "sim:vase", "--size", "32x16",
           "--lights", "3,10,27,40", "--column-period", "0.01", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            m = out / "session.json"
            if m.is_file() and json.loads(m.read_text())["textures"]:
                break
            time.sleep(0.02)
        time.sleep(0.15)                     # in the middle of the next revolution
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=10)
    s = Session.open(out)
    s.validate_pixels()
    assert 1 <= len(s.lights) < 4
    again = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert Session.open(out).lights == [3, 10, 27, 40]
    # the resumed session equals the simulator's own images, bit for bit
    from hardware.sim_devices import make_column_source
    src = make_column_source("vase", (32, 16), seed=0)
    done = Session.open(out)
    assert np.array_equal(_bits(done.points), _bits(src.range_image()))
    for light in done.lights:
        assert np.array_equal(_bits(done.texture(light)), _bits(src.texture(light)))


def test_a_door_opened_and_closed_during_a_texture_revolution_loses_no_light_silently(
        tmp_path, source, scanner_emulator, serial_scanner, grbl_emulator, grbl_mover) -> None:
    """Grbl switches the light (coolant) off when its safety door opens and on again at cycle start:
    a revolution during which that happened was lit only in part.  It is refused, naming the mover,
    and its texture is not written; the lights before it are kept, and resuming captures it again."""
    semu = scanner_emulator(column_period_s=0.004)
    memu = grbl_emulator()
    sc, mv = serial_scanner(semu), grbl_mover(memu)
    seen: list[str] = []
    state = {"opened": False}

    def on_progress(p) -> None:
        seen.append(p.stage)
        if p.stage.startswith("texture of light 10") and p.done > 20 and not state["opened"]:
            state["opened"] = True
            memu.open_door()
            time.sleep(0.15)
            memu.close_door(resume_s=0.05)      # closed and resumed: the light is on again at the end

    with pytest.raises(DeviceError) as e:
        run(acquire(tmp_path / "d", sc, mv, source.rig, lights=LIGHTS), on_progress)
    assert state["opened"]
    assert e.value.device == mv.name and "the light went out during the texture revolution of light 10" in str(e.value)
    s = Session.open(tmp_path / "d")
    assert s.lights == [3]
    assert not (tmp_path / "d" / "textures" / "light_10.exr").exists()
    sc.close()
    mv.close()
    sc2, mv2 = serial_scanner(scanner_emulator()), grbl_mover(grbl_emulator())
    run(acquire(tmp_path / "d", sc2, mv2, source.rig, lights=LIGHTS, resume=True))
    assert sorted(Session.open(tmp_path / "d").lights) == sorted(LIGHTS)


@pytest.mark.parametrize("toggles", [1, 2])
def test_the_light_toggled_at_the_controller_during_a_texture_revolution_is_noticed(
        tmp_path, source, scanner_emulator, serial_scanner, grbl_emulator, grbl_mover, toggles) -> None:
    """The flood toggle 0xA0 (a pendant, another program on the line) turns the light off without a door,
    alarm or reset; off (1) or off and on again at once (2), that texture is refused as after the door.
    Before: not counted, the part-lit texture was kept."""
    semu = scanner_emulator(column_period_s=0.004)
    memu = grbl_emulator()
    sc, mv = serial_scanner(semu), grbl_mover(memu)
    state = {"toggled": False}

    def on_progress(p) -> None:
        if p.stage.startswith("texture of light 10") and p.done > 20 and not state["toggled"]:
            state["toggled"] = True
            for _ in range(toggles):
                memu.turn_override(0xA0)

    with pytest.raises(DeviceError) as e:
        run(acquire(tmp_path / "t", sc, mv, source.rig, lights=LIGHTS), on_progress)
    assert state["toggled"]
    assert e.value.device == mv.name and "the light went out during the texture revolution of light 10" in str(e.value)
    assert Session.open(tmp_path / "t").lights == [3]
    assert not (tmp_path / "t" / "textures" / "light_10.exr").exists()


def test_the_light_switched_off_between_its_m8_and_the_revolution_is_noticed(
        tmp_path, source, scanner_emulator, serial_scanner, grbl_emulator, grbl_mover) -> None:
    """The count is taken before the light is switched on: an 0xA0 right after M8's ok, before the revolution
    starts, is an interruption too.  Before: it fell into the count taken after M8, the whole texture unlit."""
    memu = grbl_emulator()
    sc, mv = serial_scanner(scanner_emulator()), grbl_mover(memu)
    light_on, calls = mv.light_on, []

    def light_on_then_off():
        st = light_on()
        calls.append(st)
        if len(calls) == 2:                 # light 10
            st.wait(2.0)
            memu.turn_override(0xA0)
            time.sleep(0.05)
        return st

    mv.light_on = light_on_then_off
    with pytest.raises(DeviceError, match="the light went out during the texture revolution of light 10"):
        run(acquire(tmp_path / "s", sc, mv, source.rig, lights=LIGHTS))
    assert Session.open(tmp_path / "s").lights == [3]


def test_a_new_acquisition_never_replaces_a_session_in_its_folder(tmp_path, source):
    """fuzz4: ``acquire(resume=False)`` (the window's range scan into a chosen folder) rewrote the manifest of
    the session already there and wrote its range over that session's: the session's textures were left
    unlisted.  Now refused naming the manifest; a manifest stopped before its range revolution ended (the
    window's retry of a failed range scan) is still started again."""
    from core.errors import InvalidInput
    sc, mv = SimScanner(source), SimMover(source.rig)
    first = run(acquire(tmp_path / "s", sc, mv, source.rig, lights=[0, 5]))
    before = {p: p.read_bytes() for p in first.root.rglob("*") if p.is_file()}
    with pytest.raises(InvalidInput, match="session.json: holds a session"):
        run(acquire(tmp_path / "s", SimScanner(source), SimMover(source.rig), source.rig, lights=[]))
    assert {p: p.read_bytes() for p in first.root.rglob("*") if p.is_file()} == before
    manifest = json.loads((first.root / "session.json").read_text())
    stopped = tmp_path / "stopped"
    stopped.mkdir()
    (stopped / "session.json").write_text(json.dumps({**manifest, "textures": []}))
    again = run(acquire(stopped, SimScanner(source), SimMover(source.rig), source.rig, lights=[]))
    assert again.valid.any()

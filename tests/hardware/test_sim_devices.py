"""Simulated devices satisfy the Protocols, fail like the drivers, and match the serial path bit for bit."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from core.errors import Cancelled
from hardware.errors import DeviceAlarm, DeviceError, DeviceTimeout, Disconnected, NeedsHoming, ProtocolError
from hardware.protocols import LightMover, Scanner
from hardware.sim_devices import SimMover, SimScanner, make_column_source
from hardware.status import Status, StatusAlreadyFinished


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def test_status_finishes_exactly_once() -> None:
    st = Status("dev", "job")
    seen: list[Status] = []
    fractions: list[float] = []
    st.add_callback(seen.append)
    st.add_progress_callback(fractions.append)
    st.update_progress(0.25)
    with pytest.raises(DeviceTimeout, match="dev: job did not finish within 0.05 s"):
        st.wait(0.05)
    threading.Timer(0.05, st.set_finished, args=(42,)).start()
    assert st.wait(1.0) == 42 and st.success and seen == [st] and fractions == [0.25, 1.0]
    with pytest.raises(StatusAlreadyFinished):
        st.set_finished(1)
    with pytest.raises(StatusAlreadyFinished):
        st.set_exception(ValueError("late"))
    late: list[Status] = []
    st.add_callback(late.append)        # already finished: called at once
    assert late == [st]
    bad = Status("dev", "job")
    bad.set_exception(DeviceAlarm("dev", 1, "ALARM:1"))
    assert not bad.try_set_exception(ValueError("second")) and bad.fraction == 0.0
    with pytest.raises(DeviceAlarm):
        bad.wait(0.1)


def test_status_is_finished_once_under_a_race() -> None:
    st = Status()
    wins: list[bool] = []
    threads = [threading.Thread(target=lambda i=i: wins.append(st.try_set_exception(ValueError(i))))
               for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wins.count(True) == 1


def test_sim_mover(rig) -> None:
    m = SimMover(rig, rate_mm_s=5000.0, faults="alarm:1@2")
    try:
        assert isinstance(m, LightMover)
        with pytest.raises(NeedsHoming):
            m.move_to_candidate(0).wait(1.0)
        m.home().wait(1.0)
        assert m.move_to_candidate(13).wait(1.0) == rig.mover_xy(13)
        with pytest.raises(DeviceAlarm) as e:
            m.move_to_candidate(40).wait(1.0)
        assert e.value.code == 1 and not m.homed
        m.home().wait(1.0)
        st = m.move_to_candidate(59)
        m.stop()
        with pytest.raises(Cancelled):
            st.wait(1.0)
    finally:
        m.close()


def test_sim_mover_failed_homing_like_grbl(rig) -> None:
    m = SimMover(rig, faults="alarm:9@1,alarm:1@1")   # alarm:9 fails homing 1, alarm:1 move 1
    try:
        with pytest.raises(DeviceAlarm, match="ALARM:9") as e:
            m.home().wait(1.0)
        assert e.value.code == 9 and not m.homed
        m.home().wait(1.0)
        assert m.homed and m.homing_cycles == 2
        with pytest.raises(DeviceAlarm, match="ALARM:1"):
            m.move_to_candidate(3).wait(1.0)
    finally:
        m.close()


def test_sim_scanner_faults(source) -> None:
    for spec, exc in (("silence@1.4", DeviceTimeout), ("disconnect@1.4", Disconnected),
                      ("corrupt@1.4", ProtocolError), ("alarm@1.4", DeviceError)):
        sc = SimScanner(source, column_timeout=0.05, faults=spec)
        try:
            sc.home().wait(1.0)
            with pytest.raises(exc):
                sc.range_revolution().wait(1.0)
        finally:
            sc.close()


def test_sim_scanner_abort(source) -> None:
    sc = SimScanner(source, column_period_s=0.01)
    try:
        assert isinstance(sc, Scanner)
        sc.home().wait(1.0)
        st = sc.texture_revolution(3)
        time.sleep(0.05)
        sc.abort()
        with pytest.raises(Cancelled):
            st.wait(1.0)
        assert 0.0 < st.fraction < 1.0
    finally:
        sc.close()


def test_simulator_through_the_serial_emulator_equals_in_process(scanner_emulator, serial_scanner) -> None:
    src = make_column_source("vase", (32, 16), seed=4, noise=0.001)
    sim = SimScanner(src)
    try:
        sim.home().wait(1.0)
        want_range = sim.range_revolution().wait(5.0)
        want_tex = sim.texture_revolution(27).wait(5.0)
    finally:
        sim.close()
    sc = serial_scanner(scanner_emulator(src))
    sc.home().wait(1.0)
    got_range = sc.range_revolution().wait(5.0)
    got_tex = sc.texture_revolution(27).wait(5.0)
    assert np.isfinite(got_range).any() and np.isnan(got_range).any()   # hits and misses
    assert np.array_equal(_bits(got_range), _bits(want_range))
    assert np.array_equal(_bits(got_tex), _bits(want_tex))


def test_the_next_operation_may_start_once_the_last_status_is_finished(rig, monkeypatch) -> None:
    """The worker's thread outlives the status it finishes by a moment: a caller that waited for the status and
    went on at once was refused "busy with light off" while the thread was still returning (scripts/run.sh on a
    loaded machine).  Here every thread lingers 0.3 s after finishing its status."""
    real = Status.set_finished

    def finish_then_linger(self, result=None):
        real(self, result)
        time.sleep(0.3)

    monkeypatch.setattr(Status, "set_finished", finish_then_linger)
    m = SimMover(rig)
    m.home().wait(2.0)
    m.light_on().wait(2.0)
    m.light_off().wait(2.0)
    assert m.move_to_candidate(3).wait(2.0) == pytest.approx(rig.mover_xy(3))
    m.close()

"""The one status-polling job (hardware.polling.status_job): progress, result, errors, timeout."""

from __future__ import annotations

import time
from typing import Any

import pytest

from core.progress import Progress
from hardware.errors import DeviceTimeout, Disconnected
from hardware.polling import POLL_S, status_job
from hardware.status import Status, finished


def test_progress_follows_the_fraction_in_percent_or_in_a_count_and_the_result_comes_back() -> None:
    st = Status("scanner on /dev/pts/9", "range revolution")
    job = status_job(st, "range revolution", 64, poll_s=0.001, complete=True)
    assert next(job) == Progress("range revolution", 0, 64)
    st.update_progress(0.5)
    assert next(job) == Progress("range revolution", 32, 64)
    st.update_progress(0.26)
    assert next(job) == Progress("range revolution", 17, 64)       # rounded: 16.64 columns
    st.set_finished("the points")
    assert next(job) == Progress("range revolution", 64, 64)       # complete: the end is shown
    with pytest.raises(StopIteration) as done:
        next(job)
    assert done.value.value == "the points"

    percent = status_job(Status(), "moving", poll_s=0.001)          # default total: percent
    assert next(percent).total == 100


def drive(job: Any) -> tuple[list[Progress], Any]:
    """Every item of ``job`` and its result."""
    items = []
    with pytest.raises(StopIteration) as done:
        while True:
            items.append(next(job))
    return items, done.value.value


def test_a_finished_status_gives_its_result_at_once_and_its_end_only_if_asked() -> None:
    assert drive(status_job(finished(7), "light on", 1)) == ([], 7)                # as the acquisition polls
    assert drive(status_job(finished(7), "light on", 1, complete=True)) == ([Progress("light on", 1, 1)], 7)


def test_the_operation_error_is_raised_without_a_complete_progress() -> None:
    st = Status("light mover on /dev/pts/4", "move to candidate 3")
    job = status_job(st, "moving to light 3", poll_s=0.001, complete=True)
    st.update_progress(0.4)
    assert next(job).done == 40
    st.set_exception(Disconnected(st.device, "the serial line went away"))
    with pytest.raises(Disconnected, match="light mover on /dev/pts/4"):
        next(job)


def test_a_timeout_names_the_device_and_the_operation() -> None:
    st = Status("light mover on /dev/pts/4", "move to candidate 12")
    with pytest.raises(DeviceTimeout) as e:
        for _ in status_job(st, "moving to light 12", timeout=0.05, poll_s=0.01):
            pass
    assert e.value.device == "light mover on /dev/pts/4"
    assert "move to candidate 12 did not finish within 0.05 s" in str(e.value)
    assert not st.done                                  # the operation keeps running: the caller stops it


def test_the_timeout_is_measured_on_the_clock_not_by_counting_polls() -> None:
    """A consumer slower than the poll interval: the job ends after ``timeout`` s, not ``timeout / POLL_S`` polls.

    Each item takes the consumer 0.1 s and the poll 0.05 s: about 0.15 s per item, so a 0.3 s timeout
    ends after at most 3 items (fewer on a loaded machine); counting polls it would take 7.
    """
    st = Status("scanner on /dev/pts/9", "texture of light 5")
    items = 0
    with pytest.raises(DeviceTimeout):
        for _ in status_job(st, "texture of light 5", 64, timeout=0.3, poll_s=POLL_S):
            items += 1
            time.sleep(0.1)
    assert 1 <= items <= 3


def test_the_acquisition_polls_with_this_one_job() -> None:
    import hardware.acquisition
    assert hardware.acquisition.status_job is status_job


def test_the_devices_own_time_bound_outlasts_a_shorter_wait() -> None:
    """The window waited 120 s for any homing while a slow controller's own bound was 474 s ($25=300, round
    13 on the host build: about 100 s from the far side): a shorter timeout gives way to ``time_bound_s``."""
    import threading
    for bound, ends in ((0.6, "done"), (None, DeviceTimeout)):
        st = Status("light mover on /dev/pts/4", "homing")
        st.time_bound_s = bound
        threading.Timer(0.3, st.set_finished, ("done",)).start()
        if ends is DeviceTimeout:
            with pytest.raises(DeviceTimeout, match="within 0.1 s"):
                drive(status_job(st, "homing", timeout=0.1, poll_s=0.01))
            st.wait(1.0)
        else:
            assert drive(status_job(st, "homing", timeout=0.1, poll_s=0.01))[1] == "done"

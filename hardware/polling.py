"""One job that watches a device operation: poll its :class:`~hardware.status.Status`, yield progress.

Used by the acquisition (:mod:`hardware.acquisition`) and by the window's
device actions (:mod:`app.rig_controller`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Generator
from typing import Any

from core.progress import Progress
from hardware.errors import DeviceTimeout
from hardware.status import Status

#: seconds between two progress yields while a device works
POLL_S = 0.05


def status_job(st: Status, stage: str, total: int = 100, timeout: float = 600.0, *,
               poll_s: float = POLL_S, complete: bool = False) -> Generator[Progress, None, Any]:
    """Job: yield ``Progress(stage, done, total)`` while ``st`` runs; return its result.

    Parameters
    ----------
    total : the progress total: 100 (percent) or a count (columns, 1 for a switch).
    timeout : s the operation may take, on the monotonic clock from the first
        poll (a slow consumer of the progress does not stretch it); at least the
        device's own ``st.time_bound_s`` when it gives one.
    poll_s : s between two progress yields.
    complete : once the operation succeeded, also yield ``Progress(stage, total, total)``
        (for a progress bar that stays on screen after the job).

    Raises
    ------
    DeviceTimeout naming the device and the operation when ``st`` has not
    finished within ``timeout`` (the operation keeps running: the caller stops
    the device); the operation's own error when it failed.
    """
    if st.time_bound_s is not None:     # a slow controller's homing (474 s at $25=300) outlasted a 120 s wait
        timeout = max(timeout, st.time_bound_s)
    deadline = time.monotonic() + timeout
    while not st.done:
        yield Progress(stage, int(round(st.fraction * total)), total)
        left = deadline - time.monotonic()
        if left <= 0.0:
            if st.done:
                break
            raise DeviceTimeout(st.device, f"{st.what} did not finish within {timeout:g} s",
                                "stop the device, check it, re-home and resume")
        with contextlib.suppress(Exception):     # its error is raised by st.result below
            st.wait(min(poll_s, left))
    if complete and st.success:
        yield Progress(stage, total, total)
    return st.result

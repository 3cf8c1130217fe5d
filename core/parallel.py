"""How many threads a numeric stage uses: one policy for every stage.

numpy, scipy's sparse products and embree release the GIL, so the ray
casting, the radiosity products and the normal fits run in threads.  The count
is the number of cores this process may run on (its CPU affinity, which
containers and ``taskset`` restrict), at most :data:`MAX_THREADS`, or
``REFLECTSCAN_THREADS`` when that environment variable holds a positive integer (other values are ignored).
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Generator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: more threads than this gain nothing measurable on the stages' batch sizes
MAX_THREADS = 8


def available_cores() -> int:
    """Cores this process may run on (its affinity where the platform tells, else the CPU count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


#: the most threads ``REFLECTSCAN_THREADS`` may ask for (a stage submits that many calls at once)
MAX_ASKED_THREADS = 256


def thread_count() -> int:
    """Threads a parallel stage uses: ``REFLECTSCAN_THREADS`` if set to a whole number (ASCII digits; at most
    :data:`MAX_ASKED_THREADS`), else the available cores up to 8.  ``'²'`` passed ``str.isdigit`` and made
    ``int`` raise (a traceback in every command); ``10**9`` would have started a thread per call."""
    env = os.environ.get("REFLECTSCAN_THREADS", "").strip()
    if env.isascii() and env.isdigit() and int(env) > 0:
        return min(int(env), MAX_ASKED_THREADS)
    return min(MAX_THREADS, available_cores())


def ordered_map(fn: Callable[[T], R], items: Sequence[T], threads: int | None = None,
                ahead: int | None = None) -> Generator[R, None, None]:
    """``fn`` of each of ``items`` in threads, yielded in order; at most ``ahead`` (default ``threads``)
    submitted beyond the one awaited, so a slow item does not leave the other threads idle.

    A generator closed early (a cancel) waits only for the calls already running.
    ``threads`` defaults to :func:`thread_count`; 1 calls ``fn`` on this thread.
    """
    k = thread_count() if threads is None else max(1, int(threads))
    if k == 1 or len(items) < 2:
        for item in items:
            yield fn(item)
        return
    depth = k if ahead is None else max(k, int(ahead))
    with ThreadPoolExecutor(k) as pool:
        futures: deque[Future[R]] = deque()
        try:
            for item in items:
                futures.append(pool.submit(fn, item))
                if len(futures) > depth:
                    yield futures.popleft().result()
            while futures:
                yield futures.popleft().result()
        finally:
            for f in futures:
                f.cancel()

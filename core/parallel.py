"""How many threads a numeric stage uses: one policy for every stage.

numpy, scipy's sparse products and embree release the GIL, so the ray
casting, the radiosity products and the normal fits run in threads.  The count
is the number of cores this process may run on (its CPU affinity, which
containers and ``taskset`` restrict), at most :data:`MAX_THREADS`, or
``REFLECTSCAN_THREADS`` when that environment variable holds a positive integer.
"""

from __future__ import annotations

import os

#: more threads than this gain nothing measurable on the stages' batch sizes
MAX_THREADS = 8


def available_cores() -> int:
    """Cores this process may run on (its affinity where the platform tells, else the CPU count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def thread_count() -> int:
    """Threads a parallel stage uses: ``REFLECTSCAN_THREADS`` if set, else the available cores up to 8."""
    env = os.environ.get("REFLECTSCAN_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    return min(MAX_THREADS, available_cores())

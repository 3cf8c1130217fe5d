"""Two candidate lights at one place: a rig file with a row copied twice (fuzz16).

``lights_head_mm`` gave two candidates the same position (a line pasted twice in another lab's rig file), and
every command took it: ``select`` weighed one lamp twice and the mover drove the second to its own ``mover_xy_mm``
while the estimate placed it at the first's.  Positions that round to the same micrometre (:data:`SAME_MM`) are one
place.
"""

from __future__ import annotations

import numpy as np

#: the step (mm) positions are rounded to before they are compared: no two lamps are a micrometre apart
SAME_MM = 1e-3


def same_place(rows: np.ndarray, key: str, source: str) -> str | None:
    """Why ``rows`` ((n, k) mm, the rig's ``key``) is refused: the first row at the place of an earlier one."""
    seen: dict[tuple[int, ...], int] = {}
    for i, p in enumerate(np.asarray(rows, dtype=np.float64)):
        j = seen.setdefault(tuple(int(x) for x in np.round(p / SAME_MM)), i)
        if j != i:
            return (f"{source}: {key}[{i}] (candidate light {i}) is at the place of {key}[{j}] "
                    f"({[float(f'{x:.6g}') for x in p]} mm): two candidates cannot be one lamp (a row given twice?)")
    return None

"""Two candidate lights at one place: a rig file with a row copied twice (fuzz16).

``lights_head_mm`` gave two candidates the same position (a line pasted twice in another lab's rig file), and
every command took it: ``select`` weighed one lamp twice and the mover drove the second to its own ``mover_xy_mm``
while the estimate placed it at the first's; two at one ``mover_xy_mm`` were lit at one place for two positions.
Positions that round to the same micrometre (:data:`SAME_MM`) are one place.
"""

from __future__ import annotations

import numpy as np

from core.errors import InvalidRig

#: the step (mm) positions are rounded to before they are compared: no two lamps are a micrometre apart
SAME_MM = 1e-3


def check_distinct(rows: np.ndarray, key: str, source: str) -> None:
    """InvalidRig naming the first row of ``rows`` ((n, k) mm, the rig's ``key``: ``lights_head_mm``,
    ``mover_xy_mm``) at the place of an earlier one."""
    seen: dict[tuple[int, ...], int] = {}
    for i, p in enumerate(np.asarray(rows, dtype=np.float64)):
        j = seen.setdefault(tuple(int(x) for x in np.round(p / SAME_MM)), i)
        if j != i:
            raise InvalidRig(f"{source}: {key}[{i}] (candidate light {i}) is at the place of {key}[{j}] "
                    f"({[float(f'{x:.6g}') for x in p]} mm): two candidates cannot be one lamp (a row given twice?)")

"""Parsing a light list (``all``, ``none``, ``i,j,k``) against a rig's candidates."""

from __future__ import annotations

from collections.abc import Sequence


def parse_lights(spec: str | Sequence[int], n_lights: int) -> list[int]:
    """``'all'``, ``'none'``, ``'i,j,k'`` or a sequence -> sorted unique candidate indices (``n_lights`` at
    :data:`core.session.rig.MAX_LIGHTS`: the syntax only, before a rig is known)."""
    from collections import Counter

    from core.errors import InvalidInput
    from core.session.rig import MAX_LIGHTS
    from core.textlist import integer, names, split_items
    if isinstance(spec, str):
        s = spec.strip().lower()
        if s == "all":
            return list(range(n_lights))
        if s == "none":
            return []
        if not s:                        # an unset variable ("$LIGHTS") scanned and simulated no light, exit 0
            raise InvalidInput("the lights are empty: give 'all', 'none' (the range alone) or a comma-separated "
                               "list of candidate indices")
        parts = split_items(s, "the lights")    # ',,' read as no light, '3,,5' as two: a missing index
        try:
            items = [integer(x) for x in parts]
        except ValueError:
            raise InvalidInput(f"the lights must be 'all', 'none' or a comma-separated list of candidate indices, "
                               f"got {spec!r}") from None
        twice = sorted(i for i, k in Counter(items).items() if k > 1)
        if twice:                        # '3,3' was one light: a typo for another, most likely
            raise InvalidInput(f"light(s) {names(twice, most=8)} are listed twice in {spec!r}: give each once")
    else:
        items = [int(x) for x in spec]
    bad = [i for i in items if not 0 <= i < n_lights]
    if bad:
        where = "indices are 0 or more" if min(bad) < 0 and n_lights >= MAX_LIGHTS else f"0..{n_lights - 1}"
        raise InvalidInput(f"light(s) {names(bad, most=8)} are not candidates ({where})")
    return sorted(set(items))

"""Greedy light selection (docs/method.md, "Greedy light selection").

Every surface pixel must be seen diffuse-only at least once and strongly specular at least
twice.  Each round takes, among the candidates not yet chosen, the one adding most pixels still
short of diffuse coverage, then the one adding most still short of specular coverage (a pixel
counts only while all candidates together can bring it to its need); a purpose is served while
its ratio is below ``tr`` (specular) or ``tr_diffuse`` (diffuse, 1 by default: beyond the paper)
of what all candidates reach.  ``prune`` (beyond the paper) then drops picks made redundant,
earliest first, keeping the diffuse ratio reached and the specular one at its target.
:func:`greedy` is a generator yielding one :class:`Step` per chosen light and returning a
:class:`Selection`; :func:`core.selection.job.select_session` runs it on a session folder.
docs/selection.md.
"""

from __future__ import annotations

from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core import limits
from core.selection.measurability import Measurability, check_angles

TR = 0.98
#: share of what all candidates reach that the diffuse coverage must reach.  docs/method.md stops
#: both at ``tr``; we complete the diffuse one by default, since a pixel never seen diffuse-only
#: gets no albedo at all (specular is interpolated), and one or two lights more usually do it.
TR_DIFFUSE = 1.0
#: strong-specular observations a pixel needs (two fix Ks and sigma)
SPECULAR_NEED = 2


def check_thresholds(th1_deg: float, th2_deg: float, tr: float, tr_diffuse: float = TR_DIFFUSE) -> None:
    """Raise :class:`InvalidInput` unless the angles pass :func:`check_angles` and ``tr``, ``tr_diffuse`` lie in
    :data:`core.limits.RANGES` (0.01 .. 1)."""
    check_angles(th1_deg, th2_deg)
    for name, value in (("tr", tr), ("tr_diffuse", tr_diffuse)):
        limits.check(name, value)


@dataclass
class Step:
    """One chosen light.

    Attributes
    ----------
    number : 1-based position in the selection.
    light : candidate index.
    purpose : ``"diffuse"`` or ``"specular"``: which shortfall it was chosen for.
    gain : pixels it brought towards that purpose.
    diffuse_count, specular_count : (H, W) int32, times each pixel is seen
        diffuse-only / strongly specular by the lights chosen so far.
    diffuse_ratio, specular_ratio : share of surface pixels seen >= 1 times
        diffuse-only / >= 2 times strongly specular, after this step.
    """

    number: int
    light: int
    purpose: str
    gain: int
    diffuse_count: np.ndarray
    specular_count: np.ndarray
    diffuse_ratio: float
    specular_ratio: float


class _Coverage:
    """Compact (n_lights, P) coverage over the surface pixels, and the running counts."""

    def __init__(self, meas: Measurability):
        self.surface = meas.surface
        self.n_pixels = int(meas.surface.sum())
        self.d = meas.diffuse[:, meas.surface]                 # (n, P) bool
        self.s = meas.specular[:, meas.surface]
        self.df = self.d.astype(np.float32)
        self.sf = self.s.astype(np.float32)
        self.dcount = np.zeros(self.n_pixels, np.int32)
        self.scount = np.zeros(self.n_pixels, np.int32)
        self.chosen = np.zeros(self.d.shape[0], bool)
        all_d = self.d.sum(0)
        all_s = self.s.sum(0)
        # pixels that no choice can bring to the need are worth nothing to the greedy gain
        self.d_reach = all_d >= 1
        self.s_reach = all_s >= SPECULAR_NEED
        self.all_d_map, self.all_s_map = self.to_map(all_d), self.to_map(all_s)
        self.d_all = self.ratio(int(np.count_nonzero(all_d >= 1)))
        self.s_all = self.ratio(int(np.count_nonzero(all_s >= SPECULAR_NEED)))

    def ratio(self, n: int) -> float:
        return n / self.n_pixels if self.n_pixels else 0.0

    def ratios(self) -> tuple[float, float]:
        return (self.ratio(int(np.count_nonzero(self.dcount >= 1))),
                self.ratio(int(np.count_nonzero(self.scount >= SPECULAR_NEED))))

    def gains(self, purpose: str) -> np.ndarray:
        """(n_lights,) float32 marginal gain of every candidate for ``purpose``, chosen or not."""
        if purpose == "diffuse":
            return self.df @ ((self.dcount < 1) & self.d_reach).astype(np.float32)
        return self.sf @ ((self.scount < SPECULAR_NEED) & self.s_reach).astype(np.float32)

    def best(self, purpose: str) -> tuple[int, int]:
        """(light, gain) of the unchosen candidate with most marginal gain; gain 0 if none."""
        gains = self.gains(purpose)
        gains[self.chosen] = -1.0
        light = int(np.argmax(gains))
        return light, int(round(max(float(gains[light]), 0.0)))

    def reset(self) -> None:
        """Nothing chosen yet."""
        self.dcount[:] = 0
        self.scount[:] = 0
        self.chosen[:] = False

    def take(self, light: int) -> None:
        self.chosen[light] = True
        self.dcount += self.d[light]
        self.scount += self.s[light]

    def to_map(self, values: np.ndarray) -> np.ndarray:
        out = np.zeros(self.surface.shape, np.int32)
        out[self.surface] = values
        return out


@dataclass
class Selection:
    """The chosen lights and what they cover.

    Attributes
    ----------
    th1_deg, th2_deg, tr : the thresholds used (``tr_diffuse`` for the diffuse ratio).
    steps : one :class:`Step` per chosen light, in order.
    diffuse_ratio_all, specular_ratio_all : ratios with every candidate.
    diffuse_count_all, specular_count_all : (H, W) int32 counts with every candidate.
    surface : (H, W) bool, the pixels counted.
    greedy_all : ``(lights, diffuse_ratios, specular_ratios)`` of the greedy
        order continued over every candidate (the coverage curve's reference).
    pruned : lights the greedy chose but the stopping rule did not need in
        the end (dropped; ``steps`` then lists the kept lights in pick order,
        gains and ratios counted in that order).
    """

    th1_deg: float
    th2_deg: float
    tr: float
    steps: list[Step]
    diffuse_ratio_all: float
    specular_ratio_all: float
    diffuse_count_all: np.ndarray
    specular_count_all: np.ndarray
    surface: np.ndarray
    greedy_all: tuple[list[int], list[float], list[float]] = field(default_factory=lambda: ([], [], []))
    pruned: list[int] = field(default_factory=list)
    tr_diffuse: float = TR_DIFFUSE

    @property
    def lights(self) -> list[int]:
        return [s.light for s in self.steps]

    @property
    def diffuse_ratio(self) -> float:
        return self.steps[-1].diffuse_ratio if self.steps else 0.0

    @property
    def specular_ratio(self) -> float:
        return self.steps[-1].specular_ratio if self.steps else 0.0

    @property
    def diffuse_complete_after(self) -> int:
        """How many of the selected lights (in order) give the final diffuse ratio: the paper's
        "number of light positions required to estimate the diffuse reflectance" (Fig. 7(d))."""
        final = self.diffuse_ratio
        return next((st.number for st in self.steps if st.diffuse_ratio >= final), 0)

    def count_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) int32 diffuse-only and strong-specular counts of the selected lights."""
        if self.steps:
            return self.steps[-1].diffuse_count, self.steps[-1].specular_count
        z = np.zeros(self.surface.shape, np.int32)
        return z, z.copy()

    def to_json(self) -> dict[str, Any]:
        """``selection.json`` as the session contract defines it (plus ``purpose`` and ``gain`` per step)."""
        return {
            "thresholds": {"th1_deg": float(self.th1_deg), "th2_deg": float(self.th2_deg), "tr": float(self.tr),
                           "tr_diffuse": float(self.tr_diffuse)},
            "lights": [int(s.light) for s in self.steps],
            "steps": [{"light": int(s.light), "purpose": s.purpose, "gain": int(s.gain),
                       "diffuse_ratio": float(s.diffuse_ratio), "specular_ratio": float(s.specular_ratio)}
                      for s in self.steps],
            "diffuse_ratio_all": float(self.diffuse_ratio_all),
            "specular_ratio_all": float(self.specular_ratio_all),
            "pruned": [int(x) for x in self.pruned],
            "diffuse_complete_after": int(self.diffuse_complete_after),
            "greedy_all": {"lights": [int(x) for x in self.greedy_all[0]],
                           "diffuse_ratio": [float(x) for x in self.greedy_all[1]],
                           "specular_ratio": [float(x) for x in self.greedy_all[2]]},
        }


def _rounds(cov: _Coverage, target_d: float, target_s: float) -> Iterator[tuple[int, str, int]]:
    """Greedy picks ``(light, purpose, gain)`` until both targets (ratios) are met or nothing is gained."""
    while True:
        progressed = False
        for purpose in ("diffuse", "specular"):
            d, s = cov.ratios()
            if (d >= target_d) if purpose == "diffuse" else (s >= target_s):
                continue
            light, gain = cov.best(purpose)
            if gain <= 0:
                continue
            cov.take(light)
            progressed = True
            yield light, purpose, gain
        d, s = cov.ratios()
        if (d >= target_d and s >= target_s) or not progressed:
            return


def greedy(meas: Measurability, tr: float = TR, *, tr_diffuse: float = TR_DIFFUSE,
           prune: bool = True) -> Generator[Step, None, Selection]:
    """Greedy selection over the candidates of ``meas``.

    Parameters
    ----------
    meas : the prediction for every candidate (its thresholds th1, th2 apply).
    tr : stop when the specular ratio reaches ``tr`` times the all-candidate one ...
    tr_diffuse : ... and the diffuse ratio ``tr_diffuse`` times the all-candidate one.
    prune : afterwards drop the lights the stopping rule no longer needs.

    Yields
    ------
    Step, one per chosen light (before pruning).

    Returns
    -------
    Selection, including the greedy order continued over every candidate.
    """
    check_thresholds(meas.th1_deg, meas.th2_deg, tr, tr_diffuse)
    cov = _Coverage(meas)
    eps = 1e-12
    target_s = tr * cov.s_all - eps
    steps: list[Step] = []
    for light, purpose, gain in _rounds(cov, tr_diffuse * cov.d_all - eps, target_s):
        d, s = cov.ratios()
        step = Step(len(steps) + 1, light, purpose, gain, cov.to_map(cov.dcount), cov.to_map(cov.scount), d, s)
        steps.append(step)
        yield step
    dropped: list[int] = []
    if prune and steps:
        dropped = _redundant(cov, [st.light for st in steps], target_s)
        if dropped:
            steps = _replay(cov, [st for st in steps if st.light not in dropped])
    return Selection(meas.th1_deg, meas.th2_deg, tr, steps, cov.d_all, cov.s_all, cov.all_d_map,
                     cov.all_s_map, meas.surface, greedy_order(meas), dropped, tr_diffuse)


def _redundant(cov: _Coverage, lights: list[int], target_s: float) -> list[int]:
    """Lights to drop, earliest pick first: the diffuse ratio must not fall, the specular one stay at target.

    One pass suffices: dropping a light only makes the others more needed.
    """
    dcount = cov.d[lights].sum(0)
    scount = cov.s[lights].sum(0)
    d_reached = np.count_nonzero(dcount >= 1)
    dropped = []
    for light in lights:
        dc, sc = dcount - cov.d[light], scount - cov.s[light]
        if np.count_nonzero(dc >= 1) >= d_reached and cov.ratio(int(np.count_nonzero(sc >= SPECULAR_NEED))) >= target_s:
            dcount, scount = dc, sc
            dropped.append(light)
    return dropped


def _replay(cov: _Coverage, kept: list[Step]) -> list[Step]:
    """The kept steps again in their order, gains and ratios counted without the dropped lights."""
    cov.reset()
    out: list[Step] = []
    for old in kept:
        gain = int(round(float(cov.gains(old.purpose)[old.light])))
        cov.take(old.light)
        d, s = cov.ratios()
        out.append(Step(len(out) + 1, old.light, old.purpose, gain, cov.to_map(cov.dcount),
                        cov.to_map(cov.scount), d, s))
    return out


def greedy_order(meas: Measurability) -> tuple[list[int], list[float], list[float]]:
    """The greedy order continued until nothing is gained, then the remaining candidates by index.

    Returns
    -------
    lights : every candidate once.
    diffuse_ratios, specular_ratios : ratio after the first 1, 2, ... lights.
    """
    cov = _Coverage(meas)
    order = [light for light, _, _ in _rounds(cov, np.inf, np.inf)]
    order += [int(i) for i in np.flatnonzero(~cov.chosen)]
    d, s = coverage_curve(meas, order)
    return order, d, s


def coverage_curve(meas: Measurability, lights: list[int]) -> tuple[list[float], list[float]]:
    """Diffuse and specular ratios after the first 1, 2, ..., len(lights) of ``lights``."""
    cov = _Coverage(meas)
    d_out, s_out = [], []
    for light in lights:
        cov.take(int(light))
        d, s = cov.ratios()
        d_out.append(d)
        s_out.append(s)
    return d_out, s_out


def subset_ratios(meas: Measurability, lights: list[int] | np.ndarray) -> tuple[float, float]:
    """(diffuse_ratio, specular_ratio) of a set of candidates."""
    sel = np.asarray(lights, dtype=np.int64)
    n = int(meas.surface.sum())
    if n == 0 or len(sel) == 0:
        return 0.0, 0.0
    d = meas.diffuse[sel][:, meas.surface].any(0)
    s = meas.specular[sel][:, meas.surface].sum(0) >= SPECULAR_NEED
    return float(d.sum() / n), float(s.sum() / n)

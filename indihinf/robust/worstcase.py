"""Worst case over an uncertainty box: of each goal of eq. (5), and of stability.

* ``worst_case_goals``: each goal maximized over the box, as MATLAB's ``wcgain`` does: every vertex, the nominal
  point and seeded random points are evaluated, and the best few starts of each goal are refined by a bounded
  derivative-free local search (Nelder-Mead, the goals being nonsmooth in the parameters). An unstable point makes
  the goal infinite: it is reported with that point.
* ``destabilizing_point``: the smallest scaling of the box about the nominal point that holds an unstable point
  (the upper bound of ``robstab``'s stability margin), by bisection along rays from the nominal point to the box's
  vertices and to seeded random points of its boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from indihinf.config.uncertainty import UncertaintyBox
from indihinf.lti.analysis import GOAL_CHANNELS
from indihinf.robust.closedloop import UncertainClosedLoop

SPECTRAL = "spectral_abscissa"   # the pseudo-goal max Re(pole): the least stable point of the box


@dataclass(frozen=True)
class WorstCase:
    """The worst value of one goal over the box, where and at which frequency it is reached."""

    goal: str
    value: float
    point: dict[str, float]
    peak_frequency_rad_s: float
    nominal_value: float
    stable: bool
    evaluations: int

    def to_dict(self) -> dict:
        return {"value": self.value, "point": self.point, "peak_frequency_rad_s": self.peak_frequency_rad_s,
                "nominal_value": self.nominal_value, "stable_at_point": self.stable, "evaluations": self.evaluations}


def _evaluate(loop: UncertainClosedLoop, point: dict[str, float]) -> dict[str, tuple[float, float]]:
    pl = loop.at(point)
    alpha = pl.spectral_abscissa
    if alpha >= 0:
        values = {g: (math.inf, math.nan) for g in GOAL_CHANNELS}
    else:
        values = pl.goals()
    values[SPECTRAL] = (alpha, math.nan)
    return values


def worst_case_goals(loop: UncertainClosedLoop, box: UncertaintyBox, random_starts: int = 8, refine: int = 2,
                     max_evaluations: int = 40) -> dict[str, WorstCase]:
    """Worst value of each goal of eq. (5) (and of the spectral abscissa) over ``box``.

    Parameters
    ----------
    loop : UncertainClosedLoop
        The controller on the uncertain loop.
    box : UncertaintyBox
        The box searched (its seed draws the random starts).
    random_starts : int
        Random points evaluated besides the vertices and the nominal point.
    refine : int
        Best starts of each goal refined by the local search.
    max_evaluations : int
        Function evaluations of each local search.

    Returns
    -------
    dict
        Goal name -> WorstCase.
    """
    if not box.parameters:
        values = _evaluate(loop, {})
        return {g: WorstCase(g, v, {}, f, v, math.isfinite(v), 1) for g, (v, f) in values.items()}
    rng = np.random.default_rng(box.seed)
    nominal = box.nominal()
    starts = [nominal, *box.vertices(), *box.sample(random_starts, rng)]
    evaluated = [(p, _evaluate(loop, p)) for p in starts]
    nominal_values = evaluated[0][1]
    out = {}
    for goal in [*GOAL_CHANNELS, SPECTRAL]:
        count = len(evaluated)
        best_point, best = max(evaluated, key=lambda pv: pv[1][goal][0])
        if math.isfinite(best[goal][0]):
            ranked = sorted(evaluated, key=lambda pv: -pv[1][goal][0])[:refine]
            for point, _ in ranked:
                found = {}

                def negative(x, goal=goal, found=found):
                    p = box.from_unit(np.clip(x, -1, 1))
                    v = _evaluate(loop, p)
                    found[tuple(np.round(x, 12))] = (p, v)
                    return -v[goal][0] if math.isfinite(v[goal][0]) else -1e12

                minimize(negative, box.to_unit(point), method="Nelder-Mead", bounds=[(-1, 1)] * len(box.names),
                         options={"maxfev": max_evaluations, "xatol": 1e-4, "fatol": 1e-6})
                count += len(found)
                for p, v in found.values():
                    if v[goal][0] > best[goal][0]:
                        best_point, best = p, v
        value, freq = best[goal]
        out[goal] = WorstCase(goal, float(value), best_point, float(freq), float(nominal_values[goal][0]),
                              bool(best[SPECTRAL][0] < 0), count)
    return out


@dataclass(frozen=True)
class DestabilizingPoint:
    """The least scaling of the box about the nominal point found to hold an unstable point (``inf``: none up to
    ``max_scaling``), the point and the frequency of its poles on the imaginary axis."""

    scaling: float
    point: dict[str, float] | None
    crossing_frequency_rad_s: float
    rays: int

    def to_dict(self) -> dict:
        return {"scaling": self.scaling, "point": self.point,
                "crossing_frequency_rad_s": self.crossing_frequency_rad_s, "rays": self.rays}


def _ray_point(box: UncertaintyBox, target: dict[str, float], t: float) -> dict[str, float]:
    nominal = box.nominal()
    return {k: float(nominal[k] + t * (target[k] - nominal[k])) for k in box.names}


def destabilizing_point(loop: UncertainClosedLoop, box: UncertaintyBox, random_rays: int = 24,
                        max_scaling: float = 8.0, steps: int = 40, bisections: int = 30) -> DestabilizingPoint:
    """Smallest t such that nominal + t (v - nominal) is unstable, v over the vertices of ``box`` and random
    points of its boundary (every such ray point lies on the boundary of the box scaled by t)."""
    if not box.parameters:
        return DestabilizingPoint(math.inf, None, math.nan, 0)
    rng = np.random.default_rng(box.seed + 1)
    targets = box.vertices()
    for p in box.sample(random_rays, rng):
        x = box.to_unit(p)
        nominal_x = box.to_unit(box.nominal())
        d = x - nominal_x
        # stretch to the boundary of the box: the largest factor keeping every coordinate in [-1, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(d > 0, (1 - nominal_x) / d, np.where(d < 0, (-1 - nominal_x) / d, np.inf))
        f = float(np.min(room))
        if math.isfinite(f) and f > 0:
            targets.append(box.from_unit(nominal_x + f * d))
    grid = np.geomspace(1e-2, max_scaling, steps)
    best_t, best_point = math.inf, None
    for target in targets:
        def unstable(t, target=target):
            return loop.at(_ray_point(box, target, t)).spectral_abscissa >= 0
        hits = [t for t in grid if t < best_t and unstable(t)]
        if not hits:
            continue
        hi = hits[0]
        below = grid[grid < hi]
        lo = float(below[-1]) if below.size else 0.0
        for _ in range(bisections):
            mid = (lo + hi) / 2
            lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
        if hi < best_t:
            best_t, best_point = hi, _ray_point(box, target, hi)
    if best_point is None:
        return DestabilizingPoint(math.inf, None, math.nan, len(targets))
    poles = np.linalg.eigvals(loop.at(best_point).A)
    crossing = float(abs(poles[np.argmax(poles.real)].imag))
    return DestabilizingPoint(float(best_t), best_point, crossing, len(targets))

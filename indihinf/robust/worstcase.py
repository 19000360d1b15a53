"""Worst case over an uncertainty box: of each goal of eq. (5), and of stability.

* ``worst_case_goals``: each goal maximized over the box, as MATLAB's ``wcgain`` does: a nonsmooth ascent from
  several starts. Every vertex, the nominal point and seeded random points are evaluated; the best few starts of
  each goal (vertices among them) are refined by bounded quasi-Newton ascent (L-BFGS-B in the box's unit
  coordinates). The goal is the peak over frequency of |T(j w, p)|; at a peak w* its derivative with respect to a
  parameter is that of sigma_max at w* (Danskin), d sigma = Re(u^H dT v) with the singular vectors u, v of the peak
  (the subgradient the structured tuning uses), and dT = P12 (I - Delta P22)^-1 dDelta (I - P22 Delta)^-1 P21 is the
  derivative of the closed loop's LFT in the parameter (``goal_gradient``). Where several peaks are active the
  one found is a subgradient; every point evaluated is kept, so the result is never below a start. An unstable
  point makes the goal infinite: it is reported with that point.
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
from indihinf.robust.closedloop import EXOGENOUS, PERFORMANCE, UncertainClosedLoop

SPECTRAL = "spectral_abscissa"   # the pseudo-goal max Re(pole): the least stable point of the box
UNSTABLE = 1e12                   # the ascent's value at an unstable point (the goal is infinite there)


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
    local_searches: int = 0

    def to_dict(self) -> dict:
        return {"value": self.value, "point": self.point, "peak_frequency_rad_s": self.peak_frequency_rad_s,
                "nominal_value": self.nominal_value, "stable_at_point": self.stable, "evaluations": self.evaluations,
                "local_searches": self.local_searches}


def _evaluate(loop: UncertainClosedLoop, point: dict[str, float]) -> dict[str, tuple[float, float]]:
    pl = loop.at(point)
    alpha = pl.spectral_abscissa
    if alpha >= 0:
        values = {g: (math.inf, math.nan) for g in GOAL_CHANNELS}
    else:
        values = pl.goals()
    values[SPECTRAL] = (alpha, math.nan)
    return values


def _pade_coefficients(order: int) -> np.ndarray:
    """c_k of N(x) = sum c_k x^k, the Pade approximant of exp(-x) being N(-x) / N(x) (ascending powers)."""
    k = np.arange(order + 1)
    return np.array([math.factorial(2 * order - i) * math.factorial(order)
                     / (math.factorial(2 * order) * math.factorial(i) * math.factorial(order - i)) for i in k])


def _pade_response(T: float, order: int, s: complex) -> tuple[complex, complex]:
    """The order-``order`` Pade approximant of exp(-s T) at ``s`` and its derivative in T, in closed form.

    With x = s T, R(x) = N(-x) / N(x), so dR/dT = s (-N'(-x) N(x) - N(-x) N'(x)) / N(x)^2: the same rational
    function ``control.pade`` builds, without building it twice more for a difference quotient.
    """
    if T <= 0:
        return 1.0 + 0j, complex(-s)   # the approximant matches exp(-s T) to first order at T = 0
    c = _pade_coefficients(order)
    x = s * T
    powers = x ** np.arange(order + 1)
    signs = (-1.0) ** np.arange(order + 1)
    N_plus, N_minus = complex(c @ powers), complex((c * signs) @ powers)
    dc = c[1:] * np.arange(1, order + 1)   # N'(x) coefficients
    dN_plus = complex(dc @ powers[:-1])
    dN_minus = complex((dc * signs[:-1]) @ powers[:-1])   # N'(-x)
    value = N_minus / N_plus
    return value, s * (-dN_minus * N_plus - N_minus * dN_plus) / N_plus ** 2


def goal_gradient(loop: UncertainClosedLoop, box: UncertaintyBox, point: dict[str, float], goal: str,
                  omega: float) -> np.ndarray:
    """d ||goal|| / d x at ``point`` (x: the box's unit coordinates), the goal's peak being at ``omega`` (rad/s;
    inf: the feedthrough).

    The goal channel of the closed loop at ``point`` is the LFT T = P11 + P12 Delta (I - P22 Delta)^-1 P21 of the
    centre loop P(j omega) (``loop``'s matrices); its derivative in the block delta_k of Delta is
    P12 (I - Delta P22)^-1 E_k (I - P22 Delta)^-1 P21, E_k the identity on block k, and the peak's
    d sigma = Re(u^H dT v).

    Parameters
    ----------
    loop : UncertainClosedLoop
    box : UncertaintyBox
        The box the unit coordinates are of.
    point : dict
        Parameter values.
    goal : str
        A goal of ``GOAL_CHANNELS``.
    omega : float
        Its peak frequency at ``point`` (rad/s).

    Returns
    -------
    numpy.ndarray
        One derivative per parameter of ``box``.
    """
    w, z, _ = GOAL_CHANNELS[goal]
    j, i = EXOGENOUS.index(w), PERFORMANCE.index(z)
    n = loop.A.shape[0]
    if math.isfinite(omega):
        s = 1j * omega
        X = np.linalg.solve(s * np.eye(n) - loop.A, np.hstack([loop.B1[:, [j]], loop.B2]))
        P11 = loop.C1[[i]] @ X[:, :1] + loop.D11[i, j]
        P12 = loop.C1[[i]] @ X[:, 1:] + loop.D12[[i]]
        P21 = loop.C2 @ X[:, :1] + loop.D21[:, [j]]
        P22 = loop.C2 @ X[:, 1:] + loop.D22
    else:
        s = None
        P11, P12 = np.array([[loop.D11[i, j]]], complex), loop.D12[[i]].astype(complex)
        P21, P22 = loop.D21[:, [j]].astype(complex), loop.D22.astype(complex)
    nq = P22.shape[0]
    delta = np.zeros(nq, complex)
    ddelta = []   # (rows of the block, d delta / d parameter)
    row = 0
    for p in loop.parameters:
        rows = slice(row, row + p.size)
        if p.kind == "real":
            value = point.get(p.name, box[p.name].nominal)
            if p.name == "tau_m_ratio":   # the LFT's parameter is 1 / tau_m_ratio (see uncertain_plant)
                delta[rows] = (1 / value - p.center) / p.half_width
                ddelta.append((rows, -1 / (value ** 2 * p.half_width)))
            else:
                delta[rows] = (value - p.center) / p.half_width
                ddelta.append((rows, 1 / p.half_width))
        else:
            T = point.get(p.name, 0.0)
            if s is None:   # the Pade system's feedthrough is (-1)^order: not a function of T
                delta[rows] = (-1) ** loop.pade_order - 1 if T > 0 else 0.0
                ddelta.append((rows, 0.0))
            else:
                value, derivative = _pade_response(T, loop.pade_order, s)
                delta[rows] = value - 1
                ddelta.append((rows, derivative))
        row += p.size
    Dl = np.diag(delta)
    left = P12 @ np.linalg.inv(np.eye(nq) - Dl @ P22)
    right = np.linalg.solve(np.eye(nq) - P22 @ Dl, P21)
    T_value = P11 + P12 @ Dl @ right
    # the peak's singular vectors: T_value is the goal's (single-channel) response at the peak frequency
    U, _, Vh = np.linalg.svd(T_value)
    u, v = U[:, 0], Vh[0].conj()
    by_name = {}
    for p, (rows, d) in zip(loop.parameters, ddelta):
        dT = d * (left[:, rows] @ right[rows])
        by_name[p.name] = float(np.real(np.vdot(u, dT @ v)))
    return np.array([by_name.get(p.name, 0.0) * (p.high - p.low) / 2 for p in box.parameters])


def _spectral_gradient(loop: UncertainClosedLoop, box: UncertaintyBox, x: np.ndarray, h: float = 1e-6
                       ) -> np.ndarray:
    """d alpha / d x by central differences (the spectral abscissa is cheap: one eigenvalue problem)."""
    grad = np.zeros(x.size)
    for k in range(x.size):
        up, down = x.copy(), x.copy()
        up[k], down[k] = min(x[k] + h, 1.0), max(x[k] - h, -1.0)
        grad[k] = (loop.at(box.from_unit(up)).spectral_abscissa
                   - loop.at(box.from_unit(down)).spectral_abscissa) / (up[k] - down[k])
    return grad


def _ascend(loop: UncertainClosedLoop, box: UncertaintyBox, goal: str, start: dict[str, float],
            max_evaluations: int, found: list) -> None:
    """Bounded quasi-Newton ascent of ``goal`` from ``start``; every point evaluated is appended to ``found``."""
    def negative(x):
        x = np.clip(x, -1, 1)
        p = box.from_unit(x)
        v = _evaluate(loop, p)
        found.append((p, v))
        value, omega = v[goal]
        if not math.isfinite(value) or (goal != SPECTRAL and v[SPECTRAL][0] >= 0):
            return -UNSTABLE, np.zeros(x.size)
        if goal == SPECTRAL:
            return -value, -_spectral_gradient(loop, box, x)
        return -value, -goal_gradient(loop, box, p, goal, omega)

    minimize(negative, box.to_unit(start), jac=True, method="L-BFGS-B", bounds=[(-1, 1)] * len(box.names),
             options={"maxfun": max_evaluations, "ftol": 1e-10, "gtol": 1e-9})


def worst_case_goals(loop: UncertainClosedLoop, box: UncertaintyBox, random_starts: int = 8, refine: int = 3,
                     max_evaluations: int = 25) -> dict[str, WorstCase]:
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
        Best distinct starts of each goal refined by the local ascent.
    max_evaluations : int
        Function (and gradient) evaluations of each local ascent.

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
        found = list(evaluated)
        searches = 0
        if math.isfinite(max(v[goal][0] for _, v in evaluated)):
            ranked = sorted(evaluated, key=lambda pv: -pv[1][goal][0])
            chosen: list[dict[str, float]] = []
            for point, _ in ranked:
                if len(chosen) == refine:
                    break
                if all(np.max(np.abs(box.to_unit(point) - box.to_unit(c))) > 1e-6 for c in chosen):
                    chosen.append(point)
            for point in chosen:
                _ascend(loop, box, goal, point, max_evaluations, found)
                searches += 1
                if not math.isfinite(max(v[goal][0] for _, v in found)):
                    break   # an unstable point: the goal is infinite
        best_point, best = max(found, key=lambda pv: pv[1][goal][0])
        value, freq = best[goal]
        out[goal] = WorstCase(goal, float(value), best_point, float(freq), float(nominal_values[goal][0]),
                              bool(best[SPECTRAL][0] < 0), len(found), searches)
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

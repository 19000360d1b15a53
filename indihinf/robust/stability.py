"""Robust stability over the box: the mu upper bound frequency by frequency, and the scaling it certifies.

The box scaled by s about the nominal point (``UncertaintyBox.scaled``) is robustly stable if the loop is stable
at its centre and mu(M_s(jw)) < 1 at every frequency (M_s: the LFT channels of that box, normalized to
|delta| <= 1). The certified scaling is the largest s for which the D-G bound proves it, found by bisection; with
the destabilizing point's scaling it brackets ``robstab``'s stability margin.

The frequency axis is covered by ``certify`` (``FrequencyCertificate``): the D-G LMI is solved at the points of a
logarithmic grid (which also holds the crossing frequency of the destabilizing point), and between two of them
the scalings found at either end are checked without an LMI, by the eigenvalue test of the pencil
(M^H D M + j (G M - M^H G), D) of ``MuUpperBound.certified``, on frequencies a factor ``CHECK_RATIO`` apart.
Where neither end's scalings prove mu < 1, the LMI is solved at the interval's (geometric) midpoint and both
halves are checked again, down to intervals a factor ``MIN_RATIO`` wide. Below the grid the axis is checked down
to 0 (M(0), the steady state) and above it up to infinity (M(j inf) = D22), with the scalings of the grid's end
points, extended by decades.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from indihinf.config.models import DesignConfig
from indihinf.config.uncertainty import UncertaintyBox
from indihinf.lti.controller import Controller
from indihinf.lti.loops import InnerLoop
from indihinf.lti.mismatch import delay_bound
from indihinf.robust.closedloop import UncertainClosedLoop
from indihinf.robust.mu import MuUpperBound, Scalings, lower_bound, proved_bounds

CHECK_RATIO = 1.01    # neighbouring frequencies at which scalings are checked (eigenvalue test) between LMI points
MIN_RATIO = 1.0005    # an interval narrower than this that no scalings cover leaves the certificate incomplete
END_DECADES = 4       # decades checked beyond each end of the grid (then 0 and infinity themselves)
INFINITY = 1e12       # rad/s: M there is D22 (with the delay's bound at infinity) to rounding


@dataclass(frozen=True)
class MuSweep:
    """mu bounds of the box's LFT channels on a frequency grid (rad/s)."""

    omega_rad_s: np.ndarray
    upper: np.ndarray
    lower: np.ndarray

    @property
    def peak(self) -> float:
        return float(self.upper.max())

    @property
    def peak_frequency_rad_s(self) -> float:
        return float(self.omega_rad_s[int(np.argmax(self.upper))])

    def to_dict(self) -> dict:
        return {"omega_rad_s": self.omega_rad_s.tolist(), "upper": self.upper.tolist(), "lower": self.lower.tolist(),
                "peak_upper": self.peak, "peak_frequency_rad_s": self.peak_frequency_rad_s}


@dataclass(frozen=True)
class FrequencyCertificate:
    """How the proof mu < 1 covers the frequency axis: LMI points, eigenvalue checks between them, and the widest
    ratio between neighbouring checked frequencies; ``covered``: the whole axis [0, inf] passed."""

    covered: bool
    reason: str
    grid_points: int
    lmi_solves: int
    eigenvalue_checks: int
    bisections: int
    max_step_ratio: float
    omega_min_rad_s: float
    omega_max_rad_s: float
    worst_bound: float           # the largest bound proved at a checked frequency (< 1 when covered)
    worst_frequency_rad_s: float

    def to_dict(self) -> dict:
        return {"covered": self.covered, "reason": self.reason, "grid_points": self.grid_points,
                "lmi_solves": self.lmi_solves, "eigenvalue_checks": self.eigenvalue_checks,
                "bisections": self.bisections, "max_step_ratio": self.max_step_ratio,
                "omega_min_rad_s": self.omega_min_rad_s, "omega_max_rad_s": self.omega_max_rad_s,
                "worst_bound": self.worst_bound, "worst_frequency_rad_s": self.worst_frequency_rad_s,
                "check_ratio": CHECK_RATIO,
                "ends": f"{END_DECADES} decades beyond each end of the grid, then 0 (M(0), the steady state) and "
                        f"{INFINITY:g} rad/s (M = D22 to rounding)"}


def frequency_grid(config: DesignConfig, points_per_decade: int, extra: tuple[float, ...] = ()) -> np.ndarray:
    lo, hi = config.analysis.frequency_min_rad_s, config.analysis.frequency_max_rad_s
    lo = max(lo, 1e-2)   # below, M(jw) is its DC value: the integrators' loop is at its steady state
    n = int(math.log10(hi / lo) * points_per_decade) + 1
    extra = [w for w in extra if math.isfinite(w) and w > 0]
    return np.unique(np.concatenate([np.geomspace(lo, hi, n), extra]))


def mu_sweep(loop: UncertainClosedLoop, omega: np.ndarray) -> MuSweep:
    """Upper (D-G LMI) and lower (vertex eigenvalue) bounds of mu at each frequency of ``omega``; each bisection
    starts from the lower bound and from what the previous frequency's scalings prove."""
    bound = MuUpperBound(loop.blocks)
    upper, lower = np.empty(omega.size), np.empty(omega.size)
    warm = None
    for i, w in enumerate(omega):
        M = loop.M(float(w))
        lower[i] = lower_bound(M, loop.blocks)
        warm = bound.bound_with_scalings(M, lower[i], warm)
        upper[i] = warm.value
    return MuSweep(omega, upper, lower)


MODAL_CONDITION = 1e6   # below it, M(jw) in the modal basis of A is exact to ~1e-10: no linear solve per frequency


class _Coverage:
    """The bookkeeping of ``certify``."""

    def __init__(self, loop: UncertainClosedLoop, bound: MuUpperBound, warm: dict[float, Scalings]):
        self.loop, self.bound, self.warm = loop, bound, warm
        self.lmis = self.checks = self.bisections = 0
        self.worst, self.worst_at = 0.0, math.nan
        self.max_ratio = 1.0
        self.found: dict[float, Scalings] = {}
        self.modal = None
        if loop.A.size:
            lam, V = np.linalg.eig(loop.A)
            if np.linalg.cond(V) < MODAL_CONDITION:
                self.modal = (lam, loop.C2 @ V, np.linalg.solve(V, loop.B2))
        self.delay_rows = []
        row = 0
        for p in loop.parameters:
            if p.kind == "complex":
                self.delay_rows.append((slice(row, row + p.size), p.half_width))
            row += p.size

    def M(self, w: float) -> np.ndarray:
        return self.loop.M(min(w, INFINITY))

    def Ms(self, ws: np.ndarray) -> np.ndarray:
        """M(j w) for each of ``ws`` (finite), in the modal basis when it is well conditioned."""
        if self.modal is None:
            return np.array([self.loop.M(float(w)) for w in ws])
        lam, CV, VB = self.modal
        R = 1.0 / (1j * ws[:, None] - lam[None, :])
        Ms = np.einsum("ik,wk,kj->wij", CV, R, VB) + self.loop.D22[None]
        for rows, half_width in self.delay_rows:
            Ms[:, rows] *= delay_bound(ws, half_width)[:, None, None]
        return Ms

    def check(self, w: float, scalings: list[Scalings]) -> bool:
        """Whether one of ``scalings`` proves mu(M(jw)) < 1 (eigenvalue tests only)."""
        return self.check_many(np.array([min(w, INFINITY)]), scalings, exact=True)

    def check_many(self, ws: np.ndarray, scalings: list[Scalings], exact: bool = False) -> bool:
        """Whether at every frequency of ``ws`` one of ``scalings`` proves mu(M(jw)) < 1 (eigenvalue tests)."""
        if ws.size == 0:
            return True
        Ms = np.array([self.M(float(w)) for w in ws]) if exact else self.Ms(ws)
        best = np.min([proved_bounds(Ms, sc.D, sc.G) for sc in scalings], axis=0)
        self.checks += ws.size * len(scalings)
        if not np.all(best < 1):
            return False
        k = int(np.argmax(best))
        if best[k] > self.worst:
            self.worst, self.worst_at = float(best[k]), float(ws[k])
        return True

    def lmi(self, w: float) -> Scalings | None:
        """Scalings proving mu(M(jw)) < 1: the warm ones of an earlier certificate if they do, else one LMI."""
        M = self.M(w)
        old = self.warm.get(w)
        if old is not None:
            self.checks += 1
            value = MuUpperBound.certified(M, old.D, old.G)
            if value < 1:
                found = Scalings(value, old.D, old.G)
                self.found[w] = found
                if value > self.worst:
                    self.worst, self.worst_at = value, w
                return found
        self.lmis += 1
        found = self.bound.scalings_below_one(M)
        if found is not None:
            self.found[w] = found
            if found.value > self.worst:
                self.worst, self.worst_at = found.value, w
        return found

    def interval(self, a: float, sa: Scalings, b: float, sb: Scalings) -> str:
        """Cover (a, b) (a < b finite): '' when covered, else why not."""
        n = max(1, math.ceil(math.log(b / a) / math.log(CHECK_RATIO)))
        inner = np.geomspace(a, b, n + 1)[1:-1]
        if self.check_many(inner, [sa, sb]):
            self.max_ratio = max(self.max_ratio, (b / a) ** (1 / n))
            return ""
        if b / a < MIN_RATIO:
            return f"no scalings cover {a:.6g}-{b:.6g} rad/s"
        self.bisections += 1
        mid = math.sqrt(a * b)
        sm = self.lmi(mid)
        if sm is None:
            return f"mu >= 1 not excluded at {mid:.6g} rad/s"
        return self.interval(a, sa, mid, sm) or self.interval(mid, sm, b, sb)

    def end(self, w: float, scalings: Scalings, towards: float) -> str:
        """Cover from grid end ``w`` towards 0 or infinity: decades with the end's scalings (new LMIs at the
        decades where they fail), then ``towards`` itself."""
        step = 10.0 if towards > w else 0.1
        a, sa = w, scalings
        for _ in range(END_DECADES):
            b = a * step
            if not self.check(b, [sa]):
                sb = self.lmi(b)
                if sb is None:
                    return f"mu >= 1 not excluded at {b:.6g} rad/s"
            else:
                sb = sa
            why = self.interval(min(a, b), sa if a < b else sb, max(a, b), sb if a < b else sa)
            if why:
                return why
            a, sa = b, sb
        if not self.check(towards, [sa]):
            sb = self.lmi(towards)
            if sb is None:
                return f"mu >= 1 not excluded at {towards:g} rad/s"
        return ""


def certify(loop: UncertainClosedLoop, omega: np.ndarray, warm: dict[float, Scalings] | None = None
            ) -> tuple[FrequencyCertificate, dict[float, Scalings]]:
    """Whether the mu upper bound proves mu(M(jw)) < 1 for every w in [0, inf] (module docstring): the
    certificate, and the scalings found at each LMI point (to warm-start a certificate of a similar loop)."""
    cov = _Coverage(loop, MuUpperBound(loop.blocks), warm or {})

    def result(why: str) -> tuple[FrequencyCertificate, dict[float, Scalings]]:
        return FrequencyCertificate(not why, why or "every interval covered", int(omega.size), cov.lmis, cov.checks,
                                    cov.bisections, cov.max_ratio, float(omega[0]), float(omega[-1]), cov.worst,
                                    cov.worst_at), cov.found

    if not loop.center_stable():
        return result("the centre of the box is unstable")
    points = []
    for w in omega:
        sc = cov.lmi(float(w))
        if sc is None:
            return result(f"mu >= 1 not excluded at {w:.6g} rad/s")
        points.append(sc)
    for k in range(omega.size - 1):
        why = cov.interval(float(omega[k]), points[k], float(omega[k + 1]), points[k + 1])
        if why:
            return result(why)
    why = cov.end(float(omega[0]), points[0], 0.0) or cov.end(float(omega[-1]), points[-1], math.inf)
    return result(why)


def certifies(config: DesignConfig, box: UncertaintyBox, controller: Controller, omega: np.ndarray,
              inner: InnerLoop | None = None) -> bool:
    """Whether the mu upper bound proves every point of ``box`` stable (centre stable, mu < 1 on [0, inf])."""
    return certify(UncertainClosedLoop(config, box, controller, inner), omega)[0].covered


@dataclass(frozen=True)
class CertifiedScaling:
    """The largest scaling of the box the mu bound certifies, and the certificate of that box."""

    scaling: float
    certificate: FrequencyCertificate | None   # None: no scaling certified (or no uncertain parameter)


def certified_scaling_with_certificate(config: DesignConfig, box: UncertaintyBox, controller: Controller,
                                       omega: np.ndarray, upper: float, inner: InnerLoop | None = None,
                                       rtol: float = 0.01) -> CertifiedScaling:
    """The largest scaling s <= ``upper`` of ``box`` the mu bound certifies on the whole frequency axis, within
    ``rtol`` (0 if none), with its certificate; each bisection step warm-starts from the last one's scalings."""
    if not box.parameters:
        return CertifiedScaling(math.inf, None)
    if not math.isfinite(upper):
        upper = 8.0
    warm: dict[float, Scalings] = {}

    def attempt(s: float) -> FrequencyCertificate:
        cert, found = certify(UncertainClosedLoop(config, box.scaled(s), controller, inner), omega, warm)
        warm.update(found)
        return cert

    top = attempt(upper)
    if top.covered:
        return CertifiedScaling(upper, top)
    lo, hi, best = 0.0, upper, None
    while hi - lo > rtol * hi:
        mid = (lo + hi) / 2
        cert = attempt(mid)
        if cert.covered:
            lo, best = mid, cert
        else:
            hi = mid
    return CertifiedScaling(lo, best)


def certified_scaling(config: DesignConfig, box: UncertaintyBox, controller: Controller, omega: np.ndarray,
                      upper: float, inner: InnerLoop | None = None, rtol: float = 0.01) -> float:
    """The largest scaling s <= ``upper`` of ``box`` the mu bound certifies, within ``rtol`` (0 if none)."""
    return certified_scaling_with_certificate(config, box, controller, omega, upper, inner, rtol).scaling

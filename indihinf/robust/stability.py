"""Robust stability over the box: the mu upper bound frequency by frequency, and the scaling it certifies.

The box scaled by s about the nominal point (``UncertaintyBox.scaled``) is robustly stable if the loop is stable
at its centre and mu(M_s(jw)) < 1 at every frequency (M_s: the LFT channels of that box, normalized to
|delta| <= 1). The certified scaling is the largest s for which the D-G bound proves it, found by bisection; with
the destabilizing point's scaling it brackets ``robstab``'s stability margin. The frequency test is on a
logarithmic grid that also holds the crossing frequency of the destabilizing point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from indihinf.config.models import DesignConfig
from indihinf.config.uncertainty import UncertaintyBox
from indihinf.lti.controller import Controller
from indihinf.lti.loops import InnerLoop
from indihinf.robust.closedloop import UncertainClosedLoop
from indihinf.robust.mu import MuUpperBound, lower_bound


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


def frequency_grid(config: DesignConfig, points_per_decade: int, extra: tuple[float, ...] = ()) -> np.ndarray:
    lo, hi = config.analysis.frequency_min_rad_s, config.analysis.frequency_max_rad_s
    lo = max(lo, 1e-2)   # below, M(jw) is its DC value: the integrators' loop is at its steady state
    n = int(math.log10(hi / lo) * points_per_decade) + 1
    extra = [w for w in extra if math.isfinite(w) and w > 0]
    return np.unique(np.concatenate([np.geomspace(lo, hi, n), extra]))


def mu_sweep(loop: UncertainClosedLoop, omega: np.ndarray) -> MuSweep:
    """Upper (D-G LMI) and lower (vertex eigenvalue) bounds of mu at each frequency of ``omega``."""
    bound = MuUpperBound(loop.blocks)
    upper, lower = np.empty(omega.size), np.empty(omega.size)
    for i, w in enumerate(omega):
        M = loop.M(float(w))
        upper[i] = bound.bound(M)
        lower[i] = lower_bound(M, loop.blocks)
    return MuSweep(omega, upper, lower)


def certifies(config: DesignConfig, box: UncertaintyBox, controller: Controller, omega: np.ndarray,
              inner: InnerLoop | None = None) -> bool:
    """Whether the mu upper bound proves every point of ``box`` stable (centre stable, mu < 1 on ``omega``)."""
    loop = UncertainClosedLoop(config, box, controller, inner)
    if not loop.center_stable():
        return False
    bound = MuUpperBound(loop.blocks)
    return all(bound.below_one(loop.M(float(w))) for w in omega)


def certified_scaling(config: DesignConfig, box: UncertaintyBox, controller: Controller, omega: np.ndarray,
                      upper: float, inner: InnerLoop | None = None, rtol: float = 0.01) -> float:
    """The largest scaling s <= ``upper`` of ``box`` the mu bound certifies, within ``rtol`` (0 if none)."""
    if not box.parameters:
        return math.inf
    if not math.isfinite(upper):
        upper = 8.0
    if certifies(config, box.scaled(upper), controller, omega, inner):
        return upper
    lo, hi = 0.0, upper
    while hi - lo > rtol * hi:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if certifies(config, box.scaled(mid), controller, omega, inner) else (lo, mid)
    return lo

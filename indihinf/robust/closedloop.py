"""One controller on the uncertain loop: the weighted closed loop of eq. (5) with the LFT channels kept open.

Built once per controller and box (``indihinf.lti.mismatch.uncertain_plant`` closed with the templates and the
controller), it is then closed numerically at any parameter point, real parameters as a constant Delta and the
delay as the Pade system exp(-sT) - 1 on its channel, which is far cheaper than interconnecting the loop again.
The same system gives M(jw), the channels the structured singular value is taken of.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np
import scipy.linalg as sla

from indihinf.config.models import DesignConfig
from indihinf.config.uncertainty import UncertaintyBox
from indihinf.lti import blocks
from indihinf.lti.analysis import GOAL_CHANNELS
from indihinf.lti.controller import Controller
from indihinf.lti.loops import InnerLoop, template_blocks
from indihinf.lti.mismatch import delay_bound, uncertain_plant
from indihinf.lti.norms import hinf_norms
from indihinf.robust.mu import Block

EXOGENOUS = ("r", "d", "n")
PERFORMANCE = ("z1", "z2", "z3", "e")


@dataclass(frozen=True)
class PointLoop:
    """The weighted closed loop at one parameter point (inputs ``EXOGENOUS``, outputs ``PERFORMANCE``)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def spectral_abscissa(self) -> float:
        return float(np.linalg.eigvals(self.A).real.max()) if self.A.size else -np.inf

    @property
    def stable(self) -> bool:
        return self.spectral_abscissa < 0

    def goals(self) -> dict[str, tuple[float, float]]:
        """Goal name -> (value, peak frequency rad/s) of eq. (5); inf where the loop is unstable."""
        return dict(self._goals)

    @cached_property
    def _goals(self) -> dict[str, tuple[float, float]]:
        # computed once per point (a caller may ask for every goal in turn); the channels share A, whose poles,
        # stability test and frequency grid hinf_norms takes once
        channels = [([PERFORMANCE.index(z)], [EXOGENOUS.index(w)]) for w, z, _ in GOAL_CHANNELS.values()]
        norms = hinf_norms(self.A, self.B, self.C, self.D, channels)
        return {name: (float(n.value), float(n.peak_frequency)) for name, n in zip(GOAL_CHANNELS, norms)}

    def magnitude(self, output: str, input: str, omega: np.ndarray) -> np.ndarray:
        i, j = PERFORMANCE.index(output), EXOGENOUS.index(input)
        n = self.A.shape[0]
        # every frequency in one stacked solve (one solve per frequency gave the same values to round-off)
        X = np.linalg.solve(1j * np.asarray(omega, float)[:, None, None] * np.eye(n) - self.A,
                            self.B[:, [j]].astype(complex))
        return np.abs((self.C[[i]] @ X)[:, 0, 0] + self.D[i, j])


class UncertainClosedLoop:
    """The closed loop of ``controller`` on ``config``'s loop with every parameter of ``box`` as an LFT channel.

    Parameters
    ----------
    config : DesignConfig
    box : UncertaintyBox
        The loop's box (``indihinf.config.uncertainty.design_loop_box``); its ranges set the LFT's centre and
        scale, points outside it are still exact.
    controller : Controller
    inner : InnerLoop, optional
        A position design's attitude loop.
    """

    def __init__(self, config: DesignConfig, box: UncertaintyBox, controller: Controller,
                 inner: InnerLoop | None = None):
        self.box = box
        ranges = {p.name: (p.low, p.high) for p in box.parameters}
        self.plant = uncertain_plant(config, ranges, inner)
        self.parameters = self.plant.parameters
        w, z = self.plant.w, self.plant.z
        # python-control's own interconnection (not blocks.connect_exact): M(jw) is taken from these matrices, and
        # the mu sweep's warm-started LMI bisection moves by up to 0.2 % of its peak when they move by rounding
        sys = blocks.connect([self.plant.G, *template_blocks(config), controller.to_ss()],
                             inputs=[*EXOGENOUS, *w], outputs=[*PERFORMANCE, *z], ignore_inputs=["d_o"], name="T")
        self.A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
        ne, nz = len(EXOGENOUS), len(PERFORMANCE)
        self.B1, self.B2 = B[:, :ne], B[:, ne:]
        self.C1, self.C2 = C[:nz], C[nz:]
        self.D11, self.D12, self.D21, self.D22 = D[:nz, :ne], D[:nz, ne:], D[nz:, :ne], D[nz:, ne:]
        self.pade_order = box.pade_order
        self.blocks = tuple(Block(p.kind, p.size) for p in self.parameters)

    def _delta(self, point: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Delta(s) closing the channels at ``point`` (A, B, C, D): block diagonal, one Pade block for the delay."""
        blocks_ = []
        for p in self.parameters:
            if p.kind == "real":
                value = point.get(p.name, self.box[p.name].nominal)
                # the actuator's LFT parameter is 1 / tau_m_ratio (see uncertain_plant)
                value = 1 / value if p.name == "tau_m_ratio" else value
                blocks_.append((np.zeros((0, 0)), np.zeros((0, p.size)), np.zeros((p.size, 0)),
                                np.eye(p.size) * (value - p.center) / p.half_width))
            else:
                T = point.get(p.name, 0.0)
                if T > 0:
                    # python-control's realization of the Pade system at this T (a realization of exp(-s) scaled
                    # to sT moves the destabilizing point's crossing frequency by rounding, hence the mu sweep's
                    # grid and its warm-started bounds)
                    pade = ct.ss(ct.tf(*ct.pade(T, self.pade_order)))
                    a, b, c, d = (np.atleast_2d(np.asarray(m, float)) for m in (pade.A, pade.B, pade.C, pade.D))
                    blocks_.append((a, b, c, d - 1))
                else:
                    blocks_.append((np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))))
        return tuple(sla.block_diag(*(blk[k] for blk in blocks_)) for k in range(4))

    def at(self, point: dict[str, float]) -> PointLoop:
        """The weighted closed loop with the channels closed at ``point`` (parameters missing: nominal)."""
        if not self.parameters:
            return PointLoop(self.A, self.B1, self.C1, self.D11)
        a, b, c, d = self._delta(point)
        nq, nd = self.D22.shape[0], a.shape[0]
        a, b, c = a.reshape(nd, nd), b.reshape(nd, nq), c.reshape(nq, nd)
        # v = d q + c xi, q = C2 x + D21 w + D22 v  ->  v = E (d C2 x + c xi + d D21 w), E = (I - d D22)^-1
        E = np.linalg.inv(np.eye(nq) - d @ self.D22)
        vx, vxi, vw = E @ d @ self.C2, E @ c, E @ d @ self.D21
        qx, qxi, qw = self.C2 + self.D22 @ vx, self.D22 @ vxi, self.D21 + self.D22 @ vw
        A = np.block([[self.A + self.B2 @ vx, self.B2 @ vxi], [b @ qx, a + b @ qxi]])
        B = np.vstack([self.B1 + self.B2 @ vw, b @ qw])
        C = np.hstack([self.C1 + self.D12 @ vx, self.D12 @ vxi])
        D = self.D11 + self.D12 @ vw
        return PointLoop(A, B, C, D)

    def M(self, omega: float) -> np.ndarray:
        """M(j omega), the channels w -> z of the centre loop, the delay's row scaled by its bound at omega."""
        n = self.A.shape[0]
        M = self.C2 @ np.linalg.solve(1j * omega * np.eye(n) - self.A, self.B2) + self.D22
        row = 0
        for p in self.parameters:
            if p.kind == "complex":
                M[row:row + p.size] *= delay_bound(omega, p.half_width)
            row += p.size
        return M

    def center_stable(self) -> bool:
        return bool(self.A.size == 0 or np.linalg.eigvals(self.A).real.max() < 0)

"""Full-order H-infinity synthesis by linear matrix inequalities (cvxpy + Clarabel).

Follows
  P. Gahinet and P. Apkarian, "A linear matrix inequality approach to H-infinity control",
  Int. J. Robust Nonlinear Control 4 (1994) 421-448 (the bounded-real-lemma LMIs in the pair (X, Y)
  and the coupling [X I; I Y] >= 0), written with the linearizing change of variables of
  P. Gahinet, "Explicit controller formulas for LMI-based H-infinity synthesis", Automatica 32 (1996)
  1007-1014, and C. Scherer, P. Gahinet and M. Chilali, "Multiobjective output-feedback control via
  LMI optimization", IEEE TAC 42 (1997) 896-911 (section IV): the controller is carried by the
  variables (A^, B^, C^, D^) and recovered by explicit formulas, not by a second LMI.
D22 != 0 is removed by loop shifting (Safonov, Limebeer and Chiang, Int. J. Control 50 (1989)).
States are balanced by SLICOT TB01ID.

Why this form, on our plants (measured on configs/attitude.yaml)
---------------------------------------------------------------
* The INDI design plants are singular: the rate is measured without noise (D21 rank deficient) and
  the weights put poles at 1e-3 rad/s with DC gain 1e4 next to integrators.  The optimum is then
  reached only "at infinity" (controller gains and Lyapunov variables unbounded), and an unbounded,
  unscaled formulation stalls at gamma = 2.40 with "optimal_inaccurate".
* Measures: (1) balance the states (TB01ID) and give u and y unit column/row norms; (2) bound the
  variables, ||X||, ||Y||, ||(A^, B^, C^, D^)|| <= rho in balanced units, and try several rho: a
  bounded problem has a finite, well-posed optimum slightly above the infimum, which is what a
  flyable controller is; (3) never trust the solver status: every candidate controller is rebuilt
  into the closed loop, its stability checked from the eigenvalues and its norm recomputed by the
  project's cross-checked routine (AB13DD and Bruinsma-Steinbuch, ``indihinf.lti.norms``).
* First stage, the projection (elimination) form (Gahinet and Apkarian 1994): LMIs in X and Y only, a fifth of
  the variables.  On a singular plant the coupling is relaxed exactly in the directions where X or Y may grow
  without bound (noise-free measurements, unpenalized controls; Finsler's lemma, see `_ProjectionLmi`), so
  that part of the optimum no longer lies at infinity.  The controller is reconstructed for fixed (X, Y) from
  the change-of-variables LMI, linear in (A^, B^, C^, D^) alone, in coordinates where X = Y is diagonal (an
  earlier reconstruction from X_cl = [S N; N' I], condition number about 4e13, failed in Clarabel), at the
  minimum and at a central point 0.03 % above it.  Where a verified controller is within 0.1 % of the
  projection's level, the bounded-variable stages below are skipped (in exact arithmetic none goes lower).
* Where the best reconstructed controller is within 0.1 % of the projection's level but not within 0.05 %, the
  projection is solved once more on the plant in other frequency units, P(w0 s) with w0 the plant's fastest
  pole (A / w0, B and C scaled by 1 / sqrt(w0), balanced anew; the controller found is K~(s / w0)).  The
  closed loop's norm is the same, but the solver's accuracy is not: on the paper's attitude plant (noise-free
  rate) 1.41632 instead of 1.41793 against hinfsyn's 1.4155 with a fictitious rate noise.  Those levels do not
  decide the later stages.
* Near the optimum I - X Y is close to singular (the controller order could drop) and M, N are
  ill-conditioned, giving huge or even unstable controller poles.  So besides the minimum-gamma point,
  "central" points are computed at gamma_b = (1 + backoff) gamma_min, maximizing the margin of the
  coupling [X I; I Y] >= t I: they trade a fraction of a percent of gamma for a well-conditioned
  controller with slower fast poles.  Among the verified candidates within ``accept_rtol`` of the best
  recomputed gamma, the smallest gamma among the slowest (fastest pole within 2x of the slowest).
* The position plants (a weight pole at 6e-5 rad/s next to 50 rad/s filters and a double integrator) make
  Clarabel stop with a numerical error at every bound in the TB01ID coordinates: the Lyapunov variables
  needed span about 14 decades there.  In coordinates where the plant's two H2 (LQG) Riccati solutions are
  equal and diagonal (the same balancing as the re-solve on a solution, seeded without one) they span a
  few, and the LMI solves (2.1461 against the Riccati optimum 2.1435 on configs/position.yaml).  The failure
  is predicted from the H2 solutions' condition number in the TB01ID coordinates (6.7e11 and 1.4e11 on the
  position plants, at most 1.3e10 where the solver succeeds), and those coordinates are then not tried.
* Speed: the plant data are constants, the bounds and the central level cvxpy parameters, so each problem
  is compiled once per coordinate system and re-solved; bounds grow only while they lower gamma, and a
  central point is computed only where it could be chosen.  The interior-point work grows like nx^6: the
  size is estimated first (`lmi_size`) and a plant beyond the limits is refused before anything is built.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import cvxpy as cp
import numpy as np
import scipy.linalg as sla
import slycot

from indihinf.errors import DesignError, InputError
from indihinf.lti.controller import Controller
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant

__all__ = ["LmiCandidate", "LmiProgress", "LmiSize", "LmiSynthesis", "lmi_hinf_synthesis", "lmi_size"]

# variable bounds tried (balanced units); the same as multiples of the size of the H2 (LQG) Riccati solutions
# in the coordinates where those are balanced, where the first fail numerically; back-offs of the central points
DEFAULT_RHOS = (1e4, 1e5, 1e6, 1e7, 1e8)
DEFAULT_H2_RHOS = (1e5, 1e6, 1e7, 1e8)
DEFAULT_BACKOFFS = (1e-3, 3e-3)
# growths of the singular directions of X and Y before a controller is reconstructed from a projection solution
DEFAULT_KAPPAS = (1e3, 1e4, 1e5, 1e6, 1e7)
DEFAULT_PROJECTION_BACKOFFS = (3e-4,)
# frequency units tried for the projection form where its controllers stay above its level, relative to the
# plant's fastest pole (the LMI's accuracy depends on them: K(s) is found as K~(s / w0) on P(w0 s))
DEFAULT_PROJECTION_TIME_SCALES = (1.0,)
# solver statuses whose point is taken (and verified on the closed loop like every other)
_SOLVED = ("optimal", "optimal_inaccurate")
# regularization of the two H2 Riccati equations that choose the coordinates (relative to the data)
_LQG_REGULARiZATION = 1e-6
# condition number of an H2 Riccati solution (in the TB01ID coordinates) above which Clarabel fails numerically
# there, so those coordinates are not tried: measured 6.7e11 and 1.4e11 on the position plants (failed), at most
# 1.3e10 (COMPleib PAS) on the configs' and COMPleib's plants that solve (AC9 fails at 5e7, quickly)
_MAX_RICCATI_SPREAD = 4e10


@dataclass(frozen=True)
class LmiCandidate:
    """One solver point turned into a controller and verified."""

    stage: str  # which variable bound / coordinates
    kind: str  # "min-gamma" or "central"
    gamma_lmi: float  # level certified by the LMI at the solver's point
    gamma: float  # recomputed ||T_wz||_inf (inf if the closed loop is unstable)
    fastest_pole_rad_s: float
    status: str
    controller: Controller | None = field(default=None, repr=False, compare=False)

    def summary(self) -> dict:
        return {"stage": self.stage, "kind": self.kind, "gamma_lmi": self.gamma_lmi, "gamma": self.gamma,
                "fastest_pole_rad_s": self.fastest_pole_rad_s, "status": self.status}


@dataclass(frozen=True)
class LmiSynthesis:
    """Result of :func:`lmi_hinf_synthesis` (controller u = K y, full order).

    Attributes
    ----------
    controller : Controller
        The full-order controller (order nx) from the plant's y to its u.
    gamma_lmi : float
        The LMI's level at the returned controller's solver point.
    gamma : float
        ||T_wz||_inf of the closed loop rebuilt from (AK..DK), recomputed independently.
    gamma_min_lmi : float
        Smallest level any verified solver point reached (estimate of the infimum from above).
    solver_status : str
        Status of the solve that produced the returned controller.
    solve_time_s : float
        Wall-clock time of the whole synthesis.
    candidates : tuple of LmiCandidate
        Every solver point tried, verified.
    notes : tuple of str
        Human-readable record of the numerical measures taken.
    """

    controller: Controller
    gamma_lmi: float
    gamma: float
    gamma_min_lmi: float
    solver_status: str
    solve_time_s: float
    candidates: tuple[LmiCandidate, ...]
    notes: tuple[str, ...]


# ----------------------------------------------------------------------------
# input checks (the matrices themselves are validated by GeneralizedPlant)
# ----------------------------------------------------------------------------

def _check_partitions(plant: GeneralizedPlant) -> None:
    for name, k in (("B1 (disturbances w)", plant.nw), ("B2 (controls u)", plant.nu),
                    ("C1 (performance outputs z)", plant.nz), ("C2 (measurements y)", plant.ny)):
        if k == 0:
            raise InputError(f"{name} has no columns/rows; the problem needs at least one")


def _check_stabilizable_detectable(A, B2, C2, tol):
    """PBH tests on the closed right half-plane; raise DesignError naming the mode."""
    n = A.shape[0]
    lam, wl, vr = _eig_lr(A)
    scale = max(np.linalg.norm(A, 1), 1.0)
    for i, s in enumerate(lam):
        if s.real < -tol * max(abs(s), 1.0):
            continue
        kind = "unstable" if s.real > tol * max(abs(s), 1.0) else "on the imaginary axis"
        for M, side, what, vec in (
            (np.hstack([A - s * np.eye(n), B2]), "left", "controllable from u (B2)", wl[:, i]),
            (np.vstack([A - s * np.eye(n), C2]), "right", "observable from y (C2)", vr[:, i]),
        ):
            sv = np.linalg.svd(M, compute_uv=False)
            if sv[n - 1] <= tol * max(scale, np.linalg.norm(M, 1)):
                j = int(np.argmax(np.abs(vec)))
                raise DesignError(
                    f"the plant mode s = {s.real:.4g}{s.imag:+.4g}j ({kind}, "
                    f"frequency {abs(s.imag):.4g} rad/s, mostly state x[{j}]) cannot be "
                    f"stabilized: no controller can move it: it is not {what}. "
                    f"Add an actuator/sensor that reaches this mode or remove it from the plant "
                    f"(e.g. make a weight stable)."
                )


def _eig_lr(A):
    lam, wl, vr = sla.eig(A, left=True, right=True)
    return lam, wl, vr


# ----------------------------------------------------------------------------
# size guard
# ----------------------------------------------------------------------------

# Interior-point iterations a solve takes on our plants (25-60 measured), for the work estimate.
_ITERATIONS_PER_SOLVE = 40
# Default limit of the estimated work of one solve, about a minute here (NN11, the largest COMPleib plant
# shipped, 16 states: 2e11 estimated, 3 s per solve measured).  24 states are within; 50 states (1.3e14 and
# 3.4 GiB: a solve ran past 300 s) and 200 states (790 GiB estimated: the process aborted on a 53 GB
# allocation) are refused before anything is built.
MAX_FLOPS_PER_SOLVE = 3e12
MAX_MEMORY_BYTES = 2 * 1024**3


@dataclass(frozen=True)
class LmiSize:
    """Size of the full-order LMI problem of a plant, estimated before anything is built.

    Attributes
    ----------
    variables : int
        Scalar decision variables (X, Y, the four controller variables, gamma, the coupling margin).
    lmi_rows : int
        Rows of the bounded-real LMI (2 nx + nw + nz).
    kkt_size : int
        Order of the interior-point Newton system: variables plus every cone's entries.
    memory_bytes : float
        Dense factor of that system (the PSD cones' scaling blocks fill it), in bytes.
    flops_per_solve : float
        Factorizations of that system over a typical solve (``_ITERATIONS_PER_SOLVE`` x kkt^3 / 3).
    """

    variables: int
    lmi_rows: int
    kkt_size: int
    memory_bytes: float
    flops_per_solve: float


def lmi_size(plant: GeneralizedPlant) -> LmiSize:
    """Estimate the size, memory and work of :func:`lmi_hinf_synthesis` on ``plant`` (nothing is built).

    Parameters
    ----------
    plant : GeneralizedPlant
        The plant.

    Returns
    -------
    LmiSize
    """
    n, nw, nu, nz, ny = plant.nx, plant.nw, plant.nu, plant.nz, plant.ny
    hats = n * n + n * ny + nu * n + nu * ny
    variables = n * (n + 1) + hats + 2
    rows = 2 * n + nw + nz
    cones = [rows, 2 * n, n, n]  # the LMI, the coupling [X I; I Y], the bounds on X and Y
    kkt = variables + sum(k * (k + 1) // 2 for k in cones) + hats + 1  # + the second-order cone of the bound
    return LmiSize(variables=variables, lmi_rows=rows, kkt_size=kkt, memory_bytes=8.0 * kkt**2,
                   flops_per_solve=_ITERATIONS_PER_SOLVE * kkt**3 / 3)


def _check_size(plant: GeneralizedPlant, max_flops: float, max_memory: float) -> LmiSize:
    size = lmi_size(plant)
    if size.flops_per_solve > max_flops or size.memory_bytes > max_memory:
        raise DesignError(
            f"full-order LMI synthesis of a {plant.nx}-state plant is too large: {size.variables} variables, "
            f"an LMI of {size.lmi_rows} rows, about {size.memory_bytes / 1024**3:.2g} GiB and "
            f"{size.flops_per_solve:.2g} flops per solve (limits {max_memory / 1024**3:.2g} GiB, "
            f"{max_flops:.2g} flops, about 24 states); reduce the plant (fewer or lower-order weights, a "
            "balanced truncation) or design a structured controller of low order (--order K)")
    return size


# ----------------------------------------------------------------------------
# scaling
# ----------------------------------------------------------------------------

@dataclass(frozen=True)
class _Scaled:
    """Balanced plant x = T x~, u = diag(su) u~, y~ = diag(sy) y (D22 = 0)."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    su: np.ndarray
    sy: np.ndarray
    state_scales: np.ndarray
    # frequency unit w0 of a time-scaled plant (P(w0 s): A / w0, B and C / sqrt(w0)); 1 for the plant itself
    time_scale: float = 1.0


def _balance(A, B1, B2, C1, C2, D11, D12, D21) -> _Scaled:
    n = A.shape[0]
    Bt, Ct = np.hstack([B1, B2]), np.vstack([C1, C2])
    sc = slycot.tb01id(n, Bt.shape[1], Ct.shape[0], 100.0, A.copy(), Bt.copy(), Ct.copy(), job="A")[-1]
    sc = np.asarray(sc, dtype=float)
    T, Ti = np.diag(sc), np.diag(1 / sc)
    A, B1, B2, C1, C2 = Ti @ A @ T, Ti @ B1, Ti @ B2, C1 @ T, C2 @ T
    su = np.linalg.norm(np.vstack([B2, D12]), axis=0)
    su = np.where(su > 0, 1 / np.where(su > 0, su, 1.0), 1.0)
    sy = np.linalg.norm(np.hstack([C2, D21]), axis=1)
    sy = np.where(sy > 0, 1 / np.where(sy > 0, sy, 1.0), 1.0)
    return _Scaled(A, B1, B2 * su, C1, sy[:, None] * C2, D11, D12 * su, sy[:, None] * D21, su, sy, sc)


# ----------------------------------------------------------------------------
# the LMI problem (Gahinet 1996 / Scherer-Gahinet-Chilali 1997 variables)
# ----------------------------------------------------------------------------

class _ChangeOfVariablesLmi:
    """Bounded-real LMI of the closed loop in the variables (X, Y, A^, B^, C^, D^), D22 = 0.

    With M N' = I - X Y the controller is recovered from
      D_K = D^,  C_K = (C^ - D_K C2 X) M^-T,  B_K = N^-1 (B^ - Y B2 D_K),
      A_K = N^-1 (A^ - N B_K C2 X - Y B2 C_K M' - Y (A + B2 D_K C2) X) M^-T.
    """

    def __init__(self, p: _Scaled, margin: float):
        A, B2, C2 = p.A, p.B2, p.C2
        n, nu, ny = A.shape[0], B2.shape[1], C2.shape[0]
        self.p, self.n = p, n
        self.X = cp.Variable((n, n), symmetric=True)
        self.Y = cp.Variable((n, n), symmetric=True)
        self.Ah, self.Bh = cp.Variable((n, n)), cp.Variable((n, ny))
        self.Ch, self.Dh = cp.Variable((nu, n)), cp.Variable((nu, ny))
        self.gamma = cp.Variable()
        self.t = cp.Variable()  # coupling margin, used by the central problem
        # the bounds and the central level change between solves, the plant data do not: each problem is
        # compiled once (cvxpy's DPP) and re-solved with new parameter values
        self.rho = cp.Parameter(nonneg=True)
        self.rho_hat = cp.Parameter(nonneg=True)
        self.gamma_b = cp.Parameter(nonneg=True)
        X, Y, Ah, Bh, Ch, Dh, g = self.X, self.Y, self.Ah, self.Bh, self.Ch, self.Dh, self.gamma
        I = np.eye(n)
        L = _bounded_real(p, X, Y, (Ah, Bh, Ch, Dh), g)
        coupling = cp.bmat([[X, I], [I, Y]])
        coupling = (coupling + coupling.T) / 2
        hats = cp.hstack([cp.vec(Ah, order="F"), cp.vec(Bh, order="F"), cp.vec(Ch, order="F"),
                          cp.vec(Dh, order="F")])
        common = [L << -margin * np.eye(L.shape[0]), X << self.rho * I, Y << self.rho * I,
                  cp.norm(hats, 2) <= self.rho_hat]
        self._min_gamma = cp.Problem(cp.Minimize(g), common + [coupling >> margin * np.eye(2 * n)])
        self._central = cp.Problem(cp.Maximize(self.t), common + [g == self.gamma_b, coupling >> self.t * np.eye(2 * n),
                                                                   self.t <= 1])

    def min_gamma(self, rho: float, rho_hat: float, settings: dict) -> str:
        """Solve for the smallest level within the bounds; the solver's status."""
        self.rho.value, self.rho_hat.value = rho, rho_hat
        return _solve(self._min_gamma, settings)

    def central(self, gamma_b: float, settings: dict) -> str:
        """At level gamma_b (same bounds as the last min_gamma), maximize the coupling margin t."""
        self.gamma_b.value = gamma_b
        return _solve(self._central, settings)

    def solution(self):
        return (_sym(self.X.value), _sym(self.Y.value), self.Ah.value, self.Bh.value, self.Ch.value,
                self.Dh.value)

    def controller(self):
        """(A_K, B_K, C_K, D_K) of the scaled plant from the current variable values."""
        return _recover(self.p, _sym(self.X.value), _sym(self.Y.value),
                        (self.Ah.value, self.Bh.value, self.Ch.value, self.Dh.value))


def _bounded_real(p: _Scaled, X, Y, hats, g):
    """The closed loop's bounded-real LMI matrix in the change of variables (X, Y constants or variables)."""
    A, B1, B2, C1, C2, D11, D12, D21 = p.A, p.B1, p.B2, p.C1, p.C2, p.D11, p.D12, p.D21
    nw, nz = B1.shape[1], C1.shape[0]
    Ah, Bh, Ch, Dh = hats
    m11 = A @ X + B2 @ Ch
    m22 = Y @ A + Bh @ C2
    m21 = Ah + (A + B2 @ Dh @ C2).T
    m31 = (B1 + B2 @ Dh @ D21).T
    m32 = (Y @ B1 + Bh @ D21).T
    m41 = C1 @ X + D12 @ Ch
    m42 = C1 + D12 @ Dh @ C2
    m43 = D11 + D12 @ Dh @ D21
    L = cp.bmat([[m11 + m11.T, m21.T, m31.T, m41.T],
                 [m21, m22 + m22.T, m32.T, m42.T],
                 [m31, m32, -g * np.eye(nw), m43.T],
                 [m41, m42, m43, -g * np.eye(nz)]])
    return (L + L.T) / 2


def _recover(p: _Scaled, X, Y, hats):
    """(A_K, B_K, C_K, D_K) of the scaled plant from (X, Y) and the hat variables (formulas of the class above)."""
    n = X.shape[0]
    Ah, Bh, Ch, Dh = hats
    # balanced split of I - X Y: both factors carry half of its conditioning
    U, s, Vt = np.linalg.svd(np.eye(n) - X @ Y)
    if s.min() <= np.finfo(float).eps * s.max():
        raise DesignError("I - X Y is singular at the solver's point")
    M, N = U * np.sqrt(s), Vt.T * np.sqrt(s)
    DK = Dh
    CK = np.linalg.solve(M, (Ch - DK @ p.C2 @ X).T).T
    BK = np.linalg.solve(N, Bh - Y @ p.B2 @ DK)
    T = Ah - N @ BK @ p.C2 @ X - Y @ p.B2 @ CK @ M.T - Y @ (p.A + p.B2 @ DK @ p.C2) @ X
    AK = np.linalg.solve(N, np.linalg.solve(M, T.T).T)
    return AK, BK, CK, DK


def _sym(M):
    return (M + M.T) / 2


class _ProjectionLmi:
    """Projection (elimination) form of Gahinet and Apkarian (1994): LMIs in X and Y only, D22 = 0.

    With N_R a basis of the null space of [B2' D12'] and N_S one of [C2 D21]:
      N_R' [A X + X A', X C1', B1; C1 X, -g I, D11; B1', D11', -g I] N_R < 0  (N_R padded by I on w),
      N_S' [A' Y + Y A, Y B1, C1'; B1' Y, -g I, D11'; C1, D11, -g I] N_S < 0  (N_S padded by I on z),
    and the coupling [X I; I Y] >= 0.  Where the problem is singular the coupling is relaxed exactly:
    with C_r = V' C2 (V spanning the left null space of D21: the noise-free measurements), adding
    k C_r' C_r to Y leaves the second LMI unchanged (C_r x = 0 on N_S), and likewise k B_r B_r' to X
    (B_r = B2 times the null space of D12: the unpenalized controls).  By Finsler's lemma some finite k
    makes the full coupling hold iff diag(W, Z)' [X I; I Y] diag(W, Z) > 0 (W, Z spanning the null spaces
    of B_r' and C_r): the optimum no longer lies at infinity in those directions.
    """

    def __init__(self, p: _Scaled, margin: float):
        A, B1, B2, C1, C2, D11, D12, D21 = p.A, p.B1, p.B2, p.C1, p.C2, p.D11, p.D12, p.D21
        n, nw, nz = A.shape[0], B1.shape[1], C1.shape[0]
        self.p = p
        self.Cr = sla.null_space(D21.T).T @ C2
        self.Br = B2 @ sla.null_space(D12)
        W = sla.null_space(self.Br.T) if self.Br.shape[1] else np.eye(n)
        Z = sla.null_space(self.Cr) if self.Cr.shape[0] else np.eye(n)
        WR = sla.block_diag(sla.null_space(np.hstack([B2.T, D12.T])), np.eye(nw))
        WS = sla.block_diag(sla.null_space(np.hstack([C2, D21])), np.eye(nz))
        self.X = cp.Variable((n, n), symmetric=True)
        self.Y = cp.Variable((n, n), symmetric=True)
        self.gamma = cp.Variable()
        X, Y, g = self.X, self.Y, self.gamma
        MR = cp.bmat([[A @ X + X @ A.T, X @ C1.T, B1], [C1 @ X, -g * np.eye(nz), D11],
                      [B1.T, D11.T, -g * np.eye(nw)]])
        MS = cp.bmat([[A.T @ Y + Y @ A, Y @ B1, C1.T], [B1.T @ Y, -g * np.eye(nw), D11.T],
                      [C1, D11, -g * np.eye(nz)]])
        NE = sla.block_diag(W, Z)
        coupling = NE.T @ cp.bmat([[X, np.eye(n)], [np.eye(n), Y]]) @ NE
        lmis = [_sym(WR.T @ MR @ WR), _sym(WS.T @ MS @ WS)]
        # the blocks of X and Y the constraints do not see are pinned (free, they make the optimum non-unique)
        pins = [Q @ V @ Q.T == 0 for Q, V in ((sla.orth(self.Cr.T).T, Y), (sla.orth(self.Br).T, X)) if Q.shape[0]]
        strict = [M << -margin * np.eye(M.shape[0]) for M in lmis] + pins
        k = coupling.shape[0]
        self._problem = cp.Problem(cp.Minimize(g), strict + [_sym(coupling) >> margin * np.eye(k)])
        # central point: at a fixed level gamma_b, the largest margin t of the coupling (bounded by 1)
        self.t, self.gamma_b = cp.Variable(), cp.Parameter(nonneg=True)
        self._central = cp.Problem(cp.Maximize(self.t), strict + [
            g == self.gamma_b, _sym(coupling) >> self.t * np.eye(k), self.t <= 1])
        self.margin = margin

    @property
    def singular(self) -> bool:
        return bool(self.Cr.shape[0] or self.Br.shape[1])

    def min_gamma(self, settings: dict) -> str:
        return _solve(self._problem, settings)

    def central(self, gamma_b: float, settings: dict) -> str:
        self.gamma_b.value = gamma_b
        return _solve(self._central, settings)

    def grown(self) -> Callable:
        """kappa -> (X, Y) of the last solve with the singular directions grown by kappa (values held now)."""
        X, Y, Br, Cr = _sym(self.X.value), _sym(self.Y.value), self.Br, self.Cr
        return lambda kappa: (X + kappa * Br @ Br.T, Y + kappa * Cr.T @ Cr)

    def reconstruct(self, X, Y, settings: dict):
        """The controller for fixed (X, Y): the change-of-variables LMI, linear in the hat variables alone,
        minimizing the level.  Returns (status, level, scaled controller matrices or None)."""
        # in coordinates where this X and Y are equal and diagonal (the controller does not depend on them)
        n = X.shape[0]
        T = _equalizing(X, Y)
        p, Ti = _transform(self.p, T), np.linalg.inv(T)
        X, Y = _sym(Ti @ X @ Ti.T), _sym(T.T @ Y @ T)
        nu, ny = p.B2.shape[1], p.C2.shape[0]
        hats = (cp.Variable((n, n)), cp.Variable((n, ny)), cp.Variable((nu, n)), cp.Variable((nu, ny)))
        g = cp.Variable()
        L = _bounded_real(p, X, Y, hats, g)
        status = _solve(cp.Problem(cp.Minimize(g), [L << -self.margin * np.eye(L.shape[0])]), settings)
        if status not in _SOLVED or g.value is None:
            return status, None, None
        return status, float(g.value), _recover(p, X, Y, tuple(h.value for h in hats))


def _verify_into(found, controller: Callable, q, plant: GeneralizedPlant, stage, kind, level, status):
    """Controller from the solver point (``controller()``: its scaled matrices), rebuilt on the original plant
    and verified; appended to found."""
    try:
        AK, BK, CK, DK = _unscale(q, plant.D22, *controller())
        K = Controller(A=AK, B=BK, C=CK, D=DK, inputs=plant.y, outputs=plant.u)
    except (DesignError, InputError, np.linalg.LinAlgError, TypeError):
        return
    norm = hinf_norm(*closed_loop_of(plant, K))
    gamma = norm.value if norm.stable else np.inf
    fastest = float(np.abs(K.poles()).max()) if K.order else 0.0
    found.append(LmiCandidate(stage, kind, float(level), float(gamma), fastest, status, K))


def _transform(q: _Scaled, T) -> _Scaled:
    """Plant in the state coordinates x_old = T x_new (the controller does not depend on them)."""
    Ti = np.linalg.inv(T)
    return replace(q, A=Ti @ q.A @ T, B1=Ti @ q.B1, B2=Ti @ q.B2, C1=q.C1 @ T, C2=q.C2 @ T)


def _time_scaled_balance(A, B1, B2, C1, C2, D11, D12, D21, w0: float) -> _Scaled:
    """The plant P(w0 s) (frequencies in units of w0: A / w0, B and C / sqrt(w0)), balanced by TB01ID anew (the
    H-infinity norm of every closed loop is unchanged; the controller found is K(s / w0))."""
    root = np.sqrt(w0)
    q = _balance(A / w0, B1 / root, B2 / root, C1 / root, C2 / root, D11, D12, D21)
    return replace(q, time_scale=w0)


def _equalizing(X, Y, with_values=False):
    """T with inv(T) X inv(T)' = T' Y T = diag(S) (X, Y positive definite); with S if asked."""
    Lx, Ly = np.linalg.cholesky(X), np.linalg.cholesky(Y)
    _, S, Vt = np.linalg.svd(Ly.T @ Lx)
    T = Lx @ Vt.T / np.sqrt(S)
    return (T, S) if with_values else T


def _solution_balancing(solution):
    """Coordinates in which the solver's X and Y are equal and diagonal, and the solution's size there
    (largest eigenvalue of X = Y, norm of the hat variables): the bounds of a re-solve grow from these.

    With X = Lx Lx', Y = Ly Ly', Ly' Lx = U S V': T = Lx V S^-1/2 gives inv(T) X inv(T)' = T' Y T = S.
    The hat variables transform as A^ -> T' A^ inv(T)', B^ -> T' B^, C^ -> C^ inv(T)'.
    """
    X, Y, Ah, Bh, Ch, Dh = solution
    T, S = _equalizing(X, Y, with_values=True)
    TiT = np.linalg.inv(T).T
    hats = (T.T @ Ah @ TiT, T.T @ Bh, Ch @ TiT, Dh)
    hat_norm = np.sqrt(sum(float(np.sum(h ** 2)) for h in hats))
    return T, float(S.max()), hat_norm


@dataclass(frozen=True)
class _LqgBalancing:
    """Coordinates x_old = T x_new in which the H2 Riccati solutions are equal and diagonal, their size there,
    and the larger of their condition numbers in the coordinates they were computed in."""

    T: np.ndarray
    size: float
    spread: float


def _lqg_balancing(p: _Scaled) -> _LqgBalancing:
    """Coordinates in which the H2 (LQG) Riccati solutions of the plant are equal and diagonal, and their size.

    The H-infinity LMI variables X (filter side) and Y (state-feedback side) grow like the H2 Riccati
    solutions Q and P: both are Lyapunov-like matrices of the same plant.  Where the plant's time scales are
    far apart (weights with poles at 1e-4 rad/s next to 50 rad/s filters, as in the position loop) TB01ID's
    diagonal balancing leaves X and Y spread over 14 decades and Clarabel stops with a numerical error on every
    bound; in coordinates where P = Q = diag(S) the LMI solves.  The Riccati equations are regularized
    (singular D12/D21, noise-free measurements) by a small multiple of the identity.
    """
    n = p.A.shape[0]
    scale = max(1.0, float(np.linalg.norm(p.A, 2)))
    reg = _LQG_REGULARiZATION * scale
    R = p.D12.T @ p.D12 + reg * np.eye(p.D12.shape[1])
    P = sla.solve_continuous_are(p.A, p.B2, p.C1.T @ p.C1 + reg * np.eye(n), R, s=p.C1.T @ p.D12)
    V = p.D21 @ p.D21.T + reg * np.eye(p.D21.shape[0])
    Q = sla.solve_continuous_are(p.A.T, p.C2.T, p.B1 @ p.B1.T + reg * np.eye(n), V, s=p.B1 @ p.D21.T)
    zeros = (np.zeros((n, n)), np.zeros((n, p.C2.shape[0])), np.zeros((p.B2.shape[1], n)),
             np.zeros((p.B2.shape[1], p.C2.shape[0])))
    T, size, _ = _solution_balancing((_sym(Q), _sym(P), *zeros))
    spread = max(float(np.linalg.cond(_sym(P))), float(np.linalg.cond(_sym(Q))))
    return _LqgBalancing(T, size, spread)


def _h2_balanced(q: _Scaled) -> _Scaled:
    return _transform(q, _lqg_balancing(q).T)


def _solve(prob: cp.Problem, settings: dict) -> str:
    try:
        with warnings.catch_warnings():
            # "solution may be inaccurate": every point is verified on the closed loop anyway
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver="CLARABEL", **settings)
    except cp.error.SolverError as exc:
        return f"solver error ({str(exc).split('.')[0]})"
    return prob.status


# ----------------------------------------------------------------------------
# main entry
# ----------------------------------------------------------------------------

@dataclass(frozen=True)
class LmiProgress:
    """What :func:`lmi_hinf_synthesis` reports to its ``progress`` callback after every solve.

    Attributes
    ----------
    solves : int
        Solves done so far.
    stage, kind : str
        The bound or coordinates, and "min-gamma" or "central +x%".
    status : str
        The solver's status.
    gamma_lmi : float
        The level of that solve (nan if it failed).
    elapsed_s : float
        Time since the synthesis started.
    size : LmiSize
        The problem's estimated size.
    """

    solves: int
    stage: str
    kind: str
    status: str
    gamma_lmi: float
    elapsed_s: float
    size: LmiSize


@dataclass(frozen=True)
class _Attempt:
    """A solved minimum-gamma problem: its level, the solver's variables and the coordinates they are in."""

    gamma_min: float
    solution: tuple
    coordinates: _Scaled


def lmi_hinf_synthesis(plant: GeneralizedPlant, *, rhos=DEFAULT_RHOS, h2_rhos=DEFAULT_H2_RHOS,
                       backoffs=DEFAULT_BACKOFFS, projection=True, kappas=DEFAULT_KAPPAS,
                       projection_backoffs=DEFAULT_PROJECTION_BACKOFFS, projection_rtol=1e-3,
                       projection_time_scales=DEFAULT_PROJECTION_TIME_SCALES,
                       accept_rtol=2e-3, margin_rel=1e-8, stab_tol=1e-9, rebalance_steps=6,
                       rebalance_growths=(1e1, 1e2), max_iter=300, time_limit_s=60.0,
                       max_flops_per_solve=MAX_FLOPS_PER_SOLVE, max_memory_bytes=MAX_MEMORY_BYTES,
                       progress: Callable[[LmiProgress], None] | None = None) -> LmiSynthesis:
    """Full-order H-infinity controller by LMIs, verified on the closed loop.

    Plant: x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w + D22 u;
    controller u = K y of the plant's order.  D22 != 0 is handled by loop shifting.

    Parameters
    ----------
    plant : GeneralizedPlant
        The generalized plant (its matrices are validated on construction).
    rhos : sequence of float
        Bounds on the LMI variables (balanced units) tried in turn while a larger one lowers gamma.
    h2_rhos : sequence of float
        Where the solver fails numerically at the first bound: the bounds tried in coordinates that balance
        the H2 Riccati solutions, as multiples of their size.
    backoffs : sequence of float
        Relative levels above each minimum at which central (well-conditioned) points are computed.
    projection : bool
        First minimize gamma in the projection form (X, Y only, singular directions relaxed exactly) in the
        balanced and the H2-balanced coordinates, and reconstruct controllers from (X, Y).
    kappas : sequence of float
        Growths of the singular directions of X and Y tried at each reconstruction (singular plants only).
    projection_backoffs : sequence of float
        Relative levels above the projection's minimum at which central points (largest coupling margin, a
        better conditioned reconstruction with slower controller poles) are computed.
    projection_time_scales : sequence of float
        Where the best projection controller is within ``projection_rtol`` of the projection's level but not
        within half of it: frequency units, as multiples of the plant's fastest pole, in which the projection is
        solved once more (the plant P(w0 s), balanced anew; its candidates are added, its levels do not decide
        the later stages).
    projection_rtol : float
        Where a verified projection controller is within this of the projection's smallest level, the
        bounded-variable stages are skipped (they cannot go below that level).
    accept_rtol : float
        Candidates whose recomputed gamma is within this of the best are considered equal; among them
        the smallest gamma among those whose fastest pole is within a factor 2 of the slowest is returned.
    margin_rel : float
        Strictness margin of the LMIs, relative to the data scale.
    stab_tol : float
        PBH test tolerance (relative) for unstabilizable / undetectable modes.
    rebalance_steps : int
        After the bound search, at most this many re-solves in coordinates where the best solution has
        X = Y diagonal (bounds ``rebalance_growths`` times that solution's); stops when gamma stops falling.
    rebalance_growths : sequence of float
        Growths allowed to the variables at a re-balanced solve; each is tried and the best kept.
    max_iter, time_limit_s : int, float
        Limits of every single Clarabel solve.
    max_flops_per_solve, max_memory_bytes : float
        Limits of the estimated work and memory of one solve (`lmi_size`); a larger plant is refused at once.
    progress : callable, optional
        Called with an `LmiProgress` after every solve (the library itself never prints).

    Returns
    -------
    LmiSynthesis

    Raises
    ------
    InputError
        A plant without disturbances, controls, performance outputs or measurements.
    DesignError
        A plant too large for the limits (before anything is built), an unstabilizable/undetectable plant,
        infeasible LMIs, or no verified stabilizing controller.
    """
    t_start = time.perf_counter()
    if not isinstance(plant, GeneralizedPlant):
        raise InputError(f"lmi_hinf_synthesis needs a GeneralizedPlant, got {type(plant).__name__}")
    _check_partitions(plant)
    size_estimate = _check_size(plant, max_flops_per_solve, max_memory_bytes)
    A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
    p = _balance(A, B1, B2, C1, C2, D11, D12, D21)
    # on the balanced plant, so that a badly scaled but controllable mode is not refused
    _check_stabilizable_detectable(p.A, p.B2, p.C2, stab_tol)
    notes = [f"states balanced by TB01ID (scales {p.state_scales.min():.3g}..{p.state_scales.max():.3g}); "
             "u and y scaled to unit column/row norms"]
    if np.any(D22 != 0):
        notes.append("D22 != 0: synthesized for D22 = 0, controller loop-shifted K = K0 (I + D22 K0)^-1")
    singular = [what for what, M, full in (("D12", D12, D12.shape[1]), ("D21", D21, D21.shape[0]))
                if np.linalg.matrix_rank(M) < full]
    if singular:
        notes.append(f"singular problem ({' and '.join(singular)} rank deficient): the infimum is approached "
                     "only with unbounded gains, so the variables are bounded and the bound is searched")
    settings = dict(max_iter=max_iter, time_limit=float(time_limit_s))
    found: list[LmiCandidate] = []
    statuses: list[str] = []
    levels: list[float] = []

    n_solves = 0

    def report(stage: str, kind: str, status: str, level) -> None:
        nonlocal n_solves
        n_solves += 1
        if progress is not None:
            progress(LmiProgress(n_solves, stage, kind, status, float("nan") if level is None else float(level),
                                 time.perf_counter() - t_start, size_estimate))

    def margin_of(q: _Scaled) -> float:
        return margin_rel * max(1.0, *(np.linalg.norm(M, 2) for M in (q.A, q.B1, q.C1, q.D11)))

    def lmi_in(q: _Scaled) -> _ChangeOfVariablesLmi:
        return _ChangeOfVariablesLmi(q, margin_of(q))

    def attempt(lmi: _ChangeOfVariablesLmi, rho: float, rho_hat: float, label: str) -> _Attempt | None:
        """Minimize gamma within the bounds, verify, add central points."""
        status = lmi.min_gamma(rho, rho_hat, settings)
        statuses.append(f"{label}: {status}")
        # the problems are re-solved: after a failed solve the variables may still hold the previous point
        solved = status in _SOLVED
        report(label, "min-gamma", status, lmi.gamma.value if solved else None)
        if not solved or lmi.gamma.value is None:
            return None
        gamma_min = float(lmi.gamma.value)
        _verify_into(found, lmi.controller, lmi.p, plant, label, "min-gamma", gamma_min, status)
        solution = lmi.solution()
        levels.append(gamma_min)
        for backoff in backoffs:
            if (1 + backoff) * gamma_min > (1 + accept_rtol) * min(levels):
                continue  # a central point there could not be chosen: not worth a solve
            st = lmi.central((1 + backoff) * gamma_min, settings)
            report(label, f"central +{backoff:.1%}", st, (1 + backoff) * gamma_min if st in _SOLVED else None)
            if st not in _SOLVED or lmi.t.value is None or lmi.t.value <= 0:
                continue
            _verify_into(found, lmi.controller, lmi.p, plant, label, f"central +{backoff:.1%}",
                         (1 + backoff) * gamma_min, st)
        return _Attempt(gamma_min, solution, lmi.p)

    def bound_search(lmi: _ChangeOfVariablesLmi, factors, unit: float, prefix: str):
        """Minimize gamma for growing bounds while they buy gamma; the best attempt and whether the solver
        failed numerically before any solve succeeded."""
        best: _Attempt | None = None
        for rho in factors:
            out = attempt(lmi, rho * unit, rho * unit, f"{prefix}rho={rho:g}")
            if out is None and best is None and "solver error" in statuses[-1]:
                return None, True
            if out and best is not None and out.gamma_min >= best.gamma_min * (1 - 1e-4):
                break  # a larger bound no longer buys gamma: the solver's accuracy, not the bound, limits it
            if out and (best is None or out.gamma_min < best.gamma_min):
                best = out
        return best, False

    # stage 0: the projection form in (X, Y), a controller reconstructed from each solution
    proj_levels: list[float] = []
    extra_levels: list[float] = []  # of the time-scaled coordinates: they do not decide the later stages
    try:
        h2 = _lqg_balancing(p)
    except (np.linalg.LinAlgError, ValueError):
        h2 = None
    # where the H2 solutions are this ill-conditioned in the balanced coordinates, Clarabel fails numerically there
    balanced_fails = h2 is not None and h2.spread > _MAX_RICCATI_SPREAD
    if balanced_fails:
        notes.append(f"the H2 Riccati solutions have condition number {h2.spread:.3g} in the balanced coordinates "
                     f"(above {_MAX_RICCATI_SPREAD:g}, where the solver fails numerically): the LMIs are solved "
                     "only in coordinates that balance them")
    systems = [] if balanced_fails else [("projection", lambda: p, False)]
    if h2 is not None:
        systems.append(("projection H2-balanced", lambda: _transform(p, h2.T), False))
    # the time-scaled plants' frequency units: multiples of the plant's fastest pole
    radius = float(np.abs(np.linalg.eigvals(A)).max()) if A.size else 0.0
    units = [f * radius for f in projection_time_scales if radius > 0]
    systems += [(f"projection H2-balanced, time x{w0:g}", lambda w0=w0: _h2_balanced(_time_scaled_balance(
        A, B1, B2, C1, C2, D11, D12, D21, w0)), True) for w0 in units]
    extra_labels = {label for label, _, extra in systems if extra}
    for label, coordinates, extra in systems:
        if not projection:
            break
        if extra:
            # only where the projection stage is trusted (a controller within projection_rtol of its level: the
            # bounded-variable stages will be skipped) but its best controller stays above half of that
            good = [c.gamma for c in found if np.isfinite(c.gamma)]
            gap = min(good) / min(proj_levels) - 1 if good and proj_levels else np.inf
            if not projection_rtol / 2 < gap <= projection_rtol:
                break
        try:
            q = coordinates()
        except (np.linalg.LinAlgError, ValueError):
            continue
        proj = _ProjectionLmi(q, margin_of(q))
        status = proj.min_gamma(settings)
        statuses.append(f"{label}: {status}")
        solved = status in _SOLVED and proj.gamma.value is not None
        report(label, "min-gamma (X, Y)", status, proj.gamma.value if solved else None)
        if not solved:
            continue
        gamma_min = float(proj.gamma.value)
        (extra_levels if extra else proj_levels).append(gamma_min)
        points = [("", proj.grown())]
        for backoff in projection_backoffs:
            if (1 + backoff) * gamma_min > (1 + accept_rtol) * min(proj_levels + extra_levels):
                continue
            st = proj.central((1 + backoff) * gamma_min, settings)
            report(label, f"central +{backoff:.2%} (X, Y)", st, (1 + backoff) * gamma_min if st in _SOLVED else None)
            if st in _SOLVED and proj.t.value is not None and proj.t.value > 0:
                # the central point's variables, held before the next solve overwrites them
                points.append((f"central +{backoff:.2%}, ", proj.grown()))
        for prefix, xy in points:
            point_best = np.inf
            for kappa in kappas if proj.singular else (0.0,):
                try:
                    st, level, matrices = proj.reconstruct(*xy(kappa), settings)
                except (DesignError, np.linalg.LinAlgError):
                    continue  # X or Y not positive definite, or I - X Y singular: no controller from this point
                kind = f"{prefix}reconstructed" + (f" (kappa {kappa:g})" if proj.singular else "")
                report(label, kind, st, level)
                if matrices is None:
                    continue
                _verify_into(found, lambda m=matrices: m, q, plant, label, kind, level, st)
                last = found[-1].gamma if found and found[-1].kind == kind and found[-1].stage == label else np.inf
                if np.isfinite(point_best) and not last <= (1 + accept_rtol) * point_best:
                    break  # past the good growths: larger ones only make the reconstruction worse
                point_best = min(point_best, last)
    # decided on the first coordinates alone, as without the time-scaled ones
    good = [c.gamma for c in found if np.isfinite(c.gamma) and c.stage not in extra_labels]
    skip_bounded = bool(good and proj_levels and min(good) <= (1 + projection_rtol) * min(proj_levels))
    if skip_bounded:
        notes.append(f"projection form: smallest level {min(proj_levels):.6g}, verified controller "
                     f"{min(good):.6g} within {projection_rtol:g}: the bounded-variable stages were skipped")
    # stage 1: bounds on the variables in the balanced coordinates
    if skip_bounded:
        best, numerical_failure = None, False
    elif balanced_fails:
        best, numerical_failure = None, True  # predicted above, not solved
    else:
        best, numerical_failure = bound_search(lmi_in(p), rhos, 1.0, "")
    if numerical_failure:
        # Clarabel's numerical error where the plant's time scales are far apart: move to coordinates where
        # the H2 Riccati solutions are balanced, with bounds relative to their size
        if h2 is None:
            notes.append("the solver failed numerically in the balanced coordinates, and the H2 Riccati "
                         "equations that would choose better ones have no stabilizing solution")
        else:
            notes.append(f"the solver failed numerically in the balanced coordinates: the LMI variables are "
                         f"taken in coordinates that balance the H2 Riccati solutions (size {h2.size:.3g}), bounds "
                         f"{', '.join(f'{r:g}' for r in h2_rhos)} times that")
            best, _ = bound_search(lmi_in(_transform(p, h2.T)), h2_rhos, h2.size, "H2-balanced ")
    # stage 2: re-balance on the solution (X = Y = diagonal) and let the bounds grow from there
    last = best
    for k in range(rebalance_steps if best else 0):
        step: _Attempt | None = None
        try:
            Tn, size, hat_size = _solution_balancing(last.solution)
        except np.linalg.LinAlgError:
            break
        lmi = lmi_in(_transform(last.coordinates, Tn))
        for growth in rebalance_growths:
            out = attempt(lmi, growth * size, growth * hat_size, f"re-balanced {k + 1} (growth {growth:g})")
            if out and out.gamma_min < last.gamma_min * (1 - 1e-4) and (step is None or out.gamma_min < step.gamma_min):
                step = out
        if step is None:
            break
        last = step

    good = [c for c in found if np.isfinite(c.gamma)]
    if not good:
        if statuses and all("infeasible" in s for s in statuses):
            raise DesignError("the H-infinity LMIs are infeasible for every variable bound tried "
                              f"({'; '.join(statuses)}): no stabilizing controller exists within them; "
                              "check that every weight is stable and every unstable mode is seen by y")
        raise DesignError("no LMI solver point gave a stabilizing controller "
                          f"({'; '.join(statuses)}; {len(found)} candidate(s) unstable); "
                          "the problem is numerically too singular for the variable bounds tried")
    best_gamma = min(c.gamma for c in good)
    near = [c for c in good if c.gamma <= (1 + accept_rtol) * best_gamma]
    # the slowest controllers (fastest pole within a factor 2 of the slowest: better conditioned, easier to
    # sample), and among them the smallest gamma
    slowest = min(c.fastest_pole_rad_s for c in near)
    chosen = min((c for c in near if c.fastest_pole_rad_s <= 2 * slowest), key=lambda c: c.gamma)
    gamma_min_lmi = min(c.gamma_lmi for c in found)
    notes.append(f"{len(found)} solver points verified ({len(good)} stabilizing); best recomputed gamma "
                 f"{best_gamma:.6g}; returned the {chosen.kind} point of stage '{chosen.stage}' "
                 f"(gamma {chosen.gamma:.6g}, fastest controller pole {chosen.fastest_pole_rad_s:.3g} rad/s)")
    if chosen.gamma > chosen.gamma_lmi * (1 + 1e-6):
        notes.append(f"recomputed gamma {chosen.gamma:.6g} exceeds the LMI's level {chosen.gamma_lmi:.6g}: "
                     "the solver's point violates its LMIs slightly")
    return LmiSynthesis(controller=chosen.controller, gamma_lmi=chosen.gamma_lmi, gamma=chosen.gamma,
                        gamma_min_lmi=gamma_min_lmi, solver_status=chosen.status,
                        solve_time_s=time.perf_counter() - t_start, candidates=tuple(found), notes=tuple(notes))


def _unscale(p: _Scaled, D22, AK, BK, CK, DK):
    """Controller of the original plant: undo the time scaling and the u/y scaling, then the D22 loop shift."""
    root = np.sqrt(p.time_scale)
    AK, BK, CK = p.time_scale * AK, root * BK, root * CK
    BK = BK * p.sy
    CK = p.su[:, None] * CK
    DK = p.su[:, None] * DK * p.sy
    if np.any(D22 != 0):
        # the synthesized K0 sees y - D22 u; closing that gives K = K0 (I + D22 K0)^-1
        Z = np.linalg.inv(np.eye(D22.shape[1]) + DK @ D22)
        AK, BK, CK, DK = (AK - BK @ D22 @ Z @ CK, BK @ (np.eye(D22.shape[0]) - D22 @ Z @ DK),
                          Z @ CK, Z @ DK)
    return AK, BK, CK, DK

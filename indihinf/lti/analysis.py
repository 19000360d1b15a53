"""Closed-loop analysis of one controller on one loop: the goals of eq. (5), poles, margins, the
sensitivities of Figs. 6 and 9, and the check of the discretized controller.

Goal values are H-infinity norms of single channels of the weighted closed loop T_wz (eq. 5):

    We_S    = ||T_{r->z1}||  = ||We S||          (weight)
    Wd_S_di = ||T_{d->z1}||  = ||Md We S_di||    (weight)
    KS      = ||T_{r->z2}||  = ||KS||/Wu or ||Wu KS||
    S_n     = ||T_{n->z3}||  = ||Wn S_n|| or ||S_n||/Wn
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.linalg import expm

from indihinf.lti.loops import LoopModel, close_loop
from indihinf.lti.margins import Margins, loop_margins
from indihinf.lti.norms import discrete_hinf_norm, hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant
from indihinf.lti.controller import Controller

# goal name -> (w signal, z signal, what it shapes); readings come from the config's templates
GOAL_CHANNELS = {
    "We_S": ("r", "z1", "S"),
    "Wd_S_di": ("d", "z1", "S_di"),
    "KS": ("r", "z2", "KS"),
    "S_n": ("n", "z3", "S_n"),
}


@dataclass(frozen=True)
class GoalValue:
    value: float
    peak_frequency_rad_s: float
    channel: str
    shapes: str

    def to_dict(self) -> dict:
        return {"value": self.value, "peak_frequency_rad_s": self.peak_frequency_rad_s, "channel": self.channel,
                "shapes": self.shapes}


@dataclass(frozen=True)
class ClosedLoopAnalysis:
    stable: bool
    gamma_stacked: float          # ||T_wz||_inf of the whole stacked channel
    goals: dict[str, GoalValue]   # eq. (5), one per channel
    poles: np.ndarray             # closed-loop poles (design model), rad/s
    margins: Margins | None       # at the plant input (loop broken at nu)

    @property
    def goals_max(self) -> float:
        return max(g.value for g in self.goals.values())


def analyse(model: LoopModel, K: Controller) -> ClosedLoopAnalysis:
    """Goals, stacked gamma, poles and margins of ``K`` on the loop's design plant.

    Parameters
    ----------
    model : LoopModel
        The loop (``build_loop_model``).
    K : Controller
        A controller [e, rate] -> nu, continuous.

    Returns
    -------
    ClosedLoopAnalysis
        ``stable``, ``gamma_stacked`` (inf when unstable), each eq. (5) goal with its peak frequency, the
        closed-loop poles and the margins at the plant input.

    Examples
    --------
    >>> import indihinf as ih
    >>> from indihinf.lti.controller import cascaded_pd
    >>> config = ih.load_design_config("configs/attitude.yaml")
    >>> pd = cascaded_pd(config.controllers.pd.K_angle, config.controllers.pd.K_rate)
    >>> result = ih.analyse(ih.build_loop_model(config), pd)
    >>> result.stable, round(result.margins.disk_margin, 3)
    (True, 0.762)
    """
    plant = model.design
    cl = closed_loop_of(plant, K)
    poles, stable = cl.poles, cl.stable
    stacked = hinf_norm(cl.A, cl.B, cl.C, cl.D).value if stable else float("inf")
    goals = {}
    for name, (w, z, shapes) in GOAL_CHANNELS.items():
        j, i = plant.w.index(w), plant.z.index(z)
        norm = hinf_norm(cl.A, cl.B[:, [j]], cl.C[[i], :], cl.D[[i]][:, [j]])
        goals[name] = GoalValue(norm.value, norm.peak_frequency, f"{w}->{z}", shapes)
    margins = input_margins(model, K) if stable else None
    return ClosedLoopAnalysis(stable=stable, gamma_stacked=stacked, goals=goals, poles=poles, margins=margins)


def input_margins(model: LoopModel, K: Controller) -> Margins:
    """Margins of the loop broken at the plant input nu: L = -K G_y (negative-feedback convention)."""
    G = model.analysis
    inputs, outputs = list(G.input_labels), list(G.output_labels)
    j = inputs.index("nu")
    rows = [outputs.index(s) for s in K.inputs]
    Gy = ct.ss(G.A, G.B[:, [j]], G.C[rows, :], G.D[rows][:, [j]])
    L = -(K.to_ss() * Gy) if K.order else -(ct.ss(np.zeros((0, 0)), np.zeros((0, len(rows))),
                                                     np.zeros((1, 0)), K.D) * Gy)
    L = ct.ss(L)
    return loop_margins(L.A, L.B, L.C, L.D)


SENSITIVITIES = {
    # label: (closed-loop input, closed-loop output, description)
    "S": ("r", "e", "sensitivity r -> e"),
    "KS": ("r", "nu", "control sensitivity r -> nu"),
    "S_di": ("d_i", "e", "input disturbance (at nu) -> e"),
    "S_do": ("d_o", "e", "output disturbance (at the acceleration, through the INDI law) -> e"),
    "S_n": ("n", "y", "output noise n -> y"),
    "T": ("r", "angle", "complementary sensitivity r -> angle"),
}


def sensitivities(model: LoopModel, K: Controller, omega: np.ndarray) -> dict[str, np.ndarray]:
    """|S|, |KS|, |S_di|, |S_do|, |S_n|, |T| on ``omega`` (rad/s), from the analysis plant (INDI law with H)."""
    from indihinf.lti.loops import frequency_response

    cl = close_loop(model.analysis, K)
    return {name: frequency_response(cl, out, inp, omega) for name, (inp, out, _) in SENSITIVITIES.items()}


def bandwidths(model: LoopModel, K: Controller) -> dict[str, float | None]:
    """Closed-loop bandwidths (rad/s) of the analysis plant: where |S| first reaches 1/sqrt(2) from below
    (Skogestad's omega_B) and where |T| first falls below 1/sqrt(2) (omega_BT); None when not crossed."""
    omega = np.logspace(-4, 4, 1601)
    resp = sensitivities(model, K, omega)
    level = 1 / np.sqrt(2)

    def first_crossing(mag: np.ndarray, rising: bool) -> float | None:
        above = mag >= level
        idx = np.flatnonzero(above[1:] != above[:-1]) if rising else np.flatnonzero(above[:-1] & ~above[1:])
        if rising:
            idx = [i for i in idx if not above[i]]
        if not len(idx):
            return None
        i = idx[0]
        # interpolate in log-log between the two grid points
        a, b = np.log(mag[i]), np.log(mag[i + 1])
        f = (np.log(level) - a) / (b - a)
        return float(np.exp(np.log(omega[i]) + f * (np.log(omega[i + 1]) - np.log(omega[i]))))

    return {"omega_B_S_rad_s": first_crossing(np.abs(resp["S"]), rising=True),
            "omega_BT_rad_s": first_crossing(np.abs(resp["T"]), rising=False)}


@dataclass(frozen=True)
class DiscreteCheck:
    stable: bool
    gamma_stacked: float
    goals: dict[str, float]
    spectral_radius: float

    def to_dict(self) -> dict:
        return {"stable": self.stable, "gamma_stacked": self.gamma_stacked, "goals": self.goals,
                "spectral_radius": self.spectral_radius}


# samples per block of step_samples' recursion (a power of two)
STEP_BLOCK = 256


def step_samples(A: np.ndarray, b: np.ndarray, C: np.ndarray, dt: float, n_samples: int) -> np.ndarray:
    """y_k = C x_k, k = 0 .. n_samples - 1, of x' = A x + b u after a unit step on u at t = 0 (x_0 = 0), sampled
    every ``dt`` exactly (the step held over each interval: x_k = Ad x_(k-1) + b_d, the zero-order hold).

    The samples are computed by doubling up to ``STEP_BLOCK`` of them, x_(m+j) = Ad^m x_j + x_m, then block by
    block with the same relation, instead of a Python loop of n_samples steps; the values agree with the loop to
    round-off (2.6e-14 relative on the attitude box's peaks).

    Parameters
    ----------
    A : numpy.ndarray
        State matrix (n x n).
    b : numpy.ndarray
        Input column (n,).
    C : numpy.ndarray
        Output rows (p x n, or (n,) for one output).
    dt : float
        Sample time (s).
    n_samples : int
        Number of samples, the first at t = 0.

    Returns
    -------
    numpy.ndarray
        (p, n_samples), or (n_samples,) for a single output row given as (n,).
    """
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A * dt, np.ravel(b) * dt
    E = expm(M)
    Ad, bd = E[:n, :n], E[:n, n]
    X, P = np.zeros((n, 1)), Ad      # x_0 .. x_(m-1), and Ad^m
    while X.shape[1] < min(n_samples, STEP_BLOCK):
        X = np.hstack([X, P @ X + (Ad @ X[:, -1] + bd)[:, None]])
        P = P @ P
    # then block after block of the same width: products small enough that BLAS does not start its threads
    # (which cost ten times the arithmetic on these sizes)
    m = X.shape[1]
    x_m = Ad @ X[:, -1] + bd
    out = np.empty((n, max(n_samples, m)))
    out[:, :m] = X
    for start in range(m, n_samples, m):
        stop = min(start + m, n_samples)
        out[:, start:stop] = P @ out[:, start - m:stop - m] + x_m[:, None]
    return np.asarray(C) @ out[:, :n_samples]


def zoh_plant(plant: GeneralizedPlant, dt: float) -> GeneralizedPlant:
    """Zero-order-hold equivalent of the generalized plant (inputs w and u held over a sample)."""
    nx, nin = plant.nx, plant.nw + plant.nu
    B = np.hstack([plant.B1, plant.B2])
    M = np.zeros((nx + nin, nx + nin))
    M[:nx, :nx], M[:nx, nx:] = plant.A * dt, B * dt
    E = expm(M)
    Ad, Bd = E[:nx, :nx], E[:nx, nx:]
    return GeneralizedPlant(A=Ad, B1=Bd[:, :plant.nw], B2=Bd[:, plant.nw:], C1=plant.C1, C2=plant.C2,
                            D11=plant.D11, D12=plant.D12, D21=plant.D21, D22=plant.D22,
                            w=plant.w, u=plant.u, z=plant.z, y=plant.y)


def discrete_check(model: LoopModel, Kd: Controller) -> DiscreteCheck:
    """Stability and goal norms of the sampled loop: ZOH plant at Kd.dt closed with the discrete controller."""
    plant = zoh_plant(model.design, Kd.dt)
    cl = closed_loop_of(plant, Kd)
    rho = float(np.abs(np.linalg.eigvals(cl.A)).max()) if cl.A.size else 0.0
    stable = rho < 1.0
    if not stable:
        return DiscreteCheck(False, float("inf"), {k: float("inf") for k in GOAL_CHANNELS}, rho)
    goals = {}
    for name, (w, z, _) in GOAL_CHANNELS.items():
        j, i = plant.w.index(w), plant.z.index(z)
        goals[name] = discrete_hinf_norm(cl.A, cl.B[:, [j]], cl.C[[i], :], cl.D[[i]][:, [j]], Kd.dt).value
    stacked = discrete_hinf_norm(cl.A, cl.B, cl.C, cl.D, Kd.dt).value
    return DiscreteCheck(True, stacked, goals, rho)

"""The INDI loops with the vehicle off its model: the linear model behind robust analysis.

The INDI law (14) believes the effectiveness g_m and the actuator A_m(s); the vehicle has g_t = k g_m and
A_t(s) (time constant ``tau_m_ratio`` times the modelled one), possibly behind a command delay. The law filters
its actuator model by H(s) and the measured angular acceleration by H_g(s) (= H(s) unless the gyro path has
dynamics of its own, ``gyro_filter_omega_n_ratio``). In units of the modelled effectiveness the law is
u = H A_m u + nu - H_g omega_dot and the vehicle omega_dot = k A_t u + d_o, so that

    nu -> omega_dot = k A_t / (1 - H A_m + k H_g A_t),

which is A(s) at k = 1, A_t = A_m, H_g = H. A position design sees the mismatch through its inner attitude loop
(Fig. 8), closed with the attitude controller it holds.

Two forms are built from the same blocks:

* ``mismatch_loop_model``: the loop at one parameter point (delay by a Pade approximation), a ``LoopModel`` with the
  signals of ``indihinf.lti.loops.build_loop_model``;
* ``uncertain_plant``: the LFT of the plant over a box, G(s) with one pair of channels (w_p, z_p), w_p = delta_p z_p
  and |delta_p| <= 1, per parameter. The parameters enter affinely in a realization chosen for it (k on the
  torque, 1/tau_m_ratio on the actuator state derivative, the gyro filter's natural frequency on its scaled state
  derivative, a 2 x 2 repeated real block), so the LFT is exact for them; the delay, not rational, is a complex
  multiplicative block whose frequency-wise bound ``delay_bound`` covers every delay of the range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from indihinf.config.models import DesignConfig
from indihinf.errors import InputError
from indihinf.lti import blocks
from indihinf.lti.controller import Controller
from indihinf.lti.loops import InnerLoop, LoopModel, assemble_loop_model

PARAMETERS = ("effectiveness_scale", "tau_m_ratio", "command_delay_s", "gyro_filter_omega_n_ratio")


@dataclass(frozen=True)
class Mismatch:
    """One point of the uncertainty: the vehicle relative to the model (the nominal is 1, 1, 0 s, 1).

    Parameters
    ----------
    effectiveness_scale : float
        k = G12_true / G12_model on the loop's axis.
    tau_m_ratio : float
        True over modelled actuator time constant.
    command_delay_s : float
        Delay between the INDI command and the actuator, s.
    gyro_filter_omega_n_ratio : float
        Natural frequency of the filter on the measured acceleration over that of H(s).
    pade_order : int
        Order of the Pade approximation of the delay.
    """

    effectiveness_scale: float = 1.0
    tau_m_ratio: float = 1.0
    command_delay_s: float = 0.0
    gyro_filter_omega_n_ratio: float = 1.0
    pade_order: int = 3

    def __post_init__(self) -> None:
        for name in ("effectiveness_scale", "tau_m_ratio", "gyro_filter_omega_n_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.command_delay_s) and self.command_delay_s >= 0):
            raise InputError(f"command_delay_s must be >= 0 s, got {self.command_delay_s}")

    @classmethod
    def from_point(cls, point: dict[str, float], pade_order: int = 3) -> Mismatch:
        """A point of an ``UncertaintyBox`` (keys of ``PARAMETERS``; missing ones nominal)."""
        unknown = set(point) - set(PARAMETERS)
        if unknown:
            raise InputError(f"uncertainty.{sorted(unknown)[0]}: the linear INDI loop has no such parameter "
                             f"(it has {', '.join(PARAMETERS)})")
        return cls(**point, pade_order=pade_order)


def delay_bound(omega_rad_s: np.ndarray, max_delay_s: float) -> np.ndarray:
    """max over 0 <= T <= max_delay_s of |exp(-j w T) - 1| = 2 sin(min(w T_max, pi) / 2)."""
    return 2 * np.sin(np.minimum(np.asarray(omega_rad_s) * max_delay_s, math.pi) / 2)


def _scaled_filter(omega_n_rad_s: float, zeta: float, inputs, outputs, name: str, ratio: float = 1.0,
                   spread: float = 0.0) -> ct.StateSpace:
    """H(s) in the states (y, y_dot / wn), where x' = wn (A0 x + B0 u) is affine in wn.

    ``ratio`` scales wn; with ``spread`` > 0 the realization has the LFT channels of wn = wn0 (ratio + spread delta):
    extra inputs ``w`` (2) and outputs ``z`` = A0 x + B0 u (2), the last names of ``inputs`` / ``outputs``.
    """
    A0, B0 = np.array([[0.0, 1.0], [-1.0, -2 * zeta]]), np.array([[0.0], [1.0]])
    wn = omega_n_rad_s * ratio
    C = np.array([[1.0, 0.0]])
    if spread == 0.0:
        return ct.ss(wn * A0, wn * B0, C, [[0.0]], inputs=inputs, outputs=outputs, name=name)
    h = omega_n_rad_s * spread
    return ct.ss(wn * A0, np.hstack([wn * B0, h * np.eye(2)]), np.vstack([C, A0]),
                 np.block([[np.zeros((1, 3))], [B0, np.zeros((2, 2))]]), inputs=inputs, outputs=outputs, name=name)


@dataclass(frozen=True)
class UncertainParameter:
    """One block of the LFT: the parameter is ``center + half_width * delta`` (real) or, for the delay, a complex
    scalar scaled by ``delay_bound(omega, max_delay_s)``; ``size`` is its repetition."""

    name: str
    kind: str           # "real" or "complex"
    size: int
    center: float
    half_width: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]


def _rotational(tau_m_s: float, omega_n_rad_s: float, zeta: float, point: Mismatch | None,
                box: dict[str, tuple[float, float]] | None) -> tuple[ct.StateSpace, tuple[UncertainParameter, ...]]:
    """nu, d_i, d_o (and the LFT channels) -> omega_dot with the mismatch of ``point`` or the LFT of ``box``."""
    params: list[UncertainParameter] = []

    def real(name: str, low: float, high: float, size: int = 1) -> UncertainParameter:
        names = [f"{name}_{i}" for i in range(size)] if size > 1 else [name]
        par = UncertainParameter(name, "real", size, (low + high) / 2, (high - low) / 2,
                                 tuple(f"w_{n}" for n in names), tuple(f"z_{n}" for n in names))
        params.append(par)
        return par

    systems = []
    if box is None:
        k, rho, ratio_h, T = (point.effectiveness_scale, 1 / point.tau_m_ratio, point.gyro_filter_omega_n_ratio,
                              point.command_delay_s)
    else:
        k, rho, ratio_h, T = 1.0, 1.0, 1.0, 0.0
    # the true actuator, x' = rho (u - x) / tau_m with rho = 1 / tau_m_ratio
    if box is not None and "tau_m_ratio" in box:
        lo, hi = box["tau_m_ratio"]
        p = real("tau_m_ratio", 1 / hi, 1 / lo)
        rho = p.center
        systems.append(ct.ss([[-rho / tau_m_s]], [[rho / tau_m_s, p.half_width]], [[1.0], [-1 / tau_m_s]],
                             [[0.0, 0.0], [1 / tau_m_s, 0.0]], inputs=["u_del", *p.inputs],
                             outputs=["a_true", *p.outputs], name="actuator_true"))
    else:
        systems.append(blocks.actuator(tau_m_s / rho, "u_del", "a_true", "actuator_true"))
    # the command delay between the law and the vehicle
    if box is not None and "command_delay_s" in box:
        par = UncertainParameter("command_delay_s", "complex", 1, 0.0, box["command_delay_s"][1],
                                 ("w_command_delay_s",), ("z_command_delay_s",))
        params.append(par)
        systems.append(ct.summing_junction(inputs=["u_cmd", "w_command_delay_s"], output="u_del", name="delay"))
        systems.append(blocks.gain(1.0, "u_cmd", "z_command_delay_s", "delay_out"))
    elif T > 0:
        num, den = ct.pade(T, point.pade_order)
        pade = ct.ss(ct.tf(num, den))
        systems.append(ct.ss(pade.A, pade.B, pade.C, pade.D, inputs=["u_cmd"], outputs=["u_del"], name="delay"))
    else:
        systems.append(blocks.gain(1.0, "u_cmd", "u_del", "delay"))
    # the effectiveness k on the torque
    if box is not None and "effectiveness_scale" in box:
        p = real("effectiveness_scale", *box["effectiveness_scale"])
        systems.append(ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)),
                             [[p.center, p.half_width, 1.0], [1.0, 0.0, 0.0]], inputs=["a_true", *p.inputs, "d_o"],
                             outputs=["omega_dot", *p.outputs], name="torque"))
    else:
        systems.append(ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[k, 1.0]],
                             inputs=["a_true", "d_o"], outputs=["omega_dot"], name="torque"))
    # the gyro-path filter H_g
    if box is not None and "gyro_filter_omega_n_ratio" in box:
        p = real("gyro_filter_omega_n_ratio", *box["gyro_filter_omega_n_ratio"], size=2)
        systems.append(_scaled_filter(omega_n_rad_s, zeta, ["omega_dot", *p.inputs], ["omega_dot_f", *p.outputs],
                                      "H_gyro", p.center, p.half_width))
    else:
        systems.append(_scaled_filter(omega_n_rad_s, zeta, ["omega_dot"], ["omega_dot_f"], "H_gyro", ratio_h))
    # what INDI believes: A_m, then H on its output
    systems.append(blocks.actuator(tau_m_s, "u_cmd", "a_model", "actuator_model"))
    systems.append(_scaled_filter(omega_n_rad_s, zeta, ["a_model"], ["a_model_f"], "H_act"))
    systems.append(ct.summing_junction(inputs=["a_model_f", "nu", "d_i", "-omega_dot_f"], output="u_cmd",
                                       name="indi_law"))
    w = [s for p in params for s in p.inputs]
    z = [s for p in params for s in p.outputs]
    return blocks.connect(systems, inputs=["nu", "d_i", "d_o", *w], outputs=["omega_dot", *z],
                          name="indi_rot_mismatch"), tuple(params)


def _attitude_plant(config: DesignConfig, point: Mismatch | None, box) -> tuple[ct.StateSpace, tuple]:
    """nu, d_i, d_o (+ LFT channels) -> angle, rate of an attitude design."""
    plant = config.plant
    rot, params = _rotational(plant.tau_m_s, plant.filter.omega_n_rad_s, plant.filter.zeta, point, box)
    w = [s for p in params for s in p.inputs]
    z = [s for p in params for s in p.outputs]
    rate = blocks.integrator("omega_dot", "rate", "int_rate")
    angle = blocks.integrator("rate", "angle", "int_angle")
    return blocks.connect([rot, rate, angle], inputs=["nu", "d_i", "d_o", *w], outputs=["angle", "rate", *z],
                          name="G"), params


def _position_plant(config: DesignConfig, inner: InnerLoop, point: Mismatch | None, box) -> tuple[ct.StateSpace, tuple]:
    """nu, d_i, d_o (+ LFT channels) -> x, v_x of a position design, the mismatch inside its attitude loop."""
    if inner.K is None or inner.attitude_config is None:
        raise InputError("the inner loop carries no attitude controller and config: build it with "
                         "indihinf.synth.inner.resolve_inner_loop")
    G_att, params = _attitude_plant(inner.attitude_config, point, box)
    w = [s for p in params for s in p.inputs]
    z = [s for p in params for s in p.outputs]
    err = ct.summing_junction(inputs=["theta_c", "-angle"], output="e", name="error")
    closed = blocks.connect([G_att, err, inner.K.to_ss()], inputs=["theta_c", *w], outputs=["angle", *z],
                            ignore_inputs=["d_i", "d_o"], name="attitude_loop")
    closed = ct.ss(closed.A, closed.B, closed.C, closed.D, inputs=["theta_c", *w], outputs=["theta", *z],
                   name="T_theta")
    plant = config.plant
    accel = blocks.indi_translational_loop(closed, plant.filter.omega_n_rad_s, plant.filter.zeta, plant.gravity_m_s2,
                                           passthrough=(tuple(w), tuple(z)))
    rate = blocks.integrator("a", "rate", "int_rate")
    angle = blocks.integrator("rate", "angle", "int_angle")
    return blocks.connect([accel, rate, angle], inputs=["nu", "d_i", "d_o", *w], outputs=["angle", "rate", *z],
                          name="G"), params


def _plant(config: DesignConfig, inner: InnerLoop | None, point: Mismatch | None, box):
    if config.loop == "position":
        if inner is None:
            raise InputError("a position loop holds the closed attitude loop: pass inner= (build it with "
                             "indihinf.synth.inner.resolve_inner_loop)")
        return _position_plant(config, inner, point, box)
    return _attitude_plant(config, point, box)


def mismatch_loop_model(config: DesignConfig, point: Mismatch, inner: InnerLoop | None = None) -> LoopModel:
    """The loop of ``config`` with the vehicle at ``point``, with the signals of ``build_loop_model``.

    Parameters
    ----------
    config : DesignConfig
        An attitude or position design config.
    point : Mismatch
        The vehicle relative to the model.
    inner : InnerLoop, optional
        For a position design, its attitude loop (``indihinf.synth.inner.resolve_inner_loop``); the mismatch
        is applied inside it.

    Returns
    -------
    LoopModel
        ``design`` and ``analysis`` both carry the mismatched INDI loop with its filters (the nominal design model
        drops the filters only because they cancel there).

    Examples
    --------
    >>> from indihinf.config import load_design_config
    >>> model = mismatch_loop_model(load_design_config("configs/attitude.yaml"), Mismatch(tau_m_ratio=2.0))
    >>> model.loop
    'attitude'
    """
    G, _ = _plant(config, inner, point, None)
    return assemble_loop_model(config, G, G, inner.controller if inner is not None else None)


@dataclass(frozen=True)
class UncertainPlant:
    """The LFT of a loop's plant over a box: ``G`` maps nu, d_i, d_o and every parameter's ``inputs`` to angle,
    rate and every parameter's ``outputs``; closing w = delta z with |delta| <= 1 gives the whole box."""

    G: ct.StateSpace
    parameters: tuple[UncertainParameter, ...]

    @property
    def w(self) -> list[str]:
        return [s for p in self.parameters for s in p.inputs]

    @property
    def z(self) -> list[str]:
        return [s for p in self.parameters for s in p.outputs]

    def closed_loop(self, controller: Controller) -> ct.StateSpace:
        """M(s): the LFT channels w -> z with ``controller`` in the loop (no reference, disturbance or noise)."""
        err = ct.summing_junction(inputs=["-angle"], output="e", name="error")
        return blocks.connect([self.G, err, controller.to_ss()], inputs=self.w, outputs=self.z,
                              ignore_inputs=["d_i", "d_o"], name="M")


def uncertain_plant(config: DesignConfig, box: dict[str, tuple[float, float]],
                    inner: InnerLoop | None = None) -> UncertainPlant:
    """The LFT of the plant of ``config`` over ``box`` (parameter name -> (min, max), names of ``PARAMETERS``).

    Returns
    -------
    UncertainPlant
        At delta = 0 the real parameters sit at the middle of their ranges and the delay is zero.
    """
    unknown = set(box) - set(PARAMETERS)
    if unknown:
        raise InputError(f"uncertainty.{sorted(unknown)[0]}: the linear INDI loop has no such parameter "
                         f"(it has {', '.join(PARAMETERS)})")
    G, params = _plant(config, inner, None, box)
    return UncertainPlant(G=G, parameters=params)


def center_point(box: dict[str, tuple[float, float]], pade_order: int = 3) -> Mismatch:
    """The parameter point at delta = 0 of ``uncertain_plant(config, box)``: the middle of each real range (in
    1 / tau_m_ratio for the actuator), no delay."""
    values = {}
    if "effectiveness_scale" in box:
        values["effectiveness_scale"] = sum(box["effectiveness_scale"]) / 2
    if "tau_m_ratio" in box:
        lo, hi = box["tau_m_ratio"]
        values["tau_m_ratio"] = 1 / ((1 / lo + 1 / hi) / 2)
    if "gyro_filter_omega_n_ratio" in box:
        values["gyro_filter_omega_n_ratio"] = sum(box["gyro_filter_omega_n_ratio"]) / 2
    return Mismatch(**values, pade_order=pade_order)

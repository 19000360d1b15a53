"""Linear loop models built from a design configuration: the design plant of Figs. 2, 5 and 8, and the
analysis plant that also carries the output disturbance INDI rejects.

Signal conventions (docs/conventions.md, section 1: the reading that reproduces the paper's statements):

* exogenous inputs w = [r, d, n]: reference r; input disturbance d added to nu through Md
  (so that ||Wd S_di|| = ||Md We S_di||); output noise n added to the measured output, y = angle + n;
* controller inputs [e = r - y, rate] (the paper's y_bar = [(r - y), y_dot]); controller output nu;
* performance outputs z1 = We e, z2 = KS channel (nu / Wu for a bound, Wu nu for a weight),
  z3 = S_n channel (Wn y for a weight, y / Wn for a bound).

For the attitude loop "angle" is phi and "rate" is p; for the position loop they are x and v_x.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from indihinf.config.models import DesignConfig, ScalarTemplate
from indihinf.errors import InputError
from indihinf.lti import blocks
from indihinf.lti.plant import GeneralizedPlant
from indihinf.lti.controller import Controller

W = ("r", "d", "n")
U = ("nu",)
Z = ("z1", "z2", "z3")
Y = ("e", "rate")
# analysis inputs: unweighted disturbances, and nu so that the loop can be broken at the plant input
ANALYSIS_INPUTS = ("r", "d_i", "d_o", "n", "nu")
ANALYSIS_OUTPUTS = ("e", "rate", "y", "angle")


@dataclass(frozen=True)
class InnerLoop:
    """The closed attitude loop a position design holds (Fig. 8).

    Parameters
    ----------
    controller : str
        The attitude controller's name (``pd``, ``reduced``, ``full``, ...).
    closed_loop : control.StateSpace
        theta_c -> theta of the nominal attitude loop with that controller (see ``attitude_closed_loop``).
    K, attitude_config : Controller and DesignConfig, optional
        The attitude controller and design it was closed from (``indihinf.lti.mismatch`` rebuilds the loop with
        the vehicle off its model).
    """

    controller: str
    closed_loop: ct.StateSpace
    K: Controller | None = None
    attitude_config: DesignConfig | None = None


@dataclass(frozen=True)
class LoopModel:
    """The linear models of one loop: ``design`` for synthesis, ``analysis`` for sensitivities."""

    loop: str
    design: GeneralizedPlant
    analysis: ct.StateSpace
    inner_controller: str | None = None

    @property
    def design_plant_order(self) -> int:
        """Order of G(s), the plant without the weighting templates (paper: 3 attitude, 9/11 position)."""
        return self.design.nx - 1  # W_e is the only dynamic template


def _scalar_gain(template: ScalarTemplate, inputs: str, outputs: str, name: str) -> ct.StateSpace:
    k = template.value if template.reading == "weight" else 1.0 / template.value
    return blocks.gain(k, inputs, outputs, name)


def _open_loop(config: DesignConfig, with_filters: bool, attitude: ct.StateSpace | None = None) -> ct.StateSpace:
    """Plant nu, d_i, d_o -> angle, rate, with the INDI loop inside (``attitude``: the closed attitude loop
    of a position design)."""
    plant = config.plant
    if config.loop == "attitude":
        accel = blocks.indi_rotational_loop(plant.tau_m_s, plant.filter.omega_n_rad_s, plant.filter.zeta,
                                            with_filters=with_filters)
        label = "omega_dot"
    else:
        accel = blocks.indi_translational_loop(attitude, plant.filter.omega_n_rad_s, plant.filter.zeta,
                                               plant.gravity_m_s2)
        label = "a"
    rate = blocks.integrator(label, "rate", "int_rate")
    angle = blocks.integrator("rate", "angle", "int_angle")
    return blocks.connect([accel, rate, angle], inputs=["nu", "d_i", "d_o"], outputs=["angle", "rate"], name="G")


def build_loop_model(config: DesignConfig, inner: InnerLoop | None = None) -> LoopModel:
    """Design and analysis plants of the loop ``config`` describes.

    Parameters
    ----------
    config : DesignConfig
        A validated design config (plant, filter, templates; the controllers are not read).
    inner : InnerLoop, optional
        The closed attitude loop inside a position design; required for ``loop: position``, refused otherwise.
        ``indihinf.synth.inner.resolve_inner_loop`` builds it from the config's ``plant.inner_loop``.

    Returns
    -------
    LoopModel
        ``design`` (the generalized plant of Fig. 2/8 with the templates) and ``analysis`` (r, d_i, d_o, n, nu ->
        e, rate, y, angle, without weights).

    Examples
    --------
    >>> from indihinf.config import load_design_config
    >>> model = build_loop_model(load_design_config("configs/attitude.yaml"))
    >>> model.design_plant_order, model.design.nx
    (3, 4)
    """
    if config.loop == "position" and inner is None:
        raise InputError("a position loop holds the closed attitude loop: pass inner= (build it with "
                         "indihinf.synth.inner.resolve_inner_loop)")
    if config.loop == "attitude" and inner is not None:
        raise InputError("an attitude loop has no inner loop: inner= is for position designs")
    attitude = inner.closed_loop if inner is not None else None
    design_G = _open_loop(config, with_filters=config.loop == "position", attitude=attitude)
    analysis_G = _open_loop(config, with_filters=True, attitude=attitude)
    return assemble_loop_model(config, design_G, analysis_G, inner.controller if inner is not None else None)


def assemble_loop_model(config: DesignConfig, design_G: ct.StateSpace, analysis_G: ct.StateSpace,
                        inner_controller: str | None = None) -> LoopModel:
    """The LoopModel of two plants G (inputs nu, d_i, d_o; outputs angle, rate) with the config's templates.

    ``build_loop_model`` passes the nominal INDI loop; ``indihinf.lti.mismatch`` one with the vehicle off its model.
    """
    templates = config.templates
    meas, err, *weights = template_blocks(config)
    design_sys = blocks.connect([design_G, meas, err, *weights], inputs=list(W + U),
                                 outputs=list(Z + Y), ignore_inputs=["d_o"], name="P")
    design = GeneralizedPlant.from_statespace(design_sys, W, U, Z, Y)
    if templates.Wn_rate is not None:
        design = _with_rate_noise(design, templates.Wn_rate)

    analysis = blocks.connect([analysis_G, meas, err], inputs=list(ANALYSIS_INPUTS),
                               outputs=list(ANALYSIS_OUTPUTS), name="P_analysis")
    return LoopModel(loop=config.loop, design=design, analysis=analysis, inner_controller=inner_controller)


def template_blocks(config: DesignConfig) -> list[ct.StateSpace]:
    """The sensor (y = angle + n), the error e = r - y and the templates We, Md, Wu, Wn of Fig. 2, by signal name."""
    templates = config.templates
    we = templates.We
    return [ct.summing_junction(inputs=["angle", "n"], output="y", name="sensor"),
            ct.summing_junction(inputs=["r", "-y"], output="e", name="error"),
            blocks.tracking_weight(we.Ms, we.omega_b_rad_s, we.eps, "e", "z1"),
            blocks.gain(templates.Md, "d", "d_i", "Md"),
            _scalar_gain(templates.Wu, "nu", "z2", "Wu"),
            _scalar_gain(templates.Wn, "y", "z3", "Wn")]


def _with_rate_noise(plant: GeneralizedPlant, weight: float) -> GeneralizedPlant:
    """Add the exogenous input n_rate: a noise of size ``weight`` on the rate measurement only."""
    column = np.zeros((plant.ny, 1))
    column[plant.y.index("rate")] = weight
    return GeneralizedPlant(A=plant.A, B1=np.hstack([plant.B1, np.zeros((plant.nx, 1))]), B2=plant.B2,
                            C1=plant.C1, C2=plant.C2, D11=np.hstack([plant.D11, np.zeros((plant.nz, 1))]),
                            D12=plant.D12, D21=np.hstack([plant.D21, column]), D22=plant.D22,
                            w=plant.w + ("n_rate",), u=plant.u, z=plant.z, y=plant.y)


def with_ks_corner(plant: GeneralizedPlant, wu: float, md: float, corner: float) -> GeneralizedPlant:
    """z2 (= nu / Wu) shaped by Wu W(s), W(s) = (s + c Wu/Md)/(s + c): the KS bound Md below the corner c,
    Wu above it (one more state, xw' = -c xw + z2)."""
    i, n = plant.z.index("z2"), plant.nx
    A = np.block([[plant.A, np.zeros((n, 1))], [plant.C1[[i]], -corner * np.ones((1, 1))]])
    C1 = np.hstack([plant.C1, np.zeros((plant.nz, 1))])
    C1[i, n] = corner * wu / md - corner
    return GeneralizedPlant(A=A, B1=np.vstack([plant.B1, plant.D11[[i]]]), B2=np.vstack([plant.B2, plant.D12[[i]]]),
                            C1=C1, C2=np.hstack([plant.C2, np.zeros((plant.ny, 1))]), D11=plant.D11,
                            D12=plant.D12, D21=plant.D21, D22=plant.D22, w=plant.w, u=plant.u, z=plant.z, y=plant.y)


def full_order_plant(config: DesignConfig, model: LoopModel) -> GeneralizedPlant:
    """The plant the full-order controller is synthesized on: the design plant, with ``KS_corner_rad_s``."""
    t = config.templates
    if t.KS_corner_rad_s is None:
        return model.design
    return with_ks_corner(model.design, t.Wu.value, t.Md, t.KS_corner_rad_s)


def close_loop(analysis: ct.StateSpace, controller: Controller) -> ct.StateSpace:
    """Closed loop r, d_i, d_o, n -> e, nu, y, angle, rate of the analysis plant with ``controller``."""
    K = controller.to_ss()
    return blocks.connect_exact([analysis, K], inputs=["r", "d_i", "d_o", "n"],
                                 outputs=["e", "nu", "y", "angle", "rate"], name="closed_loop")


def attitude_closed_loop(config: DesignConfig, controller: Controller) -> ct.StateSpace:
    """theta_c -> theta of the nominal attitude loop (design model, no noise), the inner loop of Fig. 8."""
    G = _open_loop(config, with_filters=False)
    err = ct.summing_junction(inputs=["r", "-angle"], output="e", name="error")
    cl = blocks.connect([G, err, controller.to_ss()], inputs=["r"], outputs=["angle"],
                         ignore_inputs=["d_i", "d_o"], name="attitude_loop")
    return ct.ss(cl.A, cl.B, cl.C, cl.D, inputs=["theta_c"], outputs=["theta"], name="T_theta")


def frequency_response(sys: ct.StateSpace, output: str, input: str, omega: np.ndarray) -> np.ndarray:
    """Magnitude of one channel of ``sys`` picked by signal names."""
    i, j = list(sys.output_labels).index(output), list(sys.input_labels).index(input)
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    b, c = B[:, [j]], C[[i], :]
    n = A.shape[0]
    out = np.empty(omega.size)
    for k, w in enumerate(omega):
        out[k] = abs((c @ np.linalg.solve(1j * w * np.eye(n) - A, b))[0, 0] + D[i, j]) if n else abs(D[i, j])
    return out

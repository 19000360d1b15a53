"""Linear building blocks of the INDI loops, each a python-control system with named signals.

Blocks are connected by signal name (``control.interconnect``), never by index. Units: angles in rad,
rates in rad/s, accelerations in rad/s^2 or m/s^2, times in s.

The two INDI-linearized loops follow the paper (Hachem et al., "Improving INDI robustness using robust
control in aerial robotics"):

* rotational (Sec. IV-A): with the INDI law (14) the virtual input nu reaches the angular acceleration
  through the actuator A(s) alone; a disturbance d_i added to nu is not seen by INDI, one added to the
  angular acceleration (d_o, a torque / inertia) is estimated from the filtered measurements and rejected
  through 1 - A(s) H(s);
* translational (Sec. IV-B, eq. 21, Fig. 8): around hover a_x = -g theta; the guidance INDI law (18)
  commands theta_c = theta_f - (nu - a_f)/g to the closed attitude loop, with the same H(s) on theta
  and on the acceleration, so that nu reaches a_x through the closed attitude loop T_theta(s) and a force
  disturbance d_o is rejected through 1 - T_theta(s) H(s).
"""

from __future__ import annotations

import contextlib
import contextvars

import control as ct
import numpy as np
import scipy.linalg as sla
from control.statesp import LinearICSystem

from indihinf.errors import InputError


_EXACT = contextvars.ContextVar("exact_interconnections", default=False)


@contextlib.contextmanager
def exact_interconnections():
    """Within it, every ``connect`` is ``connect_exact`` (for a loop built at many points of a box, where
    python-control's numerical linearization is most of the time; the designs keep ``connect`` itself, whose
    floats they were tuned on)."""
    token = _EXACT.set(True)
    try:
        yield
    finally:
        _EXACT.reset(token)


def connect(systems, inputs, outputs, name, **kwargs) -> ct.StateSpace:
    """Interconnect ``systems`` by signal name; the result keeps the external signal names."""
    if _EXACT.get():
        return connect_exact(systems, inputs, outputs, name, **kwargs)
    inputs, outputs = list(inputs), list(outputs)
    return ct.interconnect(systems, inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs, name=name,
                           **kwargs)


def connect_exact(systems, inputs, outputs, name, **kwargs) -> ct.StateSpace:
    """``connect`` with the interconnection's matrices formed algebraically rather than by python-control's
    numerical linearization (which evaluates the interconnected system once per state and input, a few hundred
    Python-level passes through every block for a loop with a controller); the signals, names and checks are
    ``control.interconnect``'s, the matrices the same to rounding.

    With the blocks stacked (x' = A x + B u_s, y_s = C x + D u_s), the interconnection's maps give
    u_s = Mc y_s + Mi u and y = Mo [y_s; u_s]; y_s = E (C x + D Mi u) with E = (I - D Mc)^-1 = sum_k (D Mc)^k, a
    finite sum since the interconnection has no algebraic loop (python-control's condition: the series ends
    within as many terms as there are blocks, else it raises)."""
    systems = list(systems)
    inputs, outputs = list(inputs), list(outputs)
    if not systems or not all(isinstance(s, ct.StateSpace) and s.dt in (0, None) for s in systems):
        return ct.interconnect(systems, inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs, name=name,
                               **kwargs)
    shells = [ct.nlsys(_unused, _unused, inputs=s.input_labels, outputs=s.output_labels, states=s.state_labels,
                       name=s.name) for s in systems]
    ic = ct.interconnect(shells, inplist=inputs, outlist=outputs, inputs=inputs, outputs=outputs, name=name,
                         **kwargs)
    ic.syslist = systems     # the blocks themselves, as control.interconnect keeps them
    A, B, C, D = (sla.block_diag(*(np.asarray(getattr(s, m), float) for s in systems)) for m in "ABCD")
    A = A.reshape(sum(s.nstates for s in systems), -1)
    nu, ny = sum(s.ninputs for s in systems), sum(s.noutputs for s in systems)
    B, C, D = B.reshape(-1, nu), C.reshape(ny, -1), D.reshape(ny, nu)
    Mc, Mi, Mo = ic.connect_map, ic.input_map, ic.output_map
    N = D @ Mc
    E, term = np.eye(ny), np.eye(ny)
    for _ in range(len(systems) + 1):
        term = term @ N
        if not term.any():
            break
        E = E + term
    else:
        raise RuntimeError("algebraic loop detected")
    Yx, Yu = E @ C, E @ D @ Mi
    Ux, Uu = Mc @ Yx, Mc @ Yu + Mi
    ss = ct.ss(A + B @ Ux, B @ Uu, Mo @ np.vstack([Yx, Ux]), Mo @ np.vstack([Yu, Uu]))
    return LinearICSystem(ic, ss)


def _unused(t, x, u, params):
    raise AssertionError("connect_exact's stand-in blocks are never evaluated")


def _check_positive(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"{name} must be a positive number, got {value}")


def actuator(tau_m_s: float, inputs: str, outputs: str, name: str = "actuator") -> ct.StateSpace:
    """A(s) = 1 / (tau_m s + 1), eq. (15)."""
    _check_positive("tau_m_s", tau_m_s)
    return ct.ss([[-1 / tau_m_s]], [[1 / tau_m_s]], [[1.0]], [[0.0]], inputs=inputs, outputs=outputs, name=name)


def second_order_filter(omega_n_rad_s: float, zeta: float, inputs: str, outputs: str, name: str) -> ct.StateSpace:
    """H(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2), eq. (15); states (y, y_dot)."""
    _check_positive("omega_n_rad_s", omega_n_rad_s)
    _check_positive("zeta", zeta)
    wn = omega_n_rad_s
    return ct.ss(
        [[0.0, 1.0], [-wn * wn, -2 * zeta * wn]], [[0.0], [wn * wn]], [[1.0, 0.0]], [[0.0]],
        inputs=inputs, outputs=outputs, name=name,
    )


def integrator(inputs: str, outputs: str, name: str) -> ct.StateSpace:
    return ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], inputs=inputs, outputs=outputs, name=name)


def gain(k: float, inputs: str, outputs: str, name: str) -> ct.StateSpace:
    return ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]], inputs=inputs, outputs=outputs,
                 name=name)


def tracking_weight(Ms: float, omega_b_rad_s: float, eps: float, inputs: str, outputs: str,
                    name: str = "We") -> ct.StateSpace:
    """W_e(s) = (s/Ms + wb) / (s + wb eps), Sec. II-B item 1 (Tables I-III)."""
    wb = omega_b_rad_s
    pole = -wb * eps
    # (s/Ms + wb)/(s + wb eps) = 1/Ms + (wb - wb eps / Ms) / (s + wb eps)
    return ct.ss([[pole]], [[1.0]], [[wb - wb * eps / Ms]], [[1 / Ms]], inputs=inputs, outputs=outputs, name=name)


def indi_rotational_loop(tau_m_s: float, omega_n_rad_s: float, zeta: float, *, with_filters: bool,
                         prefix: str = "") -> ct.StateSpace:
    """INDI-linearized rotational loop: inputs (nu, d_i, d_o) -> angular acceleration ``omega_dot``.

    With ``with_filters`` the law u = a_f + (nu + d_i) - omega_dot_f is written out with H(s) on the
    actuator state and on the measured acceleration, which gives
    omega_dot = A (nu + d_i) + (1 - A H) d_o. Without it only the nominal A(s) is kept (the design
    model of Fig. 5, order 1): the two filtered signals cancel for d_o = 0.
    """
    p = prefix
    if not with_filters:
        act = actuator(tau_m_s, inputs=f"{p}u_cmd", outputs=f"{p}a_act", name=f"{p}actuator")
        law = ct.summing_junction(inputs=[f"{p}nu", f"{p}d_i"], output=f"{p}u_cmd", name=f"{p}indi_law")
        out = ct.summing_junction(inputs=[f"{p}a_act", f"{p}d_o"], output=f"{p}omega_dot", name=f"{p}torque")
        return connect([act, law, out], inputs=[f"{p}nu", f"{p}d_i", f"{p}d_o"],
                               outputs=[f"{p}omega_dot"], name=f"{p}indi_rot")
    act = actuator(tau_m_s, inputs=f"{p}u_cmd", outputs=f"{p}a_act", name=f"{p}actuator")
    out = ct.summing_junction(inputs=[f"{p}a_act", f"{p}d_o"], output=f"{p}omega_dot", name=f"{p}torque")
    h_act = second_order_filter(omega_n_rad_s, zeta, f"{p}a_act", f"{p}a_act_f", f"{p}H_act")
    h_meas = second_order_filter(omega_n_rad_s, zeta, f"{p}omega_dot", f"{p}omega_dot_f", f"{p}H_gyro")
    law = ct.summing_junction(inputs=[f"{p}a_act_f", f"{p}nu", f"{p}d_i", f"-{p}omega_dot_f"],
                              output=f"{p}u_cmd", name=f"{p}indi_law")
    return connect([act, out, h_act, h_meas, law], inputs=[f"{p}nu", f"{p}d_i", f"{p}d_o"],
                           outputs=[f"{p}omega_dot"], name=f"{p}indi_rot")


def indi_translational_loop(attitude_loop: ct.StateSpace, omega_n_rad_s: float, zeta: float,
                            gravity_m_s2: float, passthrough: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())
                            ) -> ct.StateSpace:
    """INDI-linearized x-axis translational loop around hover: inputs (nu, d_i, d_o) -> ``a`` (m/s^2).

    ``attitude_loop`` is the closed attitude loop theta_c -> theta (inputs ``theta_c``, outputs
    ``theta``). Eq. (21): a_x = -g theta + d_o; eq. (18) linearized: theta_c = theta_f - (nu + d_i - a_f)/g.
    The two H(s) filters stay in the model (the paper's order-11 plant) even though they cancel for d_o = 0.
    ``passthrough``: further (inputs, outputs) of ``attitude_loop`` kept as external signals (the uncertainty
    channels of an LFT).
    """
    g = gravity_m_s2
    thrust_tilt = ct.summing_junction(inputs=["a_tilt", "d_o"], output="a", name="force")
    tilt = gain(-g, "theta", "a_tilt", "tilt")
    h_att = second_order_filter(omega_n_rad_s, zeta, "theta", "theta_f", "H_att")
    h_acc = second_order_filter(omega_n_rad_s, zeta, "a", "a_f", "H_acc")
    # theta_c = theta_f - (nu + d_i)/g + a_f/g
    law = ct.ss(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((1, 0)), [[1.0, -1 / g, -1 / g, 1 / g]],
                inputs=["theta_f", "nu", "d_i", "a_f"], outputs=["theta_c"], name="guidance_indi")
    return connect([attitude_loop, thrust_tilt, tilt, h_att, h_acc, law], inputs=["nu", "d_i", "d_o", *passthrough[0]],
                   outputs=["a", *passthrough[1]], name="indi_trans")

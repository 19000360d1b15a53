"""Loop models and PD baselines against the numbers measured in docs/conventions.md, section 1
(python-control 0.10.2 + slycot on this project's machines) and the paper's stated model orders."""

import numpy as np
import pytest
from conftest import CONFIGS

from indihinf.config import load_design_config
from indihinf.lti.analysis import analyse
from indihinf.lti.blocks import indi_rotational_loop
from indihinf.synth.inner import loop_model
from indihinf.lti.loops import frequency_response
from indihinf.lti.controller import cascaded_pd


def _pd_analysis(name):
    path = CONFIGS / name
    cfg = load_design_config(path)
    model = loop_model(cfg, path)
    return model, analyse(model, cascaded_pd(cfg.controllers.pd.K_angle, cfg.controllers.pd.K_rate))


def test_attitude_pd_goals_match_reference():
    model, a = _pd_analysis("attitude.yaml")
    # docs/conventions.md: ||We S|| = 1.057, peak |KS| = 464 (so ||KS||/Wu = 0.580), ||Wn S_n|| = 0.143 (+/- 1 %)
    assert a.goals["We_S"].value == pytest.approx(1.057, rel=1e-2)
    assert a.goals["KS"].value * 800 == pytest.approx(464, rel=1e-2)
    assert a.goals["S_n"].value == pytest.approx(0.143, rel=1e-2)
    # no integral action: ||Wd S_di|| = Md We(0) |S_di(0)| = 400 * 1e4 / (K_mu K_Omega) = 13351
    assert a.goals["Wd_S_di"].value == pytest.approx(4e6 / (10.7 * 28), rel=1e-3)
    # closed-loop poles -17.4 +/- 23.3j, -19.1 (docs/conventions.md) plus the weight's pole
    poles = sorted(a.poles, key=lambda p: p.real)
    assert min(abs(p - complex(-17.4, 23.3)) for p in poles) < 0.1
    assert min(abs(p + 19.1) for p in poles) < 0.1


def test_position_pd_goals_and_plant_order():
    model, a = _pd_analysis("position.yaml")
    # paper Sec. IV-B: G(s) of order 9 with the PD attitude loop (11 with a 2nd-order one)
    assert model.design_plant_order == 9
    # docs/conventions.md: ||We S|| = 1.0025 (Table II We), peak |KS| = 1.212 (so Wu = 1.2 is the PD's own peak)
    assert a.goals["We_S"].value == pytest.approx(1.0025, rel=1e-3)
    assert a.goals["KS"].value * 1.2 == pytest.approx(1.212, rel=1e-2)


def test_indi_rotational_loop_rejects_output_disturbance_through_1_minus_AH():
    tau, wn, zeta = 1 / 53.94, 50.0, 0.55
    loop = indi_rotational_loop(tau, wn, zeta, with_filters=True)
    w = np.logspace(-2, 3, 50)
    s = 1j * w
    A = 1 / (tau * s + 1)
    H = wn**2 / (s**2 + 2 * zeta * wn * s + wn**2)
    np.testing.assert_allclose(frequency_response(loop, "omega_dot", "nu", w), np.abs(A), rtol=1e-9)
    np.testing.assert_allclose(frequency_response(loop, "omega_dot", "d_i", w), np.abs(A), rtol=1e-9)
    np.testing.assert_allclose(frequency_response(loop, "omega_dot", "d_o", w), np.abs(1 - A * H), rtol=1e-9)


def test_experimental_pd_poles_match_paper():
    # Sec. V-A: PD 5.2/13.3 places the inner-loop poles at -8.85 and -8.4 +/- 11.2j rad/s. The paper's
    # gains are rounded to two digits: with them exactly the poles are -9.42, -8.11 +/- 11.06j, so the
    # tolerance is 0.8 rad/s; their sum is -1/tau_m = -25.65 exactly (trace of the loop).
    _, a = _pd_analysis("experimental/attitude.yaml")
    loop_poles = [p for p in a.poles if abs(p) > 1.0]  # drop the template's pole at -6.3e-4
    for target in (-8.85, complex(-8.4, 11.2)):
        assert min(abs(p - target) for p in loop_poles) < 0.8
    assert sum(loop_poles).real == pytest.approx(-25.65, rel=1e-9)

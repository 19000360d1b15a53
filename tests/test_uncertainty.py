"""The uncertainty section of design and scenario configs, and the linear INDI loop with the vehicle off its model."""

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from indihinf.config import load_design_config, load_scenario_config
from indihinf.config.uncertainty import design_loop_box
from indihinf.errors import InputError
from indihinf.lti.analysis import input_margins
from indihinf.lti.controller import Controller
from indihinf.lti.loops import build_loop_model, close_loop, frequency_response
from indihinf.lti.mismatch import Mismatch, center_point, mismatch_loop_model, uncertain_plant

from conftest import CONFIGS, DATA

# k and the time constant alone (attitude.yaml's box also has a command delay, merged in unless set to null)
BOX = {"effectiveness_scale": {"roll": [0.7, 1.3]}, "tau_m_ratio": [1.0, 2.0], "command_delay_s": None}


def controllers() -> dict[str, Controller]:
    doc = json.loads((DATA / "attitude_controllers.json").read_text())
    return {name: Controller.from_dict(d) for name, d in doc["controllers"].items()}


def test_a_box_resolves_to_the_loop_parameters():
    config = load_design_config(CONFIGS / "attitude.yaml", {"uncertainty": BOX})
    box = design_loop_box(config.uncertainty)
    assert box.names == ("effectiveness_scale", "tau_m_ratio")
    assert (box["tau_m_ratio"].low, box["tau_m_ratio"].high, box["tau_m_ratio"].nominal) == (1.0, 2.0, 1.0)
    assert len(box.vertices()) == 4
    # scaling about the nominal point: the tau range grows from its nominal end
    assert box.scaled(0.5)["tau_m_ratio"].high == 1.5
    assert box.scaled(0.5)["effectiveness_scale"].low == pytest.approx(0.85)


@pytest.mark.parametrize("section, key", [
    ({"tau_m_ratio": [2.0, 1.0]}, "uncertainty.tau_m_ratio"),
    ({"tau_m_ratio": {"min": 1.5, "max": 1.5}}, "uncertainty.tau_m_ratio"),
    ({"command_delay_s": [-0.01, 0.01]}, "uncertainty.command_delay_s"),
    ({"mass_scale": [0.9, 1.1]}, "uncertainty.mass_scale"),
    ({"effectiveness_scale": {"yaw": [0.9, 1.1]}}, "uncertainty.effectiveness_scale.yaw"),
    ({"tau_m_ratio": [1.0, 2.0], "interval_factor": 2.0}, "interval_factor"),
])
def test_bad_ranges_and_foreign_parameters_name_the_key(section, key):
    with pytest.raises(InputError) as err:
        load_design_config(CONFIGS / "attitude.yaml", {"uncertainty": section})
    assert key in str(err.value) and "\n" not in str(err.value)


@given(st.floats(-10, 10, allow_nan=False), st.floats(-10, 10, allow_nan=False))
def test_a_range_is_accepted_exactly_when_min_is_below_max(a, b):
    from pydantic import ValidationError

    from indihinf.config.uncertainty import Range

    if a < b:
        r = Range.model_validate([a, b])
        assert (r.min, r.max, r.distribution) == (a, b, "uniform")
    else:
        with pytest.raises(ValidationError, match="inverted|empty"):
            Range.model_validate({"min": a, "max": b})


def test_flights_take_mass_and_inertia(tmp_path):
    config = load_scenario_config(CONFIGS / "scenarios" / "attitude-input-disturbance.yaml",
                                  {"uncertainty": {"mass_scale": [0.9, 1.1], "inertia_scale": [0.8, 1.2]}})
    assert config.uncertainty.inertia_scale.max == 1.2


def test_ranges_from_an_identified_file(tmp_path):
    ident = tmp_path / "identified.yaml"
    ident.write_text("format_version: 1\nkind: identified\ntau_m_s: 0.02\ntau_m_interval_s: [0.019, 0.022]\n"
                     "delay_s: 0.0\ndelay_interval_s: null\n"
                     "G12: [[-2, 2, 2, -2], [1, 1, -1, -1], [0.3, -0.3, 0.3, -0.3], [-1, -1, -1, -1]]\n"
                     "G12_interval: {lower: [[-2.2, 1.9, 1.9, -2.1], [0.9, 0.9, -1.1, -1.1], [0.2, -0.4, 0.2, -0.4],"
                     " [-1.1, -1.1, -1.1, -1.1]], upper: [[-1.8, 2.1, 2.1, -1.9], [1.1, 1.1, -0.9, -0.9],"
                     " [0.4, -0.2, 0.4, -0.2], [-0.9, -0.9, -0.9, -0.9]]}\n")
    config = tmp_path / "design.yaml"
    shipped = (CONFIGS / "attitude.yaml").read_text()
    config.write_text(shipped[:shipped.index("\nuncertainty:")]  # the shipped box, replaced by the identified one
                      + "\nuncertainty: {from_identified: identified.yaml, interval_factor: 2.0}\n")
    design = load_design_config(config)
    box = design_loop_box(design.uncertainty, config, model_tau_m_s=0.02)
    # roll row: entries within -10 % .. +10 % of the estimate, doubled: [0.8, 1.2]; pitch the same
    assert box["effectiveness_scale"].low == pytest.approx(0.8)
    assert box["effectiveness_scale"].high == pytest.approx(1.2)
    # tau: [0.019, 0.022] about 0.02 doubled: [0.018, 0.024] / 0.02
    assert box["tau_m_ratio"].low == pytest.approx(0.9)
    assert box["tau_m_ratio"].high == pytest.approx(1.2)


def test_nominal_mismatch_loop_is_the_design_loop():
    config = load_design_config(CONFIGS / "attitude.yaml")
    nominal, same = build_loop_model(config), mismatch_loop_model(config, Mismatch())
    omega = np.logspace(-2, 3, 60)
    for K in controllers().values():
        a, b = close_loop(nominal.analysis, K), close_loop(same.analysis, K)
        for out, inp in (("e", "d_i"), ("e", "d_o"), ("nu", "r")):
            ref = frequency_response(a, out, inp, omega)
            np.testing.assert_allclose(frequency_response(b, out, inp, omega), ref, rtol=1e-7, atol=1e-10)


def test_mismatch_transfer_is_k_At_over_one_minus_H_Am_plus_k_H_At():
    # nu -> omega_dot evaluated by hand at one frequency, against the interconnected model (x s^2)
    config = load_design_config(CONFIGS / "attitude.yaml")
    point = Mismatch(effectiveness_scale=1.2, tau_m_ratio=1.7)
    model = mismatch_loop_model(config, point)
    s = 1j * 30.0
    tau, wn, zeta = config.plant.tau_m_s, 50.0, 0.55
    Am, At, H = 1 / (tau * s + 1), 1 / (1.7 * tau * s + 1), wn ** 2 / (s * s + 2 * zeta * wn * s + wn ** 2)
    expected = 1.2 * At / (1 - H * Am + 1.2 * H * At) / s ** 2
    G = model.analysis
    i, j = list(G.output_labels).index("angle"), list(G.input_labels).index("nu")
    got = (G.C[[i]] @ np.linalg.solve(s * np.eye(G.nstates) - G.A, G.B[:, [j]]) + G.D[i, j])[0, 0]
    assert abs(got - expected) < 1e-9 * abs(expected)


def _destabilizing_tau_ratio(config, K) -> float:
    def stable(r):
        cl = close_loop(mismatch_loop_model(config, Mismatch(tau_m_ratio=r)).analysis, K)
        return np.linalg.eigvals(cl.A).real.max() < 0
    lo, hi = 1.0, 8.0
    for _ in range(25):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


@pytest.mark.slow
def test_slow_motors_destabilize_reduced_first():
    # a linear INDI-with-mismatch model and an independent 500 Hz loop found 1.68 (reduced), 2.3 (pd), 4.3 (full)
    config = load_design_config(CONFIGS / "attitude.yaml")
    ratios = {name: _destabilizing_tau_ratio(config, K) for name, K in controllers().items()}
    assert ratios["reduced"] == pytest.approx(1.68, abs=0.01)
    assert ratios["pd"] == pytest.approx(2.3, abs=0.05)
    assert ratios["full"] == pytest.approx(4.3, abs=0.05)
    # and the nominal disk margins of the same controllers (synth.json): 0.497, 0.762, 1.405
    nominal = build_loop_model(config)
    margins = {n: input_margins(nominal, K).disk_margin for n, K in controllers().items()}
    assert margins == pytest.approx({"reduced": 0.497, "pd": 0.762, "full": 1.405}, abs=5e-4)


def test_lft_closed_at_a_point_is_the_point_model():
    config = load_design_config(CONFIGS / "attitude.yaml")
    box = {"effectiveness_scale": (0.7, 1.3), "tau_m_ratio": (1.0, 2.0), "gyro_filter_omega_n_ratio": (0.5, 1.5)}
    lft = uncertain_plant(config, box)
    # k = 1.3 (delta 1), 1/tau ratio 0.8 (centre 0.75, half-width 0.25: delta 0.2), wn ratio 0.8 (centre 1,
    # half-width 0.5: delta -0.4)
    delta = {"w_effectiveness_scale": 1.0, "w_tau_m_ratio": 0.2, "w_gyro_filter_omega_n_ratio_0": -0.4,
             "w_gyro_filter_omega_n_ratio_1": -0.4}
    G = lft.G
    ins, outs = list(G.input_labels), list(G.output_labels)
    iw, iz = [ins.index(s) for s in lft.w], [outs.index(s) for s in lft.z]
    ext, meas = [ins.index("nu")], [outs.index("angle")]
    Dl = np.diag([delta[s] for s in lft.w])
    X = np.linalg.inv(np.eye(len(iw)) - Dl @ G.D[np.ix_(iz, iw)]) @ Dl
    A = G.A + G.B[:, iw] @ X @ G.C[iz]
    B = G.B[:, ext] + G.B[:, iw] @ X @ G.D[np.ix_(iz, ext)]
    C = G.C[meas] + G.D[np.ix_(meas, iw)] @ X @ G.C[iz]
    point = mismatch_loop_model(config, Mismatch(effectiveness_scale=1.3, tau_m_ratio=1.25,
                                                 gyro_filter_omega_n_ratio=0.8)).analysis
    centre = mismatch_loop_model(config, center_point(box)).analysis
    assert center_point(box).tau_m_ratio == pytest.approx(1 / 0.75)
    i, j = list(centre.output_labels).index("angle"), list(centre.input_labels).index("nu")
    ia, ja = list(G.output_labels).index("angle"), list(G.input_labels).index("nu")
    s = 20j
    at_zero = (G.C[[ia]] @ np.linalg.solve(s * np.eye(G.nstates) - G.A, G.B[:, [ja]]))[0, 0]
    ref = (centre.C[[i]] @ np.linalg.solve(s * np.eye(centre.nstates) - centre.A, centre.B[:, [j]]))[0, 0]
    assert abs(at_zero - ref) < 1e-9 * abs(ref)
    for w in (0.5, 20.0, 300.0):
        s = 1j * w
        got = (C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B))[0, 0]
        i, j = list(point.output_labels).index("angle"), list(point.input_labels).index("nu")
        ref = (point.C[[i]] @ np.linalg.solve(s * np.eye(point.nstates) - point.A, point.B[:, [j]]))[0, 0]
        assert abs(got - ref) < 1e-9 * abs(ref)


def test_position_mismatch_sits_in_the_inner_attitude_loop():
    from indihinf.lti.controller import cascaded_pd
    from indihinf.synth.inner import resolve_inner_loop

    path = CONFIGS / "position.yaml"
    config = load_design_config(path)
    inner = resolve_inner_loop(config, path)
    K = cascaded_pd(config.controllers.pd.K_angle, config.controllers.pd.K_rate)
    omega = np.logspace(-2, 2, 40)
    nominal = close_loop(build_loop_model(config, inner).analysis, K)
    same = close_loop(mismatch_loop_model(config, Mismatch(), inner).analysis, K)
    ref = frequency_response(nominal, "e", "d_i", omega)
    np.testing.assert_allclose(frequency_response(same, "e", "d_i", omega), ref, rtol=1e-7)
    # slower motors in the attitude loop: T_theta lags, which the guidance loop's |S_di| shows above ~10 rad/s
    slow = close_loop(mismatch_loop_model(config, Mismatch(tau_m_ratio=2.0), inner).analysis, K)
    changed = frequency_response(slow, "e", "d_i", omega) / ref
    assert np.abs(changed[omega < 0.1] - 1).max() < 1e-3 and np.abs(changed[omega > 10] - 1).max() > 0.1
    # the LFT of the position plant closes to the same loop at a vertex
    lft = uncertain_plant(config, {"tau_m_ratio": (1.0, 2.0)}, inner)
    assert lft.w == ["w_tau_m_ratio"] and "z_tau_m_ratio" in lft.G.output_labels

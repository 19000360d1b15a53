"""Robust analysis: mu bounds, worst cases over the box, the stability margin and its nonlinear check."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indihinf.config import load_design_config
from indihinf.config.uncertainty import design_loop_box
from indihinf.lti.controller import Controller
from indihinf.lti.loops import build_loop_model
from indihinf.robust.closedloop import UncertainClosedLoop
from indihinf.robust.margins import margins
from indihinf.robust.mu import Block, MuUpperBound, lower_bound
from indihinf.robust.stability import certified_scaling, frequency_grid, mu_sweep
from indihinf.robust.worstcase import SPECTRAL, destabilizing_point, worst_case_goals

from conftest import CONFIGS, DATA


def controllers() -> dict[str, Controller]:
    doc = json.loads((DATA / "attitude_controllers.json").read_text())
    return {name: Controller.from_dict(d) for name, d in doc["controllers"].items()}


def attitude(box: dict | None = None):
    override = {"uncertainty": box} if box is not None else None
    config = load_design_config(CONFIGS / "attitude.yaml", override)
    return config, design_loop_box(config.uncertainty)


STRUCTURE = (Block("real", 1), Block("real", 2), Block("complex", 1))


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_mu_upper_bound_is_above_the_lower_and_below_the_largest_singular_value(seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(4, 4)) + 1j * rng.normal(size=(4, 4))
    ub = MuUpperBound(STRUCTURE).bound(M)
    assert lower_bound(M, STRUCTURE) <= ub * (1 + 1e-6)
    assert ub <= np.linalg.norm(M, 2) * (1 + 1e-9)


def test_mu_of_scalar_blocks():
    # one complex scalar: mu = |m|; one real scalar: mu = |m| for real m and 0 for a non-real m
    # (1 - m delta = 0 needs delta = 1/m real); the D-G bound reaches both
    assert MuUpperBound((Block("complex", 1),)).bound(np.array([[2 + 1j]])) == pytest.approx(math.sqrt(5), rel=1e-3)
    assert MuUpperBound((Block("real", 1),)).bound(np.array([[-3.0 + 0j]])) == pytest.approx(3.0, rel=1e-3)
    assert MuUpperBound((Block("real", 1),)).bound(np.array([[1.0 + 1.0j]])) < 0.01


def test_mu_of_a_repeated_complex_scalar_is_the_spectral_radius_for_a_normal_matrix():
    # delta I with |delta| <= 1: mu = spectral radius, which the D scaling reaches when M is normal
    Q, _ = np.linalg.qr(np.array([[1.0, 2.0], [3.0, -1.0]]))
    M = Q @ np.diag([1.5 + 0.5j, -0.4j]) @ Q.T
    bound = MuUpperBound((Block("complex", 2),)).bound(M)
    assert bound == pytest.approx(max(abs(np.linalg.eigvals(M))), rel=2e-3)


def test_input_margins_are_the_synth_json_numbers():
    # the disk margins measured on the shipped synth.json: pd 0.762 (phase margin 41.7 deg), full 1.405,
    # reduced 0.497 (27.9 deg), each +-5e-4
    config, _ = attitude()
    model = build_loop_model(config)
    got = {n: margins(model, K) for n, K in controllers().items()}
    assert {n: m.input.disk_margin for n, m in got.items()} == pytest.approx(
        {"pd": 0.762, "full": 1.405, "reduced": 0.497}, abs=5e-4)
    assert got["reduced"].input.phase_margin_deg == pytest.approx(27.9, abs=0.05)
    assert got["pd"].input.phase_margin_deg == pytest.approx(41.7, abs=0.1)
    # output margins: one measurement broken at a time, every loop stable
    assert set(got["reduced"].outputs) == {"e", "rate"}
    assert all(m.closed_loop_stable and m.disk_margin > 0 for g in got.values() for m in g.outputs.values())


def test_reduced_has_a_destabilizing_point_inside_the_box():
    config, box = attitude()
    loop = UncertainClosedLoop(config, box, controllers()["reduced"])
    found = destabilizing_point(loop, box, random_rays=4)
    assert found.scaling < 1
    p = found.point
    assert 0.7 <= p["effectiveness_scale"] <= 1.3 and 1.0 <= p["tau_m_ratio"] <= 2.0
    nominal = box.nominal()     # 1 for the ratios, 0 s for the delay
    assert loop.at({k: nominal[k] + 1.01 * (v - nominal[k]) for k, v in p.items()}).spectral_abscissa > 0
    assert loop.at({k: nominal[k] + 0.99 * (v - nominal[k]) for k, v in p.items()}).spectral_abscissa < 0


@pytest.mark.slow
@pytest.mark.parametrize("name, box", [
    # the box of k and the time constant, over which full is robustly stable (the command delay of attitude.yaml's
    # box destabilizes its fast poles near 2.7 ms), and pd's own stable box (the delay destabilizes it with a slow
    # motor): the samples must all be stable for their worst to bound the search from below
    ("full", {"command_delay_s": None}),
    ("pd", {"effectiveness_scale": {"roll": [0.8, 1.2]}, "tau_m_ratio": [1.0, 1.8], "command_delay_s": None}),
])
def test_worst_cases_are_never_below_300_random_samples(name, box):
    config, box = attitude(box)
    loop = UncertainClosedLoop(config, box, controllers()[name])
    worst = worst_case_goals(loop, box)
    samples = [loop.at(p) for p in box.sample(300, np.random.default_rng(12345))]
    assert all(s.stable for s in samples) and worst[SPECTRAL].value < 0
    sampled = {g: max(s.goals()[g][0] for s in samples) for g in ("We_S", "Wd_S_di", "KS", "S_n")}
    for goal, value in sampled.items():
        assert worst[goal].value >= value * (1 - 1e-9), goal
        assert worst[goal].value >= worst[goal].nominal_value


@pytest.mark.slow
def test_mu_upper_bound_is_never_below_the_worst_case_found():
    config, box = attitude()
    K = controllers()["reduced"]
    loop = UncertainClosedLoop(config, box, K)
    found = destabilizing_point(loop, box, random_rays=8)
    # the destabilizing point, in the LFT's normalized coordinates, makes I - M(j w0) Delta singular at its
    # crossing frequency: mu(M(j w0)) >= 1 / max |delta|
    deltas = []
    for p in loop.parameters:
        value = found.point[p.name]
        value = 1 / value if p.name == "tau_m_ratio" else value
        deltas.append(abs(value - p.center) / p.half_width)
    omega = frequency_grid(config, 5, (found.crossing_frequency_rad_s,))
    sweep = mu_sweep(loop, omega)
    at_crossing = sweep.upper[np.argmin(abs(omega - found.crossing_frequency_rad_s))]
    assert at_crossing >= 1 / max(deltas) * (1 - 1e-3)
    assert np.all(sweep.upper >= sweep.lower * (1 - 1e-6))
    # the certified scaling never exceeds the one a destabilizing point was found at; the gap is small here
    cert = certified_scaling(config, box, K, omega, found.scaling)
    assert cert <= found.scaling
    assert found.scaling - cert < 0.05


@pytest.mark.slow
def test_cli_robust_on_a_synth_file_and_flights_agree(attitude_synth_dir, tmp_path):
    from typer.testing import CliRunner

    from indihinf_cli.main import app

    out = tmp_path / "robust"
    result = CliRunner().invoke(app, ["robust", str(attitude_synth_dir / "synth.json"), "--out", str(out),
                                      "-c", "reduced", "-c", "full", "-c", "reduced_robust", "--scenario",
                                      str(CONFIGS / "scenarios" / "attitude-input-disturbance.yaml")])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "robust.json").read_text())
    reduced, full = doc["controllers"]["reduced"], doc["controllers"]["full"]
    assert reduced["margins"]["input"]["disk_margin"] == pytest.approx(0.497, abs=5e-4)
    sm = reduced["stability_margin"]
    assert sm["upper"] < 1 and sm["lower"] <= sm["upper"] and not sm["robustly_stable_over_box"]
    # the certificate of the certified scaling covers the whole frequency axis, not only the grid points: the
    # neighbouring frequencies checked are at most 1 % apart and every bound proved there is below 1
    for c in (reduced, full):
        cert = c["stability_margin"]["certificate"]
        assert cert["covered"] and cert["max_step_ratio"] <= 1.01 + 1e-12 and cert["worst_bound"] < 1
    # the destabilizing point loses stability in the nonlinear simulator
    assert [f["lost_stability"] for f in reduced["flights"]] == [True]
    assert all(f["agrees"] for f in reduced["flights"])
    # with the command delay in the box (0-4 ms) the full-order controller is not robustly stable either: it
    # loses stability at ~330 rad/s (its fast poles) at a delay near 2.7 ms (measured: margin 0.611 .. 0.668).
    # Flown there, the motors saturate almost the whole 8 s flight while the roll stays small (3.6e-3 rad): an
    # oscillation bounded by the motor limits, which the flight verdict counts as lost stability, as predicted
    fm = full["stability_margin"]
    assert not fm["robustly_stable_over_box"] and 0.5 < fm["lower"] <= fm["upper"] < 0.8
    assert fm["destabilizing_point"]["crossing_frequency_rad_s"] > 200
    assert full["flights"] and all(f["saturation_s"] > 7.0 for f in full["flights"])
    assert all(f["lost_stability"] and f["agrees"] for f in full["flights"])
    # where the bound says robustly stable (reduced_robust, designed over this box), the flights at points of the
    # certified box do not lose stability (and the one 1.1 x beyond its destabilizing point does, as predicted)
    robust = doc["controllers"]["reduced_robust"]
    assert robust["stability_margin"]["robustly_stable_over_box"] and robust["stability_margin"]["lower"] > 1
    certified = [f for f in robust["flights"] if f["predicted_stable"]]
    assert certified and not any(f["lost_stability"] or f["diverged"] for f in certified)
    assert all(f["agrees"] for f in robust["flights"])
    assert (out / "s_di_worst_case.png").stat().st_size > 0
    # the report's Robustness section reads the same file
    from indihinf.report.render import _robustness_section

    run = tmp_path / "run"
    (run / "robust").mkdir(parents=True)
    (out).rename(run / "robust" / "attitude")
    section = _robustness_section(run, "attitude")
    header = section.tables[0].header
    rows = {r[0]: dict(zip(header, r)) for r in section.tables[0].rows}
    stable = "robustly stable over the box"
    assert rows["reduced"]["disk margin (input)"] == "0.497" and rows["full"][stable] == "no"
    assert rows["reduced"][stable] == "no" and rows["full"]["certificate over frequency"].startswith("0 to infinity")


def test_cli_a_position_scenario_is_refused_before_designing(tmp_path):
    from typer.testing import CliRunner

    from indihinf_cli.main import app

    result = CliRunner().invoke(app, ["robust", str(CONFIGS / "attitude.yaml"), "--out", str(tmp_path / "out"),
                                      "--scenario", str(CONFIGS / "scenarios" / "position-disturbance.yaml")])
    assert result.exit_code == 2 and "--scenario" in result.output and result.output.count("\n") == 1


@pytest.mark.parametrize("section, key", [
    ({"tau_m_ratio": [2.0, 1.0]}, "uncertainty.tau_m_ratio"),
    ({"mass_scale": [0.9, 1.1]}, "uncertainty.mass_scale"),
])
def test_cli_bad_box_is_one_line_exit_2(write_config, tmp_path, section, key):
    import yaml
    from typer.testing import CliRunner

    from indihinf_cli.main import app

    doc = yaml.safe_load((CONFIGS / "attitude.yaml").read_text())
    doc["uncertainty"] = section
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    result = CliRunner().invoke(app, ["robust", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert key in result.output and result.output.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_the_batched_pencil_test_is_the_generalized_eigenvalue_bound():
    # the certificate's eigenvalue test between grid points (batched, and MuUpperBound.certified through it)
    # proves what the D-G pencil's largest generalized eigenvalue says, to rounding
    import scipy.linalg as sla

    from indihinf.robust.mu import proved_bounds

    rng = np.random.default_rng(3)
    Ms = rng.normal(size=(5, 4, 4)) + 1j * rng.normal(size=(5, 4, 4))
    A = rng.normal(size=(4, 4)) + 1j * rng.normal(size=(4, 4))
    D = A @ A.conj().T + np.eye(4)
    G = np.diag(np.r_[rng.normal(size=3), 0.0]).astype(complex)   # real blocks only carry G
    got = proved_bounds(Ms, D, G)
    # the generalized Hermitian eigenproblem (M^H D M + j (G M - M^H G)) x = beta^2 D x, solved by LAPACK's
    # ZHEGV rather than by the Cholesky transform the batched code uses
    pencils = [M.conj().T @ D @ M + 1j * (G @ M - M.conj().T @ G) for M in Ms]
    reference = [np.sqrt(sla.eigh((P + P.conj().T) / 2, D, eigvals_only=True)[-1]) for P in pencils]
    assert got == pytest.approx(reference, rel=1e-9)
    assert MuUpperBound.certified(Ms[2], D, G) == pytest.approx(reference[2], rel=1e-9)


def test_the_pade_response_and_its_delay_derivative_in_closed_form():
    # against control.pade's own polynomials, and the derivative against central differences of them
    # (h = 1e-9 s: agreement to 1e-6 relative, the differences' rounding)
    import control as ct

    from indihinf.robust.worstcase import _pade_response

    for order in (1, 3, 5):
        for T in (1e-3, 4e-3):
            for omega in (1.0, 300.0, 1e4):
                s = 1j * omega
                num, den = ct.pade(T, order)
                value, derivative = _pade_response(T, order, s)
                assert abs(value - np.polyval(num, s) / np.polyval(den, s)) < 1e-14
                h = 1e-9
                up, down = ct.pade(T + h, order), ct.pade(T - h, order)
                numeric = (np.polyval(up[0], s) / np.polyval(up[1], s)
                           - np.polyval(down[0], s) / np.polyval(down[1], s)) / (2 * h)
                assert abs(derivative - numeric) < 1e-6 * abs(numeric), (order, T, omega)
    assert _pade_response(0.0, 5, 2j) == (1.0, -2j)   # no delay: R = 1, dR/dT = -s


@pytest.mark.slow
@pytest.mark.parametrize("name", ["full", "pd"])
def test_the_worst_case_gradient_is_the_finite_difference_of_the_goal(name):
    # d ||goal|| / d x from the LFT derivative at the peak (Re u^H dT v) against central differences of the
    # certified norm, h = 1e-6 in unit coordinates: agreement to 1e-3 relative (or 1e-6 absolute)
    from indihinf.robust.worstcase import _evaluate, goal_gradient

    config, box = attitude()
    loop = UncertainClosedLoop(config, box, controllers()[name])
    x = np.array([0.3, -0.6, 0.2][: len(box.parameters)])  # one unit coordinate per parameter of the box
    point = box.from_unit(x)
    values = _evaluate(loop, point)
    for goal in ("We_S", "KS", "S_n"):
        analytic = goal_gradient(loop, box, point, goal, values[goal][1])
        h = 1e-6
        numeric = [(_evaluate(loop, box.from_unit(x + h * e))[goal][0]
                    - _evaluate(loop, box.from_unit(x - h * e))[goal][0]) / (2 * h) for e in np.eye(len(x))]
        assert analytic == pytest.approx(numeric, rel=1e-3, abs=1e-6), goal

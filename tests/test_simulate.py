"""``indihinf simulate``: the nonlinear 6-DoF quadrotor with the INDI loops, against the linear design models
and against its own invariants; the acceptance numbers of the simulator.

The linear references come from the design core (``indihinf.lti.loops``): the continuous closed loop of the
attitude design with the continuous controller of synth.json. The nonlinear loop differs by the 500 Hz
sampling (Tustin controller, ZOH filters, one-step computation), hence the stated tolerances.
"""

import json
from pathlib import Path

import control as ct
import numpy as np
import pytest
import yaml
from conftest import CONFIGS, resolved_scenario
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()
ALL = ["attitude-step", "attitude-disturbance", "attitude-input-disturbance", "position-disturbance",
       "position-input-disturbance", "wind-hover", "wind-waypoints"]


def _run(path: Path):
    from indihinf.config import load_scenario_config
    from indihinf.sim.scenario import run_scenario

    return run_scenario(load_scenario_config(path), path)


def _simulate_cli(path: Path, out: Path, *extra):
    return runner.invoke(app, ["simulate", str(path), "--out", str(out), *extra])


# ---- self-checks -----------------------------------------------------------------------------------------

def test_hover_trim_is_held_exactly_with_zero_input(scenario):
    """No noise, no disturbance, no reference change: the vehicle stays at its trim (rounding level)."""
    def edit(doc):
        doc.update(disturbances=[], duration_s=5.0, controllers=["pd", "reduced"])
        doc["metrics"]["windows"] = [[0.0, 5.0]]

    result = _run(scenario("attitude-disturbance", edit, quiet=True))
    from indihinf.sim.vehicle import hover_command

    u_hover = hover_command(result.vehicle)
    for f in result.flights.values():
        assert np.abs(f.channel("z") + 1.0).max() < 1e-9
        assert np.abs(np.column_stack([f.channel("x"), f.channel("y")])).max() < 1e-9
        assert np.abs(f.channel("phi")).max() < 1e-12
        for i in range(1, 5):
            assert f.channel(f"u{i}") == pytest.approx(u_hover, abs=1e-6)
        assert f.metrics["saturation_s"] == 0.0


def test_rk4_at_the_control_rate_is_converged(scenario):
    """One RK4 step per 2 ms period against eight: the motor time scale (18.5 ms) is resolved (max |d phi| < 1e-6 rad
    during a disturbance step that moves phi by 0.04 rad)."""
    coarse = _run(scenario("attitude-input-disturbance", lambda d: d.update(controllers=["reduced"]), quiet=True))
    fine = _run(scenario("attitude-input-disturbance", lambda d: d.update(controllers=["reduced"], substeps=8),
                         quiet=True))
    phi_c, phi_f = coarse.flights["reduced"].channel("phi"), fine.flights["reduced"].channel("phi")
    assert np.abs(phi_f).max() > 0.03
    assert np.abs(phi_c - phi_f).max() < 1e-6


@pytest.mark.parametrize("name", ["pd", "reduced"])
def test_small_roll_step_matches_the_linear_closed_loop(scenario, attitude_synth_dir, name):
    """A 0.02 rad roll step: the nonlinear sampled loop follows the design core's continuous linear loop
    within 3 % of the step (sampling at 500 Hz adds ~1 ms of lag to a 0.1 s rise)."""
    from indihinf.config import load_design_config
    from indihinf.synth.inner import loop_model
    from indihinf.lti.loops import close_loop
    from indihinf.lti.controller import Controller

    def edit(doc):
        doc.update(controllers=[name], duration_s=3.0)
        doc["reference"] = {"roll_rad": [[0.0, 0.0], [0.5, 0.02]]}
        doc["metrics"]["windows"] = [[0.5, 3.0]]

    f = _run(scenario("attitude-step", edit, quiet=True)).flights[name]
    t, phi = f.channel("t"), f.channel("phi")
    model = loop_model(load_design_config(CONFIGS / "attitude.yaml"), CONFIGS / "attitude.yaml")
    doc = json.loads((attitude_synth_dir / "synth.json").read_text())
    cl = close_loop(model.analysis, Controller.from_dict(doc["controllers"][name]["continuous"]))
    after = t >= 0.5
    lin = ct.forced_response(cl[list(cl.output_labels).index("angle"), list(cl.input_labels).index("r")],
                             T=t[after] - 0.5, U=np.full(after.sum(), 0.02)).outputs
    err = np.abs(phi[after] - lin)
    assert err.max() < 0.03 * 0.02, f"max |phi - phi_linear| = {err.max():.2e} rad"
    assert np.abs(phi[~after]).max() < 1e-9


@pytest.mark.slow
def test_same_seed_same_flight_and_batch_size_does_not_matter(scenario):
    from indihinf.config import load_scenario_config
    from indihinf.sim.scenario import build_batch, fly

    path = scenario("position-disturbance")
    a, b = _run(path), _run(path)
    for name in a.flights:
        np.testing.assert_array_equal(a.flights[name].record, b.flights[name].record)
    # a flight is the same alone or in a batch of 7 (same code path, vehicles never interact)
    batch = build_batch(load_scenario_config(path), path).batch
    met, rec = fly(batch.repeated(7))
    np.testing.assert_array_equal(rec[-1], a.flights[batch.names[-1]].record)
    other = _run(scenario("position-disturbance", lambda d: d.update(seed=1)))
    assert not np.array_equal(other.flights["pd"].record, a.flights["pd"].record)


def test_divergence_exit_4_names_controller_time_and_state(scenario, tmp_path):
    """A roll torque of 1 N m at t = 1 s is twice what the rotors can oppose (2 x 2.7 N x 0.095 m): the
    vehicle rolls over; the command says which controller, when, and what, and writes nothing."""
    def edit(doc):
        doc.update(controllers=["pd"])
        doc["disturbances"] = [{"kind": "torque", "start_s": 1.0, "value": [1.0, 0.0, 0.0]}]

    out = tmp_path / "out"
    result = _simulate_cli(scenario("attitude-disturbance", edit), out)
    assert result.exit_code == 4, result.output
    line = result.output.strip()
    assert line.startswith("error: attitude-disturbance: controller 'pd' diverged at t = 1.")
    assert "the tilt passed 90 deg (upside down)" in line or "body rate exceeded" in line
    assert not out.exists()


def test_saturation_is_measured_and_survived(scenario):
    """A 0.3 N m roll torque for 0.2 s asks more than the rotors' differential thrust gives (about 0.5 N m
    minus the INDI transient): the commands hit their limits for a while, then the vehicle recovers."""
    def edit(doc):
        doc.update(controllers=["pd"])
        doc["disturbances"] = [{"kind": "torque", "start_s": 1.0, "end_s": 1.2, "value": [0.3, 0.0, 0.0]}]

    m = _run(scenario("attitude-disturbance", edit)).flights["pd"].metrics
    assert 0.05 < m["saturation_s"] < 0.5
    # the motors lag their saturated commands but never leave their speed range (bebop.yaml: 314.16..1256.6)
    assert 314.16 <= m["rotor_speed_min_rad_s"] < 500 and m["rotor_speed_max_rad_s"] <= 1256.6


@pytest.mark.slow
def test_nonzero_initial_attitude_and_heading_near_pi(scenario):
    """A scenario may start banked; a heading of pi flies like a heading of 0 (the filtered yaw is unwrapped):
    without sensor noise, the same wind gives the same peak deviation to 5 %."""
    def at(psi):
        def edit(doc):
            doc.update(controllers=["reduced"], duration_s=12.0)
            doc["wind"] = doc["wind"][:1]        # the 3.6 m/s step at 5 s
            doc["reference"] = {"yaw_rad": [[0.0, psi]]}
        return _run(scenario("wind-hover", edit, quiet=True)).flights["reduced"].metrics["peak_deviation"]

    # (with the wrapped yaw filtered, the heading-pi deviation was 4 to 100 times larger)
    assert at(np.pi) == pytest.approx(at(0.0), rel=0.05)
    banked = _run(scenario("attitude-step", lambda d: d.update(reference={"roll_rad": [[0.0, 0.1], [1.0, 0.0]]})))
    assert banked.flights["pd"].channel("phi")[0] == pytest.approx(0.1)


def test_cross_track_leg_starts_at_the_previous_waypoint_on_any_axis():
    from indihinf.sim.scenario import _previous_waypoint

    ref = np.array([[0, 0, -1], [0, 0, -1], [1, 0, -1], [1, 3, -1], [1, 3, -1]], dtype=float)
    np.testing.assert_array_equal(_previous_waypoint(ref)[[1, 2, 3, 4]],
                                  [[0, 0, -1], [0, 0, -1], [1, 0, -1], [1, 0, -1]])


def test_monte_carlo_repeats_draw_their_own_noise(scenario):
    from indihinf.config import load_scenario_config
    from indihinf.sim.scenario import build_batch, fly

    path = scenario("attitude-disturbance", lambda d: d.update(controllers=["pd"], duration_s=3.0,
                                                             disturbances=d["disturbances"][:1]))
    batch = build_batch(load_scenario_config(path), path).batch
    _, same = fly(batch.repeated(2))
    _, own = fly(batch.repeated(2, seed=5))
    np.testing.assert_array_equal(same[0], same[1])
    assert not np.array_equal(own[0], own[1])


# ---- outputs ---------------------------------------------------------------------------------------------

def test_outputs_and_log_round_trip(scenario, tmp_path):
    out, log = tmp_path / "out", tmp_path / "flight-log.csv"
    result = _simulate_cli(scenario("attitude-disturbance"), out, "--log", str(log), "--log-controller", "reduced")
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["controllers"]) == {"pd", "full", "reduced"}
    assert set(metrics["improvement_percent"]) == {"full", "reduced"}
    assert (out / "figure.png").stat().st_size > 20_000
    header = (out / "reduced.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t [s]", "x [m]", "y [m]"] and header[-1] == "deviation [rad]"
    series = np.genfromtxt(out / "reduced.csv", delimiter=",", skip_header=1)
    # the log, read back by column name, is the flight's onboard signals
    names = log.read_text().splitlines()[0].split(",")
    assert names == ["t", "p", "q", "r", "az", "u1", "u2", "u3", "u4"]
    data = np.genfromtxt(log, delimiter=",", names=True)
    assert data.size == 4000
    np.testing.assert_allclose(np.diff(data["t"]), 0.002, rtol=1e-6)   # every control step, 500 Hz
    col = dict(zip((c.split(" ")[0] for c in header), series.T))
    # the logged gyro is the true body rate plus the vehicle file's noise (0.003 rad/s, no bias)
    gyro_error = data["p"] - col["p"]
    assert np.std(gyro_error) == pytest.approx(0.003, rel=0.05) and abs(np.mean(gyro_error)) < 2e-4
    np.testing.assert_allclose(data["u3"], col["u3"], rtol=1e-8)
    assert np.median(data["az"]) == pytest.approx(-9.81, abs=0.05)


def test_log_requests_are_checked_before_flying(scenario, tmp_path):
    path = scenario("attitude-step")
    result = _simulate_cli(path, tmp_path / "out", "--log", str(tmp_path / "l.csv"), "--log-controller", "nope")
    assert result.exit_code == 2 and "--log-controller 'nope' is not flown" in result.output
    path = scenario("attitude-step", lambda d: d.update(record_rate_hz=100.0))
    result = _simulate_cli(path, tmp_path / "out", "--log", str(tmp_path / "l.csv"))
    assert result.exit_code == 2 and "record_rate_hz (100) must equal indi.rate_hz (500)" in result.output
    assert not (tmp_path / "out").exists() and not (tmp_path / "l.csv").exists()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(duraton_s=5.0), "unknown key 'duraton_s' (did you mean 'duration_s'?)"),
    (lambda d: d.update(controllers=["pd", "nope"]), "controllers: 'nope' is not a controller of"),
    (lambda d: d["synth"].update(attitude="missing/synth.json"), "run 'indihinf synth'"),
    (lambda d: d.update(reference={"roll_rad": [[1.0, 0.1]]}), "reference.roll_rad: a schedule starts at time 0"),
    (lambda d: d.update(disturbances=[{"kind": "torque", "start_s": 2.0, "end_s": 1.0, "value": [0, 0, 0]}]),
     "end_s (1.0) must be after start_s (2.0)"),
    (lambda d: d.update(mode="position"), "synth.position is required in position mode"),
    (lambda d: d.update(vehicle="nowhere.yaml"), "no such file"),
    (lambda d: d["metrics"].update(windows=[[3.0, 2.0]]), "a window [t0, t1] needs t1 > t0"),
    (lambda d: d["metrics"].update(windows=[[9.0, 12.0]]),
     "metrics.windows: the window starting at 9.0 s is after the end"),
    (lambda d: d["metrics"].update(windows=[[1.0005, 1.0015]]), "no control step lies in a metric window"),
])
def test_bad_scenario_config_exit_2_one_line_no_output(scenario, tmp_path, edit, message):
    out = tmp_path / "out"
    result = _simulate_cli(scenario("attitude-step", edit), out)
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not out.exists()


def test_vehicle_that_cannot_hover_is_refused(scenario, tmp_path):
    v = yaml.safe_load((CONFIGS / "vehicles" / "bebop.yaml").read_text())
    v["body"]["mass_kg"] = 2.0
    (tmp_path / "heavy.yaml").write_text(yaml.safe_dump(v))
    result = _simulate_cli(scenario("attitude-step", lambda d: d.update(vehicle=str(tmp_path / "heavy.yaml"))),
                           tmp_path / "out")
    assert result.exit_code == 2
    assert "the vehicle cannot hover: weight 19.6 N is outside the thrust range" in result.output


# ---- acceptance: the paper's scenarios ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def flown(synth_dirs, tmp_path_factory):
    """Every shipped scenario, flown once (nominal model)."""
    tmp = tmp_path_factory.mktemp("flown")
    results = {}
    for name in ALL:
        doc = resolved_scenario(name, synth_dirs)
        path = tmp / f"{name}.yaml"
        path.write_text(yaml.safe_dump(doc))
        results[name] = _run(path).metrics()
    return results


def test_input_disturbance_scenarios_meet_the_linear_prediction(flown):
    """Issue acceptance: reduced at least 40 % (attitude) and 50 % (position) below pd in peak deviation
    (the linear loops predict about 56-59 % and 83 %)."""
    assert flown["attitude-input-disturbance"]["improvement_percent"]["reduced"] >= 40
    assert flown["position-input-disturbance"]["improvement_percent"]["reduced"] >= 50


def test_physical_disturbance_scenarios_reduced_beats_pd_and_pitch_command_stays_below_45_deg(flown):
    assert flown["attitude-disturbance"]["improvement_percent"]["reduced"] > 0
    assert flown["position-disturbance"]["improvement_percent"]["reduced"] > 0
    for name in ("pd", "reduced"):
        m = flown["position-disturbance"]["controllers"][name]
        assert m["max_pitch_cmd_rad"] < 0.78 and m["tilt_limit_s"] == 0.0


def test_attitude_step_rise_times_are_alike(flown):
    steps = {n: m["step_response"] for n, m in flown["attitude-step"]["controllers"].items()}
    rise = [s["rise_time_s"] for s in steps.values()]
    assert max(rise) < 0.2 and max(rise) / min(rise) < 1.5
    assert all(s["overshoot_percent"] < 10 for s in steps.values())


@pytest.mark.parametrize("g12, tau", [(1.3, 2.0), (0.7, 2.0), (1.3, 1.0), (0.7, 1.0)])
def test_controllers_fly_every_scenario_with_the_model_wrong(scenario, g12, tau):
    """Sec. V-A: the INDI model's G12 off by +/-30 % and tau_m by a factor of 2; no divergence, no saturation,
    for every controller including the full-order ones (position: Wn_rate and the KS corner, see README)."""
    for name in ALL:
        def edit(doc):
            doc["controllers"] = ["pd", "full", "reduced"]
            doc.setdefault("indi", {})["model"] = {"G12_scale": g12, "tau_m_scale": tau}
        result = _run(scenario(name, edit))
        for f in result.flights.values():
            assert f.metrics["saturation_s"] == 0.0, (name, f.name)
            assert f.metrics["max_tilt_rad"] < 0.78, (name, f.name)

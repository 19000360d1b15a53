"""``indi.model``: what INDI believes about the vehicle. Every setting must change the flight (a setting that
cancels out is a bug a user cannot see), and INDI must still fly with each error (its incremental law needs
no exact model).
"""

import numpy as np
import pytest
import yaml


def _flight(scenario, model: dict, tmp_path=None):
    from indihinf.config import load_scenario_config
    from indihinf.sim.scenario import run_scenario

    def edit(doc):
        # a hover with a 0.5 m climb at 1 s and a roll step at 2 s: thrust, attitude and motors all move
        doc.update(controllers=["pd"], duration_s=3.0, disturbances=[])
        doc["reference"] = {"z_m": [[0.0, -1.0], [1.0, -1.5]], "roll_rad": [[0.0, 0.0], [2.0, 0.1]]}
        doc["metrics"]["windows"] = [[1.0, 3.0]]
        doc.setdefault("indi", {})["model"] = model

    path = scenario("attitude-disturbance", edit, quiet=True)
    return run_scenario(load_scenario_config(path), path).flights["pd"]


def _identified(tmp_path, scale: float) -> str:
    """An identified.yaml whose G12 is the truth at hover times ``scale`` (as `identify` would write it)."""
    from indihinf.config import load_vehicle_config
    from conftest import CONFIGS
    from indihinf.sim.vehicle import hover_effectiveness

    truth = hover_effectiveness(load_vehicle_config(CONFIGS / "vehicles" / "bebop.yaml"), 0.002)
    doc = {"format_version": 1, "kind": "identified", "tau_m_s": 1 / 53.94, "G12": (truth.G12 * scale).tolist(),
           "G2": truth.G2.tolist(), "sample_rate_hz": 500.0, "actuator": "model",
           "filter": {"omega_n_rad_s": 50.0, "zeta": 0.55}}
    path = tmp_path / "identified.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


@pytest.mark.slow
@pytest.mark.parametrize("setting, value, channel", [
    ("mass_scale", 1.5, "z"),         # believed heavier: larger thrust increments, the climb changes
    ("G12_scale", 1.3, "phi"),
    ("tau_m_scale", 2.0, "phi"),
    ("identified", 0.8, "phi"),
])
def test_every_model_error_setting_changes_the_flight(scenario, tmp_path, setting, value, channel):
    nominal = _flight(scenario, {})
    model = {setting: _identified(tmp_path, value) if setting == "identified" else value}
    wrong = _flight(scenario, model)
    t = nominal.channel("t")
    change = np.abs(wrong.channel(channel) - nominal.channel(channel))
    # changed well above rounding (1e-12) where the loop is moved (after the climb / roll step) ...
    assert change[t > 1.0].max() > 1e-4, f"{setting}: max change of {channel} {change.max():.2e}"
    # ... and not before it: the hover trim is the same whatever INDI believes
    assert change[t < 1.0].max() < 1e-9
    # (and flown: run_scenario raises on a divergence and on a broken hover trim)


@pytest.mark.slow
def test_mass_scale_reaches_the_thrust_effectiveness(scenario):
    """Where the believed mass enters: the a_z row of G12 (thrust per command over the mass) and eq. (18);
    the rotational rows are unchanged."""
    from indihinf.config import load_scenario_config
    from indihinf.sim.scenario import build_batch

    def edit(mass_scale):
        return lambda d: d.setdefault("indi", {}).update(model={"mass_scale": mass_scale})

    path = scenario("attitude-disturbance")
    nominal = np.array(build_batch(load_scenario_config(path), path).controller_model["G12"])
    path = scenario("attitude-disturbance", edit(1.25))
    heavy = build_batch(load_scenario_config(path), path).controller_model
    np.testing.assert_allclose(np.array(heavy["G12"])[:3], nominal[:3], rtol=1e-15)
    np.testing.assert_allclose(np.array(heavy["G12"])[3], nominal[3] / 1.25, rtol=1e-15)
    assert heavy["mass_kg"] == pytest.approx(1.25 * 0.381, rel=1e-12)


@pytest.mark.parametrize("model, message", [
    ({"tau_m_scale": 2.0}, "tau_m_scale has no effect with actuator_feedback: rpm"),
])
def test_a_setting_that_would_do_nothing_is_refused(scenario, tmp_path, model, message):
    from indihinf_cli.main import app
    from typer.testing import CliRunner

    def edit(doc):
        doc["indi"] = {"actuator_feedback": "rpm", "model": model}

    result = CliRunner().invoke(app, ["simulate", str(scenario("attitude-step", edit)), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and message in result.output, result.output


def test_identified_with_mass_scale_is_refused(scenario, tmp_path):
    from indihinf_cli.main import app
    from typer.testing import CliRunner

    def edit(doc):
        doc["indi"] = {"model": {"identified": _identified(tmp_path, 1.0), "mass_scale": 1.2}}

    result = CliRunner().invoke(app, ["simulate", str(scenario("attitude-step", edit)), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "identified replaces G12_scale, tau_m_scale and mass_scale" in result.output

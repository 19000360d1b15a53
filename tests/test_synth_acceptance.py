"""``indihinf synth`` on the shipped configs: the design-core acceptance numbers, read back from synth.json.

Sources: REFERENCE.md section 1 (PD: ||We S|| = 1.057, peak |KS| = 464, +/- 1 %; full order: Riccati
value 1.4155 with 1e-4 rate noise, the noise-free infimum being no larger, so we must be within 0.5 %);
paper Sec. IV-B (design plant order 9 with the PD inner loop).
"""

import json

import numpy as np
import pytest
from conftest import CONFIGS
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()


@pytest.fixture(scope="module")
def attitude(tmp_path_factory):
    out = tmp_path_factory.mktemp("attitude")
    result = runner.invoke(app, ["synth", str(CONFIGS / "attitude.yaml"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return json.loads((out / "synth.json").read_text()), out


def test_attitude_pd_reference_numbers(attitude):
    pd = attitude[0]["controllers"]["pd"]
    assert pd["goals"]["We_S"]["value"] == pytest.approx(1.057, rel=1e-2)
    assert pd["goals"]["KS"]["value"] * 800 == pytest.approx(464, rel=1e-2)


def test_attitude_full_order_gamma_recomputed_within_half_a_percent(attitude):
    full = attitude[0]["controllers"]["full"]
    assert full["order"] == 4
    assert 1.4150 <= full["gamma"] <= 1.4155 * 1.005
    # the reported gamma is the closed loop rebuilt from the written matrices, recomputed here once more
    from indihinf.lti.norms import closed_loop, hinf_norm

    plant = attitude[0]["plant"]
    P = [np.array(plant[k], dtype=float) for k in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")]
    K = [np.array(full["continuous"][k], dtype=float) for k in ("A", "B", "C", "D")]
    assert hinf_norm(*closed_loop(*P, *K)).value == pytest.approx(full["gamma"], rel=1e-6)


def test_attitude_full_order_flies_at_500_hz(attitude):
    full = attitude[0]["controllers"]["full"]
    assert full["inputs"] == ["e", "rate"]
    assert full["discrete"]["dt"] == pytest.approx(0.002)
    assert full["discrete_check"]["stable"]
    # residualisation is reported with what it costs
    res = full["residualization"]
    if res is not None:
        assert res["gamma_after"] >= res["gamma_before"] * (1 - 1e-6)
    assert (attitude[1] / "sensitivities.png").stat().st_size > 10_000


def test_position_synthesises_with_the_attitude_loop_inside(tmp_path):
    result = runner.invoke(app, ["synth", str(CONFIGS / "position.yaml"), "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "synth.json").read_text())
    assert data["design_plant_order"] == 9
    assert data["inner_controller"] == "pd"
    full = data["controllers"]["full"]
    assert full["stable"] and full["discrete_check"]["stable"]
    # hinfsyn with 1e-4 rate noise reaches 8.384 (benchmarks/run.py); the LMI route is within 0.5 %
    assert full["gamma"] <= 8.384 * 1.005


def test_position_design_plant_has_order_11_with_a_second_order_attitude_controller(tmp_path):
    """Paper Sec. IV-B: G(s) of the guidance loop has order 11 when the attitude controller has order 2.

    The 2nd-order attitude controller here is the PD of Table I with a first-order roll-off (1/500 s) on
    each of its two inputs, written in the synth.json format the position config reads.
    """
    from indihinf.config import load_design_config
    from indihinf.lti.loops import build_loop_model

    tau = 1 / 500
    K_angle, K_rate = 10.7, 28.0  # Table I PD (configs/attitude.yaml)
    second_order = {"A": [[-1 / tau, 0.0], [0.0, -1 / tau]], "B": [[1 / tau, 0.0], [0.0, 1 / tau]],
                    "C": [[K_rate * K_angle, -K_rate]], "D": [[0.0, 0.0]], "dt": 0.0,
                    "inputs": ["e", "rate"], "outputs": ["nu"]}
    (tmp_path / "attitude").mkdir()
    (tmp_path / "attitude" / "synth.json").write_text(json.dumps({"controllers": {"second": {
        "continuous": second_order}}}))
    text = (CONFIGS / "position.yaml").read_text()
    text = text.replace("config: attitude.yaml", f"config: {CONFIGS / 'attitude.yaml'}")
    text = text.replace("controller: pd", "controller: second\n    synth: attitude/synth.json")
    path = tmp_path / "position.yaml"
    path.write_text(text)
    model = build_loop_model(load_design_config(path), path)
    assert model.design_plant_order == 11

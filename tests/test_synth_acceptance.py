"""``indihinf synth`` on the shipped configs: the design-core acceptance numbers, read back from synth.json.

Sources: docs/conventions.md section 1 (PD: ||We S|| = 1.057, peak |KS| = 464, +/- 1 %); full order: the Riccati
solution (python-control hinfsyn, SLICOT SB10AD) of the same plant, regular since the config's Wn_rate puts a
noise on the rate measurement; the LMI must be within the 0.5 % backoff it may spend on the sampled loop
(The 1.4155 of docs/conventions.md is the paper's plant with 1e-4 rate noise; Wn_rate = 0.1 raises it to 1.4240);
paper Sec. IV-B (design plant order 9 with the PD inner loop).
"""

import json

import numpy as np
import pytest
from conftest import CONFIGS

from indihinf.lti.controller import Controller
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant



@pytest.fixture(scope="module")
def attitude(attitude_synth_dir):
    return json.loads((attitude_synth_dir / "synth.json").read_text()), attitude_synth_dir


def test_attitude_pd_reference_numbers(attitude):
    pd = attitude[0]["controllers"]["pd"]
    assert pd["goals"]["We_S"]["value"] == pytest.approx(1.057, rel=1e-2)
    assert pd["goals"]["KS"]["value"] * 800 == pytest.approx(464, rel=1e-2)


def test_attitude_full_order_gamma_recomputed_within_half_a_percent(attitude):
    import control as ct

    full = attitude[0]["controllers"]["full"]
    assert full["order"] == 4
    plant = attitude[0]["plant"]
    P = GeneralizedPlant.from_dict(plant)
    A, B1, B2, C1, C2, D11, D12, D21, D22 = P.matrices()
    riccati = ct.hinfsyn(ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]])),
                         C2.shape[0], B2.shape[1])[2]
    assert riccati == pytest.approx(1.4240, abs=1e-4)
    assert riccati * (1 - 1e-4) <= full["gamma"] <= riccati * 1.005
    # the reported gamma is the closed loop rebuilt from the written matrices, recomputed here once more
    K = Controller.from_dict(full["continuous"])
    assert hinf_norm(*closed_loop_of(P, K)).value == pytest.approx(full["gamma"], rel=1e-6)


def test_attitude_full_order_flies_at_500_hz(attitude):
    full = attitude[0]["controllers"]["full"]
    assert full["inputs"] == ["e", "rate"]
    assert full["discrete"]["dt"] == pytest.approx(0.002)
    assert full["discrete_check"]["stable"]
    # the LMI controller has one pole near -3.2e6 rad/s, far above the 500 Hz loop: it is residualized before
    # sampling, and what that costs is reported (measured: gamma 1.42636 -> 1.42643)
    res = full["residualization"]
    assert len(res["removed_poles"]) == 1 and res["removed_poles"][0][0] < -res["max_frequency_rad_s"]
    assert res["gamma_before"] * (1 - 1e-6) <= res["gamma_after"] <= res["gamma_before"] * 1.001
    assert (attitude[1] / "sensitivities.png").stat().st_size > 10_000


@pytest.fixture(scope="module")
def position(position_synth_dir):
    return json.loads((position_synth_dir / "synth.json").read_text())


def _controller(doc, name):
    return Controller.from_dict(doc["controllers"][name]["continuous"])


def _recomputed_goals(doc, name):
    """Each eq. (5) goal rebuilt from the written plant and controller matrices."""
    from indihinf.lti.analysis import GOAL_CHANNELS
    plant = GeneralizedPlant.from_dict(doc["plant"])
    cl = closed_loop_of(plant, _controller(doc, name))
    w, z = plant.w, plant.z
    return {g: hinf_norm(cl.A, cl.B[:, [w.index(wi)]], cl.C[[z.index(zi)]], cl.D[[z.index(zi)]][:, [w.index(wi)]]).value
            for g, (wi, zi, _) in GOAL_CHANNELS.items()}


def test_attitude_reduced_order_structured_design(attitude):
    """Two first-order blocks with stable or integrating poles, max of the eq. (5)
    goals <= 1.11 (docs/conventions.md: restarted Nelder-Mead reaches 1.1069), recomputed from synth.json."""
    doc = attitude[0]
    red = doc["controllers"]["reduced"]
    assert red["order"] == 2 and red["inputs"] == ["e", "rate"] and red["output"] == "nu"
    goals = _recomputed_goals(doc, "reduced")
    assert max(goals.values()) <= 1.11
    assert max(goals.values()) == pytest.approx(red["goals_max"], rel=1e-6)
    assert all(p[0] <= 0 for p in red["controller_poles"])
    assert red["discrete_check"]["stable"]
    info = red["synthesis"]
    assert info["seed"] == 0 and len(info["per_start"]) == 10
    assert info["certificate"]["relative"] < 1e-3
    assert {b: set(v) >= {"b1", "b0", "a0"} for b, v in info["blocks"].items()} == {"K_mu": True, "K_Omega": True}


def _peak_angle_after_unit_step(model, K, disturbance):
    import control as ct

    from indihinf.lti.loops import close_loop

    cl = close_loop(model.analysis, K)
    sys = cl[list(cl.output_labels).index("angle"), list(cl.input_labels).index(disturbance)]
    return np.abs(ct.step_response(sys, np.linspace(0, 5, 50001)).outputs).max()


def test_attitude_reduced_halves_the_peak_roll_after_an_input_disturbance_step(attitude):
    """docs/conventions.md linear check: PD 3.34e-3 rad after a unit step on d; the structured design at least
    50 % lower (the 1.1069 design gives 53 %)."""
    from indihinf.config import load_design_config
    from indihinf.synth.inner import loop_model

    model = loop_model(load_design_config(CONFIGS / "attitude.yaml"), CONFIGS / "attitude.yaml")
    pd = _peak_angle_after_unit_step(model, _controller(attitude[0], "pd"), "d_i")
    reduced = _peak_angle_after_unit_step(model, _controller(attitude[0], "reduced"), "d_i")
    assert pd == pytest.approx(3.34e-3, rel=1e-2)
    assert reduced <= 0.5 * pd


def test_attitude_pd_tuned_keeps_ks_bound_and_improves_tracking(attitude):
    tuned = attitude[0]["controllers"]["pd_tuned"]
    assert tuned["order"] == 0
    assert tuned["goals"]["KS"]["value"] <= 1 + 1e-6           # hard: |KS| <= Wu
    assert tuned["goals"]["We_S"]["value"] < 1.057              # the PD's ||We S||
    assert tuned["discrete_check"]["stable"]


def test_position_reduced_beats_the_pd_on_disturbances_at_low_frequency(position):
    """Fig. 9: |S_di| and |S_do| of the reduced design below the PD's at low frequency."""
    from indihinf.config import load_design_config
    from indihinf.lti.analysis import sensitivities
    from indihinf.synth.inner import loop_model

    model = loop_model(load_design_config(CONFIGS / "position.yaml"), CONFIGS / "position.yaml")
    omega = np.logspace(-4, -1, 31)   # rad/s, below the 0.1 Hz tracking bandwidth of Table II
    pd = sensitivities(model, _controller(position, "pd"), omega)
    reduced = sensitivities(model, _controller(position, "reduced"), omega)
    assert np.all(reduced["S_di"] < pd["S_di"])
    assert np.all(reduced["S_do"] < pd["S_do"])
    red = position["controllers"]["reduced"]
    assert red["discrete_check"]["stable"] and all(p[0] <= 0 for p in red["controller_poles"])


def test_position_synthesizes_with_the_attitude_loop_inside(position):
    data = position
    assert data["design_plant_order"] == 9
    assert data["inner_controller"] == "pd"
    full = data["controllers"]["full"]
    assert full["stable"] and full["discrete_check"]["stable"]


def _hinfsyn_gamma(plant) -> float:
    """Optimal level of python-control's hinfsyn, the reference for the Riccati route of the configs."""
    import control as ct

    A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]]))
    return ct.hinfsyn(P, plant.ny, plant.nu)[2]


def test_no_position_controller_has_a_stacked_gamma_below_md_over_wu(position):
    """Table II's stacked problem: d -> z2 is Md T_i / Wu with T_i(0) = 1 behind the two integrators, so every
    stabilizing controller has ||T_wz|| >= Md / Wu = 10 / 1.2 (why the full-order design shapes the KS bound)."""
    for name in ("pd", "full", "reduced"):
        assert position["controllers"][name]["gamma"] >= 10 / 1.2 * (1 - 1e-6)


@pytest.mark.parametrize("config, reference, goals", [
    # hinfsyn's optimum of each synthesis plant (Wn_rate = 0.1, KS corner 20 rad/s for Table II); goals:
    # values of this design recomputed from its controller, pinned to +/- 1 % (Table II: all near the
    # reduced controller's 1.05; Table III: We_S above 1, the price of the Wn_rate noise on the velocity)
    ("position.yaml", 2.1435, {"We_S": 1.0549, "Wd_S_di": 1.3426, "KS": 1.2370, "S_n": 0.3448}),
    ("experimental/position.yaml", 2.0218, {"We_S": 1.3987, "Wd_S_di": 0.2965, "KS": 0.9207, "S_n": 0.1363}),
])
def test_position_full_order_is_the_riccati_solution_within_the_backoff(position, experimental_synth_dirs, config,
                                                                        reference, goals):
    from indihinf.config import load_design_config
    from indihinf.synth.inner import loop_model
    from indihinf.lti.loops import full_order_plant

    data = position if config == "position.yaml" else json.loads(
        (experimental_synth_dirs[1] / "synth.json").read_text())
    cfg = load_design_config(CONFIGS / config)
    plant = full_order_plant(cfg, loop_model(cfg, CONFIGS / config))
    riccati = _hinfsyn_gamma(plant)
    assert riccati == pytest.approx(reference, abs=1e-3)
    full = data["controllers"]["full"]
    gamma = full["synthesis"]["gamma_recomputed_by_synthesis"]
    assert riccati * (1 - 1e-4) <= gamma <= riccati * (1 + cfg.controllers.full.backoff) * (1 + 1e-4)
    assert full["warnings"] == [] and full["discrete_check"]["stable"]
    for name, value in goals.items():
        assert full["goals"][name]["value"] == pytest.approx(value, rel=1e-2)


def test_position_design_plant_has_order_11_with_a_second_order_attitude_controller(tmp_path):
    """Paper Sec. IV-B: G(s) of the guidance loop has order 11 when the attitude controller has order 2.

    The 2nd-order attitude controller here is the PD of Table I with a first-order roll-off (1/500 s) on
    each of its two inputs, written in the synth.json format the position config reads.
    """

    tau = 1 / 500
    K_angle, K_rate = 10.7, 28.0  # Table I PD (configs/attitude.yaml)
    second_order = {"A": [[-1 / tau, 0.0], [0.0, -1 / tau]], "B": [[1 / tau, 0.0], [0.0, 1 / tau]],
                    "C": [[K_rate * K_angle, -K_rate]], "D": [[0.0, 0.0]], "dt": 0.0,
                    "inputs": ["e", "rate"], "outputs": ["nu"]}
    (tmp_path / "attitude").mkdir()
    (tmp_path / "attitude" / "synth.json").write_text(json.dumps({"controllers": {"second": {
        "continuous": second_order}}}))
    model = _position_model(tmp_path, "controller: second\n    synth: attitude/synth.json")
    assert model.design_plant_order == 11


def _position_model(tmp_path, inner_controller: str):
    """The loop model of position.yaml with its inner-loop controller line replaced."""
    from indihinf.config import load_design_config
    from indihinf.synth.inner import loop_model

    text = (CONFIGS / "position.yaml").read_text()
    text = text.replace("config: attitude.yaml", f"config: {CONFIGS / 'attitude.yaml'}")
    text = text.replace("controller: pd ", inner_controller + " ", 1)
    path = tmp_path / "position.yaml"
    path.write_text(text)
    return loop_model(load_design_config(path), path)


@pytest.mark.slow
def test_position_config_can_close_the_reduced_attitude_design_inside(tmp_path):
    """plant.inner_loop.controller: reduced without a synth.json designs the attitude config's structured
    controller (seeded) on the fly: G(s) of the guidance loop then has order 11 (paper Sec. IV-B: the
    stabilization loop of order 5, two integrators, two H(s) filters)."""
    model = _position_model(tmp_path, "controller: reduced")
    assert model.design_plant_order == 11 and model.inner_controller == "reduced"

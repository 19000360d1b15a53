"""Margin goals and multi-model structured tuning.

References: the balanced disk margins of lti.margins.loop_margins (an independent frequency-domain routine)
for the shipped attitude controllers, pd 0.762 and reduced 0.497 (tests/data/attitude_reduced.json holds the
reduced controller as tune_structured ships it); finite differences (central, step 1e-6) for the multi-model
gradients; each model's own TuningProblem for the multi-model values.
"""

import json

import numpy as np
import pytest
from conftest import CONFIGS, DATA

from indihinf.config import load_design_config
from indihinf.lti.analysis import GOAL_CHANNELS, input_margins
from indihinf.lti.controller import Controller, cascaded_pd
from indihinf.lti.loops import build_loop_model
from indihinf.lti.norms import closed_loop, hinf_norm
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.structured.blocks import FirstOrder
from indihinf.synth.structured.margin import disk_margin_goal, disk_margin_of, with_input_margin_channel
from indihinf.synth.structured.problem import Goal, MultiModelProblem, TuningProblem
from indihinf.synth.structured.structure import ControllerStructure
from indihinf.synth.structured.tune import tune


@pytest.fixture(scope="module")
def attitude():
    return build_loop_model(load_design_config(CONFIGS / "attitude.yaml"))


def _reduced() -> Controller:
    return Controller.from_dict(json.loads((DATA / "attitude_reduced.json").read_text())["controller"])


def _goal_value(plant: GeneralizedPlant, K: Controller, goal: Goal) -> float:
    channel = goal.resolve(plant)
    cl = closed_loop(*plant.matrices(), K.A, K.B, K.C, K.D)
    z, w = list(channel.z), list(channel.w)
    return hinf_norm(cl.A, cl.B[:, w], goal.scale * cl.C[z], goal.scale * cl.D[np.ix_(z, w)]).value


@pytest.mark.parametrize("controller, expected", [("pd", 0.762), ("reduced", 0.497)])
def test_margin_goal_is_the_disk_margin_of_the_loop_broken_at_the_plant_input(attitude, controller, expected):
    """alpha = 1/||S - 1/2||: the goal channel against loop_margins on L = -K G (to 1e-6), and the shipped values
    (to the 3 digits quoted)."""
    K = cascaded_pd(10.7, 28.0) if controller == "pd" else _reduced()
    plant = with_input_margin_channel(attitude.design, "nu")
    goal = disk_margin_goal("nu", 0.76, hard=True)
    alpha = disk_margin_of(_goal_value(plant, K, goal), 0.76)
    assert alpha == pytest.approx(input_margins(attitude, K).disk_margin, rel=1e-6)
    assert alpha == pytest.approx(expected, abs=5e-4)


def test_margin_channel_leaves_the_other_channels_unchanged(attitude):
    plant = with_input_margin_channel(attitude.design, "nu")
    K = _reduced()
    for name, (w, z, _) in GOAL_CHANNELS.items():
        goal = Goal(name, outputs=(z,), inputs=(w,))
        assert _goal_value(plant, K, goal) == pytest.approx(_goal_value(attitude.design, K, goal), rel=1e-9)


def _cascade(plant):
    blocks = (FirstOrder("K_mu", b1=10.7, b0=107.0, a0=10.0), FirstOrder("K_Omega", b1=28.0, b0=280.0, a0=10.0))
    return ControllerStructure(blocks, {"K_mu": "e", "K_Omega": "K_mu - rate"}, {"nu": "K_Omega"}, plant.y)


def _scaled_loop(plant: GeneralizedPlant, k: float) -> GeneralizedPlant:
    """The plant with its control input scaled by k (an effectiveness error)."""
    return GeneralizedPlant(A=plant.A, B1=plant.B1, B2=k * plant.B2, C1=plant.C1, C2=plant.C2, D11=plant.D11,
                            D12=k * plant.D12, D21=plant.D21, D22=k * plant.D22, w=plant.w, u=plant.u, z=plant.z,
                            y=plant.y)


def _models(attitude):
    return [with_input_margin_channel(_scaled_loop(attitude.design, k), "nu") for k in (1.0, 0.7, 1.3)]


def _goals():
    return [Goal(n, outputs=(z,), inputs=(w,)) for n, (w, z, _) in GOAL_CHANNELS.items()] + \
        [disk_margin_goal("nu", 0.76, hard=True)]


def test_multi_model_values_and_subgradients(attitude):
    """Each model's goals as its own problem gives them; gradients match central differences."""
    plants, goals = _models(attitude), _goals()
    structure = _cascade(plants[0])
    singles = [TuningProblem(structure.augment(p), structure, goals) for p in plants]
    multi = MultiModelProblem(singles)
    x = multi.x_from_theta(np.array([10.0, 30.0, 9.0, 40.0, 400.0, 30.0]))
    ev = multi.evaluate(x)
    assert ev.stable
    expected = np.concatenate([p.evaluate(x).goal_values for p in singles])
    assert np.allclose(ev.goal_values, expected, rtol=1e-12)
    for k in range(len(multi.goals)):
        fd = np.zeros(x.size)
        for i in range(x.size):
            e = np.zeros(x.size)
            e[i] = 1e-6 * max(1.0, abs(x[i]))
            fd[i] = (multi.evaluate(x + e).goal_values[k] - multi.evaluate(x - e).goal_values[k]) / (2 * e[i])
        assert np.allclose(ev.goal_grads[k], fd, rtol=1e-4, atol=1e-6 * max(1.0, np.abs(fd).max())), k
    # the block constraints counted once, whatever the number of models
    assert np.sum(ev.piece_goal < 0) == np.sum(singles[0].evaluate(x).piece_goal < 0)


@pytest.mark.slow
def test_multi_model_tuning_takes_every_goal_at_its_worst_model(attitude):
    plants, goals = _models(attitude), _goals()
    structure = _cascade(plants[0])
    result = tune(plants[0], structure, goals, starts=2, seed=0, workers=1, models=plants[1:])
    assert result.hard_satisfied
    K = result.controller
    for goal in goals:
        values = [_goal_value(p, K, goal) for p in plants]
        assert result.goals[goal.name].value == pytest.approx(max(values), rel=1e-9)
        assert result.goals[goal.name].model == int(np.argmax(values))
    # the margin is kept on every model, as loop_margins sees it
    for k in (1.0, 0.7, 1.3):
        assert input_margins(attitude, Controller(A=K.A, B=K.B, C=k * K.C, D=k * K.D, inputs=K.inputs,
                                                  outputs=K.outputs)).disk_margin >= 0.76 * (1 - 1e-6)


@pytest.mark.slow
def test_box_check_of_the_shipped_controllers():
    """On the 5 x 5 x 5 grid of attitude.yaml's box (k, time-constant ratio, delay 0-4 ms): the PD against itself
    (ratio 1) is unstable at 11 points, all with a slow motor: without delay only at k = 0.7 with twice the
    modelled time constant (abscissa +0.039 rad/s, a linear check of its own), there at every delay, and at the
    longer delays further along k. reduced, which loses stability at a time-constant ratio of 1.68 (k = 1, no
    delay), is unstable at 1.75 and 2 there, and at 68 of the 125 points."""
    from indihinf.synth.structured.front import check_on_box

    config = load_design_config(CONFIGS / "attitude.yaml")
    pd = check_on_box(config, cascaded_pd(10.7, 28.0))
    assert pd.worst_peak_ratio == pytest.approx(1.0, rel=1e-12)
    assert pd.unstable_points == pd.pd_unstable_points
    got = sorted((p["effectiveness_scale"], p["tau_m_ratio"], round(p["command_delay_s"] * 1e3))
                 for p in pd.unstable_points)
    assert got == sorted([(0.7, 1.75, 4), *((0.7, 2.0, ms) for ms in range(5)), (0.85, 2.0, 3), (0.85, 2.0, 4),
                          (1.0, 2.0, 4), (1.15, 2.0, 4), (1.3, 2.0, 4)])
    assert pd.nominal_disk_margin == pytest.approx(0.762, abs=5e-4)
    reduced = check_on_box(config, _reduced())
    at_nominal = sorted(p["tau_m_ratio"] for p in reduced.unstable_points
                        if p["effectiveness_scale"] == 1.0 and p["command_delay_s"] == 0)
    assert at_nominal == [1.75, 2.0] and len(reduced.unstable_points) == 68
    assert not reduced.meets

"""Structured H-infinity synthesis: subgradients, realization invariance, determinism, failures, COMPleib.

References: finite differences (central, step 1e-6) for the gradients; COMPleib static-output-feedback
gammas reached by HIFOO 3.5 on this project's machines (tests/data/compleib/index.json); the full-order
LMI synthesis for the full-order comparison.
"""

import json

import numpy as np
import pytest
from conftest import CONFIGS, DATA
from indihinf_cli.main import app
from typer.testing import CliRunner

from indihinf.config import load_design_config
from indihinf.errors import DesignError
from indihinf.lti.analysis import GOAL_CHANNELS
from indihinf.synth.inner import loop_model
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant, load_plant_file
from indihinf.synth.lmi import lmi_hinf_synthesis
from indihinf.synth.structured.blocks import PID, FirstOrder, StateSpaceBlock, StaticGain
from indihinf.synth.structured.optimizer import OptimizerOptions
from indihinf.synth.structured.problem import Goal, TuningProblem
from indihinf.synth.structured.structure import ControllerStructure, output_feedback_structure
from indihinf.synth.structured.tune import start_points, tune

runner = CliRunner()
INDEX = json.loads((DATA / "compleib" / "index.json").read_text())["plants"]


@pytest.fixture(scope="module")
def attitude_plant() -> GeneralizedPlant:
    config = load_design_config(CONFIGS / "attitude.yaml")
    return loop_model(config, CONFIGS / "attitude.yaml").design


def _eq5_goals(plant, hard=()):
    return [Goal(name, outputs=(z,), inputs=(w,), hard=name in hard)
            for name, (w, z, _) in GOAL_CHANNELS.items()]


def _cascade(plant, inner="first_order"):
    k_mu = FirstOrder("K_mu", b1=10.7, b0=107.0, a0=10.0)
    k_om = FirstOrder("K_Omega", b1=28.0, b0=280.0, a0=10.0) if inner == "first_order" else \
        PID("K_Omega", Kp=28.0, Ki=5.0, Kd=0.2, Tf=0.01)
    return ControllerStructure((k_mu, k_om), {"K_mu": "e", "K_Omega": "K_mu - rate"}, {"nu": "K_Omega"}, plant.y)


def _central_differences(problem, x, k, step=1e-6):
    grad = np.zeros(x.size)
    for i in range(x.size):
        h = step * max(1.0, abs(x[i]))
        e = np.zeros(x.size)
        e[i] = h
        grad[i] = (problem.evaluate(x + e).goal_values[k] - problem.evaluate(x - e).goal_values[k]) / (2 * h)
    return grad


def _away_from_kinks(problem, x, step=1e-6) -> bool:
    """Forward and backward differences of every goal agree: no two peaks of a goal are equal at x (there
    only one-sided derivatives exist, and the gradient at the global peak is one of several)."""
    f0 = problem.evaluate(x).goal_values
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = step * max(1.0, abs(x[i]))
        fwd = problem.evaluate(x + e).goal_values - f0
        bwd = f0 - problem.evaluate(x - e).goal_values
        if not np.allclose(fwd, bwd, rtol=1e-2, atol=1e-9):
            return False
    return True


def _stable_random_points(problem, structure, count, seed):
    points, _ = start_points(structure, problem, 40, seed)
    good = []
    for x in points[1:]:
        ev = problem.evaluate(x)
        if ev.stable and _away_from_kinks(problem, x):
            good.append(x)
        if len(good) == count:
            break
    return good


@pytest.mark.parametrize("inner", ["first_order", "pid"])
def test_goal_subgradients_match_finite_differences(attitude_plant, inner):
    structure = _cascade(attitude_plant, inner)
    problem = TuningProblem(structure.augment(attitude_plant), structure, _eq5_goals(attitude_plant))
    points = [problem.x_from_theta(structure.initial())] + _stable_random_points(problem, structure, 2, seed=1)
    assert len(points) == 3
    for x in points:
        ev = problem.evaluate(x)
        for k in range(len(problem.goals)):
            fd = _central_differences(problem, x, k)
            assert np.allclose(ev.goal_grads[k], fd, rtol=1e-4, atol=1e-6 * max(1.0, np.abs(fd).max())), \
                (problem.goals[k].name, ev.goal_grads[k], fd)


@pytest.mark.slow
def test_mimo_state_space_subgradient_matches_finite_differences():
    plant = load_plant_file(DATA / "compleib" / "AC8.npz")  # 5 measurements, MIMO T_wz (10 x 2)
    structure = output_feedback_structure(plant, 2)
    problem = TuningProblem(structure.augment(plant), structure, [Goal("T_wz", outputs=plant.z,
                                                                      inputs=plant.w)])
    result = tune(plant, structure, list(problem.goals), starts=2, seed=0, workers=1)
    x = problem.x_from_theta(result.theta) + 1e-2 * np.random.default_rng(0).normal(size=problem.n_free)
    ev = problem.evaluate(x)
    assert ev.stable and _away_from_kinks(problem, x)
    fd = _central_differences(problem, x, 0)
    assert np.allclose(ev.goal_grads[0], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


def test_abscissa_subgradient_matches_finite_differences(attitude_plant):
    structure = _cascade(attitude_plant)
    problem = TuningProblem(structure.augment(attitude_plant), structure, _eq5_goals(attitude_plant))
    # a destabilizing start: negative inner gain
    x = problem.x_from_theta(np.array([10.0, 0.0, 10.7, 10.0, 0.0, -28.0]))
    vals, grads, _ = problem.abscissa_pieces(x)
    assert vals.max() > 0
    k = int(np.argmax(vals))
    fd = np.zeros(x.size)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = 1e-6
        fd[i] = (problem.abscissa_pieces(x + e)[0].max() - problem.abscissa_pieces(x - e)[0].max()) / 2e-6
    assert np.allclose(grads[k], fd, rtol=1e-4, atol=1e-7)


def test_gamma_does_not_depend_on_the_blocks_realization(attitude_plant):
    """The tuned 2nd-order attitude controller entered as one state-space block, from similarity-transformed
    realizations in the full parameterization (A as given) and in the modal one (brought to 2x2 real modal
    form): every goal value equals the tuned ones to 1e-9."""
    structure = _cascade(attitude_plant)
    result = tune(attitude_plant, structure, _eq5_goals(attitude_plant), starts=1, seed=0, workers=1)
    K = result.controller
    expected = [g.value for g in result.goals.values()]
    rng = np.random.default_rng(7)
    for form in ("full", "modal"):
        ss = ControllerStructure((StateSpaceBlock("K", 2, 2, 1, form=form),), {"K": "y"}, {"nu": "K"},
                                 attitude_plant.y)
        problem = TuningProblem(ss.augment(attitude_plant), ss, _eq5_goals(attitude_plant))
        for _ in range(3):
            T = rng.normal(size=(2, 2)) + 2 * np.eye(2)
            A, B, C = np.linalg.solve(T, K.A @ T), np.linalg.solve(T, K.B), K.C @ T
            if form == "full":
                theta = np.concatenate([A.ravel(), B.ravel(), C.ravel(), K.D.ravel()])
            else:
                theta = StateSpaceBlock.from_matrices("K", A, B, C, K.D).initial
            values = problem.evaluate(problem.x_from_theta(theta)).goal_values
            assert np.allclose(values, expected, rtol=1e-9), (form, values, expected)


def test_min_decay_is_met_by_every_pole_the_controller_moves(attitude_plant):
    """min_decay = 2 rad/s: the weight's pole at -1.1e-3 rad/s cannot move and is exempt; all others meet it."""
    structure = _cascade(attitude_plant)
    result = tune(attitude_plant, structure, _eq5_goals(attitude_plant), starts=2, seed=0, workers=1, min_decay=2.0)
    K = result.controller
    poles = closed_loop_of(attitude_plant, K).poles
    weight_pole = -2 * np.pi * 1.8 * 1e-4
    others = poles[np.abs(poles - weight_pole) > 1e-6]
    assert np.any(np.abs(poles - weight_pole) < 1e-6)
    assert others.real.max() <= -2.0 + 1e-6


def _random_plant(seed, nx=3, nw=2, nz=2, nu=1, ny=2, d22=True):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nx, nx))
    A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(nx)
    return GeneralizedPlant(A=A, B1=rng.normal(size=(nx, nw)), B2=rng.normal(size=(nx, nu)),
                            C1=rng.normal(size=(nz, nx)), C2=rng.normal(size=(ny, nx)),
                            D11=0.1 * rng.normal(size=(nz, nw)), D12=rng.normal(size=(nz, nu)),
                            D21=rng.normal(size=(ny, nw)), D22=0.3 * rng.normal(size=(ny, nu)) if d22 else
                            np.zeros((ny, nu)))


def test_plant_feedthrough_d22_is_handled_in_gradients_and_verification():
    plant = _random_plant(3)
    structure = output_feedback_structure(plant, 1)
    goal = [Goal("T_wz", outputs=("z1", "z2"), inputs=("w1", "w2"))]
    problem = TuningProblem(structure.augment(plant), structure, goal)
    x = problem.x_from_theta(np.array([-2.0, 0.3, -0.2, 0.5, 0.1, -0.3]))
    ev = problem.evaluate(x)
    assert ev.stable and _away_from_kinks(problem, x)
    assert np.allclose(ev.goal_grads[0], _central_differences(problem, x, 0), rtol=1e-4, atol=1e-8)
    result = tune(plant, structure, goal, starts=3, seed=0, workers=1)
    assert not result.notes  # the optimizer's values agree with the independent recomputation


def test_upper_bound_only_mapping_has_the_right_derivative():
    """A gain bounded above only (theta = hi - x^2): gradient through the mapping vs finite differences."""
    plant = _random_plant(5, ny=1, nw=1, nz=1, d22=False)
    gain = StaticGain("K", 1, 1, [-1.0]).set_bounds({"k": (None, -0.2)})
    structure = ControllerStructure((gain,), {"K": "y"}, {"u1": "K"}, plant.y)
    problem = TuningProblem(structure.augment(plant), structure, [Goal("T_wz", outputs=("z1",), inputs=("w1",))])
    x = problem.x_from_theta(np.array([-1.0]))
    ev = problem.evaluate(x)
    assert ev.stable, "the seeded plant must be stabilized by k = -1 for this check to mean anything"
    assert ev.goal_grads[0] == pytest.approx(_central_differences(problem, x, 0)[0], rel=1e-5)
    assert problem.reparam.to_theta(x)[0][0] == pytest.approx(-1.0)


def test_a_channel_that_is_identically_zero_has_norm_zero():
    """K S of a zero static gain on a stable plant is 0: no singular Hamiltonian, the start proceeds."""
    plant = _random_plant(4, d22=False)
    structure = output_feedback_structure(plant, 0)
    # z2 = D12 u only (C1 row and D11 row set to zero): the control-sensitivity channel
    P = GeneralizedPlant(A=plant.A, B1=plant.B1, B2=plant.B2, C1=np.vstack([plant.C1[:1], 0 * plant.C1[1:]]),
                         C2=plant.C2, D11=np.vstack([plant.D11[:1], 0 * plant.D11[1:]]), D12=plant.D12,
                         D21=plant.D21, D22=plant.D22)
    problem = TuningProblem(structure.augment(P), structure, [Goal("KS", outputs=("z2",), inputs=("w1", "w2"))])
    ev = problem.evaluate(problem.x_from_theta(np.zeros(2)))
    assert ev.stable and ev.goal_values[0] == 0.0


@pytest.mark.parametrize("n, m, p", [(1, 1, 1), (6, 1, 1), (12, 1, 1), (12, 3, 2), (15, 2, 4)])
def test_compiled_shifted_solves_agree_with_numpy(n, m, p):
    """The compiled LU of j omega I - A (the peak search's route where the modal form is ill-conditioned)
    against numpy's solve: the same algorithm (partial pivoting), so agreement to rounding, 1e-12 relative
    (measured up to 5e-13 on random systems), for G, dG/domega, the adjoint solve and the SISO slope."""
    from indihinf.synth.structured import shifted

    rng = np.random.default_rng(n * 100 + m * 10 + p)
    A = rng.standard_normal((n, n)) - 2.0 * np.eye(n)
    B, C, D = rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))
    omegas = np.array([0.0, 1e-3, 0.7, 3.0, 1e3])
    M = (1j * omegas)[:, None, None] * np.eye(n) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (omegas.size, n, m)))
    G, regular = shifted.responses(A, B, C, D, omegas)
    assert regular and np.abs(G - (C @ X + D)).max() <= 1e-12 * np.abs(C @ X + D).max()
    w = 0.7
    Mw = 1j * w * np.eye(n) - A
    G1, dG, regular = shifted.response_and_derivative(A, B, C, D, w)
    dG_ref = -1j * (C @ np.linalg.solve(Mw, np.linalg.solve(Mw, B)))
    assert regular and np.abs(dG - dG_ref).max() <= 1e-12 * np.abs(dG_ref).max()
    left, right = rng.standard_normal(n) + 1j * rng.standard_normal(n), rng.standard_normal(n) + 0j
    x, y, regular = shifted.adjoint_and_direct(A, w, left, right)
    assert regular and np.abs(x - np.linalg.solve(Mw.T, left)).max() <= 1e-12 * np.abs(x).max()
    assert np.abs(y - np.linalg.solve(Mw, right)).max() <= 1e-12 * np.abs(y).max()
    if m == p == 1:
        sigma, slope, regular = shifted.siso_sigma_and_slope(A, B, C, D, w)
        g, dg = G1[0, 0], dG[0, 0]
        assert sigma == pytest.approx(abs(g), rel=1e-14)
        assert slope == pytest.approx((np.conj(g) * dg).real / abs(g), rel=1e-12, abs=1e-14 * abs(dg))


def test_a_frequency_on_a_pole_is_reported_as_singular():
    """j omega I - A singular (omega = 2 on a pole at 2j) in the compiled solves: numpy's LinAlgError, as numpy's
    own solve raises, not a division by zero."""
    from indihinf.synth.structured.peaks import _responses

    A = np.array([[0.0, 2.0], [-2.0, 0.0]])
    B, C, D = np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    with pytest.raises(np.linalg.LinAlgError, match="Singular"):
        _responses(A, B, C, D, np.array([1.0, 2.0]), compiled=True)


def test_only_loops_without_a_modal_form_take_the_compiled_solves():
    """A loop with a modal form keeps numpy's solves (its designs follow the path they always did, bit for bit:
    COMPleib HE3 ends in another local minimum when the rounding changes); one without takes the compiled ones."""
    from indihinf.synth.structured.peaks import ChannelPeaks, modal_basis

    B, C, D = np.array([[1.0], [1.0]]), np.array([[1.0, 1.0]]), np.zeros((1, 1))
    for A, compiled in ((np.diag([-1.0, -2.0]), False), (np.array([[-1.0, 1.0], [0.0, -1.0]]), True)):
        poles, modal = modal_basis(A)
        peaks = ChannelPeaks(A, B, C, D, poles, modal=modal)
        assert peaks.resp.compiled is compiled and (modal is None) is compiled


def test_a_design_loads_the_compiled_solves_before_forking_only_where_a_start_needs_them():
    """The attitude ``reduced`` design's start loops all have a modal form (its workers never need the compiled
    solves, so the parent does not pay numba's start-up for them); the position design's have none."""
    needs = {}
    for name in ("attitude.yaml", "position.yaml"):
        plant, structure, goals, spec = _reduced_design(CONFIGS / name)
        problem = TuningProblem(structure.augment(plant), structure, goals)
        points, _ = start_points(structure, problem, spec.starts, spec.seed)
        needs[name] = [problem.solves_directly(x) for x in points]
    assert not any(needs["attitude.yaml"]) and all(needs["position.yaml"])


def test_loading_the_compiled_solves_loads_every_one():
    """``shifted.load`` runs before a multi-start forks its workers, so that none of them pays numba's loading of a
    solve on its first use: in a fresh process, every public compiled function has its code once it has run. The
    probe runs twice and the second is checked: a first run may compile into a cold cache, and compiling one
    function registers its siblings' signatures too, which would hide a function that ``load`` leaves out."""
    import subprocess
    import sys

    probe = ("from numba.core.registry import CPUDispatcher\n"
             "from indihinf.synth.structured import shifted\n"
             "shifted.load()\n"
             "print(sorted(n for n, f in vars(shifted).items()\n"
             "             if isinstance(f, CPUDispatcher) and not n.startswith('_') and not f.signatures))\n")
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_norm_of_a_defective_loop_by_direct_solves_matches_slycot():
    """A Jordan block (no eigenvector basis: every evaluation takes the direct solves) certified to 1e-7 by the
    level set, against SLICOT's AB13DD."""
    from indihinf.synth.structured.peaks import ChannelPeaks, modal_basis

    A = np.array([[-1.0, 1.0, 0.0, 0.0], [0.0, -1.0, 1.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, -0.05]])
    A[3, 2] = 3.0   # an oscillation-free but strongly peaked chain
    B, C, D = np.array([[0.0], [0.0], [1.0], [0.5]]), np.array([[1.0, -0.4, 0.2, 0.3]]), np.array([[0.01]])
    poles, modal = modal_basis(A)
    assert modal is None
    value = ChannelPeaks(A, B, C, D, poles, modal=modal).value
    assert value == pytest.approx(hinf_norm(A, B, C, D).value, rel=2e-7)


@pytest.mark.slow
def test_same_seed_same_controller_on_one_or_two_cores():
    plant = load_plant_file(DATA / "compleib" / "AC4.npz")
    structure = output_feedback_structure(plant, 1)
    goal = [Goal("T_wz", outputs=("z1", "z2"), inputs=("w1", "w2"))]
    serial = tune(plant, structure, goal, starts=4, seed=3, workers=1)
    parallel = tune(plant, structure, goal, starts=4, seed=3, workers=2)
    assert np.array_equal(serial.theta, parallel.theta)
    assert [s.soft for s in serial.starts] == [s.soft for s in parallel.starts]
    problem = TuningProblem(structure.augment(plant), structure, goal)
    other = start_points(structure, problem, 4, seed=4)[0]
    assert not np.allclose(other[1], start_points(structure, problem, 4, seed=3)[0][1])


@pytest.mark.slow
def test_hard_goal_is_met_and_soft_goals_minimized(attitude_plant):
    """pd_tuned of attitude.yaml: |KS| <= Wu hard; the soft maximum is then lower than the PD's 1.057."""
    structure = ControllerStructure(
        (StateSpaceBlock("K", 1, 2, 1),), {"K": "y"}, {"nu": "K"}, attitude_plant.y)
    goals = [g for g in _eq5_goals(attitude_plant, hard=("KS",)) if g.name != "Wd_S_di"]
    result = tune(attitude_plant, structure, goals, starts=3, seed=0, workers=1)
    assert result.hard_satisfied
    assert result.goals["KS"].value <= 1 + 1e-6
    assert result.gamma < 1.057


def _plant(A, B2, C2, nz=1):
    n = A.shape[0]
    return GeneralizedPlant(A=A, B1=np.eye(n)[:, :1], B2=B2, C1=np.vstack([np.eye(n)[:1], np.zeros((1, n))]),
                            C2=C2, D11=np.zeros((2, 1)), D12=np.array([[0.0], [1.0]]), D21=np.ones((C2.shape[0], 1)),
                            D22=np.zeros((C2.shape[0], 1)))


def test_static_feedback_cannot_stabilize_a_double_integrator_measured_in_position(tmp_path):
    """u = k x1 on x1'' = u gives s^2 - k: never asymptotically stable; every start must fail, exit 3."""
    P = _plant(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    path = tmp_path / "dint.npz"
    np.savez(path, **{k: getattr(P, k) for k in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21")})
    out = tmp_path / "out"
    result = runner.invoke(app, ["synth", str(path), "--order", "0", "--starts", "3", "--out", str(out)])
    assert result.exit_code == 3
    assert "no start of the structured synthesis stabilized" in result.output
    assert "raise the order" in result.output
    assert not out.exists()
    # one state more (a lead filter) does it
    ok = runner.invoke(app, ["synth", str(path), "--order", "1", "--starts", "3", "--out", str(out)])
    assert ok.exit_code == 0, ok.output


def test_unreachable_unstable_mode_is_named():
    P = _plant(np.diag([1.0, -2.0]), np.array([[0.0], [1.0]]), np.array([[1.0, 1.0]]))
    with pytest.raises(DesignError, match=r"plant pole \+1.*not reachable"):
        tune(P, output_feedback_structure(P, 0), [Goal("T_wz", outputs=("z1", "z2"), inputs=("w1",))], starts=2,
             workers=1)


def test_structure_naming_an_unknown_signal_is_a_design_error(write_config, tmp_path):
    path = write_config("bad.yaml", "input: K_mu - rate", "input: K_mu - pitch_rate")
    out = tmp_path / "out"
    result = runner.invoke(app, ["synth", str(path), "--out", str(out)])
    assert result.exit_code == 3
    assert "pitch_rate" in result.output and "known: e, rate" in result.output
    assert not out.exists()


@pytest.mark.parametrize("old, new, expected", [
    ("K_mu: {type: first_order,", "K_mu: {type: second_order,", "type"),
    ("start: {b1: 10.7, b0: 107.0, a0: 10.0}", "start: {b1: 10.7, kp: 1.0}", "'kp' is not a parameter"),
    ("      starts: 10          # the PD", "      starts: 0          # the PD", "starts"),
    ("      starts: 10          # the PD", "      screen_factor: 1\n      starts: 10          # the PD",
     "screen_factor"),
])
def test_bad_structured_config_names_the_field(write_config, tmp_path, old, new, expected):
    path = write_config("bad.yaml", old, new)
    result = runner.invoke(app, ["synth", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert expected in result.output
    assert "controllers.structured.reduced" in result.output


def test_a_start_that_runs_out_of_iterations_continues():
    """Every start stopped by max_iter is continued with a fresh metric: it ends lower than without the
    continuation, with the iterations of both counted, and on one worker as on two.
    Reference: AC4 static output feedback, HIFOO 3.5's 0.935467 (index.json), reached to 1e-4."""
    plant = load_plant_file(DATA / "compleib" / "AC4.npz")
    structure, goal = output_feedback_structure(plant, 0), [Goal("T_wz", outputs=plant.z, inputs=plant.w)]
    short = tune(plant, structure, goal, starts=2, seed=0, workers=1,
                 options=OptimizerOptions(max_iter=3, continue_iter=0))
    longer = tune(plant, structure, goal, starts=2, seed=0, workers=1,
                  options=OptimizerOptions(max_iter=3, continue_iter=100))
    assert all(s.status == "max_iter" for s in short.starts)
    assert all("after 3" in s.status and s.iterations > 3 for s in longer.starts)
    assert longer.gamma < short.gamma
    assert longer.gamma == pytest.approx(INDEX["AC4"]["hifoo_static_gamma"], rel=1e-4)
    two = tune(plant, structure, goal, starts=2, seed=0, workers=2,
               options=OptimizerOptions(max_iter=3, continue_iter=100))
    assert two.gamma == longer.gamma and two.best_start == longer.best_start


def test_each_start_keeps_a_timed_trace_across_its_continuation():
    """The trace behind the time-to-HIFOO's-gamma benchmark: one value per accepted step, the last the start's
    end value, times from the start's beginning that never decrease and never pass its time, the continuation's
    times after the first run's; time_to_reach finds the first entry at or below a value.
    Reference: AC4 static output feedback, HIFOO 3.5's 0.935467 (index.json)."""
    plant = load_plant_file(DATA / "compleib" / "AC4.npz")
    structure, goal = output_feedback_structure(plant, 0), [Goal("T_wz", outputs=plant.z, inputs=plant.w)]
    result = tune(plant, structure, goal, starts=2, seed=0, workers=1,
                  options=OptimizerOptions(max_iter=3, continue_iter=100))
    for start in result.starts:
        assert len(start.history) == len(start.history_time_s) > 4   # 3 steps, then the continuation's
        assert start.history[-1] == start.soft
        times = np.array(start.history_time_s)
        assert np.all(np.diff(times) >= 0) and times[-1] <= start.time_s
        target = start.history[4]   # first reached by the continuation's first step (or earlier)
        i = next(k for k, v in enumerate(start.history) if v <= target)
        assert start.time_to_reach(target) == start.history_time_s[i]
        assert start.time_to_reach(0.5 * start.soft) is None
        assert "history" not in start.to_dict()
    best = result.starts[result.best_start]
    assert best.time_to_reach(INDEX["AC4"]["hifoo_static_gamma"] * 1.01) is not None


def _reduced_design(path=CONFIGS / "attitude.yaml"):
    """Plant, structure, goals and spec of a config's ``reduced`` design."""
    from indihinf.synth.structured import from_config

    cfg = load_design_config(path)
    plant = loop_model(cfg, path).design
    spec = cfg.controllers.structured["reduced"]
    built = from_config(spec, plant, cfg.residualize_above_rad_s)
    return plant, built.structure, built.goals, spec


def test_a_paused_run_resumes_as_if_it_never_paused():
    """The screening pauses every start and resumes the survivors, possibly in another process: the resumed run
    must take exactly the steps of a run that never paused (bit for bit: points, values, counts, status)."""
    import pickle

    from indihinf.synth.structured.optimizer import minimize

    plant, structure, goals, spec = _reduced_design()
    problem = TuningProblem(structure.augment(plant), structure, goals)
    x0 = start_points(structure, problem, 6, seed=spec.seed)[0][5]     # the best start of the shipped design
    options = OptimizerOptions(max_iter=60, continue_iter=0)
    straight = minimize(problem, x0, options)
    paused = minimize(problem, x0, options, pause_after=7)
    assert paused.status == "paused" and paused.iterations == 7
    assert paused.merit == straight.history[len(paused.history) - 1]
    state = pickle.loads(pickle.dumps(paused.paused))
    resumed = minimize(problem, None, options, resume=state)
    assert np.array_equal(resumed.x, straight.x)
    assert resumed.history == straight.history
    assert (resumed.iterations, resumed.evaluations, resumed.status) == \
        (straight.iterations, straight.evaluations, straight.status)
    assert resumed.soft == straight.soft and resumed.time_s >= paused.time_s


@pytest.mark.slow
def test_screening_abandons_only_the_starts_stuck_far_above_and_keeps_the_answer():
    """The shipped attitude ``reduced`` design with screening (10 iterations, factor 100: the default) and
    without. Unscreened, five of the starts end in a local minimum near 189, 200 times gamma (a K_mu pole near
    4400 rad/s); after 10 iterations they stand more than 100 times above the lowest start and are abandoned.
    The answer is the same bit for bit; every start kept is unchanged; on one core or two."""
    plant, structure, goals, spec = _reduced_design()
    options = OptimizerOptions(max_iter=spec.max_iterations, continue_iter=0, screen_iter=10, screen_factor=100.0)
    screened = tune(plant, structure, goals, starts=spec.starts, seed=spec.seed, workers=1, options=options)
    full = tune(plant, structure, goals, starts=spec.starts, seed=spec.seed, workers=1,
                options=OptimizerOptions(max_iter=spec.max_iterations, continue_iter=0, screen_iter=0))
    abandoned = [s.index for s in screened.starts if s.status.startswith("abandoned after 10 iterations")]
    assert abandoned == [1, 2, 6, 8, 9]
    assert all(full.starts[i].soft > 150 * full.gamma for i in abandoned)
    assert all(screened.starts[i].soft > 100 * min(s.history[10] for s in screened.starts) for i in abandoned)
    for kept, unscreened in zip(screened.starts, full.starts):
        if kept.index not in abandoned:
            assert (kept.soft, kept.iterations, kept.evaluations) == \
                (unscreened.soft, unscreened.iterations, unscreened.evaluations)
    assert np.array_equal(screened.theta, full.theta) and screened.gamma == full.gamma
    assert screened.best_start == full.best_start == 5
    assert screened.gamma == pytest.approx(0.9461039, rel=1e-7)     # the README's figure of this design
    two = tune(plant, structure, goals, starts=spec.starts, seed=spec.seed, workers=2, options=options)
    assert np.array_equal(two.theta, screened.theta) and [s.status for s in two.starts] == \
        [s.status for s in screened.starts]


@pytest.mark.slow
def test_a_start_far_above_after_ten_iterations_can_still_end_near_the_best():
    """Why the screening never abandons the given start, and why it is a heuristic for the random ones: on the
    shipped experimental attitude ``reduced`` design (10 starts, seed 0, no screening) the given start stands
    more than 100 times above the lowest start after 10 iterations and still ends within 7 % of gamma (with the
    identified motor time constant of the pipeline's experimental stage it is the best start: see the next
    test), and start 6 sits near the poor local minimum of 37 (40 times gamma) for 20 iterations before ending
    within 7 %."""
    plant, structure, goals, spec = _reduced_design(CONFIGS / "experimental" / "attitude.yaml")
    result = tune(plant, structure, goals, starts=spec.starts, seed=spec.seed,
                  options=OptimizerOptions(max_iter=spec.max_iterations, continue_iter=0, screen_iter=0))
    lowest_at_10 = min(s.history[min(10, len(s.history) - 1)] for s in result.starts if s.history)
    given, sixth = result.starts[0], result.starts[6]
    assert given.history[10] > 100 * lowest_at_10 and given.soft < 1.07 * result.gamma
    assert all(30 < v < 45 for v in sixth.history[20:41]) and sixth.soft < 1.07 * result.gamma


@pytest.mark.slow
def test_the_screening_keeps_the_given_start_that_ends_best(write_config):
    """The experimental attitude ``reduced`` design with the motor time constant the pipeline's identification
    stage finds (0.0389369 s; the config's own is 1/25.65 s), screened as by default (10 iterations, factor
    100): after 10 iterations the given start stands more than 100 times above the lowest, yet it ends best
    (0.8488082, against 0.8696 for the best random start). The screening abandons random starts only, so it
    keeps that answer; were the given start screened like the others, the design would end 2.5 % higher."""
    path = write_config("identified.yaml", "tau_m_s: 0.038986354775828460", "tau_m_s: 0.0389369",
                        base="experimental/attitude.yaml")
    plant, structure, goals, spec = _reduced_design(path)
    result = tune(plant, structure, goals, starts=spec.starts, seed=spec.seed, workers=1,
                  options=OptimizerOptions(max_iter=spec.max_iterations, continue_iter=0))
    given, lowest_at_10 = result.starts[0], min(s.history[10] for s in result.starts)
    assert given.kind == "given" and given.history[10] > 100 * lowest_at_10
    assert result.best_start == 0 and result.gamma == pytest.approx(0.8488082, rel=1e-6)
    abandoned = [s for s in result.starts if s.status.startswith("abandoned")]
    assert abandoned and all(s.kind == "random" for s in abandoned)
    kept_random = [s.soft for s in result.starts if s.kind == "random" and s not in abandoned]
    assert min(kept_random) > 1.02 * result.gamma


@pytest.mark.slow
@pytest.mark.parametrize("name", ["AC4", "HE1", "AC7", "NN2", "REA2"])
def test_static_output_feedback_matches_hifoo(name):
    """gamma within 5 % of HIFOO 3.5 (index.json), a stabilizing K, recomputed independently."""
    plant = load_plant_file(DATA / "compleib" / f"{name}.npz")
    result = tune(plant, output_feedback_structure(plant, 0), [Goal("T_wz", outputs=plant.z,
                                                                    inputs=plant.w)], starts=6, seed=0)
    K = result.controller
    recomputed = hinf_norm(*closed_loop_of(plant, K))
    assert recomputed.stable
    assert recomputed.value == pytest.approx(result.gamma, rel=1e-6)
    assert result.gamma <= 1.05 * INDEX[name]["hifoo_static_gamma"]


@pytest.mark.slow
def test_full_order_structured_reaches_the_lmi_gamma_on_a_regular_plant():
    """AC4 (D12, D21 full rank: the optimum is attained by a finite controller): within 1 %."""
    plant = load_plant_file(DATA / "compleib" / "AC4.npz")
    lmi = lmi_hinf_synthesis(plant)
    goal = Goal("T_wz", outputs=("z1", "z2"), inputs=("w1", "w2"))
    result = tune(plant, output_feedback_structure(plant, plant.nx), [goal],
                  starts=6, seed=0)
    assert result.gamma <= 1.01 * lmi.gamma


@pytest.mark.slow
def test_parameter_bounds_are_respected(write_config, tmp_path):
    """controllers.structured.<name>.blocks.<block>.bounds: the tuned K_Omega pole stays in [5, 50] rad/s and
    the outer high-frequency gain b1 below 8 (the unbounded design has a0 ~ 0 and b1 ~ 10)."""
    path = write_config("bounded.yaml", "K_mu: {type: first_order, input: e, start: {b1: 10.7, b0: 107.0, a0: 10.0}}",
                        "K_mu: {type: first_order, input: e, start: {b1: 7.0, b0: 70.0, a0: 10.0}, "
                        "bounds: {b1: [null, 8.0]}}")
    text = path.read_text().replace(
        "K_Omega: {type: first_order, input: K_mu - rate, start: {b1: 28.0, b0: 280.0, a0: 10.0}}",
        "K_Omega: {type: first_order, input: K_mu - rate, start: {b1: 28.0, b0: 280.0, a0: 10.0}, "
        "bounds: {a0: [5.0, 50.0]}}")
    path.write_text(text)
    config = load_design_config(path)
    from indihinf.synth.structured import from_config

    plant = loop_model(config, path).design
    spec = from_config(config.controllers.structured["reduced"], plant)
    structure, goals = spec.structure, spec.goals
    result = tune(plant, structure, goals, starts=3, seed=0, workers=1)
    assert 5.0 - 1e-9 <= result.blocks["K_Omega"]["a0"] <= 50.0 + 1e-9
    assert result.blocks["K_mu"]["b1"] <= 8.0 + 1e-9
    assert result.hard_satisfied

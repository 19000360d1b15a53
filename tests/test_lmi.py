"""Tests of indihinf.synth.lmi (Gahinet-Apkarian LMI H-infinity synthesis).

Sources: reference attitude plant from the project brief (python-control hinfsyn
with 1e-4 / 1e-5 fictitious rate noise gives 1.41551 / 1.41542, so the noise-free
infimum is about 1.4154); COMPleib 1.1 plants in tests/data/compleib.
Agreement with hinfsyn and COMPleib is in test_lmi_reference.py.
"""

import time

import numpy as np
import pytest
from conftest import DATA

from indihinf.errors import DesignError, InputError
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant, load_plant_file
from indihinf.synth.lmi import MAX_FLOPS_PER_SOLVE, LmiProgress, lmi_hinf_synthesis, lmi_size


def compleib_plant(name):
    return load_plant_file(DATA / "compleib" / f"{name}.npz")


def attitude_plant():
    tau = 1 / 53.94; Ms = 2; wb = 2 * np.pi * 1.8; eps = 1e-4; Md = 400; Wu = 800; Wn = 0.1
    A = np.zeros((4, 4)); A[0, 0] = -1 / tau; A[1, 0] = 1; A[2, 1] = 1
    aw = -wb * eps; cw = wb - wb * eps / Ms; dw = 1 / Ms
    A[3, 3] = aw; A[3, 2] = -1.0
    B1 = np.zeros((4, 3)); B1[0, 1] = Md / tau; B1[3, 0] = 1; B1[3, 2] = -1
    B2 = np.zeros((4, 1)); B2[0, 0] = 1 / tau
    C1 = np.zeros((3, 4)); C1[0, 3] = cw; C1[0, 2] = -dw; C1[2, 2] = Wn
    D11 = np.zeros((3, 3)); D11[0, 0] = dw; D11[0, 2] = -dw; D11[2, 2] = Wn
    D12 = np.zeros((3, 1)); D12[1, 0] = 1 / Wu
    C2 = np.zeros((2, 4)); C2[0, 2] = -1; C2[1, 1] = 1
    D21 = np.zeros((2, 3)); D21[0, 0] = 1; D21[0, 2] = -1
    return plant_of(A, B1, B2, C1, C2, D11, D12, D21)


def plant_of(A, B1, B2, C1, C2, D11, D12, D21):
    return GeneralizedPlant(A, B1, B2, C1, C2, D11, D12, D21, np.zeros((C2.shape[0], B2.shape[1])))


def test_input_error_names_matrix():
    mats = dict(zip(("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22"), attitude_plant().matrices()))
    mats["D12"] = np.zeros((2, 1))  # wrong number of rows
    with pytest.raises(InputError, match=r"D12 must be 3x1 to match .* is 2x1"):
        GeneralizedPlant(**mats)


def test_lmi_needs_a_generalized_plant():
    with pytest.raises(InputError, match="needs a GeneralizedPlant"):
        lmi_hinf_synthesis(attitude_plant().matrices())


def test_design_error_unstabilizable():
    A = np.diag([1.0, -1.0]); B1 = np.eye(2); B2 = np.array([[0.0], [1.0]])
    C1 = np.eye(2); C2 = np.eye(2); D11 = np.zeros((2, 2)); D12 = np.array([[0.0], [1.0]])
    D21 = np.eye(2)
    with pytest.raises(DesignError, match="not controllable from u"):
        lmi_hinf_synthesis(plant_of(A, B1, B2, C1, C2, D11, D12, D21))


# Acceptance: within 0.5 % of the Riccati value 1.4155 (1e-4 rate noise); the
# noise-free infimum is no larger (about 1.4154), so 1.4155 * 1.005 bounds what we must reach.
ATTITUDE_REFERENCE_GAMMA = 1.4155


@pytest.mark.slow
def test_attitude_full_order_near_the_riccati_value():
    plant = attitude_plant()
    result = lmi_hinf_synthesis(plant)
    assert result.gamma <= ATTITUDE_REFERENCE_GAMMA * 1.005
    # cannot beat the infimum (hinfsyn with 1e-5 rate noise: 1.41542, so no less than ~1.4154)
    assert result.gamma >= 1.4150
    assert result.controller.order == 4
    # the reported gamma is the returned controller's, recomputed here on the closed loop (rel. 1e-6: the two
    # norm routines' tolerance), and it is the best stabilizing candidate within accept_rtol (2e-3)
    recomputed = hinf_norm(*closed_loop_of(plant, result.controller))
    assert recomputed.stable
    assert recomputed.value == pytest.approx(result.gamma, rel=1e-6)
    best = min(c.gamma for c in result.candidates)
    assert best <= result.gamma <= best * (1 + 2e-3)


def test_infeasible_plant_is_a_design_error_naming_the_mode():
    # an integrator in the weight that u cannot reach: the classic "imaginary-axis pole no weight sees"
    A = np.array([[0.0, 0.0], [0.0, -1.0]]); B1 = np.eye(2); B2 = np.array([[0.0], [1.0]])
    C1 = np.eye(2); C2 = np.eye(2); D11 = np.zeros((2, 2)); D12 = np.array([[0.0], [1.0]]); D21 = np.eye(2)
    with pytest.raises(DesignError, match=r"s = 0\+0j.*not controllable from u"):
        lmi_hinf_synthesis(plant_of(A, B1, B2, C1, C2, D11, D12, D21))


def _chain_plant(n):
    """A stable n-state chain with one disturbance, control, output and measurement (size tests only)."""
    A = -np.eye(n) + np.diag(np.ones(n - 1), -1)
    e1, en = np.eye(n)[:, :1], np.eye(n)[:, -1:]
    return GeneralizedPlant(A, e1, e1, en.T, en.T, np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)),
                            np.zeros((1, 1)))


@pytest.mark.parametrize("n", [50, 200])
def test_a_plant_too_large_for_the_lmi_is_refused_at_once(n):
    """Measured before the guard: 50 states ran past 300 s, 200 states aborted on a 53 GB allocation."""
    calls = []
    t0 = time.perf_counter()
    with pytest.raises(DesignError, match=rf"{n}-state plant is too large: .* GiB .*limits.*--order K"):
        lmi_hinf_synthesis(_chain_plant(n), progress=calls.append)
    assert time.perf_counter() - t0 < 1.0  # refused before anything is built
    assert calls == []


def test_the_size_estimate_grows_like_the_interior_point_system():
    small, position, large = (lmi_size(_chain_plant(n)) for n in (4, 11, 50))
    # 11 states: 2 nx^2 + ... = 290 scalar variables, LMI of 2*11 + 1 + 1 rows
    assert (position.variables, position.lmi_rows) == (11 * 12 + 121 + 11 + 11 + 1 + 2, 24)
    assert small.flops_per_solve < position.flops_per_solve < MAX_FLOPS_PER_SOLVE < large.flops_per_solve
    # the largest shipped COMPleib plant (NN11, 16 states) stays well within the default limit
    assert lmi_size(compleib_plant("NN11")).flops_per_solve < MAX_FLOPS_PER_SOLVE / 5


def test_progress_is_reported_after_every_solve():
    calls = []
    result = lmi_hinf_synthesis(_chain_plant(3), progress=calls.append)
    assert [c.solves for c in calls] == list(range(1, len(calls) + 1))
    assert all(isinstance(c, LmiProgress) and c.elapsed_s >= 0 for c in calls)
    # every verified candidate came from a reported solve, and the levels reported are the candidates' levels
    assert len(calls) >= len(result.candidates)
    reported = {(c.stage, c.kind): c.gamma_lmi for c in calls}
    for cand in result.candidates:
        assert reported[(cand.stage, cand.kind)] == pytest.approx(cand.gamma_lmi, rel=1e-12)


def test_the_relaxed_directions_do_not_change_the_projected_filter_lmi():
    # the paper's attitude plant measures the rate without noise: Y + k C_r' C_r leaves the projected filter
    # LMI unchanged (C_r x = 0 on the null space of [C2 D21]); checked at a random Y to rounding of the 1e6 terms
    from indihinf.synth.lmi import _balance, _ProjectionLmi

    A, B1, B2, C1, C2, D11, D12, D21, _ = load_plant_file(DATA / "paper_attitude_plant.npz").matrices()
    p = _balance(A, B1, B2, C1, C2, D11, D12, D21)
    proj = _ProjectionLmi(p, 1e-8)
    assert proj.Cr.shape[0] == 1 and proj.Br.shape[1] == 0 and proj.singular
    NS = np.linalg.svd(np.hstack([p.C2, p.D21]))[2][p.C2.shape[0]:].T  # null space of [C2 D21]

    def projected(Y):
        nw = p.B1.shape[1]
        M = np.block([[p.A.T @ Y + Y @ p.A, Y @ p.B1], [p.B1.T @ Y, np.zeros((nw, nw))]])
        return NS.T @ M @ NS

    Y = np.random.default_rng(1).normal(size=(4, 4))
    Y = Y + Y.T
    grown = projected(Y + 1e6 * proj.Cr.T @ proj.Cr)
    assert np.allclose(grown, projected(Y), rtol=0, atol=1e-6)
    assert not np.allclose(projected(Y + 1e6 * np.eye(4)), projected(Y))  # a direction that is seen


@pytest.mark.slow
def test_paper_attitude_plant_by_the_projection_form():
    # the noise-free rate (singular): old bounded-variable formulation 1.4201 (+0.33 % over hinfsyn's 1.4155 with a
    # fictitious 1e-4 rate noise); the projection stage in the plant's own frequency units reaches 1.4179 (best
    # candidate 1.4174); in units of its fastest pole (53.94 rad/s) 1.41632, so within 0.1 % of 1.4155 is asserted,
    # and no less than the noise-free infimum (about 1.4154)
    plant = load_plant_file(DATA / "paper_attitude_plant.npz")
    result = lmi_hinf_synthesis(plant)
    assert 1.4150 <= result.gamma <= ATTITUDE_REFERENCE_GAMMA * 1.001
    assert result.candidates[0].stage.startswith("projection")
    chosen = next(c for c in result.candidates if c.controller is result.controller)
    assert chosen.stage == "projection H2-balanced, time x53.94"
    recomputed = hinf_norm(*closed_loop_of(plant, result.controller))
    assert recomputed.stable and recomputed.value == pytest.approx(result.gamma, rel=1e-6)
    # without the time-scaled coordinates: the previous 1.41793 (+0.17 %)
    plain = lmi_hinf_synthesis(plant, projection_time_scales=())
    assert plain.gamma > ATTITUDE_REFERENCE_GAMMA * 1.001
    assert plain.gamma == pytest.approx(1.41793, rel=1e-4)


@pytest.mark.slow
def test_position_skips_the_balanced_coordinates_where_the_solver_would_fail():
    # configs/position.yaml: the H2 Riccati solutions have condition number 6.7e11 in the TB01ID coordinates (the
    # solver failed there, a third of the time); predicted, those coordinates are not tried and gamma is unchanged
    from pathlib import Path

    from indihinf.config import load_design_config
    from indihinf.lti.loops import full_order_plant
    from indihinf.synth.inner import loop_model

    path = Path(__file__).resolve().parents[1] / "configs" / "position.yaml"
    cfg = load_design_config(path)
    plant = full_order_plant(cfg, loop_model(cfg, path))
    calls = []
    result = lmi_hinf_synthesis(plant, progress=calls.append)
    assert all(c.stage != "projection" for c in calls)  # no solve in the TB01ID coordinates
    assert any("condition number" in n for n in result.notes)
    assert result.gamma == pytest.approx(2.14687, rel=1e-4)  # as when the failing solve was made (measured)


def test_a_controller_of_the_time_scaled_plant_is_unscaled_to_the_same_closed_loop_norm():
    # P(w0 s) with the states balanced anew and u, y scaled: a controller K~ of it is K~(s / w0) of the plant, and
    # the closed loop's norm is the same (to the norm routines' 1e-6); checked with a controller of the plant
    # mapped into the scaled units and back
    from indihinf.lti.controller import Controller
    from indihinf.synth.lmi import _time_scaled_balance, _unscale

    plant = load_plant_file(DATA / "paper_attitude_plant.npz")
    A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
    # u = y1 - y2 (y1 = -attitude, y2 = rate: a PD, stable as 53.94 kd > kp) and a filtered path from y1
    K = Controller(A=np.array([[-200.0]]), B=np.array([[200.0, 0.0]]), C=np.array([[0.1]]),
                   D=np.array([[1.0, -1.0]]), inputs=plant.y, outputs=plant.u)
    reference = hinf_norm(*closed_loop_of(plant, K))
    assert reference.stable
    w0 = 53.94
    q = _time_scaled_balance(A, B1, B2, C1, C2, D11, D12, D21, w0)
    assert q.time_scale == w0
    # K~ in the scaled units: s -> w0 s, and the u / y scalings of q undone
    root = np.sqrt(w0)
    Kt = (K.A / w0, K.B / root / q.sy, (K.C / root) / q.su[:, None], K.D / q.sy / q.su[:, None])
    scaled = GeneralizedPlant(q.A, q.B1, q.B2, q.C1, q.C2, q.D11, q.D12, q.D21, np.zeros_like(D22),
                              w=plant.w, u=plant.u, z=plant.z, y=plant.y)
    in_scaled_units = hinf_norm(*closed_loop_of(scaled, Controller(*Kt, inputs=plant.y, outputs=plant.u)))
    assert in_scaled_units.stable and in_scaled_units.value == pytest.approx(reference.value, rel=1e-6)
    back = _unscale(q, D22, *Kt)
    for got, want in zip(back, (K.A, K.B, K.C, K.D)):
        assert np.allclose(got, want, rtol=1e-12, atol=0)

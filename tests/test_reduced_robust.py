"""``reduced_robust`` of configs/attitude.yaml and configs/position.yaml against its design requirements,
recomputed on a loop built here from transfer functions (not through indihinf.lti.mismatch or the robust
analysis):

* the INDI loop with the vehicle off its model: the law uses A_m(s) = 1/(tau s + 1), the vehicle has the
  effectiveness k (true over modelled), A_t(s) = 1/(rho tau s + 1) and gets the command after a delay T (D(s) =
  exp(-s T), here its Pade approximation of order 5, where the library uses order 3); H(s) filters the actuator
  model and the measured acceleration, so nu -> omega_dot = k A_t D / (1 - H A_m + k H A_t D);
* the box: k in [0.7, 1.3], rho (true over modelled time constant) in [1, 2], T in [0, 4 ms] for the attitude
  design (the position design's box has no delay), on a 7 x 6 x 3 grid with its vertices, and stability on a
  finer 13 x 11 x 5 grid;
* requirements: nominal balanced disk margin >= 0.76 (1/||S - 1/2||, from the frequency response of L = -K G on a
  dense grid here, against lti.margins' value in synth.json); closed-loop stability at every point; the peak
  roll after a unit step on the input disturbance (added to nu) at most half the PD's at the same point (where
  the PD itself is unstable the requirement holds for any stable design).

The position design cannot meet every point (its PD attitude loop is itself unstable in one corner of the
box); it ships the best point of the front of indihinf.synth.structured.front, and its test checks what that
point claims: every requirement wherever the attitude loop it holds is stable, and that corner small.
"""

import json

import control as ct
import numpy as np
import pytest

from indihinf.lti.analysis import step_samples
from indihinf.lti.controller import Controller

K_RANGE, RHO_RANGE, DELAY_RANGE_S = (0.7, 1.3), (1.0, 2.0), (0.0, 0.004)
PADE_ORDER = 5


def _controller(doc: dict, name: str) -> ct.StateSpace:
    """u = K [e, rate] as synth.json holds it (continuous)."""
    K = Controller.from_dict(doc["controllers"][name]["continuous"])
    assert K.inputs == ("e", "rate")
    return ct.ss(K.A, K.B, K.C, K.D) if K.order else ct.ss([], [], [], K.D)


def _nu_to_accel(k: float, rho: float, tau: float, wn: float, zeta: float, delay_s: float = 0.0
                 ) -> ct.TransferFunction:
    s = ct.tf("s")
    A_m, A_t = 1 / (tau * s + 1), 1 / (rho * tau * s + 1)
    H = wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)
    D = ct.tf(*ct.pade(delay_s, PADE_ORDER)) if delay_s > 0 else ct.tf(1, 1)
    return ct.minreal(k * A_t * D / (1 - H * A_m + k * H * A_t * D), verbose=False)


def _measured(G: ct.TransferFunction) -> ct.StateSpace:
    """u -> [e, rate] of a double integrator behind G, r = 0: e = -angle, rate = G u / s."""
    s = ct.tf("s")
    return ct.ss(ct.tf([[(-G / s ** 2).num[0][0]], [(G / s).num[0][0]]],
                       [[(-G / s ** 2).den[0][0]], [(G / s).den[0][0]]]))


def _attitude_plant(k: float, rho: float, plant: dict, delay_s: float = 0.0) -> ct.StateSpace:
    """u (= nu + d_i) -> [e, rate] with r = 0: e = -phi, rate = p."""
    return _measured(_nu_to_accel(k, rho, plant["tau_m_s"], plant["filter"]["omega_n_rad_s"],
                                  plant["filter"]["zeta"], delay_s))


def _closed(G: ct.StateSpace, K: ct.StateSpace) -> ct.StateSpace:
    """d_i -> [e, rate] of u = d_i + K y (the INDI virtual input nu = K y)."""
    return ct.feedback(G, K, sign=+1)


def _stable(cl: ct.StateSpace) -> bool:
    return bool(np.linalg.eigvals(cl.A).real.max() < 0)


def _step_output(sys: ct.StateSpace, t: np.ndarray) -> np.ndarray:
    """``ct.step_response(sys, t).outputs`` of a single-input single-output system on the evenly spaced t from 0:
    the same exact discretization (python-control takes its input as interpolated linearly, which for a constant
    input is the zero-order hold), by the library's doubling (``lti.analysis.step_samples``); it agrees with
    python-control to round-off (test_step_output_is_python_controls_step_response)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    return (step_samples(A, B[:, 0], C, t[1] - t[0], len(t)) + D).ravel()


def _peak_roll(cl: ct.StateSpace, horizon_s: float = 5.0) -> float:
    if not _stable(cl):
        return np.inf
    t = np.linspace(0, horizon_s, 20001)
    return float(np.abs(_step_output(cl[0, 0], t)).max())  # |e| = |phi|


def _disk_margin(G: ct.StateSpace, K: ct.StateSpace) -> float:
    """1 / max |S - 1/2| over a dense grid, S = 1/(1 + L), L = -K G."""
    w = np.logspace(-3, 4, 40001)
    L = -(K * G)
    resp = L.frequency_response(w).complex.squeeze()
    return float(1 / np.abs(1 / (1 + resp) - 0.5).max())


def test_step_output_is_python_controls_step_response():
    """_step_output against ct.step_response on closed loops of the kind the tests below take (the PD of
    configs/attitude.yaml on mismatched plants with and without delay), on both horizons: equal to 1e-12 of the
    peak (round-off)."""
    import yaml
    from conftest import CONFIGS

    attitude = yaml.safe_load((CONFIGS / "attitude.yaml").read_text())
    plant, gains = attitude["plant"], attitude["controllers"]["pd"]
    pd = ct.ss([], [], [], [[gains["K_angle"] * gains["K_rate"], -gains["K_rate"]]])
    for (k, rho, T), horizon_s in zip([(1.0, 1.0, 0.0), (0.8, 1.5, 0.0), (1.3, 1.0, 0.002)], (5.0, 40.0, 5.0)):
        cl = _closed(_attitude_plant(k, rho, plant, T), pd)
        assert _stable(cl) and cl.nstates >= 3 + 2 * (T > 0)
        t = np.linspace(0, horizon_s, 20001)
        expected = ct.step_response(cl[0, 0], t).outputs
        got = _step_output(cl[0, 0], t)
        assert got.shape == expected.shape
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


@pytest.fixture(scope="module")
def attitude(attitude_synth_dir):
    doc = json.loads((attitude_synth_dir / "synth.json").read_text())
    return doc, doc["config"]["plant"]


def _grid(nk: int, nr: int):
    return [(k, r) for k in np.linspace(*K_RANGE, nk) for r in np.linspace(*RHO_RANGE, nr)]


def _grid_with_delay(nk: int, nr: int, nt: int):
    return [(k, r, T) for k, r in _grid(nk, nr) for T in np.linspace(*DELAY_RANGE_S, nt)]


@pytest.mark.slow
def test_attitude_reduced_robust_meets_its_requirements_on_the_box(attitude):
    doc, plant = attitude
    box = doc["config"]["uncertainty"]     # the box tested here is the one the design was made for
    got = [(r["min"], r["max"]) for r in (box["effectiveness_scale"]["roll"], box["effectiveness_scale"]["pitch"],
                                          box["tau_m_ratio"], box["command_delay_s"])]
    assert got == [K_RANGE, K_RANGE, RHO_RANGE, DELAY_RANGE_S]
    K, pd = _controller(doc, "reduced_robust"), _controller(doc, "pd")
    nominal = _attitude_plant(1.0, 1.0, plant)
    alpha = _disk_margin(nominal, K)
    assert alpha == pytest.approx(doc["controllers"]["reduced_robust"]["margins"]["disk_margin"], rel=1e-3)
    assert alpha >= 0.76 * (1 - 1e-3)
    plants = {}     # the coarse grid's points are points of the fine one: each plant built once
    for k, rho, T in _grid_with_delay(13, 11, 5):
        plants[k, rho, T] = _attitude_plant(k, rho, plant, T)
        assert _stable(_closed(plants[k, rho, T], K)), (k, rho, T)
    for k, rho, T in _grid_with_delay(7, 6, 3):
        G = plants[k, rho, T] if (k, rho, T) in plants else _attitude_plant(k, rho, plant, T)
        robust, reference = _peak_roll(_closed(G, K)), _peak_roll(_closed(G, pd))
        assert robust <= 0.5 * reference, (k, rho, T, robust, reference)



def _position_plant(k: float, rho: float, attitude_plant: dict, K_e: float, K_r: float) -> ct.StateSpace:
    """u (= nu + d_i) -> [e, rate] of the position loop, r = 0. The guidance INDI law makes nu -> a_x the closed
    attitude loop T(s) = theta / theta_c (the same H(s) on theta and on a_x = -g theta cancel), here closed with
    the mismatched attitude plant and the attitude controller u = K_e (theta_c - theta) + K_r p."""
    s = ct.tf("s")
    G = _nu_to_accel(k, rho, attitude_plant["tau_m_s"], attitude_plant["filter"]["omega_n_rad_s"],
                     attitude_plant["filter"]["zeta"])
    T = ct.minreal(K_e * G / s ** 2 / (1 + K_e * G / s ** 2 - K_r * G / s), verbose=False)
    return _measured(T)


@pytest.fixture(scope="module")
def position(position_synth_dir):
    import yaml
    from conftest import CONFIGS

    attitude = yaml.safe_load((CONFIGS / "attitude.yaml").read_text())
    return json.loads((position_synth_dir / "synth.json").read_text()), attitude


@pytest.mark.slow
def test_position_reduced_robust_meets_its_requirements_wherever_its_attitude_loop_is_stable(position):
    """The position design holds the PD attitude loop (plant.inner_loop); at k = 0.7 with a time constant near
    twice the modelled one that loop is itself unstable, which no outer design with a usable margin stabilizes
    (the front in configs/position.yaml's comment): the requirements are checked wherever it is stable, and
    the unstable corner is checked to be that small."""
    doc, attitude = position
    plant, pd_gains = attitude["plant"], attitude["controllers"]["pd"]
    K_e, K_r = pd_gains["K_angle"] * pd_gains["K_rate"], -pd_gains["K_rate"]
    attitude_pd = ct.ss([], [], [], [[K_e, K_r]])
    K, pd = _controller(doc, "reduced_robust"), _controller(doc, "pd")
    alpha = _disk_margin(_position_plant(1.0, 1.0, plant, K_e, K_r), K)
    assert alpha == pytest.approx(doc["controllers"]["reduced_robust"]["margins"]["disk_margin"], rel=1e-3)
    assert alpha >= 0.76 * (1 - 1e-3)
    corner, plants = [], {}     # the coarse grid's points are points of the fine one: each plant built once
    for k, rho in _grid(13, 11):
        if not _stable(_closed(_attitude_plant(k, rho, plant), attitude_pd)):
            corner.append((k, rho))
            continue
        plants[k, rho] = _position_plant(k, rho, plant, K_e, K_r)
        assert _stable(_closed(plants[k, rho], K)), (k, rho)
    assert corner and all(k <= 0.75 and rho >= 1.9 for k, rho in corner)
    for k, rho in _grid(7, 6):
        if (k, rho) in corner or not _stable(_closed(_attitude_plant(k, rho, plant), attitude_pd)):
            continue
        G = plants[k, rho] if (k, rho) in plants else _position_plant(k, rho, plant, K_e, K_r)
        robust, reference = _peak_roll(_closed(G, K), 40.0), _peak_roll(_closed(G, pd), 40.0)
        assert robust <= 0.5 * reference, (k, rho, robust, reference)

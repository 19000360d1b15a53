"""Tests for indihinf.lti.norms.

References: analytic norms of first/second-order systems (the resonant peak
1/(2 zeta sqrt(1 - zeta^2)) at wn sqrt(1 - 2 zeta^2), e.g. Ogata, "Modern
Control Engineering", 5th ed., Sec. 7-2), SLICOT AB13DD vs the independent
Hamiltonian iteration, and dense frequency grids (which can only
under-estimate the norm).
"""

import json

import numpy as np
import pytest
from scipy.signal import cont2discrete

from indihinf.errors import InputError
from indihinf.lti.controller import Controller
from indihinf.lti.norms import (
    STABILITY_RTOL,
    HinfNorm,
    as_matrix,
    closed_loop,
    discrete_hinf_norm,
    hinf_norm,
    hinf_norm_bisection,
    is_stable,
    stability_threshold,
)
from indihinf.lti.plant import GeneralizedPlant, closed_loop_of

from conftest import DATA

BOTH = [hinf_norm, hinf_norm_bisection]


def _sigma_max(A, B, C, D, s):
    n = A.shape[0]
    G = C @ np.linalg.solve(s * np.eye(n) - A, B) + D
    return np.linalg.norm(G, 2)


def _random_stable(rng, n, m, p, with_d):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    return A, B, C, D


@pytest.mark.parametrize("fn", BOTH)
def test_first_order_lowpass(fn):
    # 1/(s+1): |G| = 1/sqrt(1 + w^2), peak 1 at DC (analytic).
    r = fn([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    assert isinstance(r, HinfNorm) and r.stable
    assert r.value == pytest.approx(1.0, rel=1e-9)
    assert r.peak_frequency == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("fn", BOTH)
def test_highpass_peak_at_infinity(fn):
    # s/(s+1) = 1 - 1/(s+1): supremum 1 approached as w -> inf (analytic).
    r = fn([[-1.0]], [[1.0]], [[-1.0]], [[1.0]])
    assert r.value == pytest.approx(1.0, rel=1e-9)
    assert r.peak_frequency == np.inf


@pytest.mark.parametrize("fn", BOTH)
def test_nonzero_feedthrough(fn):
    # 1/(s+1) + 2: peak 3 at DC (analytic), gamma must exceed sigma_max(D) = 2.
    r = fn([[-1.0]], [[1.0]], [[1.0]], [[2.0]])
    assert r.value == pytest.approx(3.0, rel=1e-9)


@pytest.mark.parametrize("fn", BOTH)
@pytest.mark.parametrize("zeta", [0.05, 0.2])
def test_lightly_damped_second_order(fn, zeta):
    wn = 2.0
    A = np.array([[0.0, 1.0], [-(wn**2), -2 * zeta * wn]])
    B = np.array([[0.0], [wn**2]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    r = fn(A, B, C, D)
    peak = 1.0 / (2 * zeta * np.sqrt(1 - zeta**2))
    w_peak = wn * np.sqrt(1 - 2 * zeta**2)
    # value: AB13DD tol 1e-10; iteration rtol 1e-8 -> true norm within 2e-8
    assert r.value == pytest.approx(peak, rel=3e-8)
    # the peak is flat (second order), so a value error eps gives a
    # frequency error ~ sqrt(eps): 1e-3 relative is the honest tolerance
    assert r.peak_frequency == pytest.approx(w_peak, rel=1e-3)


def test_random_systems_ab13dd_vs_iteration():
    rng = np.random.default_rng(20240611)
    for k in range(25):
        n = int(rng.integers(1, 31))
        m = int(rng.integers(1, 4))
        p = int(rng.integers(1, 4))
        A, B, C, D = _random_stable(rng, n, m, p, with_d=bool(k % 2))
        a = hinf_norm(A, B, C, D)
        b = hinf_norm_bisection(A, B, C, D)
        assert b.value == pytest.approx(a.value, rel=1e-6), (k, n, m, p)
        # the iteration's value is a frequency-response evaluation at its peak
        if np.isfinite(b.peak_frequency):
            g = _sigma_max(A, B, C, D, 1j * b.peak_frequency)
            assert g == pytest.approx(b.value, rel=1e-12)


def test_stiff_system_poles_1e_minus3_to_1e8():
    # Slow pole -1e-3, fast pole -1e8 and a resonance at 1e4 rad/s (zeta 0.01),
    # coupled through upper-triangular terms so the realization is not diagonal.
    wr, zr = 1e4, 0.01
    A = np.zeros((4, 4))
    A[0, 0] = -1e-3
    A[1, 1] = -1e8
    A[2:, 2:] = [[0.0, 1.0], [-(wr**2), -2 * zr * wr]]
    A[0, 2] = 1e-3
    A[1, 3] = 1e4
    B = np.array([[1e-3, 0.0], [0.0, 1e8], [0.0, 0.0], [wr**2, 1.0]])
    C = np.array([[1.0, 0.0, 0.5, 0.0], [0.0, 1.0, 1.0, 0.0]])
    D = np.array([[0.0, 0.0], [0.0, 0.1]])
    a = hinf_norm(A, B, C, D)
    b = hinf_norm_bisection(A, B, C, D)
    assert a.stable and b.stable
    assert b.value == pytest.approx(a.value, rel=1e-6)
    # dense grid lower bound over 1e-5 .. 1e10 rad/s plus the resonance
    w = np.concatenate([np.logspace(-5, 10, 3000), np.linspace(0.95 * wr, 1.05 * wr, 4001)])
    grid = max(_sigma_max(A, B, C, D, 1j * wi) for wi in w)
    assert grid <= a.value * (1 + 1e-9)
    assert grid == pytest.approx(a.value, rel=1e-4)


@pytest.mark.parametrize("fn", BOTH)
def test_unstable_and_marginal_are_infinite(fn):
    r = fn([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    assert r.value == np.inf and not r.stable
    # integrator: pole on the imaginary axis
    r = fn([[0.0]], [[1.0]], [[1.0]], [[0.0]])
    assert r.value == np.inf and not r.stable


@pytest.mark.parametrize("fn", BOTH)
def test_static_gain(fn):
    # sigma_max([3, 4]) = 5 exactly
    r = fn(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[3.0, 4.0]])
    assert r.value == pytest.approx(5.0, rel=1e-15)
    assert r.stable


def test_shape_errors():
    with pytest.raises(InputError):
        hinf_norm([[-1.0]], [[1.0, 2.0]], [[1.0]], [[0.0]])


def test_discrete_analytic():
    # G(z) = 1/(z + 0.5): |G| max at z = -1 (theta = pi) where it is 2.
    dt = 0.01
    r = discrete_hinf_norm([[-0.5]], [[1.0]], [[1.0]], [[0.0]], dt)
    assert r.value == pytest.approx(2.0, rel=1e-9)
    assert r.peak_frequency == pytest.approx(np.pi / dt, rel=1e-9)
    assert not discrete_hinf_norm([[1.0]], [[1.0]], [[1.0]], [[0.0]], dt).stable


def test_discrete_vs_dense_grid():
    rng = np.random.default_rng(7)
    n, m, p, dt = 6, 2, 2, 0.02
    A = rng.standard_normal((n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m))
    r = discrete_hinf_norm(A, B, C, D, dt)
    theta = np.linspace(0.0, np.pi, 20001)
    g = [_sigma_max(A, B, C, D, np.exp(1j * t)) for t in theta]
    k = int(np.argmax(g))
    assert max(g) <= r.value * (1 + 1e-9)
    assert max(g) == pytest.approx(r.value, rel=1e-5)
    assert r.peak_frequency == pytest.approx(theta[k] / dt, abs=5 * np.pi / 20000 / dt)


def _lft_response(P, K, s):
    """F_l(P, K)(s) = P11 + P12 K (I - P22 K)^{-1} P21 evaluated pointwise."""
    (A, B1, B2, C1, C2, D11, D12, D21, D22) = P
    AK, BK, CK, DK = K
    n = A.shape[0]
    R = np.linalg.inv(s * np.eye(n) - A)
    P11 = C1 @ R @ B1 + D11
    P12 = C1 @ R @ B2 + D12
    P21 = C2 @ R @ B1 + D21
    P22 = C2 @ R @ B2 + D22
    Ks = DK if AK.shape[0] == 0 else CK @ np.linalg.solve(s * np.eye(AK.shape[0]) - AK, BK) + DK
    return P11 + P12 @ Ks @ np.linalg.solve(np.eye(P22.shape[0]) - P22 @ Ks, P21)


@pytest.mark.parametrize("nk", [0, 3])
def test_closed_loop_matches_frequency_domain_lft(nk):
    rng = np.random.default_rng(3 + nk)
    n, nw, nu, nz, ny = 4, 2, 2, 3, 2
    P = (
        rng.standard_normal((n, n)),
        rng.standard_normal((n, nw)),
        rng.standard_normal((n, nu)),
        rng.standard_normal((nz, n)),
        rng.standard_normal((ny, n)),
        rng.standard_normal((nz, nw)),
        rng.standard_normal((nz, nu)),
        rng.standard_normal((ny, nw)),
        0.3 * rng.standard_normal((ny, nu)),  # D22 != 0
    )
    K = (
        rng.standard_normal((nk, nk)),
        rng.standard_normal((nk, ny)),
        rng.standard_normal((nu, nk)),
        0.5 * rng.standard_normal((nu, ny)),
    )
    cl = closed_loop(*P, *K)
    Acl, Bcl, Ccl, Dcl = cl  # tuple-style unpacking is supported
    assert Acl.shape == (n + nk, n + nk)
    for s in [0.3j, 2.0 + 1.0j, 10j]:
        G = Ccl @ np.linalg.solve(s * np.eye(n + nk) - Acl, Bcl) + Dcl
        np.testing.assert_allclose(G, _lft_response(P, K, s), rtol=1e-9, atol=1e-12)


def test_closed_loop_ill_posed():
    # D22 = 0.5, DK = 2 -> I - D22 DK = 0
    e = np.zeros((1, 1))
    with pytest.raises(InputError, match="ill-posed"):
        closed_loop(
            [[-1.0]],
            [[1.0]],
            [[1.0]],
            [[1.0]],
            [[1.0]],
            e,
            e,
            e,
            [[0.5]],
            np.zeros((0, 0)),
            np.zeros((0, 1)),
            np.zeros((1, 0)),
            [[2.0]],
        )


def _random_plant_and_controller(seed, nk=2):
    rng = np.random.default_rng(seed)
    n, nw, nu, nz, ny = 3, 2, 1, 2, 2
    shapes = {"A": (n, n), "B1": (n, nw), "B2": (n, nu), "C1": (nz, n), "C2": (ny, n), "D11": (nz, nw),
              "D12": (nz, nu), "D21": (ny, nw), "D22": (ny, nu)}
    plant = GeneralizedPlant(**{k: rng.standard_normal(s) for k, s in shapes.items()},
                             w=("gust", "noise"), u=("nu",), z=("e", "u_w"), y=("e_m", "rate"))
    K = Controller(A=rng.standard_normal((nk, nk)), B=rng.standard_normal((nk, ny)),
                   C=rng.standard_normal((nu, nk)), D=0.1 * rng.standard_normal((nu, ny)),
                   inputs=plant.y, outputs=plant.u)
    return plant, K


def test_closed_loop_of_is_the_lft_of_the_plant_and_controller():
    plant, K = _random_plant_and_controller(3)
    cl = closed_loop_of(plant, K)
    for s in [0.5j, 1.0 + 3.0j]:
        G = cl.C @ np.linalg.solve(s * np.eye(cl.A.shape[0]) - cl.A, cl.B) + cl.D
        np.testing.assert_allclose(G, _lft_response(plant.matrices(), (K.A, K.B, K.C, K.D), s),
                                   rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(cl.poles), np.sort_complex(np.linalg.eigvals(cl.A)))
    assert cl.stable == is_stable(cl.A)


def test_closed_loop_of_names_a_controller_of_the_wrong_size():
    plant, _ = _random_plant_and_controller(3)
    K = Controller(A=np.zeros((0, 0)), B=np.zeros((0, 1)), C=np.zeros((1, 0)), D=[[1.0]], inputs=("e",),
                   outputs=("nu",))
    with pytest.raises(InputError, match="DK must have 2 columns"):
        closed_loop_of(plant, K)


def test_generalized_plant_round_trips_through_its_dict():
    plant, _ = _random_plant_and_controller(5)
    back = GeneralizedPlant.from_dict(json.loads(json.dumps(plant.to_dict())))
    for a, b in zip(plant.matrices(), back.matrices()):
        np.testing.assert_array_equal(a, b)  # JSON floats round-trip exactly (repr is shortest exact)
    assert (back.w, back.u, back.z, back.y) == (plant.w, plant.u, plant.z, plant.y)


def test_generalized_plant_from_dict_keeps_empty_partitions_by_their_sizes():
    # no disturbance feedthrough to y: D21 of shape (2, 0) is [[], []] in JSON, D11 (1, 0) is [[]]
    plant = GeneralizedPlant(A=[[-1.0]], B1=np.zeros((1, 0)), B2=[[1.0]], C1=[[1.0]], C2=[[1.0], [2.0]],
                             D11=np.zeros((1, 0)), D12=[[0.0]], D21=np.zeros((2, 0)), D22=np.zeros((2, 1)))
    back = GeneralizedPlant.from_dict(json.loads(json.dumps(plant.to_dict())))
    assert (back.nw, back.D21.shape, back.B1.shape) == (0, (2, 0), (1, 0))


@pytest.mark.parametrize("change,message", [
    ({"D12": None}, "missing matrix D12"),
    ({"D12": [[1.0, 2.0]]}, "D12 must be 2x1"),
    ({"A": [["a", 1.0, 0.0]] * 3}, "plant.A is not numeric"),
    ({"sizes": {"nx": 4}}, r"sizes.nx = 4 does not match the matrices \(nx = 3\)"),
])
def test_generalized_plant_from_dict_names_what_is_wrong(change, message):
    data = _random_plant_and_controller(5)[0].to_dict()
    for key, value in change.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    with pytest.raises(InputError, match=message):
        GeneralizedPlant.from_dict(data)


def test_as_matrix_refuses_complex_and_non_finite_data_naming_the_matrix():
    with pytest.raises(InputError, match="matrix B2 must be real"):
        as_matrix("B2", [[1.0 + 2.0j]])
    with pytest.raises(InputError, match="matrix C1 contains NaN"):
        as_matrix("C1", [[np.nan]])
    with pytest.raises(InputError, match="matrix D must have 3 rows"):
        as_matrix("D", np.zeros((2, 2)), rows=3)


def test_one_stability_threshold_relative_to_the_balanced_norm():
    """A pole at -1e-3 next to one at -1e8 is stable (threshold 1e-14 * 1e8 = 1e-6 in magnitude); a pole
    at -1e-7 next to it is not: it is within the eig's rounding of the axis."""
    assert STABILITY_RTOL == 1e-14
    assert stability_threshold(np.diag([-1e-3, -1e8])) == pytest.approx(1e-6)
    assert is_stable(np.diag([-1e-3, -1e8]))
    assert not is_stable(np.diag([-1e-7, -1e8]))
    # balancing: the same poles in badly scaled coordinates give the same answer
    T = np.diag([1e-6, 1e6])
    A = np.linalg.solve(T, np.array([[-1e-3, 1.0], [0.0, -1e8]]) @ T)
    assert stability_threshold(A) < 1e-5
    assert is_stable(A)


def test_a_peak_just_above_the_feedthrough_is_found():
    """A KS channel of a robust attitude design: |D| = 1.26644 and a hump of 1.38932 at 108 rad/s. Starting the
    level-set iteration at |D| leaves the Hamiltonian nearly singular, and both it and AB13DD once returned |D|.
    Reference: the largest gain on a 10,000-point log grid from 1e-3 to 1e6 rad/s (1.3893233), which the certified
    norm may only exceed by the grid's resolution."""
    data = np.load(DATA / "ks_channel_peak_above_d.npz")
    A, B, C, D = (data[k] for k in "ABCD")
    w = np.logspace(-3, 6, 10_000)
    grid = max(abs((C @ np.linalg.solve(1j * x * np.eye(A.shape[0]) - A, B) + D)[0, 0]) for x in w)
    assert abs(D[0, 0]) == pytest.approx(1.26644, abs=1e-5)
    for norm in (hinf_norm(A, B, C, D), hinf_norm_bisection(A, B, C, D)):
        assert grid * (1 - 1e-9) <= norm.value <= grid * (1 + 1e-4)
        assert norm.value == pytest.approx(1.3893233, rel=1e-6)
        assert norm.peak_frequency == pytest.approx(108.08, rel=1e-3)


def test_discrete_norm_cross_check_keeps_every_value_of_the_response():
    """The discrete norm's second route flies the continuous system G((1 + s) / (1 - s)); it must equal G(z) at
    z = e^{j theta} for s = j tan(theta / 2) (the bilinear map, exact to rounding), and on the Tustin form of the
    KS channel above at 500 Hz the norm must be the dense-grid maximum (1.3893233, the continuous peak kept)."""
    from indihinf.lti.norms import _cayley_continuous

    data = np.load(DATA / "ks_channel_peak_above_d.npz")
    A, B, C, D = (data[k] for k in "ABCD")
    dt = 0.002
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, D), dt, method="bilinear")
    Ac, Bc, Cc, Dc = _cayley_continuous(Ad, Bd, Cd, Dd)
    for theta in (1e-3, 0.2, 1.0, 3.0):
        zd = Cd @ np.linalg.solve(np.exp(1j * theta) * np.eye(len(Ad)) - Ad, Bd) + Dd
        zc = Cc @ np.linalg.solve(1j * np.tan(theta / 2) * np.eye(len(Ac)) - Ac, Bc) + Dc
        assert np.allclose(zd, zc, rtol=1e-9, atol=1e-12)
    theta = np.linspace(1e-6, np.pi, 20001)
    grid = max(_sigma_max(Ad, Bd, Cd, Dd, np.exp(1j * t)) for t in theta)
    norm = discrete_hinf_norm(Ad, Bd, Cd, Dd, dt)
    assert grid * (1 - 1e-9) <= norm.value <= grid * (1 + 1e-5)
    assert norm.value == pytest.approx(1.3893233, rel=1e-6)

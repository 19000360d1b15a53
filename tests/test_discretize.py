"""Tests for indihinf.lti.discretize.

References: scipy.signal.cont2discrete(method="bilinear") (same realization
of the bilinear transform), the prewarp identity G_d(e^{j wp dt}) = G(j wp)
(Franklin, Powell & Workman, Sec. 6.3.2), and analytic transfer functions
for residualization (singular perturbation keeps G(0) exactly; Zhou, Doyle &
Glover 1996, Sec. 7.2).
"""

import numpy as np
import pytest
from scipy.signal import cont2discrete

from indihinf.errors import InputError
from indihinf.lti.discretize import DiscreteController, residualize_fast_poles, tustin


def _G(A, B, C, D, s):
    n = A.shape[0]
    return C @ np.linalg.solve(s * np.eye(n) - A, B) + D


def test_tustin_first_order_matches_scipy():
    A, B, C, D = [[-1.0]], [[1.0]], [[1.0]], [[0.0]]
    d = tustin(A, B, C, D, 0.1)
    assert isinstance(d, DiscreteController) and d.dt == 0.1
    Ad, Bd, Cd, Dd, _ = cont2discrete(
        (np.array(A), np.array(B), np.array(C), np.array(D)), 0.1, method="bilinear"
    )
    for ours, ref in zip((d.A, d.B, d.C, d.D), (Ad, Bd, Cd, Dd)):
        np.testing.assert_allclose(ours, ref, rtol=1e-14, atol=1e-16)
    # analytic: 1/(s+1) with s = 20 (z-1)/(z+1) -> pole (1 - 0.05)/(1 + 0.05)
    assert d.A[0, 0] == pytest.approx(0.95 / 1.05, rel=1e-15)


def test_tustin_mimo_matches_scipy():
    rng = np.random.default_rng(11)
    A = rng.standard_normal((5, 5)) - 2 * np.eye(5)
    B, C, D = rng.standard_normal((5, 2)), rng.standard_normal((3, 5)), rng.standard_normal((3, 2))
    d = tustin(A, B, C, D, 0.005)
    ref = cont2discrete((A, B, C, D), 0.005, method="bilinear")
    for ours, r in zip((d.A, d.B, d.C, d.D), ref[:4]):
        np.testing.assert_allclose(ours, r, rtol=1e-12, atol=1e-14)


def test_tustin_prewarp_exact_at_prewarp_frequency():
    # lightly damped notch-like second order; prewarp at its 30 rad/s resonance
    wn, zeta, dt = 30.0, 0.05, 0.02
    A = np.array([[0.0, 1.0], [-(wn**2), -2 * zeta * wn]])
    B, C, D = np.array([[0.0], [wn**2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    d = tustin(A, B, C, D, dt, prewarp_frequency=wn)
    z = np.exp(1j * wn * dt)
    np.testing.assert_allclose(_G(d.A, d.B, d.C, d.D, z), _G(A, B, C, D, 1j * wn), rtol=1e-12)
    # without prewarp the same point is off (frequency warping) -> sanity check
    d0 = tustin(A, B, C, D, dt)
    assert abs(_G(d0.A, d0.B, d0.C, d0.D, z) - _G(A, B, C, D, 1j * wn))[0, 0] > 1e-2


def test_tustin_static_gain_and_errors():
    d = tustin(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1.0, 2.0]], 0.1)
    assert d.A.shape == (0, 0) and d.B.shape == (0, 2) and d.C.shape == (1, 0)
    np.testing.assert_array_equal(d.D, [[1.0, 2.0]])
    with pytest.raises(InputError):
        tustin([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0.0)
    with pytest.raises(InputError):
        tustin([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 0.1, prewarp_frequency=40.0)  # > pi/dt
    with pytest.raises(InputError, match="pole at s"):
        tustin([[20.0]], [[1.0]], [[1.0]], [[0.0]], 0.1)  # pole at 2/dt


def test_residualize_parallel_fast_pole():
    # G = 1/(s+1) + 1e6/(s+1e6); residualized: 1/(s+1) + 1.
    # Error = |1e6/(jw+1e6) - 1| = w / sqrt(w^2 + 1e12)  (analytic).
    A = np.diag([-1.0, -1e6])
    B = np.array([[1.0], [1e6]])
    C = np.array([[1.0, 1.0]])
    D = np.zeros((1, 1))
    r = residualize_fast_poles(A, B, C, D, max_frequency=1e3)
    assert r.removed_poles == pytest.approx((-1e6 + 0j,), rel=1e-14)
    assert r.A.shape == (1, 1) and r.A[0, 0] == pytest.approx(-1.0, rel=1e-14)
    for w in np.logspace(-3, 2, 26):
        g, gr = _G(A, B, C, D, 1j * w)[0, 0], _G(r.A, r.B, r.C, r.D, 1j * w)[0, 0]
        assert abs(gr - g) == pytest.approx(w / np.hypot(w, 1e6), rel=1e-8)
        assert abs(gr - g) / abs(g) <= 1e-4
    np.testing.assert_allclose(_G(r.A, r.B, r.C, r.D, 0.0), _G(A, B, C, D, 0.0), rtol=1e-14)


def test_residualize_dc_gain_preserved_random():
    rng = np.random.default_rng(5)
    slow = [-0.5, -2.0, -1.0 + 3.0j, -1.0 - 3.0j]
    fast = [-5e4, -2e5 + 1e5j, -2e5 - 1e5j]
    # real block-diagonal modal form, then a well-conditioned similarity
    blocks = [
        np.array([[-0.5]]),
        np.array([[-2.0]]),
        np.array([[-1.0, 3.0], [-3.0, -1.0]]),
        np.array([[-5e4]]),
        np.array([[-2e5, 1e5], [-1e5, -2e5]]),
    ]
    from scipy.linalg import block_diag, qr

    Q, _ = qr(rng.standard_normal((7, 7)))
    A = Q @ block_diag(*blocks) @ Q.T
    B, C, D = rng.standard_normal((7, 2)), rng.standard_normal((2, 7)), rng.standard_normal((2, 2))
    r = residualize_fast_poles(A, B, C, D, max_frequency=100.0)
    np.testing.assert_allclose(
        sorted(r.removed_poles, key=lambda p: (abs(p), p.imag)),
        sorted(fast, key=lambda p: (abs(p), p.imag)),
        rtol=1e-9,
    )
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(r.A)), np.sort_complex(np.array(slow)), rtol=1e-9, atol=1e-9
    )
    # DC gain kept (Zhou-Doyle-Glover Sec. 7.2), to rounding of the O(1) gain
    np.testing.assert_allclose(_G(r.A, r.B, r.C, r.D, 0.0), _G(A, B, C, D, 0.0), rtol=1e-9, atol=1e-12)


def test_residualize_stiff_badly_scaled_cascade():
    # Cascade 2.7e8/(s+2.7e8) -> 1e6/(s+1e6) -> 1/(s+1) -> 1e-3/(s+1e-3), DC gain 1,
    # in a deliberately badly scaled realization.  Slow poles must survive to
    # full relative precision and the DC gain exactly.
    A = np.array([[-2.7e8, 0, 0, 0], [1e6, -1e6, 0, 0], [0, 1.0, -1.0, 0], [0, 0, 1e-3, -1e-3]])
    B = np.array([[2.7e8], [0.0], [0.0], [0.0]])
    C = np.array([[0.0, 0.0, 0.0, 1.0]])
    S = np.diag([1e-4, 1.0, 1e3, 1e-2])
    A2, B2, C2 = np.linalg.solve(S, A @ S), np.linalg.solve(S, B), C @ S
    r = residualize_fast_poles(A2, B2, C2, np.zeros((1, 1)), max_frequency=100.0)
    assert r.removed_poles == pytest.approx((-1e6 + 0j, -2.7e8 + 0j), rel=1e-12)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(r.A).real), [-1.0, -1e-3], rtol=1e-12)
    assert _G(r.A, r.B, r.C, r.D, 0.0)[0, 0] == pytest.approx(1.0, rel=1e-12)
    for w in [1e-3, 1.0, 10.0]:
        exact = 1.0 / ((1j * w / 2.7e8 + 1) * (1j * w / 1e6 + 1) * (1j * w + 1) * (1j * w / 1e-3 + 1))
        assert _G(r.A, r.B, r.C, r.D, 1j * w)[0, 0] == pytest.approx(exact, rel=1e-4)


def test_residualize_no_fast_pole_unchanged_and_errors():
    A, B, C, D = np.array([[-1.0]]), np.array([[2.0]]), np.array([[3.0]]), np.array([[0.5]])
    r = residualize_fast_poles(A, B, C, D, max_frequency=10.0)
    assert r.removed_poles == ()
    for ours, ref in zip((r.A, r.B, r.C, r.D), (A, B, C, D)):
        np.testing.assert_array_equal(ours, ref)
    with pytest.raises(InputError):
        residualize_fast_poles(A, B, C, D, max_frequency=0.0)
    with pytest.raises(InputError, match="not stable"):
        residualize_fast_poles(np.array([[1e6]]), B, C, D, max_frequency=10.0)

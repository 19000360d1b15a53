"""Controller discretization and residualization of fast poles.

Algorithms and sources
----------------------
* ``tustin``: bilinear (trapezoidal) transform s = (2/T)(z - 1)/(z + 1),
  optionally prewarped so that the frequency response matches exactly at w_p
  by T' = 2 tan(w_p T / 2) / w_p (G. F. Franklin, J. D. Powell and
  M. Workman, "Digital Control of Dynamic Systems", 3rd ed., Sec. 6.3.2).
  The state-space form is the generalized bilinear transform with alpha = 1/2
  (G. Zhang, X. Chen and T. Chen, "Digital redesign via the generalized
  bilinear transformation", Int. J. Control 82(4), 2009), the same
  realization as ``scipy.signal.cont2discrete(..., method="bilinear")``.
* ``residualize_fast_poles``: the state is split into slow and fast modal
  subspaces by an ordered real Schur form followed by a Sylvester equation
  that removes the coupling block (G. H. Golub and C. F. Van Loan, "Matrix
  Computations", 4th ed., Sec. 7.6.3, block diagonalization); the fast part is
  then residualized (singular perturbation approximation, K. Zhou, J. C. Doyle
  and K. Glover, "Robust and Optimal Control", 1996, Sec. 7.2;
  P. V. Kokotovic, H. K. Khalil and J. O'Reilly, "Singular Perturbation
  Methods in Control", 1986), which keeps the DC gain exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from indihinf.errors import InputError
from indihinf.lti.norms import validate_state_space

__all__ = ["DiscreteController", "Residualized", "residualize_fast_poles", "tustin"]


@dataclass(frozen=True)
class DiscreteController:
    """Discrete-time realization x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k].

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        State-space matrices (A is (0, 0) for a static gain).
    dt : float
        Sample time in seconds.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float


@dataclass(frozen=True)
class Residualized:
    """Continuous-time system after residualizing its fast poles.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        Reduced realization (slow modal coordinates; unchanged input if no
        pole was removed).
    removed_poles : tuple of complex
        Eigenvalues of the residualized fast block, sorted by modulus.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    removed_poles: tuple[complex, ...]


def tustin(
    A, B, C, D, dt: float, *, prewarp_frequency: float | None = None, singular_tol: float = 1e-12
) -> DiscreteController:
    """Bilinear (Tustin) discretization of a continuous-time controller.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time realization; A of shape (0, 0) for a static gain, which
        passes through unchanged.
    dt : float
        Sample time in seconds (> 0).
    prewarp_frequency : float, optional
        Frequency in rad/s, 0 < w_p < pi/dt, at which the discrete frequency
        response equals the continuous one.  ``None`` (default): no prewarp.
    singular_tol : float, optional
        Relative threshold on sigma_min(I - A T'/2) below which the map is
        rejected: a continuous pole at s = 2/T' is sent to z = infinity.

    Returns
    -------
    DiscreteController

    Raises
    ------
    InputError
        For a non-positive dt, a prewarp frequency outside (0, pi/dt), or a
        pole at s = 2/T'.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"sample time dt must be positive and finite, got {dt}")
    A, B, C, D = validate_state_space(A, B, C, D)
    n = A.shape[0]
    if prewarp_frequency is None:
        T = dt
    else:
        wp = float(prewarp_frequency)
        if not (0.0 < wp < np.pi / dt):
            raise InputError(
                f"prewarp_frequency must lie in (0, pi/dt) = (0, {np.pi / dt:.6g}) rad/s, got {wp}"
            )
        # s = (wp / tan(wp dt/2)) (z-1)/(z+1) is the bilinear map with T' below
        T = 2.0 * np.tan(wp * dt / 2.0) / wp
    if n == 0:
        return DiscreteController(A.copy(), B.copy(), C.copy(), D.copy(), float(dt))
    M = np.eye(n) - 0.5 * T * A
    sv = np.linalg.svd(M, compute_uv=False)
    if sv[-1] < singular_tol * max(1.0, sv[0]):
        raise InputError(
            f"Tustin map is singular: the controller has a pole at s = 2/T = {2.0 / T:.6g} rad/s"
        )
    lu = sla.lu_factor(M)
    Ad = sla.lu_solve(lu, np.eye(n) + 0.5 * T * A)
    Bd = sla.lu_solve(lu, T * B)
    Cd = sla.lu_solve(lu, C.T, trans=1).T
    Dd = D + 0.5 * C @ Bd
    return DiscreteController(Ad, Bd, Cd, Dd, float(dt))


def residualize_fast_poles(
    A,
    B,
    C,
    D,
    *,
    max_frequency: float,
    allow_unstable: bool = False,
    sylvester_tol: float = 1e-8,
) -> Residualized:
    """Residualize the poles with modulus above ``max_frequency``.

    The realization is balanced (exact diagonal scaling), brought to a real
    Schur form T = [[T11, T12], [0, T22]] ordered so that T11 holds the poles
    with |lambda| <= max_frequency, and block-diagonalized by solving
    T11 X - X T22 = -T12.  In the decoupled coordinates the fast subsystem
    (T22, B2, C2) is replaced by its DC gain -C2 T22^{-1} B2, so the reduced
    model is (T11, B1, C1, D - C2 T22^{-1} B2) and G(0) is preserved exactly.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous-time realization.
    max_frequency : float
        Threshold in rad/s (> 0); poles with |lambda| > max_frequency are
        removed.
    allow_unstable : bool, optional
        Residualizing an unstable fast pole discards an unstable mode, which
        changes closed-loop stability; refused unless True.
    sylvester_tol : float, optional
        Backward-error bound for the decoupling: the split is rejected if
        ||T11 X - X T22 + T12||_1 > sylvester_tol * max(||T12||_1,
        ||T||_1 ||X||_1) or X is not finite (Sylvester solve failed, e.g.
        slow and fast poles nearly coincide at the threshold).

    Returns
    -------
    Residualized
        The input unchanged (``removed_poles=()``) if no pole exceeds
        ``max_frequency``.

    Raises
    ------
    InputError
        For max_frequency <= 0, unstable fast poles (unless allowed) or an
        ill-conditioned slow/fast split.
    """
    if not (np.isfinite(max_frequency) and max_frequency > 0):
        raise InputError(f"max_frequency must be positive and finite, got {max_frequency}")
    A, B, C, D = validate_state_space(A, B, C, D)
    n = A.shape[0]
    if n == 0:
        return Residualized(A, B, C, D, ())
    lam = np.linalg.eigvals(A)
    if not np.any(np.abs(lam) > max_frequency):
        return Residualized(A.copy(), B.copy(), C.copy(), D.copy(), ())

    # Balancing first: poles at -2.7e8 next to -1e-3 often come with badly
    # scaled states; a diagonal power-of-two similarity is exact and lets the
    # Schur form resolve the slow eigenvalues to eps * ||balanced A||.
    Ab, (scale, _perm) = sla.matrix_balance(A, permute=False, separate=True)
    Bb = B / scale[:, None]
    Cb = C * scale[None, :]

    # Real Schur with the slow eigenvalues first.  The callable receives
    # (re, im) for real output; complex pairs share the modulus so they are
    # never split.
    T, Z, sdim = sla.schur(Ab, output="real", sort=lambda re, im: np.hypot(re, im) <= max_frequency)
    k = int(sdim)
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    fast = np.linalg.eigvals(T22)
    if not allow_unstable and np.any(fast.real >= 0):
        raise InputError(
            "residualize_fast_poles: fast poles "
            f"{[complex(p) for p in fast if p.real >= 0]} are not stable; residualizing them "
            "would discard an unstable mode (pass allow_unstable=True to force)"
        )

    Bz = Z.T @ Bb
    Cz = Cb @ Z
    if k > 0:
        # Decouple: with V = [[I, X], [0, I]], V^{-1} T V = diag(T11, T22)
        # iff T11 X - X T22 = -T12.  Uniquely solvable since T11 and T22 have
        # disjoint spectra (|lambda| <= w_max vs > w_max).
        X = sla.solve_sylvester(T11, -T22, -T12)
        res = np.linalg.norm(T11 @ X - X @ T22 + T12, 1)
        ref = max(np.linalg.norm(T12, 1), np.finfo(float).tiny)
        if not np.all(np.isfinite(X)) or res > sylvester_tol * max(
            ref, np.linalg.norm(T, 1) * np.linalg.norm(X, 1)
        ):
            raise InputError(
                "residualize_fast_poles: slow/fast split is ill-conditioned (poles on both "
                f"sides of max_frequency={max_frequency:g} are too close); choose another threshold"
            )
        # x_z = V xi  ->  B_xi = V^{-1} Bz, C_xi = Cz V
        B1 = Bz[:k] - X @ Bz[k:]
        B2 = Bz[k:]
        C1 = Cz[:, :k]
        C2 = Cz[:, :k] @ X + Cz[:, k:]
    else:
        B1, B2 = Bz[:0], Bz
        C1, C2 = Cz[:, :0], Cz
    # Residualization: 0 = T22 xi_f + B2 u  =>  xi_f = -T22^{-1} B2 u.
    Dr = D - C2 @ np.linalg.solve(T22, B2)
    removed = tuple(sorted((complex(p) for p in fast), key=lambda p: (abs(p), p.imag)))
    return Residualized(T11.copy(), B1, C1, Dr, removed)

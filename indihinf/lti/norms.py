"""H-infinity norms of state-space systems and the lower LFT closed loop.

Algorithms and sources
----------------------
* ``hinf_norm`` / ``discrete_hinf_norm`` call SLICOT ``AB13DD`` through slycot.
  AB13DD implements the quadratically convergent two-step algorithm of
  N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the
  H-infinity-norm of a transfer function matrix", Systems & Control Letters
  14(4), 287-293, 1990, with the structure-preserving refinements of
  P. Benner, V. Sima and M. Voigt (SLICOT Working Note 2011-1).
* ``hinf_norm_bisection`` is an independent numpy/scipy implementation of the
  same level-set idea, used to cross-check AB13DD:
  S. Boyd and V. Balakrishnan, "A regularity result for the singular values of
  a transfer matrix and a quadratically convergent algorithm for computing its
  L-infinity norm", Systems & Control Letters 15(1), 1-7, 1990, and
  Bruinsma & Steinbuch (1990).  For gamma > sigma_max(D), gamma is a singular
  value of G(jw) iff jw is an eigenvalue of the Hamiltonian M(gamma)
  (Boyd, Balakrishnan & Kabamba, Math. Control Signals Systems 2, 1989,
  Theorem 1); the midpoints of the imaginary-axis eigenvalues give the next
  lower bound.
* ``closed_loop`` forms the lower linear fractional transformation
  F_l(P, K) for u = K y, e.g. K. Zhou, J. C. Doyle and K. Glover,
  "Robust and Optimal Control", Prentice Hall 1996, Section 10.1 (well-posedness
  requires I - D22 DK to be invertible, Lemma 5.1 / Section 5.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import slycot

from indihinf.errors import DesignError, InputError


__all__ = [
    "STABILITY_RTOL",
    "ClosedLoop",
    "HinfNorm",
    "as_matrix",
    "closed_loop",
    "discrete_hinf_norm",
    "hinf_norm",
    "hinf_norm_bisection",
    "hinf_norms",
    "is_stable",
    "stability_threshold",
    "validate_state_space",
]

# The one definition of "stable" in the project: continuous-time A is Hurwitz iff
#   max Re(eig(A)) < -STABILITY_RTOL * ||balance(A)||_1.
# 1e-14 is about 50 machine epsilons: a normwise backward-stable eig resolves well-conditioned eigenvalues
# to O(eps ||A||), so a pole closer to the axis than this cannot be told from a marginal one.  The scale
# is the norm of the diagonally balanced A, so that badly scaled coordinates do not inflate it; with poles
# at -1e-3 and -1e8 rad/s (slow weights next to a fast controller) the threshold is about 1e-6, and the
# slow pole still counts as stable.  Any other tolerance (a larger one for an optimizer's line search)
# is a multiple of this one.
STABILITY_RTOL = 1e-14


@dataclass(frozen=True)
class HinfNorm:
    """Result of an H-infinity norm computation.

    Attributes
    ----------
    value : float
        Peak gain sup_w sigma_max(G(jw)); ``inf`` if the system is unstable.
    peak_frequency : float
        Frequency in rad/s where the peak is attained: 0 for DC, ``inf`` if
        the supremum is approached as w -> infinity, ``nan`` if unstable.
        For discrete systems it lies in [0, pi/dt].
    stable : bool
        Whether all poles are strictly inside the stability region (within the
        stability tolerance of the routine that produced the result).
    """

    value: float
    peak_frequency: float
    stable: bool


# ---------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------


def as_matrix(name: str, M, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    """The project's matrix validator: a finite, real, 2-D float array of the expected shape.

    Parameters
    ----------
    name : str
        How the matrix is named in the error message (``"D12"``, ``"plant matrix A"``).
    M : array_like
        The data; a scalar becomes 1 x 1 (a vector is refused: row or column would be a guess).
    rows, cols : int, optional
        Required numbers of rows and columns.

    Returns
    -------
    ndarray
        A new float array (the caller may freeze it).

    Raises
    ------
    InputError
        Non-numeric, complex, non-finite, more than 2-D, or of the wrong shape, naming ``name``.
    """
    if np.iscomplexobj(M) and np.any(np.imag(M) != 0):
        raise InputError(f"matrix {name} must be real, has complex entries")
    try:
        arr = np.array(np.real(M) if np.iscomplexobj(M) else M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"matrix {name} is not numeric: {exc}") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2:
        raise InputError(f"matrix {name} must be 2-D, got shape {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise InputError(f"matrix {name} must have {rows} rows, got shape {arr.shape}")
    if cols is not None and arr.shape[1] != cols:
        raise InputError(f"matrix {name} must have {cols} columns, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"matrix {name} contains NaN or Inf")
    return arr


def validate_state_space(A, B, C, D) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (A, B, C, D) as float arrays with consistent shapes.

    An empty A (shape (0, 0)) denotes a static gain; B must then be (0, m)
    and C (p, 0).  Raises `InputError` on inconsistent shapes or non-finite
    entries.
    """
    Dm = as_matrix("D", D)
    p, m = Dm.shape
    A_arr = np.asarray(A, dtype=float)
    n = A_arr.shape[0] if A_arr.ndim == 2 else (0 if A_arr.size == 0 else -1)
    if n < 0:
        raise InputError(f"matrix A must be square 2-D, got shape {A_arr.shape}")
    if n == 0:
        # static gain: accept any empty spelling of A, B, C
        return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), Dm
    Am = as_matrix("A", A, n, n)
    Bm = as_matrix("B", B, n, m)
    Cm = as_matrix("C", C, p, n)
    return Am, Bm, Cm, Dm


def _balanced_scale(A: np.ndarray) -> float:
    """Norm of the diagonally balanced A: a realization-independent scale.

    Balancing (similarity with powers of two, exact in floating point) removes
    artificial badly scaled coordinates, so the relative stability tolerance
    is not inflated by e.g. a state measured in micro-units.
    """
    if A.size == 0:
        return 0.0
    Ab, _ = sla.matrix_balance(A, permute=False)
    return float(np.linalg.norm(Ab, 1))


def stability_threshold(A, *, stability_tol: float = STABILITY_RTOL) -> float:
    """How far left of the imaginary axis every pole of A must lie to count as stable (see `STABILITY_RTOL`).

    Parameters
    ----------
    A : array_like
        Square state matrix (continuous time).
    stability_tol : float, optional
        Relative margin; the threshold is ``stability_tol * ||balance(A)||_1``.

    Returns
    -------
    float
        The (non-negative) distance; a pole with real part >= minus this counts as unstable.
    """
    return stability_tol * _balanced_scale(np.asarray(A, dtype=float))


def is_stable(A, *, stability_tol: float = STABILITY_RTOL) -> bool:
    """Continuous-time Hurwitz test with the project's relative margin.

    Parameters
    ----------
    A : array_like
        Square state matrix; an empty one (static system) is stable.
    stability_tol : float, optional
        Relative margin, see `STABILITY_RTOL` (the default) and `stability_threshold`.

    Returns
    -------
    bool
        True iff max Re(eig(A)) < -stability_tol * ||balance(A)||_1.
    """
    A = np.asarray(A, dtype=float)
    if A.size == 0:
        return True
    lam = np.linalg.eigvals(A)
    return bool(np.max(lam.real) < -stability_threshold(A, stability_tol=stability_tol))


def _sigma_max(A, B, C, D, s: complex) -> float:
    """sigma_max(C (sI - A)^{-1} B + D) at one complex point."""
    if A.shape[0] == 0:
        G = D.astype(complex)
    else:
        G = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D
    return float(np.linalg.norm(G, 2)) if G.size else 0.0


def _sigma_max_on_axis(A, B, C, D, w: np.ndarray) -> np.ndarray:
    """``_sigma_max`` at s = j w for every frequency of ``w`` at once (one stacked solve and SVD: a grid of a
    hundred frequencies costs about what a few single evaluations do)."""
    return _sigma_max_of(C @ _axis_solves(A, B, w) + D)


def _axis_solves(A, B, w) -> np.ndarray:
    """(j w_k I - A)^-1 B for every frequency of ``w``, stacked."""
    I = np.eye(A.shape[0])
    return np.linalg.solve(1j * np.asarray(w, float)[:, None, None] * I - A, B.astype(complex))


def _sigma_max_of(G: np.ndarray) -> np.ndarray:
    """The largest singular value of each matrix of the stack ``G`` (0 for an empty one)."""
    return np.linalg.svd(G, compute_uv=False)[:, 0] if G[0].size else np.zeros(len(G))


# ---------------------------------------------------------------------------
# primary routine: SLICOT AB13DD
# ---------------------------------------------------------------------------


def hinf_norm(A, B, C, D, *, tol: float = 1e-10, stability_tol: float = STABILITY_RTOL) -> HinfNorm:
    """Continuous-time H-infinity norm via SLICOT AB13DD.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space realization of G(s) = C (sI - A)^{-1} B + D.  A of shape
        (0, 0) denotes a static gain.
    tol : float, optional
        Relative accuracy requested from AB13DD, 0 <= tol < 1.
    stability_tol : float, optional
        Relative Hurwitz margin, see `is_stable`.  If A has an eigenvalue with
        real part >= -stability_tol * ||balance(A)||_1 the norm is reported
        as infinite.

    Returns
    -------
    HinfNorm
        ``value=inf, peak_frequency=nan, stable=False`` for unstable systems.

    Raises
    ------
    InputError
        On inconsistent shapes or an out-of-range tolerance.
    DesignError
        If AB13DD fails (e.g. it does not converge).
    """
    if not 0.0 <= tol < 1.0:
        raise InputError(f"tol must satisfy 0 <= tol < 1, got {tol}")
    A, B, C, D = validate_state_space(A, B, C, D)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 0 or p == 0:
        return HinfNorm(0.0, 0.0, True)
    if n == 0:
        # static gain: flat frequency response, report the peak at DC
        return HinfNorm(float(np.linalg.norm(D, 2)), 0.0, True)
    poles = _poles_if_stable(A, stability_tol)
    if poles is None:
        return HinfNorm(float("inf"), float("nan"), False)
    return _hinf_norm_of_stable(A, B, C, D, poles, tol)


def hinf_norms(A, B, C, D, channels, *, tol: float = 1e-10, stability_tol: float = STABILITY_RTOL) -> list[HinfNorm]:
    """`hinf_norm` of several channels of one system: ``[hinf_norm(A, B[:, c], C[r], D[np.ix_(r, c)]) for r, c
    in channels]``, with the work that depends on A alone (its poles and stability test, the level-set
    iteration's initial frequency grid and the solves on it) done once for all of them.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space realization of the whole system.
    channels : sequence of (rows, cols)
        Output rows and input columns (lists of indices) of each channel.
    tol, stability_tol : float, optional
        As for `hinf_norm`.

    Returns
    -------
    list of HinfNorm
        One per channel, in the order given.
    """
    if not 0.0 <= tol < 1.0:
        raise InputError(f"tol must satisfy 0 <= tol < 1, got {tol}")
    A, B, C, D = validate_state_space(A, B, C, D)
    channels = [(list(r), list(c)) for r, c in channels]
    if A.shape[0] == 0 or not all(r and c for r, c in channels):
        return [hinf_norm(A, B[:, c], C[r], D[np.ix_(r, c)], tol=tol, stability_tol=stability_tol)
                for r, c in channels]
    poles = _poles_if_stable(A, stability_tol)
    if poles is None:
        return [HinfNorm(float("inf"), float("nan"), False) for _ in channels]
    frequencies = _initial_frequencies(poles)
    X = _axis_solves(A, B, frequencies)
    out = []
    for r, c in channels:
        gains = _sigma_max_of(C[r] @ X[:, :, c] + D[np.ix_(r, c)])
        out.append(_hinf_norm_of_stable(A, B[:, c], C[r], D[np.ix_(r, c)], poles, tol, (frequencies, gains)))
    return out


def _poles_if_stable(A: np.ndarray, stability_tol: float) -> np.ndarray | None:
    """The eigenvalues of a non-empty A if it is stable by `is_stable`'s test (the same floats), else None."""
    lam = np.linalg.eigvals(A)
    return lam if np.max(lam.real) < -stability_threshold(A, stability_tol=stability_tol) else None


def _hinf_norm_of_stable(A, B, C, D, poles: np.ndarray, tol: float, grid=None) -> HinfNorm:
    """`hinf_norm` of a validated, stable system with inputs and outputs whose poles are known; ``grid``: the
    level-set iteration's initial frequencies and their gains, when already evaluated."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    jobd = "D" if np.any(D) else "Z"
    try:
        gpeak, fpeak = slycot.ab13dd("C", "I", "N", jobd, n, m, p, A, np.eye(n), B, C, D, tol=tol)
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError
        raise DesignError(f"SLICOT AB13DD failed to compute the H-infinity norm: {exc}") from exc
    # AB13DD can miss the peak of a non-minimal realization (seen here: a single channel of the attitude
    # loop whose weight state is unobservable gave |D| = 0.3745 instead of 0.5797 at 35.7 rad/s). The
    # independent Hamiltonian iteration is cheap at our sizes, so both run and the larger certified
    # value wins; each candidate is re-evaluated at its own peak frequency, so it is a true lower bound.
    other = _level_set(A, B, C, D, poles, grid=grid)
    candidates = [(float(gpeak), float(fpeak)), (other.value, other.peak_frequency)]
    gains = [_certified_gain(A, B, C, D, f, g) for g, f in candidates]   # each evaluated once
    best = 1 if gains[1] > gains[0] else 0     # AB13DD's unless the other is larger
    return HinfNorm(gains[best], candidates[best][1], True)


def _certified_gain(A, B, C, D, frequency: float, claimed: float) -> float:
    """sigma_max at ``frequency`` (the claimed peak), or the claim itself where it cannot be evaluated."""
    if not np.isfinite(frequency):
        return float(np.linalg.norm(D, 2)) if np.isinf(frequency) else claimed
    return max(_sigma_max(A, B, C, D, 1j * frequency), 0.0)


def discrete_hinf_norm(
    A, B, C, D, dt: float, *, tol: float = 1e-10, stability_tol: float = STABILITY_RTOL
) -> HinfNorm:
    """Discrete-time H-infinity norm sup_theta sigma_max(G(e^{j theta})) via AB13DD.

    Parameters
    ----------
    A, B, C, D : array_like
        Discrete-time realization, G(z) = C (zI - A)^{-1} B + D.
    dt : float
        Sample time in seconds (> 0); used to convert the peak from rad/sample
        to rad/s.
    tol : float, optional
        Relative accuracy requested from AB13DD.
    stability_tol : float, optional
        Schur-stability margin: stable iff max |eig(A)| < 1 - stability_tol.

    Returns
    -------
    HinfNorm
        ``peak_frequency`` in rad/s, in [0, pi/dt].
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"sample time dt must be positive and finite, got {dt}")
    if not 0.0 <= tol < 1.0:
        raise InputError(f"tol must satisfy 0 <= tol < 1, got {tol}")
    A, B, C, D = validate_state_space(A, B, C, D)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 0 or p == 0:
        return HinfNorm(0.0, 0.0, True)
    if n == 0:
        return HinfNorm(float(np.linalg.norm(D, 2)), 0.0, True)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0 - stability_tol:
        return HinfNorm(float("inf"), float("nan"), False)
    jobd = "D" if np.any(D) else "Z"
    try:
        gpeak, fpeak = slycot.ab13dd("D", "I", "N", jobd, n, m, p, A, np.eye(n), B, C, D, tol=tol)
    except Exception as exc:
        raise DesignError(f"SLICOT AB13DD failed to compute the discrete H-infinity norm: {exc}") from exc
    # The same cross-check as the continuous norm: AB13DD can miss a peak, so the level-set iteration also runs,
    # on the continuous system the bilinear map z = (1 + s) / (1 - s) makes of G(z). The map sends the unit
    # circle onto the imaginary axis (theta = 2 atan(w)) and keeps every value of G, hence its H-infinity norm.
    # Each candidate is re-evaluated on the unit circle at its own frequency, so the larger one is a true value.
    candidates = [(float(gpeak), float(fpeak))]
    cayley = _cayley_continuous(A, B, C, D)
    if cayley is not None:
        other = hinf_norm_bisection(*cayley, stability_tol=stability_tol)
        if other.stable:
            candidates.append((other.value, 2.0 * float(np.arctan(other.peak_frequency))))
    best = max(candidates, key=lambda c: _certified_discrete_gain(A, B, C, D, c[1], c[0]))
    return HinfNorm(_certified_discrete_gain(A, B, C, D, best[1], best[0]), best[1] / dt, True)


def _cayley_continuous(A, B, C, D):
    """The continuous realization of G((1 + s) / (1 - s)), or None when A has an eigenvalue near -1."""
    n = A.shape[0]
    M = A + np.eye(n)
    if np.linalg.cond(M) > 1e10:
        return None
    MinvB = np.linalg.solve(M, B)
    CMinv = np.linalg.solve(M.T, C.T).T
    return (np.linalg.solve(M, A - np.eye(n)), np.sqrt(2.0) * MinvB, np.sqrt(2.0) * CMinv, D - C @ MinvB)


def _certified_discrete_gain(A, B, C, D, theta: float, claimed: float) -> float:
    """sigma_max on the unit circle at ``theta`` rad/sample (the claimed peak), or the claim where it cannot be."""
    if not np.isfinite(theta):
        return claimed
    return max(_sigma_max(A, B, C, D, complex(np.cos(theta), np.sin(theta))), 0.0)


# ---------------------------------------------------------------------------
# independent cross-check: Hamiltonian level-set iteration
# ---------------------------------------------------------------------------


def _hamiltonian(A, B, C, D, gamma: float) -> np.ndarray:
    """Hamiltonian M(gamma) whose imaginary eigenvalues jw are the frequencies
    where gamma is a singular value of G(jw) (valid for gamma > sigma_max(D)).

    Bruinsma & Steinbuch (1990), eq. (3), with R = D^T D - gamma^2 I and
    S = D D^T - gamma^2 I (both negative definite here).
    """
    m, p = B.shape[1], C.shape[0]
    R = D.T @ D - gamma**2 * np.eye(m)
    S = D @ D.T - gamma**2 * np.eye(p)
    RinvDtC = np.linalg.solve(R, D.T @ C)
    RinvBt = np.linalg.solve(R, B.T)
    H11 = A - B @ RinvDtC
    H12 = -gamma * B @ RinvBt
    H21 = gamma * C.T @ np.linalg.solve(S, C)
    H22 = -A.T + C.T @ D @ RinvBt
    return np.block([[H11, H12], [H21, H22]])


def hinf_norm_bisection(
    A,
    B,
    C,
    D,
    *,
    rtol: float = 1e-8,
    imag_tol: float = 1e-6,
    stability_tol: float = STABILITY_RTOL,
    max_iter: int = 200,
) -> HinfNorm:
    """Continuous-time H-infinity norm by the Boyd-Balakrishnan / Bruinsma-Steinbuch iteration.

    Independent of SLICOT (numpy/scipy only); intended to cross-check
    `hinf_norm`.  Despite the name kept for the caller, the iteration is the
    quadratically convergent level-set method, not plain bisection.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space realization; A of shape (0, 0) denotes a static gain.
    rtol : float, optional
        Relative accuracy: on return the true norm lies in
        [value, (1 + 2 rtol) value] up to rounding in the eigenvalue problem.
    imag_tol : float, optional
        An eigenvalue lam of the Hamiltonian counts as imaginary if
        |Re lam| <= imag_tol * max(|lam|, eps * ||M||).  Deliberately generous:
        a spurious crossing only adds a frequency at which the gain is
        evaluated, which can never lower the (always valid) lower bound,
        whereas a missed crossing would stop the iteration early.
    stability_tol : float, optional
        Relative Hurwitz margin, see `is_stable`.
    max_iter : int, optional
        Bound on the number of Hamiltonian eigenvalue problems.

    Returns
    -------
    HinfNorm
        ``value`` is the best lower bound found (a frequency-response
        evaluation) and ``peak_frequency`` the frequency where it was attained.

    Raises
    ------
    DesignError
        If the iteration does not converge within ``max_iter`` steps.
    """
    if not 0.0 < rtol < 1.0:
        raise InputError(f"rtol must satisfy 0 < rtol < 1, got {rtol}")
    A, B, C, D = validate_state_space(A, B, C, D)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 0 or p == 0:
        return HinfNorm(0.0, 0.0, True)
    if n == 0:
        return HinfNorm(float(np.linalg.norm(D, 2)), 0.0, True)
    poles = _poles_if_stable(A, stability_tol)
    if poles is None:
        return HinfNorm(float("inf"), float("nan"), False)
    return _level_set(A, B, C, D, poles, rtol=rtol, imag_tol=imag_tol, max_iter=max_iter)


def _initial_frequencies(poles: np.ndarray) -> list[float]:
    """The level-set iteration's initial frequencies (see `_level_set`): they depend on the poles alone."""
    moduli = sorted({float(abs(lam)) for lam in poles if abs(lam) > 0}
                    | {float(abs(lam.imag)) for lam in poles if abs(lam.imag) > 0})
    grid = (np.logspace(np.log10(moduli[0]) - 1, np.log10(moduli[-1]) + 1,
                        int(20 * (np.log10(moduli[-1] / moduli[0]) + 2)) + 1).tolist() if moduli else [])
    return [0.0] + moduli + grid


def _level_set(A, B, C, D, poles: np.ndarray, *, rtol: float = 1e-8, imag_tol: float = 1e-6, max_iter: int = 200,
               grid=None) -> HinfNorm:
    """`hinf_norm_bisection` of a validated, stable system with inputs and outputs whose poles are known;
    ``grid``: the initial frequencies and their gains, when already evaluated."""
    # Initial lower bound (Bruinsma & Steinbuch, step 1): gain at DC, at
    # infinity (sigma_max(D)), at every pole modulus and imaginary part, and on
    # a log grid over the poles' range.  The grid matters: when the bound
    # starts at sigma_max(D) while the true peak lies above it, the Hamiltonian
    # at gamma just above sigma_max(D) is nearly singular (gamma^2 - D'D ~ 0)
    # and its imaginary eigenvalues are lost (seen here: a KS channel with
    # |D| = 1.2664 whose peak 1.3893 at 108 rad/s both this iteration and
    # AB13DD missed).  A start on the peak's hump keeps the test well posed.
    candidates, gains = grid if grid is not None else (_initial_frequencies(poles), None)
    gamma_lb = float(np.linalg.norm(D, 2))
    w_peak = float("inf")
    if gains is None:
        gains = _sigma_max_on_axis(A, B, C, D, np.asarray(candidates))
    best = int(np.argmax(gains))   # the first of the largest, if above
    if gains[best] > gamma_lb:
        gamma_lb, w_peak = float(gains[best]), candidates[best]
    if gamma_lb == 0.0:
        return HinfNorm(0.0, 0.0, True)
    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * rtol) * gamma_lb
        M = _hamiltonian(A, B, C, D, gamma)
        # scipy's eigvals calls LAPACK *geev, which balances M first; this
        # matters for poles spread over 1e-3 .. 1e8 rad/s.
        lam = sla.eigvals(M)
        floor = np.finfo(float).eps * np.linalg.norm(M, 1)
        on_axis = np.abs(lam.real) <= imag_tol * np.maximum(np.abs(lam), floor)
        freqs = np.unique(np.abs(lam[on_axis].imag))
        if freqs.size == 0:
            return HinfNorm(gamma_lb, w_peak, True)
        # Step 2: evaluate at the crossing frequencies' midpoints (and at the
        # crossings themselves, which is free insurance against a rounding-
        # shifted pair).
        probes = np.concatenate([freqs, 0.5 * (freqs[:-1] + freqs[1:])])
        # all probes in one stacked solve (the same floats as one at a time); as the probes were taken in turn,
        # the bound rises to the first of the largest, and any probe above gamma is an improvement
        g = _sigma_max_on_axis(A, B, C, D, probes)
        k = int(np.argmax(g))
        improved = bool(np.any(g > gamma))
        if g[k] > gamma_lb:
            gamma_lb, w_peak = float(g[k]), float(probes[k])
        if not improved:
            # In exact arithmetic, if ||G|| > gamma the largest singular value
            # exceeds gamma on a whole interval between two consecutive
            # crossings, so some midpoint exceeds gamma.  None did, hence
            # gamma >= ||G|| and the remaining crossings are rounding noise
            # or crossings of the smaller singular values.
            return HinfNorm(gamma_lb, w_peak, True)
    raise DesignError(f"H-infinity level-set iteration did not converge in {max_iter} steps")


# ---------------------------------------------------------------------------
# lower LFT
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ClosedLoop:
    """State-space realization of the closed loop F_l(P, K).

    The state is [plant state; controller state].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __iter__(self):
        # allows ``hinf_norm(*closed_loop_of(plant, K))``; field access is preferred elsewhere
        return iter((self.A, self.B, self.C, self.D))

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles in rad/s (empty for a static loop)."""
        return np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, dtype=complex)

    @property
    def stable(self) -> bool:
        """Hurwitz by the project's one definition (`is_stable`, `STABILITY_RTOL`)."""
        return is_stable(self.A)


def closed_loop(
    A, B1, B2, C1, C2, D11, D12, D21, D22, AK, BK, CK, DK, *, well_posedness_tol: float = 1e-10
) -> ClosedLoop:
    """Lower LFT F_l(P, K) from raw matrices; `closed_loop_of` is the form for a plant and a controller.

    Plant::

        x' = A x + B1 w + B2 u
        z  = C1 x + D11 w + D12 u
        y  = C2 x + D21 w + D22 u

    Controller: xk' = AK xk + BK y, u = CK xk + DK y (AK of shape (0, 0) for a
    static gain DK).

    Parameters
    ----------
    A, B1, B2, C1, C2, D11, D12, D21, D22 : array_like
        Generalized plant partitions.
    AK, BK, CK, DK : array_like
        Controller realization.
    well_posedness_tol : float, optional
        The loop is ill-posed if sigma_min(I - DK D22) <
        well_posedness_tol * max(1, sigma_max(I - DK D22)).

    Returns
    -------
    ClosedLoop
        Realization (A, B, C, D) from w to z with state [x; xk].

    Raises
    ------
    InputError
        On inconsistent dimensions or an ill-posed loop (I - D22 DK singular).
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise InputError(f"plant A must be square, got shape {A.shape}")
    D11 = as_matrix("D11", D11)
    D12 = as_matrix("D12", D12)
    D21 = as_matrix("D21", D21)
    D22 = as_matrix("D22", D22)
    nz, nw = D11.shape
    nu = D12.shape[1]
    ny = D21.shape[0]
    D12 = as_matrix("D12", D12, nz, nu)
    D21 = as_matrix("D21", D21, ny, nw)
    D22 = as_matrix("D22", D22, ny, nu)
    B1 = as_matrix("B1", np.reshape(B1, (n, nw)) if np.size(B1) == 0 else B1, n, nw)
    B2 = as_matrix("B2", np.reshape(B2, (n, nu)) if np.size(B2) == 0 else B2, n, nu)
    C1 = as_matrix("C1", np.reshape(C1, (nz, n)) if np.size(C1) == 0 else C1, nz, n)
    C2 = as_matrix("C2", np.reshape(C2, (ny, n)) if np.size(C2) == 0 else C2, ny, n)

    DK = as_matrix("DK", DK, nu, ny)
    nk = np.asarray(AK).shape[0] if np.size(AK) else 0
    if nk == 0:
        AK, BK, CK = np.zeros((0, 0)), np.zeros((0, ny)), np.zeros((nu, 0))
    else:
        AK = as_matrix("AK", AK, nk, nk)
        BK = as_matrix("BK", BK, nk, ny)
        CK = as_matrix("CK", CK, nu, nk)

    # Well-posedness (Zhou, Doyle & Glover 1996, Sec. 5.1): I - DK D22 and
    # I - D22 DK are invertible together (same nonzero spectrum of DK D22).
    Q0 = np.eye(nu) - DK @ D22
    sv = np.linalg.svd(Q0, compute_uv=False) if nu else np.ones(1)
    if nu and sv[-1] < well_posedness_tol * max(1.0, sv[0]):
        raise InputError(
            "closed loop is ill-posed: I - D22*DK is singular "
            f"(sigma_min = {sv[-1]:.3e}); change DK or remove the feedthrough D22"
        )
    # u = Q0^{-1} (DK C2 x + CK xk + DK D21 w); y then follows from the plant.
    Ux = np.linalg.solve(Q0, np.hstack([DK @ C2, CK])) if nu else np.zeros((0, n + nk))
    Uw = np.linalg.solve(Q0, DK @ D21) if nu else np.zeros((0, nw))
    Yx = np.hstack([C2, np.zeros((ny, nk))]) + D22 @ Ux
    Yw = D21 + D22 @ Uw

    B2e = np.vstack([B2, np.zeros((nk, nu))])
    BKe = np.vstack([np.zeros((n, ny)), BK])
    Acl = sla.block_diag(A, AK) + B2e @ Ux + BKe @ Yx
    Bcl = np.vstack([B1, np.zeros((nk, nw))]) + B2e @ Uw + BKe @ Yw
    Ccl = np.hstack([C1, np.zeros((nz, nk))]) + D12 @ Ux
    Dcl = D11 + D12 @ Uw
    return ClosedLoop(Acl, Bcl, Ccl, Dcl)

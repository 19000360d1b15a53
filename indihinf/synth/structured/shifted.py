"""Frequency responses G(j omega) = C (j omega I - A)^-1 B + D by direct solves, compiled.

Where a closed loop's eigenvector basis is too ill-conditioned for the modal formula (the position loop with the
attitude loop inside is one: every evaluation of its design takes this route), the peak search solves
(j omega I - A) X = B at every frequency it tries, about a hundred thousand small systems (12 states) per design.
numpy's ``linalg.solve`` spends most of its 60-90 us per call on argument checks and dispatch, not on the
arithmetic (about 2 us for 12 states). Why numba: it is already the simulator's compiler, and these loops are
the textbook LU with partial pivoting, which LAPACK's unblocked ``zgetf2``/``zgetrs`` also compute (rows picked
by the largest |Re| + |Im|, as ``izamax``), so the values agree with numpy's to rounding, not bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _factor(M: np.ndarray, piv: np.ndarray) -> bool:
    """LU of M with partial pivoting, in place (unit lower L below the diagonal, U on and above); False if
    singular."""
    n = M.shape[0]
    for k in range(n):
        p = k
        best = abs(M[k, k].real) + abs(M[k, k].imag)
        for i in range(k + 1, n):
            v = abs(M[i, k].real) + abs(M[i, k].imag)
            if v > best:
                p, best = i, v
        piv[k] = p
        if best == 0.0:
            return False
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
        inv = 1.0 / M[k, k]
        for i in range(k + 1, n):
            M[i, k] *= inv
        for i in range(k + 1, n):
            f = M[i, k]
            if f != 0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]
    return True


@njit(cache=True)
def _solve(LU: np.ndarray, piv: np.ndarray, X: np.ndarray) -> None:
    """X <- M^-1 X from the factors of ``_factor``, in place."""
    n, m = X.shape
    for k in range(n):
        p = piv[k]
        if p != k:
            for j in range(m):
                X[k, j], X[p, j] = X[p, j], X[k, j]
    for i in range(n):
        for k in range(i):
            f = LU[i, k]
            if f != 0:
                for j in range(m):
                    X[i, j] -= f * X[k, j]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            f = LU[i, k]
            if f != 0:
                for j in range(m):
                    X[i, j] -= f * X[k, j]
        inv = 1.0 / LU[i, i]
        for j in range(m):
            X[i, j] *= inv


@njit(cache=True)
def _shifted(A: np.ndarray, omega: float, M: np.ndarray) -> None:
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            M[i, j] = -A[i, j]
        M[i, i] += 1j * omega


@njit(cache=True)
def _output(C: np.ndarray, X: np.ndarray, D: np.ndarray, out: np.ndarray) -> None:
    """out <- C X + D."""
    p, n = C.shape
    m = X.shape[1]
    for i in range(p):
        for j in range(m):
            acc = complex(D[i, j])
            for k in range(n):
                acc += C[i, k] * X[k, j]
            out[i, j] = acc


@njit(cache=True)
def responses(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, omegas: np.ndarray):
    """G(j omega) for every omega, shape (len(omegas), p, m), and False if some j omega I - A was singular."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    G = np.empty((omegas.size, p, m), np.complex128)
    M = np.empty((n, n), np.complex128)
    X = np.empty((n, m), np.complex128)
    piv = np.empty(n, np.int64)
    for k in range(omegas.size):
        _shifted(A, omegas[k], M)
        if not _factor(M, piv):
            return G, False
        for i in range(n):
            for j in range(m):
                X[i, j] = B[i, j]
        _solve(M, piv, X)
        _output(C, X, D, G[k])
    return G, True


@njit(cache=True)
def response_and_derivative(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, omega: float):
    """G(j omega) and dG/domega = -j C (j omega I - A)^-2 B, each (p, m), and False if j omega I - A was
    singular."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    M = np.empty((n, n), np.complex128)
    piv = np.empty(n, np.int64)
    G = np.empty((p, m), np.complex128)
    dG = np.empty((p, m), np.complex128)
    _shifted(A, omega, M)
    if not _factor(M, piv):
        return G, dG, False
    X = np.empty((n, m), np.complex128)
    for i in range(n):
        for j in range(m):
            X[i, j] = B[i, j]
    _solve(M, piv, X)
    _output(C, X, D, G)
    _solve(M, piv, X)   # (j omega I - A)^-2 B
    _output(C, X, np.zeros((p, m)), dG)
    for i in range(p):
        for j in range(m):
            dG[i, j] *= -1j
    return G, dG, True


@njit(cache=True)
def _solve_transposed(LU: np.ndarray, piv: np.ndarray, x: np.ndarray) -> None:
    """x <- M^-T x from the factors of ``_factor`` (P M = L U, so M^T = U^T L^T P), in place."""
    n = x.size
    for i in range(n):          # U^T z = x: forward
        for k in range(i):
            x[i] -= LU[k, i] * x[k]
        x[i] /= LU[i, i]
    for i in range(n - 1, -1, -1):   # L^T w = z: backward, unit diagonal
        for k in range(i + 1, n):
            x[i] -= LU[k, i] * x[k]
    for k in range(n - 1, -1, -1):   # x = P^T w
        p = piv[k]
        if p != k:
            x[k], x[p] = x[p], x[k]


@njit(cache=True)
def adjoint_and_direct(A: np.ndarray, omega: float, left: np.ndarray, right: np.ndarray):
    """(j omega I - A)^-T left and (j omega I - A)^-1 right (complex vectors), from one factorization, and False
    if j omega I - A was singular."""
    n = A.shape[0]
    M = np.empty((n, n), np.complex128)
    piv = np.empty(n, np.int64)
    x = left.copy()
    y = np.empty((n, 1), np.complex128)
    _shifted(A, omega, M)
    if not _factor(M, piv):
        return x, y[:, 0], False
    _solve_transposed(M, piv, x)
    for i in range(n):
        y[i, 0] = right[i]
    _solve(M, piv, y)
    return x, y[:, 0], True


@njit(cache=True)
def siso_sigma_and_slope(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, omega: float):
    """|G(j omega)| and d|G|/domega = Re(conj(G) dG/domega) / |G| of a single-input single-output channel (two
    floats, no arrays to return: the peak search calls it about ten times per evaluated channel), and False if
    j omega I - A was singular."""
    G, dG, regular = response_and_derivative(A, B, C, D, omega)
    g, dg = G[0, 0], dG[0, 0]
    return abs(g), (g.conjugate() * dg).real / max(abs(g), 1e-300), regular


def load() -> None:
    """Load the compiled code of every solve now (about 0.4 s, once per process: numba's start-up and its cache),
    so that worker processes forked afterwards inherit it instead of each paying it again."""
    A, B, C, D = -np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    responses(A, B, C, D, np.ones(1))
    response_and_derivative(A, B, C, D, 1.0)   # the MIMO channels' slope (8 ms per process when left to first use)
    siso_sigma_and_slope(A, B, C, D, 1.0)
    adjoint_and_direct(A, 1.0, np.ones(1, np.complex128), np.ones(1, np.complex128))

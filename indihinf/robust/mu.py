"""Bounds on the structured singular value mu of a constant matrix with mixed real/complex blocks.

Upper bound: the D-G scaling bound of Fan, Tits and Doyle ("Robustness in the presence of mixed parametric
uncertainty and unmodeled dynamics", IEEE TAC 36(1), 1991), in the LMI form of Young ("Robustness analysis with
real parametric and dynamic uncertainty", PhD thesis, Caltech, 1993): mu(M) <= beta if there are Hermitian D > 0
and G, both commuting with the uncertainty structure (G = 0 on complex blocks), with

    M^H D M + j (G M - M^H G) - beta^2 D <= 0.

For fixed beta this is an LMI in (D, G), solved with cvxpy and Clarabel; beta is bisected. The reported bound is
recomputed from the scalings found (the largest generalized eigenvalue of the pencil), so a solver tolerance
cannot make it too small.

Lower bound: every real eigenvalue lambda > 0 of M Delta_v, Delta_v a vertex of the real blocks (+-1) times a
phase of the complex ones, gives a perturbation Delta_v / lambda of size 1/lambda with det(I - M Delta) = 0, so
mu(M) >= lambda.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from indihinf.errors import DesignError


@dataclass(frozen=True)
class Block:
    """A repeated scalar block delta I_size: ``kind`` ``real`` (delta in [-1, 1]) or ``complex`` (|delta| <= 1)."""

    kind: str
    size: int


def _hermitian_basis(n: int) -> list[np.ndarray]:
    basis = []
    for i in range(n):
        E = np.zeros((n, n), complex)
        E[i, i] = 1
        basis.append(E)
    for i, j in itertools.combinations(range(n), 2):
        E = np.zeros((n, n), complex)
        E[i, j] = E[j, i] = 1
        basis.append(E)
        F = np.zeros((n, n), complex)
        F[i, j], F[j, i] = 1j, -1j
        basis.append(F)
    return basis


def _embedded(blocks: tuple[Block, ...], which: str) -> list[np.ndarray]:
    """Basis of the D (``which`` = 'D') or G scalings of the structure, as full matrices."""
    n = sum(b.size for b in blocks)
    out, offset = [], 0
    for b in blocks:
        if which == "D" or b.kind == "real":
            for E in _hermitian_basis(b.size):
                full = np.zeros((n, n), complex)
                full[offset:offset + b.size, offset:offset + b.size] = E
                out.append(full)
        offset += b.size
    return out


@dataclass(frozen=True)
class Scalings:
    """D-G scalings and the bound ``value`` they prove for the matrix they were found for (``certified``)."""

    value: float
    D: np.ndarray
    G: np.ndarray


def proved_bounds(Ms: np.ndarray, D: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The smallest beta the scalings (D, G) prove for each matrix of the stack ``Ms`` (shape (k, n, n)).

    beta^2 is the largest eigenvalue of the pencil (M^H D M + j (G M - M^H G), D), taken as the largest
    eigenvalue of L^-1 (M^H D M + j (G M - M^H G)) L^-H with D = L L^H, for the whole stack at once.

    Parameters
    ----------
    Ms : numpy.ndarray
        Complex matrices M(j omega), stacked along the first axis.
    D, G : numpy.ndarray
        The scalings (D Hermitian positive definite, G Hermitian).

    Returns
    -------
    numpy.ndarray
        One bound per matrix.
    """
    D = (D + D.conj().T) / 2
    L_inv = np.linalg.inv(np.linalg.cholesky(D))
    MH = np.conj(np.swapaxes(Ms, 1, 2))
    lhs = MH @ D @ Ms + 1j * (G @ Ms - MH @ G)
    lhs = L_inv @ lhs @ L_inv.conj().T
    lhs = (lhs + np.conj(np.swapaxes(lhs, 1, 2))) / 2
    return np.sqrt(np.maximum(np.linalg.eigvalsh(lhs)[:, -1], 0.0))


class MuUpperBound:
    """The D-G LMI of one block structure, compiled once and re-solved for each matrix and beta.

    Parameters
    ----------
    blocks : tuple of Block
        The uncertainty structure, in the order of the rows of M.
    scaling_bound : float
        D is kept in [I, scaling_bound I] (the LMI is homogeneous; the bound makes the problem bounded).
    """

    def __init__(self, blocks: tuple[Block, ...], scaling_bound: float = 1e6):
        self.blocks = blocks
        self.n = sum(b.size for b in blocks)
        self.D_basis, self.G_basis = _embedded(blocks, "D"), _embedded(blocks, "G")
        n = self.n
        self.x = cp.Variable(len(self.D_basis))
        self.y = cp.Variable(len(self.G_basis)) if self.G_basis else None
        self.lam = cp.Variable()
        self.P = [cp.Parameter((n, n), hermitian=True) for _ in self.D_basis]
        self.Q = [cp.Parameter((n, n), hermitian=True) for _ in self.G_basis]
        D = sum(self.x[i] * E for i, E in enumerate(self.D_basis))
        lmi = sum(self.x[i] * self.P[i] for i in range(len(self.P)))
        if self.G_basis:
            lmi = lmi + sum(self.y[i] * self.Q[i] for i in range(len(self.Q)))
            bounds = [cp.abs(self.y) <= scaling_bound]
        else:
            bounds = []
        eye = np.eye(n)
        constraints = [lmi << self.lam * eye, D >> eye, D << scaling_bound * eye] + bounds
        self.problem = cp.Problem(cp.Minimize(self.lam), constraints)

    def _scalings(self, M: np.ndarray, beta: float) -> tuple[np.ndarray, np.ndarray] | None:
        for P, E in zip(self.P, self.D_basis):
            P.value = M.conj().T @ E @ M - beta ** 2 * E
        for Q, E in zip(self.Q, self.G_basis):
            Q.value = 1j * (E @ M - M.conj().T @ E)
        try:
            with warnings.catch_warnings():
                # "solution may be inaccurate": harmless, the bound is re-certified from the scalings in numpy
                warnings.simplefilter("ignore")
                self.problem.solve(solver=cp.CLARABEL)
        except cp.SolverError:
            return None
        if self.x.value is None:
            return None
        D = sum(v * E for v, E in zip(self.x.value, self.D_basis))
        G = sum(v * E for v, E in zip(self.y.value, self.G_basis)) if self.G_basis else np.zeros_like(D)
        return D, G

    @staticmethod
    def certified(M: np.ndarray, D: np.ndarray, G: np.ndarray) -> float:
        """The smallest beta these scalings prove for M (``proved_bounds`` of one matrix)."""
        return float(proved_bounds(np.asarray(M, complex)[None], D, G)[0])

    def bound(self, M: np.ndarray, rtol: float = 1e-3, max_steps: int = 30) -> float:
        """An upper bound on mu(M), within ``rtol`` of the best D-G bound.

        Raises
        ------
        DesignError
            If the solver fails at every beta (ill-conditioned M).
        """
        return self.bound_with_scalings(M, rtol=rtol, max_steps=max_steps).value

    def bound_with_scalings(self, M: np.ndarray, lower: float = 0.0, warm: Scalings | None = None,
                            rtol: float = 1e-3, max_steps: int = 30) -> Scalings:
        """The D-G bound on mu(M) with the scalings that prove it, bisecting beta between ``lower`` (a known lower
        bound of mu) and what ``warm`` scalings (e.g. a neighbouring frequency's) or D = I, G = 0 prove.

        Raises
        ------
        DesignError
            If the solver fails at every beta (ill-conditioned M).
        """
        M = np.asarray(M, complex)
        eye = np.eye(self.n, dtype=complex)
        best = Scalings(max(float(np.linalg.norm(M, 2)), 1e-12), eye, np.zeros_like(eye))
        if warm is not None:
            proved = self.certified(M, warm.D, warm.G)
            if proved < best.value:
                best = Scalings(proved, warm.D, warm.G)
        hi, lo = best.value, min(max(lower, 0.0), best.value)
        for _ in range(max_steps):
            if hi - lo <= rtol * hi:
                break
            beta = (lo + hi) / 2
            found = self._scalings(M, beta)
            if found is None:
                lo = beta
                continue
            proved = self.certified(M, *found)
            if proved < best.value:
                best = Scalings(proved, *found)
            if proved <= beta * (1 + 1e-9):
                hi = proved
            else:
                lo = beta
        if not np.isfinite(best.value):
            raise DesignError("mu upper bound: the LMI solver failed")
        return best

    def below_one(self, M: np.ndarray) -> bool:
        """Whether the D-G scalings prove mu(M) < 1 (one LMI at beta = 1, re-checked in floating point)."""
        return self.scalings_below_one(M) is not None

    def scalings_below_one(self, M: np.ndarray) -> Scalings | None:
        """Scalings proving mu(M) < 1 (D = I, G = 0 when the largest singular value is below 1; else one LMI at
        beta = 1, re-checked in floating point), or None."""
        M = np.asarray(M, complex)
        norm = float(np.linalg.norm(M, 2))
        if norm < 1:
            eye = np.eye(self.n, dtype=complex)
            return Scalings(norm, eye, np.zeros_like(eye))
        found = self._scalings(M, 1.0)
        if found is None:
            return None
        proved = self.certified(M, *found)
        return Scalings(proved, *found) if proved < 1.0 else None


def lower_bound(M: np.ndarray, blocks: tuple[Block, ...], phases: int = 8) -> float:
    """The largest real positive eigenvalue of M Delta over the vertices of the real blocks and ``phases``
    phases of each complex block: a perturbation of size 1/lambda that makes I - M Delta singular."""
    choices = []
    for b in blocks:
        if b.kind == "real":
            choices.append((1.0, -1.0))
        else:
            choices.append(tuple(np.exp(2j * np.pi * np.arange(phases) / phases)))
    best = 0.0
    for combo in itertools.product(*choices):
        delta = np.concatenate([np.full(b.size, c) for b, c in zip(blocks, combo)])
        eig = np.linalg.eigvals(M * delta[None, :])
        real = eig[(np.abs(eig.imag) <= 1e-9 * np.maximum(1.0, np.abs(eig))) & (eig.real > 0)].real
        if real.size:
            best = max(best, float(real.max()))
    return best

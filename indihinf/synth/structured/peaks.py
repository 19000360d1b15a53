"""The H-infinity norm of one goal channel with its peak frequencies, fast enough to run at every
iterate of the optimizer.

Method: a lower bound from the frequency response on a grid built from the closed-loop poles (every
resonance is near |Im p| or |p|) plus the previous iterate's peaks, local maxima located to machine
precision (Newton, or bracketed secant, on d sigma / d omega), then the level-set test of
Boyd-Balakrishnan / Bruinsma-Steinbuch:
the Hamiltonian M(gamma) at gamma = (1 + rtol) * lower bound has no imaginary eigenvalue exactly when
the lower bound is within rtol of the norm. If it has some, their midpoints are evaluated and the
iteration continues, so the value returned is certified to ``rtol`` and never a grid artefact.

Besides the global peak, ``ChannelPeaks.model_peaks`` returns the local peaks within ``active`` of it
and every peak within 0.1 % (found by a second level set): the optimizer needs them (Apkarian & Noll's
enlarged set of active frequencies) so that its model of the max function does not step onto a
neighbouring peak.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgeev as _geev

from indihinf.synth.structured.shifted import response_and_derivative, siso_sigma_and_slope
from indihinf.synth.structured.shifted import responses as solved_responses

GRID_POINTS = 24
ZERO_GAIN = 1e-150   # a channel gain below this is zero (its Hamiltonian would be singular)
IMAG_RTOL = 1e-4
NEAR_RTOL = 1e-3     # peaks within this (relative) of the norm are all located by a second level set
SUBGRID_POINTS = 17  # samples per interval above that level
EXACT_MODAL_CONDITION = 1e6  # below it, modal-form values (error ~ cond x rounding) need no linear solves
SHOULDER_POINTS = 3  # fixed-frequency pieces per interval where sigma rises without a local maximum
# log-spaced templates (0..1) of the grid and the subgrid: scaled per call instead of rebuilt
_GRID_STEPS = np.linspace(0.0, 1.0, GRID_POINTS)
_SUBGRID_STEPS = np.linspace(0.0, 1.0, SUBGRID_POINTS)


def _log_space(start: float, stop: float, steps: np.ndarray) -> np.ndarray:
    """``start * (stop / start) ** steps`` (np.geomspace without its checks)."""
    return start * np.exp(np.log(stop / start) * steps)


def _local_maxima(sig: np.ndarray) -> np.ndarray:
    """Indices i with sig[i] >= both neighbours (a missing neighbour counts as -inf)."""
    padded = np.concatenate([[-np.inf], sig, [-np.inf]])
    return np.flatnonzero((sig >= padded[:-2]) & (sig >= padded[2:]))


# singular values within this (relative) of sigma_max count as a multiple top singular value
MULTIPLICITY_RTOL = 1e-2


@dataclass(frozen=True)
class Peak:
    """sigma_max at a peak with its singular vectors. Where the top singular value is (nearly) multiple,
    ``directions`` holds several (u, v) pairs u = U_r y, v = V_r y: extreme points of the subdifferential
    {Re tr(Y U_r^H dG V_r): Y >= 0, tr Y = 1} for a few unit vectors y (Apkarian & Noll 2006, Sec. IV)."""

    value: float           # sigma_max(G(j omega))
    omega: float           # rad/s; inf for a peak at infinite frequency (the D term)
    directions: tuple      # ((value along y, u, v), ...), the principal pair first


def _directions(U: np.ndarray, s: np.ndarray, V: np.ndarray) -> tuple:
    r = int(min(3, np.sum(s >= (1 - MULTIPLICITY_RTOL) * s[0])))
    ys = [np.eye(r)[k] for k in range(r)]
    for i in range(r):
        for j in range(i + 1, r):
            for c in (1, -1, 1j, -1j):
                y = np.zeros(r, complex)
                y[i], y[j] = 1 / np.sqrt(2), c / np.sqrt(2)
                ys.append(y)
    out = []
    for y in ys:
        out.append((float(np.real(np.vdot(y, s[:r] * y))), U[:, :r] @ y, V[:, :r] @ y))
    return tuple(out)


def _real(X) -> np.ndarray:
    return np.ascontiguousarray(X, dtype=np.float64)   # one compiled variant of the solves (a no-op usually)


def _responses(A, B, C, D, omegas: np.ndarray, compiled: bool = False) -> np.ndarray:
    """G(j omega) by direct solves, shape (len(omegas), p, m): numpy's, or with ``compiled`` those of ``shifted``
    (the same to rounding, not bit for bit). The compiled ones serve the loops with no modal form, which solve at
    every frequency they try; a loop with one keeps numpy's, so that its designs (COMPleib's, attitude's) follow
    the same path to the last bit as before: some end in another local minimum when the rounding changes
    (HE3 2.7 % above HIFOO instead of 0.7 % below)."""
    if compiled:
        G, regular = solved_responses(_real(A), _real(B), _real(C), _real(D), _real(omegas))
        if not regular:
            raise np.linalg.LinAlgError("Singular matrix")   # as numpy's solve: j omega is a pole
        return G
    n = A.shape[0]
    M = (1j * omegas)[:, None, None] * np.eye(n) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (omegas.size, *B.shape)))
    return C @ X + D


def _sigma(G: np.ndarray) -> np.ndarray:
    if G.shape[1] == 1 or G.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(G) ** 2, axis=(1, 2)))
    return np.linalg.svd(G, compute_uv=False)[:, 0]


class _Response:
    """sigma_max(G(j omega)) on many frequencies: in modal coordinates (G = sum_i c_i b_i' / (s - p_i) + D)
    when the eigenvector basis is well conditioned, by linear solves otherwise. Only used to locate the
    peaks; the value of ``ChannelPeaks`` is certified by the Hamiltonian test."""

    def __init__(self, A, B, C, D, modal, compiled: bool | None = None):
        """``compiled``: the direct solves by ``shifted`` (default: where there is no modal form)."""
        self.A, self.B, self.C, self.D = A, B, C, D
        self.compiled = modal is None if compiled is None else compiled
        self._real = (_real(A), _real(B), _real(C), _real(D)) if self.compiled else None
        self._residues = None
        self.modal = None
        self.exact = False  # modal values good to rounding (a well-conditioned basis)
        if modal is not None:
            poles, V, Vinv, cond = modal
            self.modal = (poles, C @ V, Vinv @ B)
            self.exact = cond < EXACT_MODAL_CONDITION
            if self.D.shape == (1, 1):
                self._residues = self.modal[1][0] * self.modal[2][:, 0]   # SISO residues c_i b_i

    def sigma(self, omegas) -> np.ndarray:
        omegas = np.atleast_1d(np.asarray(omegas, dtype=float))
        if self.modal is None:
            return _sigma(_responses(self.A, self.B, self.C, self.D, omegas, self.compiled))
        poles, CV, VB = self.modal
        inv = 1.0 / (1j * omegas[:, None] - poles[None, :])          # (N, n)
        if self._residues is not None:  # SISO: sum_i w_i / (j omega - p_i) + D
            return np.abs(inv @ self._residues + self.D[0, 0])
        G = np.einsum("in,kn,nj->kij", CV, inv, VB, optimize=False) + self.D
        return _sigma(G)

    def response(self, omega: float) -> np.ndarray:
        """G(j omega) from the modal form."""
        poles, CV, VB = self.modal
        return (CV * (1.0 / (1j * omega - poles))) @ VB + self.D

    def newton_step(self, omega: float) -> tuple[float, float] | None:
        """sigma and the Newton step -sigma'/sigma'' for a SISO channel in modal form (None otherwise)."""
        if self.modal is None or self.D.shape != (1, 1):
            return None
        poles, CV, VB = self.modal
        r = 1.0 / (1j * omega - poles)
        w = self._residues
        r2 = r * r
        G = complex(w @ r) + self.D[0, 0]
        G1 = -1j * complex(w @ r2)
        G2 = -2.0 * complex(w @ (r2 * r))
        sig = abs(G)
        if sig == 0:
            return None
        # Python complex arithmetic (the same IEEE operations as numpy's scalars, without their overhead)
        G_conj = G.conjugate()
        d1 = (G_conj * G1).real / sig
        d2 = (abs(G1) ** 2 + (G_conj * G2).real) / sig - d1 * d1 / sig
        if d2 >= 0:  # not concave here: no Newton step towards a maximum
            return None
        return sig, -d1 / d2

    def slope(self, omega: float) -> tuple[float, float]:
        """sigma_max(G(j omega)) and Re(u^H dG/domega v), with dG/domega = -j C (j omega - A)^-2 B."""
        if self.modal is None and not self.compiled:
            M = 1j * omega * np.eye(self.A.shape[0]) - self.A
            RB = np.linalg.solve(M, self.B)
            G = self.C @ RB + self.D
            dG = -1j * (self.C @ np.linalg.solve(M, RB))
        elif self.modal is None:
            siso = self.D.shape == (1, 1)
            solve = siso_sigma_and_slope if siso else response_and_derivative
            *out, regular = solve(*self._real, float(omega))
            if not regular:
                raise np.linalg.LinAlgError("Singular matrix")
            if siso:
                return out[0], out[1]
            G, dG = out
        else:
            poles, CV, VB = self.modal
            r = 1.0 / (1j * omega - poles)
            G = (CV * r) @ VB + self.D
            dG = (CV * (-1j * r * r)) @ VB
        if G.shape == (1, 1):
            g = complex(G[0, 0])
            return abs(g), float(np.real(np.conj(g) * dG[0, 0])) / max(abs(g), 1e-300)
        U, s, Vh = np.linalg.svd(G)
        return float(s[0]), float(np.real(U[:, 0].conj() @ dG @ Vh[0].conj()))


def _maximize(resp: _Response, lo: float, mid: float, hi: float, f_mid: float, iters: int = 14
              ) -> tuple[float, float]:
    """Local maximum of sigma on [lo, hi] around ``mid``: the zero of d sigma / d omega by bracketed secant
    (Illinois) steps, to near machine precision. The goal's subgradient is evaluated at this frequency,
    and a frequency off by 1e-5 already costs 1e-3 in it (seen on COMPleib HE3)."""
    if mid <= 0:
        return mid, f_mid
    lo = lo if lo > 0 else mid * 1e-3
    w = mid
    for _ in range(8):  # Newton first (SISO, modal form): quadratic convergence from a grid point
        step = resp.newton_step(w)
        if step is None or not (lo < w + step[1] < hi):
            break
        w_new = w + step[1]
        if abs(w_new - w) < 1e-12 * w:
            s_new = resp.sigma([w_new])[0]
            return (w_new, s_new) if s_new >= f_mid else (mid, f_mid)
        w = w_new
    (_, ga), (_, gb) = resp.slope(lo), resp.slope(hi)
    if not (ga > 0 > gb):
        return _refine(resp, lo, mid, hi, f_mid)
    a, b = lo, hi
    best_w, best_s = mid, f_mid
    side, w_prev = 0, mid
    for _ in range(iters):
        w = b - gb * (b - a) / (gb - ga)
        if not (a < w < b):
            w = 0.5 * (a + b)
        s_w, g_w = resp.slope(w)
        if s_w > best_s:
            best_w, best_s = w, s_w
        if g_w == 0 or abs(w - w_prev) < 1e-11 * w:
            break
        w_prev = w
        if g_w > 0:
            a, ga = w, g_w
            if side == 1:
                gb *= 0.5
            side = 1
        else:
            b, gb = w, g_w
            if side == -1:
                ga *= 0.5
            side = -1
    return best_w, best_s


def _refine(resp: _Response, lo: float, mid: float, hi: float, f_mid: float, iters: int = 8) -> tuple[float, float]:
    """Maximize sigma on [lo, hi] around ``mid`` by parabolic steps in log omega, kept inside the bracket
    (the fallback of ``_maximize`` where the slope does not change sign across the bracket)."""
    if lo <= 0:
        lo = mid * 1e-3 if mid > 0 else 0.0
    if lo <= 0 or mid <= 0:
        return mid, f_mid
    xs = np.log([lo, mid, hi])
    fs = resp.sigma(np.exp(xs))
    fs[1] = f_mid
    best_x, best_f = xs[1], f_mid
    for _ in range(iters):
        a, b, c = xs
        fa, fb, fc = fs
        den = (b - a) * (fb - fc) - (b - c) * (fb - fa)
        if den == 0:
            break
        x = b - 0.5 * ((b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)) / den
        if not (a < x < c) or abs(x - b) < 1e-10 * (1 + abs(b)):
            break
        fx = resp.sigma([np.exp(x)])[0]
        if fx > best_f:
            best_x, best_f = x, fx
        if x < b:
            xs, fs = (np.array([a, x, b]), np.array([fa, fx, fb])) if fx > fb else \
                (np.array([x, b, c]), np.array([fx, fb, fc]))
        else:
            xs, fs = (np.array([b, x, c]), np.array([fb, fx, fc])) if fx > fb else \
                (np.array([a, b, x]), np.array([fa, fb, fx]))
    return float(np.exp(best_x)), float(best_f)


def _hamiltonian_crossings(A, B, C, D, gamma: float) -> np.ndarray:
    """Frequencies where gamma is a singular value of G(j omega) (imaginary eigenvalues of M(gamma))."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 1 and p == 1:
        r = float(D[0, 0] ** 2 - gamma**2)
        RinvDtC, RinvBt, SinvC = (D[0, 0] / r) * C, B.T / r, C / r
    else:
        R = D.T @ D - gamma**2 * np.eye(m)
        S = D @ D.T - gamma**2 * np.eye(p)
        RinvDtC, RinvBt, SinvC = np.linalg.solve(R, D.T @ C), np.linalg.solve(R, B.T), np.linalg.solve(S, C)
    H = np.empty((2 * n, 2 * n))
    H[:n, :n] = A - B @ RinvDtC
    H[:n, n:] = -gamma * (B @ RinvBt)
    H[n:, :n] = gamma * (C.T @ SinvC)
    H[n:, n:] = -A.T + (C.T @ D) @ RinvBt
    if not np.isfinite(H).all():
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs")   # as numpy's eigvals
    wr, wi, _, _, info = _geev(H, compute_vl=0, compute_vr=0)   # numpy's eigvals, without its wrapper
    if info != 0:
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    lam = wr + 1j * wi
    # generous on purpose: two crossings of a narrow peak nearly coalesce and rounding moves them off the
    # axis by ~1e-6 |lam| (seen on COMPleib HE3); a spurious crossing only costs one more evaluation
    scale = max(1.0, float(np.abs(lam).max()) * 1e-9)
    imag = lam[(np.abs(lam.real) <= IMAG_RTOL * np.maximum(np.abs(lam), scale)) & (lam.imag >= 0)]
    return np.sort(imag.imag)


def _peak_at(A, B, C, D, omega: float, resp: _Response | None = None) -> Peak:
    """The peak at ``omega`` with its singular vectors (in modal form where that is exact to rounding)."""
    if not np.isfinite(omega):
        G = D.astype(complex)
    elif resp is not None and resp.exact:
        G = resp.response(omega)
    else:
        G = _responses(A, B, C, D, np.array([omega]), resp is not None and resp.compiled)[0]
    if G.shape == (1, 1):
        g = complex(G[0, 0])
        u = np.array([g / abs(g) if g != 0 else 1.0 + 0j])
        return Peak(abs(g), omega, ((abs(g), u, np.ones(1, complex)),))
    U, s, Vh = np.linalg.svd(G)
    return Peak(float(s[0]), omega, _directions(U, s, Vh.conj().T))


def _near_peaks(A, B, C, D, resp: _Response, level: float, d_gain: float, known: list[tuple[float, float]],
                top_frequency: float) -> list[tuple[float, float]]:
    """Frequencies where sigma is above ``level`` (just below the norm), for the optimizer's model.

    The crossings of M(level) bound the intervals where sigma > level; each is sampled finely (an
    interval can hold several humps with a shallow valley between them) and every local maximum is
    located, because the coarse grid can miss one of several peaks the optimizer has equalized (missing
    it by 1e-7 makes the goal jump between iterates and stalls the line search). Where sigma rises
    towards its value at infinite frequency, a shoulder that is no local maximum yet becomes the peak as
    soon as the D term is lowered; a few of the highest samples are returned as fixed-frequency pieces,
    the enlarged set of active frequencies of Apkarian & Noll.
    """
    if level <= ZERO_GAIN:
        return []
    cross = _hamiltonian_crossings(A, B, C, D, level) if level > d_gain else np.zeros(0)
    edges = np.concatenate([[0.0], cross, [np.inf]])
    found = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi <= lo or (not np.isfinite(hi) and level > d_gain):
            continue
        start = lo if lo > 0 else (hi if np.isfinite(hi) else top_frequency) * 1e-4
        stop = hi if np.isfinite(hi) else max(10 * start, top_frequency)
        sub = _log_space(start, stop, _SUBGRID_STEPS)
        sig = resp.sigma(sub)
        if sig.max() <= level:
            continue
        maxima = [int(i) for i in _local_maxima(sig) if 0 < i < sig.size - 1]
        for i in maxima:
            if sig[i] > level:
                w, v = _maximize(resp, sub[i - 1], sub[i], sub[i + 1], sig[i])
                if not any(np.isfinite(kw) and abs(w - kw) <= 1e-6 * kw for kw, _ in known + found):
                    found.append((w, v))
        if not maxima or not np.isfinite(hi) or sig[-1] > level:  # sigma still rising at an end: shoulders
            shoulders = [i for i in np.argsort(-sig) if sig[i] > level and i not in maxima][:SHOULDER_POINTS]
            found += [(float(sub[i]), float(sig[i])) for i in shoulders]
    return found


def modal_basis(A: np.ndarray, max_condition: float = 1e8):
    """(poles, V, V^-1, cond(V)) of A, or None where the eigenvector basis is too ill-conditioned to use."""
    poles, V = np.linalg.eig(A)
    try:
        Vinv = np.linalg.inv(V)
    except np.linalg.LinAlgError:
        return poles, None
    # 1-norm condition number, no SVD needed (the largest column sum of |V|, as np.linalg.norm(V, 1) computes it)
    cond = np.abs(V).sum(axis=0).max(initial=0) * np.abs(Vinv).sum(axis=0).max(initial=0)
    if not cond <= max_condition:
        return poles, None
    return poles, (poles, V, Vinv, cond)


@dataclass(frozen=True)
class PoleGrid:
    """The frequencies every channel of one closed loop is first sampled at (from its poles: every resonance is
    near |Im p| or |p|), unsorted; and the top of the range, 10 |p|max."""

    frequencies: np.ndarray
    top_frequency: float

    @classmethod
    def of(cls, poles: np.ndarray) -> PoleGrid:
        mags = np.abs(poles)
        mags = mags[mags > 0]
        lo, hi = (mags.min(), mags.max()) if mags.size else (1.0, 1.0)
        grid = np.concatenate([[0.0], _log_space(lo / 10, hi * 10, _GRID_STEPS), mags, np.abs(poles.imag)])
        return cls(grid[np.isfinite(grid) & (grid >= 0)], 10 * hi)


class ChannelPeaks:
    """The H-infinity norm of one channel (certified on construction) and, on demand, the peaks the
    optimizer's model needs (``model_peaks``): a line search only needs the norm of its trial points.

    ``poles`` are the eigenvalues of A (already computed by the caller), ``modal`` optionally the
    eigenvector basis of ``modal_basis``; ``warm`` are frequencies worth trying (the previous iterate's
    peaks); ``pole_grid`` optionally ``PoleGrid.of(poles)``, shared by the channels of one loop. A must be stable.
    """

    def __init__(self, A, B, C, D, poles: np.ndarray, warm=(), *, modal=None, rtol: float = 1e-7,
                 active: float = 0.1, max_iter: int = 30, stop_above: float = np.inf, certify: bool = True,
                 pole_grid: PoleGrid | None = None):
        """``stop_above``: once a lower bound of the norm exceeds it, stop (``exceeded`` is set and
        ``value`` is that lower bound): a line-search trial is rejected as soon as one goal is too large.
        With ``certify`` False, ``value`` is the located lower bound until ``certify()`` is called (a line search
        first bounds every goal from below, and certifies only a trial that none of them rejects)."""
        self.A, self.B, self.C, self.D, self.active = A, B, C, D, active
        self.d_gain = (abs(float(D[0, 0])) if D.shape == (1, 1) else float(np.linalg.norm(D, 2))) if D.size else 0.0
        self._model = None
        self.exceeded = False
        self._pending = None
        if A.shape[0] == 0:
            self.candidates, self.value, self.top_frequency, self.resp = [(np.inf, self.d_gain)], self.d_gain, 1.0, None
            return
        pole_grid = pole_grid if pole_grid is not None else PoleGrid.of(poles)
        self.top_frequency = pole_grid.top_frequency
        warm = np.asarray(warm, dtype=float)
        grid = np.sort(np.concatenate([pole_grid.frequencies, warm[np.isfinite(warm) & (warm >= 0)]]))
        grid = grid[np.concatenate(([True], grid[1:] != grid[:-1]))]   # np.unique without its overhead
        self.resp = resp = _Response(A, B, C, D, modal)
        sig = resp.sigma(grid)
        top = sig.max()
        if top > stop_above and (resp.exact or resp.modal is None):  # grid values are exact: a lower bound
            self.candidates, self.value, self.exceeded = [(float(grid[np.argmax(sig)]), float(top))], top, True
            return
        # local maxima of the grid response (ends included), refined
        peaks: list[tuple[float, float]] = []
        for i in _local_maxima(sig):
            if sig[i] >= (1 - active) * top:
                if 0 < i < grid.size - 1:
                    peaks.append(_maximize(resp, grid[i - 1], grid[i], grid[i + 1], sig[i]))
                else:
                    peaks.append((grid[i], sig[i]))
        # the level-set test needs a true lower bound: re-evaluate the candidates by direct solves (the
        # modal formula only locates them, and is inexact near defective pole pairs)
        finite = [p[0] for p in peaks if np.isfinite(p[0])]
        if finite and not resp.exact:
            exact = _sigma(_responses(A, B, C, D, np.array(finite), resp.compiled))
            peaks = [(w, float(v)) for w, v in zip(finite, exact)]
        if self.d_gain > 0:
            peaks.append((np.inf, self.d_gain))
        gamma = max(p[1] for p in peaks)
        if gamma > stop_above:  # a true lower bound (exact values) already too large: no certification needed
            self.candidates, self.value, self.exceeded = peaks, gamma, True
            return
        self.candidates, self.value = peaks, gamma
        self._pending = (grid, rtol, max_iter)
        if certify:
            self.certify()

    def certify(self) -> float:
        """Raise ``value`` to the norm, certified to ``rtol`` by the level-set test (once; returns it)."""
        if self._pending is None:
            return self.value
        (grid, rtol, max_iter), self._pending = self._pending, None
        A, B, C, D = self.A, self.B, self.C, self.D
        peaks, gamma = self.candidates, self.value
        # level-set certification (Bruinsma & Steinbuch 1990); a channel that is identically zero (e.g.
        # K S of a zero controller) has no level set to test
        for _ in range(max_iter if gamma > ZERO_GAIN else 0):
            cross = _hamiltonian_crossings(A, B, C, D, gamma * (1 + rtol))
            if cross.size == 0:
                break
            mids = np.concatenate([cross, 0.5 * (cross[:-1] + cross[1:])]) if cross.size > 1 else cross
            vals = _sigma(_responses(A, B, C, D, mids, self.resp.compiled))
            k = int(np.argmax(vals))
            if vals[k] <= gamma * (1 + rtol):
                break
            i = np.searchsorted(grid, mids[k])
            lo_b = mids[k] * 0.5 if i == 0 else min(grid[i - 1], mids[k] * 0.99)
            hi_b = mids[k] * 2.0 if i >= grid.size else max(grid[i], mids[k] * 1.01)
            peaks.append(_maximize(_Response(A, B, C, D, None, self.resp.compiled), lo_b, mids[k], hi_b, vals[k]))
            gamma = max(gamma, peaks[-1][1])
        self.candidates, self.value = peaks, gamma
        return gamma

    @property
    def warm(self) -> list[float]:
        """Finite frequencies of the peaks found, for the next iterate's grid."""
        return [w for w, _ in self.candidates if np.isfinite(w)]

    def model_peaks(self, near: bool = True) -> list[Peak]:
        """The global peak first, then every other peak within ``active`` of it (see ``_near_peaks``; with
        ``near`` False, only the peaks already located: for a goal far below the maximum of the goals, whose
        pieces do not shape the step, the second level set is not worth its eigenvalue problem)."""
        if self._model is not None:
            return self._model
        A, B, C, D, gamma, active = self.A, self.B, self.C, self.D, self.value, self.active
        peaks = list(self.candidates)
        if self.resp is not None and near:
            peaks += _near_peaks(A, B, C, D, self.resp, gamma * (1 - NEAR_RTOL), self.d_gain, peaks,
                                 self.top_frequency)
        peaks.sort(key=lambda p: -p[1])
        out: list[Peak] = []
        for omega, value in peaks:
            if value < (1 - active) * gamma or any(
                    omega == q.omega or (np.isfinite(q.omega) and abs(omega - q.omega) <= 1e-3 * q.omega)
                    for q in out):
                continue
            peak = _peak_at(A, B, C, D, omega, self.resp)
            if peak.value >= (1 - active) * gamma:
                out.append(peak)
        self._model = out
        return out

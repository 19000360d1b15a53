"""Loop-at-a-time (SISO) stability margins: classical and balanced disk margins.

Algorithms and sources
----------------------
* Classical margins follow the usual definitions (e.g. K. J. Astrom and
  R. M. Murray, "Feedback Systems", 2nd ed., 2021, Sec. 10.3) and the
  selection conventions of python-control ``stability_margins``: among all
  phase crossovers (L(jw) real and negative) the gain margin closest to 1 in
  log scale is reported, among all gain crossovers (|L(jw)| = 1) the phase
  margin of smallest magnitude.  Crossovers are bracketed on a dense
  logarithmic grid (refined around lightly damped poles and zeros and
  extended along the low/high-frequency asymptotes) and refined with Brent's
  method (scipy.optimize.brentq).
* Balanced (skew sigma = 0) disk margin: P. Seiler, A. Packard and
  P. Gahinet, "An introduction to disk margins", IEEE Control Systems
  Magazine 40(5), 78-95, 2020:
  alpha_max = 1 / ||S + (sigma - 1)/2||_inf = 1 / ||S - 1/2||_inf
  = 1 / ||(S - T)/2||_inf with S = 1/(1 + L), T = L/(1 + L), provided the
  nominal loop is stable (alpha_max = 0 otherwise).  The disk covers gain
  variations [(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)] and phase
  variations +-2 atan(alpha/2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from indihinf.errors import InputError
from indihinf.lti.norms import STABILITY_RTOL, hinf_norm, is_stable, validate_state_space

__all__ = ["Margins", "disk_gain_margin_db", "disk_phase_margin_deg", "loop_margins"]


@dataclass(frozen=True)
class Margins:
    """Stability margins of a SISO negative-feedback loop L.

    Attributes
    ----------
    gain_margin_db : float
        20 log10(1/|L(j w_pc)|) at the phase crossover whose margin is closest
        to 0 dB; negative values mean the loop tolerates only a gain decrease.
        ``inf`` if the Nyquist plot never crosses the negative real axis.
    phase_crossover_rad_s : float
        Frequency of that phase crossover (``nan`` if none; 0 or ``inf`` for
        a crossing at DC / at infinity).
    phase_margin_deg : float
        180 + arg L(j w_gc) wrapped to [-180, 180), smallest in magnitude over
        all gain crossovers; ``inf`` if |L| never equals 1.
    gain_crossover_rad_s : float
        Frequency of that gain crossover (``nan`` if none).
    disk_margin : float
        Balanced disk margin alpha_max = 1/||S - 1/2||_inf (0 if the nominal
        closed loop is unstable).
    disk_gain_margin_db : float
        20 log10((2 + alpha)/(2 - alpha)); symmetric in dB; ``inf`` for
        alpha >= 2.
    disk_phase_margin_deg : float
        2 atan(alpha/2) in degrees.
    disk_margin_frequency_rad_s : float
        Frequency of the peak of |S - 1/2| (``nan`` if unstable).
    closed_loop_stable : bool
        Whether the nominal loop 1/(1 + L) is stable.
    """

    gain_margin_db: float
    phase_crossover_rad_s: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    disk_margin_frequency_rad_s: float
    closed_loop_stable: bool


def disk_gain_margin_db(alpha: float) -> float:
    """Symmetric disk gain margin 20 log10((2 + alpha)/(2 - alpha)) for sigma = 0."""
    if alpha >= 2.0:
        return float("inf")
    return float(20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)))


def disk_phase_margin_deg(alpha: float) -> float:
    """Disk phase margin 2 atan(alpha/2) in degrees for sigma = 0.

    A point e^{j phi} lies in the balanced disk iff |tan(phi/2)| <= alpha/2,
    so the formula holds for every alpha >= 0 (90 deg at alpha = 2).
    """
    return float(math.degrees(2.0 * math.atan(alpha / 2.0)))


def _freqresp(A, B, C, D, w: np.ndarray) -> np.ndarray:
    """L(jw) for a vector of frequencies (SISO), one dense solve per frequency.

    Loops here have n <= ~50 states, so this is cheap; inf at a pole on the axis.
    """
    n = A.shape[0]
    out = np.empty(w.shape, dtype=complex)
    if n == 0:
        out[:] = D[0, 0]
        return out
    eye = np.eye(n)
    for i, wi in enumerate(w):
        with np.errstate(all="ignore"):
            try:
                out[i] = (C @ np.linalg.solve(1j * wi * eye - A, B))[0, 0] + D[0, 0]
            except np.linalg.LinAlgError:
                out[i] = complex("inf")
    return out


def _finite_zeros(A, B, C, D) -> np.ndarray:
    """Finite transmission zeros of a SISO realization from the Rosenbrock pencil."""
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, dtype=complex)
    M = np.block([[A, B], [C, D]])
    N = sla.block_diag(np.eye(n), np.zeros((1, 1)))
    with np.errstate(all="ignore"):
        z = sla.eigvals(M, N)
    z = z[np.isfinite(z)]
    return z[np.abs(z) < 1e15]


def _grid(A, B, C, D, points_per_decade: int, local_points: int) -> np.ndarray:
    """Logarithmic grid covering all break frequencies, refined at resonances."""
    feats = np.concatenate([np.linalg.eigvals(A) if A.size else np.zeros(0), _finite_zeros(A, B, C, D)])
    mags = np.abs(feats)
    nz = mags[mags > 0]
    lo = 1e-3 * nz.min() if nz.size else 1e-3
    hi = 1e3 * nz.max() if nz.size else 1e3

    def mag(w):
        return abs(_freqresp(A, B, C, D, np.array([w]))[0])

    # Extend along the asymptotes L ~ K s^k: at most a few steps because each
    # step jumps straight to the predicted crossing of |L| = 1.
    for _ in range(4):
        m1, m2 = mag(lo), mag(10 * lo)
        if not (np.isfinite(m1) and np.isfinite(m2)) or m1 == 0 or m2 == 0:
            break
        slope = math.log10(m2 / m1)  # per decade
        if m1 < 1.0 and slope < -0.5:
            lo = lo * m1 ** (1.0 / -slope) / 100.0
        else:
            break
    for _ in range(4):
        m1, m2 = mag(hi / 10), mag(hi)
        if not (np.isfinite(m1) and np.isfinite(m2)) or m1 == 0 or m2 == 0:
            break
        slope = math.log10(m2 / m1)
        if m2 > 1.0 and slope < -0.5:
            hi = hi * m2 ** (1.0 / -slope) * 100.0
        else:
            break

    decades = max(math.log10(hi / lo), 1.0)
    w = [np.logspace(math.log10(lo), math.log10(hi), int(decades * points_per_decade) + 1)]
    # Lightly damped poles/zeros: resonance width ~ |Re p|, finer than the
    # log grid, so add a linear patch to keep paired crossings bracketed.
    for p in feats:
        if abs(p.imag) > 0 and abs(p.real) < 0.1 * abs(p):
            half = max(10 * abs(p.real), 1e-9 * abs(p))
            patch = np.linspace(abs(p.imag) - half, abs(p.imag) + half, local_points)
            w.append(patch[patch > 0])
    return np.unique(np.concatenate(w))


def _roots(f, u: np.ndarray, vals: np.ndarray, xtol: float) -> list[float]:
    """Sign changes of vals on grid u, refined with brentq (in u = ln w)."""
    roots = []
    for i in range(len(u) - 1):
        a, b = vals[i], vals[i + 1]
        if not (np.isfinite(a) and np.isfinite(b)):
            continue
        if a == 0.0:
            roots.append(u[i])
        elif a * b < 0.0:
            fa, fb = f(u[i]), f(u[i + 1])
            if fa * fb < 0.0:
                roots.append(brentq(f, u[i], u[i + 1], xtol=xtol, rtol=4 * np.finfo(float).eps))
            else:
                # the pointwise evaluation disagrees with the batched one at rounding level (a crossing
                # within ~1e-16 of a grid point); the grid's linear interpolation is as accurate there
                roots.append(u[i] + (u[i + 1] - u[i]) * a / (a - b))
    if len(vals) and vals[-1] == 0.0:
        roots.append(u[-1])
    return roots


def loop_margins(
    A,
    B,
    C,
    D,
    *,
    points_per_decade: int = 200,
    local_points: int = 81,
    crossing_tol: float = 1e-6,
    hinf_tol: float = 1e-10,
    stability_tol: float = STABILITY_RTOL,
) -> Margins:
    """Classical and balanced disk margins of the SISO loop L(s) = C (sI - A)^{-1} B + D.

    The loop is closed with negative unit feedback; the caller breaks it at
    the chosen point (e.g. plant input: L = K G).

    Parameters
    ----------
    A, B, C, D : array_like
        Open-loop realization, one input and one output.
    points_per_decade : int, optional
        Density of the logarithmic bracketing grid.
    local_points : int, optional
        Extra linear grid points around each lightly damped pole/zero.
    crossing_tol : float, optional
        A bracketed phase-crossover root is accepted only if
        |Im L| <= crossing_tol * |L| there (rejects sign changes of Im L across
        an undamped pole, where Im L jumps through infinity).
    hinf_tol : float, optional
        Relative accuracy of the H-infinity norm of S - 1/2.
    stability_tol : float, optional
        Relative Hurwitz margin for the closed-loop test (see
        `indihinf.lti.norms.is_stable`).

    Returns
    -------
    Margins

    Raises
    ------
    InputError
        If the loop is not SISO or 1 + D = 0 (ill-posed feedback).
    """
    A, B, C, D = validate_state_space(A, B, C, D)
    if D.shape != (1, 1):
        raise InputError(f"loop_margins needs a SISO loop, got {D.shape[0]} outputs x {D.shape[1]} inputs")
    d = float(D[0, 0])
    if abs(1.0 + d) < 1e-12:
        raise InputError("loop is ill-posed: 1 + L(inf) = 1 + D = 0")
    n = A.shape[0]

    # ---- classical margins -------------------------------------------------
    w = _grid(A, B, C, D, points_per_decade, local_points)
    u = np.log(w)
    Lw = _freqresp(A, B, C, D, w)

    def logmag(ui):
        return math.log(abs(_freqresp(A, B, C, D, np.array([math.exp(ui)]))[0]))

    def imag_rel(ui):
        v = _freqresp(A, B, C, D, np.array([math.exp(ui)]))[0]
        return v.imag / abs(v)

    with np.errstate(all="ignore"):
        lm = np.log(np.abs(Lw))
        ir = Lw.imag / np.abs(Lw)
    xtol = 1e-13
    wgc = np.exp(_roots(logmag, u, lm, xtol))
    wpc = []
    for r in _roots(imag_rel, u, ir, xtol):
        v = _freqresp(A, B, C, D, np.array([math.exp(r)]))[0]
        if np.isfinite(v) and abs(v.imag) <= crossing_tol * abs(v) and v.real < 0:
            wpc.append(math.exp(r))
    resp_pc = list(_freqresp(A, B, C, D, np.array(wpc)).real) if wpc else []
    # DC and infinity: the Nyquist plot starts/ends on the real axis; count
    # them when it sits on the negative real axis there (no pole at s = 0).
    # A pole at s = 0 is detected from sigma_min(A) rather than eig(A): a
    # defective zero eigenvalue (double integrator) is only resolved to
    # sqrt(eps) by eig, but A is still numerically singular.
    sv = np.linalg.svd(A, compute_uv=False) if n else np.ones(1)
    if sv[-1] > 1e-12 * max(1.0, sv[0]):
        L0 = float(_freqresp(A, B, C, D, np.array([0.0]))[0].real)
        if L0 < 0:
            wpc.insert(0, 0.0)
            resp_pc.insert(0, L0)
    if d < 0:
        wpc.append(float("inf"))
        resp_pc.append(d)

    if wpc:
        with np.errstate(divide="ignore"):
            gm_db = np.array([-20.0 * math.log10(abs(r)) if r != 0 else np.inf for r in resp_pc])
        i = int(np.argmin(np.abs(gm_db)))
        gain_margin_db, phase_crossover = float(gm_db[i]), float(wpc[i])
    else:
        gain_margin_db, phase_crossover = float("inf"), float("nan")

    if wgc.size:
        Lc = _freqresp(A, B, C, D, wgc)
        pm = np.remainder(np.degrees(np.angle(Lc)), 360.0) - 180.0
        i = int(np.argmin(np.abs(pm)))
        phase_margin, gain_crossover = float(pm[i]), float(wgc[i])
    else:
        phase_margin, gain_crossover = float("inf"), float("nan")

    # ---- balanced disk margin ---------------------------------------------
    # S = (1 + L)^{-1}:  A_S = A - B C/(1+d), B_S = B/(1+d), C_S = -C/(1+d),
    # D_S = 1/(1+d); its poles are the closed-loop poles.
    g = 1.0 / (1.0 + d)
    AS = A - g * (B @ C)
    stable = is_stable(AS, stability_tol=stability_tol)
    if stable:
        nrm = hinf_norm(AS, g * B, -g * C, np.array([[g - 0.5]]), tol=hinf_tol, stability_tol=stability_tol)
        alpha = 1.0 / nrm.value if nrm.value > 0 else float("inf")
        w_dm = nrm.peak_frequency
    else:
        alpha, w_dm = 0.0, float("nan")

    return Margins(
        gain_margin_db=gain_margin_db,
        phase_crossover_rad_s=phase_crossover,
        phase_margin_deg=phase_margin,
        gain_crossover_rad_s=gain_crossover,
        disk_margin=float(alpha),
        disk_gain_margin_db=disk_gain_margin_db(alpha),
        disk_phase_margin_deg=disk_phase_margin_deg(alpha),
        disk_margin_frequency_rad_s=float(w_dm),
        closed_loop_stable=bool(stable),
    )

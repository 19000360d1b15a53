"""Control effectiveness G12 and actuator time constant tau_m from a flight log (paper Sec. V-A, eqs. 22-24).

The model (eq. 22 with the actuator model of eq. 23), at the log's sample time T, for M motors:

    y_k = G1 dw_k + G2 T dw'_k,    G12 = G1 + G2  (4 x M),
    y   = increments of [p_dot_f, q_dot_f, r_dot_f, az_f],  dw = increments of H(s) A(s) u  (or H(s) rpm),
    dw' = increments of s H(s) A(s) u  (T dw' is eq. (22)'s dw_k - dw_{k-1} without its half-sample lag),

where every signal passes through the same H(s) of eq. (15), p_dot_f is the derivative state of H(s) on the
gyro rates, A(s) = 1/(tau_m s + 1) with a command delay D in [0, delay_max], discretized exactly for commands
held over each sample. G2 (the rotor-inertia yaw reaction, per command increment per sample) acts on the yaw
row only (eq. 9); the paper drops it (``g2: off``), which leaves the yaw row of G12 at about G1.

Method, better than a generic fmincon over 17 variables:

* Variable projection: for fixed (tau_m, D) the model is linear in G1, G2, so they are eliminated by least
  squares and only (tau_m, D) are searched: a grid over the bounds (the global optimum up to the grid), then
  Nelder-Mead from the best grid point. The objective is the concentrated Gaussian likelihood sum_i log RSS_i,
  which does not depend on the outputs' units (the paper's ||y - y_hat|| would weight rad/s^2 against m/s^2).
* The LTI operations commute, so H(s) and the increments are applied to the commands once; each trial tau_m
  costs one first-order recursion, and every delay of the grid at that tau_m is a shift of it (the fractional
  part of the delay blends two neighbouring shifts, which is exact for held commands).
* Each segment's filters start at the steady state of its first sample, and its first ``startup_s`` are left
  out of the fit, so the filter transients do not bias it. Only the excitation segments are fitted (see
  ``indihinf.identify.segments``); the filters run through the whole log.
* With measured rotor speeds the regressor is H(s) rpm advanced by the telemetry lag (the rotor-speed
  telemetry reaches the log later than the IMU), searched like the command delay; tau_m and the command delay
  come from the rotor model rpm = k A(s) u + c, and the command fit is run as well for comparison.
* Two kinds of interval: statistical (the sandwich covariance with the score summed over blocks of
  ``block_s``, since filtered residuals are strongly autocorrelated), and between-parts (a leave-one-part-out
  jackknife over the excitation segments or contiguous parts of the fit, which sees what changes from one part
  of the flight to another). The reported interval is the wider of the two, per parameter.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import njit
from scipy import linalg, optimize, signal, stats

from indihinf.config.identification import IdentifyConfig
from indihinf.errors import InputError
from indihinf.identify.log import FlightLog
from indihinf.identify.segments import excitation_segments, fit_parts

OUTPUTS = ("p_dot", "q_dot", "r_dot", "a_z")
OUTPUT_UNITS = ("rad/s^2", "rad/s^2", "rad/s^2", "m/s^2")
YAW = 2
# grid points over log tau_m: the objective is smooth over a factor 1.5 in tau_m, the local search refines
TAU_GRID = 10
# a regression this badly conditioned cannot separate the motors at all (four commands moving as one); the
# normal equations square it, so beyond this the least-squares solution itself loses its digits
UNEXCITED_CONDITION = 1e6


@dataclass(frozen=True)
class Fit:
    """The least-squares fit at one (tau_m, delay); rows of ``G1`` and ``G2`` are ``OUTPUTS``, columns motors.
    ``delay_s`` is the command delay (command mode) or the rotor-speed telemetry lag (rpm mode)."""

    tau_m_s: float
    delay_s: float
    G1: np.ndarray
    G2: np.ndarray
    predicted: np.ndarray  # (n, 4)
    rss: np.ndarray        # (4,)

    @property
    def G12(self) -> np.ndarray:
        return self.G1 + self.G2


@dataclass(frozen=True)
class Spread:
    """Leave-one-part-out jackknife standard errors (``None`` where too few parts could be left out)."""

    kind: str                 # what the parts are
    parts: int
    tau_m_s: float | None
    G12: np.ndarray | None


@dataclass(frozen=True)
class OtherWay:
    """The command-mode fit of a log with rotor speeds, for the comparison of tau_m."""

    tau_m_s: float
    tau_m_interval_s: tuple[float, float]
    delay_s: float
    G12: np.ndarray
    fit_percent: np.ndarray


@dataclass(frozen=True)
class Identification:
    """What ``identify`` returns; ``measured``/``predicted`` are the fitted increments y (n x 4)."""

    fit: Fit
    tau_m_se_s: float
    delay_se_s: float | None     # None: the delay sits at a bound and is not a free parameter
    G12_se: np.ndarray
    G2_se: np.ndarray
    interval_level: float
    fit_percent: np.ndarray
    condition_number: float
    condition_number_g2: float | None
    initial: Fit                 # the paper's start: pseudo-inverse at tau_m_initial, no delay, no G2
    initial_fit_percent: np.ndarray
    measured: np.ndarray
    t: np.ndarray                # time stamps of the fitted rows
    sample_time_s: float
    actuator: str                # "model" (commands through A(s)) or "rpm" (measured rotor speeds)
    evaluations: int
    warnings: tuple[str, ...]
    config: IdentifyConfig
    segments_s: tuple[tuple[float, float], ...] = ()   # the time ranges fitted
    spread: Spread | None = None
    command_delay_s: float = 0.0                       # command -> rotor delay (both modes)
    rpm_lag_s: float | None = None                     # rotor-speed telemetry lag behind the IMU (rpm mode)
    rotor_tau_m_se_s: float | None = None              # rpm mode: jackknife s.e. of the rotor model's tau_m
    other_way: OtherWay | None = None
    motor_names: tuple[str, ...] = field(default=("u1", "u2", "u3", "u4"))

    def interval(self, value, se):
        z = stats.norm.ppf(0.5 + self.interval_level / 2)
        return np.asarray(value) - z * np.asarray(se), np.asarray(value) + z * np.asarray(se)

    @property
    def jackknife_factor(self) -> float:
        """A jackknife over K parts has K - 1 degrees of freedom: its interval takes Student's t quantile,
        written here as a factor on its standard error so that every interval is value +/- z se."""
        return _t_factor(self.spread.parts if self.spread is not None else 0, self.interval_level)

    @property
    def tau_m_interval_se_s(self) -> float:
        """The s.e. behind the reported tau_m interval: the wider of the statistical and the between-parts
        (the latter scaled by ``jackknife_factor``)."""
        if self.actuator == "rpm":
            return math.nan if self.rotor_tau_m_se_s is None else self.rotor_tau_m_se_s * self.jackknife_factor
        jack = self.spread.tau_m_s if self.spread is not None and self.spread.tau_m_s is not None else 0.0
        return max(self.tau_m_se_s, jack * self.jackknife_factor)

    @property
    def G12_interval_se(self) -> np.ndarray:
        if self.spread is None or self.spread.G12 is None:
            return self.G12_se
        return np.maximum(self.G12_se, self.spread.G12 * self.jackknife_factor)


def _t_factor(parts: int, level: float) -> float:
    if parts < 2:
        return 1.0
    q = 0.5 + level / 2
    return float(stats.t.ppf(q, parts - 1) / stats.norm.ppf(q))


def _filter_matrices(cfg: IdentifyConfig, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H(s) of eq. (15), states (y, y_dot), ZOH-discretized: numerators of y and y_dot, common denominator."""
    wn, zeta = cfg.filter.omega_n_rad_s, cfg.filter.zeta
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    B = np.array([[0.0], [wn * wn]])
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), T, method="zoh")
    num, den = signal.ss2tf(Ad, Bd, Cd, Dd)
    return num[0], num[1], den


def _lfilter_steady(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Filter along axis 0 starting from the steady state of the first sample (so no start-up step)."""
    zi = signal.lfilter_zi(b, a)  # the state of a unit step's steady state (output: the filter's DC gain)
    return signal.lfilter(b, a, x, axis=0, zi=np.multiply.outer(zi, x[0]))[0]


def _actuator(tau_m_s: float, delay_s: float, T: float) -> tuple[np.ndarray, np.ndarray, int]:
    """A(s) = 1/(tau s + 1) for commands held over each sample and delayed by delay_s (exact discretization):
    a_{k+1} = phi a_k + g0 u_{k-m} + g1 u_{k-m-1}, with delay = (m + lam) T. Returns the filter for the
    fractional part and the whole samples m, applied as a shift (a short filter runs faster)."""
    m = int(math.floor(delay_s / T + 1e-12))
    lam = delay_s / T - m
    phi = math.exp(-T / tau_m_s)
    rest = math.exp(-(1 - lam) * T / tau_m_s)
    return np.array([0.0, 1 - rest, rest - phi]), np.array([1.0, -phi]), m


def _apply_actuator(u: np.ndarray, tau_m_s: float, delay_s: float, T: float) -> np.ndarray:
    """A(s) with its delay on the rows of ``u`` (signals along the last axis, zero before the first sample)."""
    b, a, m = _actuator(tau_m_s, delay_s, T)
    x = signal.lfilter(b, a, u, axis=-1)
    if m == 0:
        return x
    shifted = np.zeros_like(x)
    shifted[..., m:] = x[..., :-m]
    return shifted


@njit(cache=True)
def _first_order_blend(du: np.ndarray, phi: float, a: float, b: float, start: int,
                       stop: int) -> np.ndarray:  # pragma: no cover - compiled
    """a w[:, start:stop] + b w[:, start - 1:stop - 1] of w_k = phi w_{k-1} + du_k along the rows of ``du``
    (zero before the first sample), in one pass: w is held in registers, never stored. Why numba: this
    sequential recursion is a large part of the search's time; compiled, and four rows at a time (four
    independent chains hide the latency of each multiply-add), it runs 12x faster than lfilter and 4x faster
    than one row at a time (8 x 30000: 0.12 ms). Per element the operations are those of one row at a time, in
    the same order, so the numbers are too, to the bit."""
    rows = du.shape[0]
    out = np.empty((rows, stop - start))
    i = 0
    while i + 4 <= rows:
        a0 = a1 = a2 = a3 = 0.0
        for k in range(start):
            a0 = phi * a0 + du[i, k]
            a1 = phi * a1 + du[i + 1, k]
            a2 = phi * a2 + du[i + 2, k]
            a3 = phi * a3 + du[i + 3, k]
        for k in range(start, stop):
            p0, p1, p2, p3 = a0, a1, a2, a3
            a0 = phi * a0 + du[i, k]
            a1 = phi * a1 + du[i + 1, k]
            a2 = phi * a2 + du[i + 2, k]
            a3 = phi * a3 + du[i + 3, k]
            out[i, k - start] = a * a0 + b * p0
            out[i + 1, k - start] = a * a1 + b * p1
            out[i + 2, k - start] = a * a2 + b * p2
            out[i + 3, k - start] = a * a3 + b * p3
        i += 4
    for r in range(i, rows):
        acc = 0.0
        for k in range(start):
            acc = phi * acc + du[r, k]
        for k in range(start, stop):
            prev = acc
            acc = phi * acc + du[r, k]
            out[r, k - start] = a * acc + b * prev
    return out


@njit(cache=True)
def _solve_in_place(A: np.ndarray, B: np.ndarray) -> bool:  # pragma: no cover - compiled
    """A X = B by Gaussian elimination with partial pivoting (LAPACK's gesv without blocking), X into B; False
    at an exactly zero pivot (np.linalg.solve's LinAlgError). For the search's 4x4 and 8x8 systems, where
    numpy's call costs 50x the arithmetic."""
    n = A.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            return False
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            for j in range(B.shape[1]):
                B[c, j], B[p, j] = B[p, j], B[c, j]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for j in range(c + 1, n):
                A[r, j] -= f * A[c, j]
            for j in range(B.shape[1]):
                B[r, j] -= f * B[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(B.shape[1]):
            acc = B[c, j]
            for k in range(c + 1, n):
                acc -= A[c, k] * B[k, j]
            B[c, j] = acc / A[c, c]
    return True


@njit(cache=True)
def _residual_sums(gram: np.ndarray, cross: np.ndarray, yy: np.ndarray, M: int,
                   g2_row: int) -> tuple[np.ndarray, bool]:  # pragma: no cover - compiled
    """The residual sums of squares of ``_Problem.coefficients_from`` (the same scaled normal equations), for
    the search; row ``g2_row`` (-1: none) takes all 2M regressors, the others the first M. False: singular."""
    R = gram.shape[0]
    scale = np.empty(R)
    for i in range(R):
        scale[i] = 1 / math.sqrt(gram[i, i] + 1e-300)
    S, C = np.empty((R, R)), np.empty((R, 4))  # columns scaled to unit norm
    for i in range(R):
        for j in range(R):
            S[i, j] = gram[i, j] * (scale[i] * scale[j])
        for o in range(4):
            C[i, o] = cross[i, o] * scale[i]
    rss = np.empty(4)
    beta = C[:M].copy()
    if not _solve_in_place(S[:M, :M].copy(), beta):
        return rss, False
    for o in range(4):
        acc = 0.0
        for i in range(M):
            acc += C[i, o] * beta[i, o]
        rss[o] = yy[o] - acc
    if g2_row >= 0:
        b2 = C[:, g2_row:g2_row + 1].copy()
        if not _solve_in_place(S.copy(), b2):
            return rss, False
        acc = 0.0
        for i in range(R):
            acc += C[i, g2_row] * b2[i, 0]
        rss[g2_row] = yy[g2_row] - acc
    return rss, True


def _split(delay_s: float, T: float) -> tuple[int, float]:
    m = int(math.floor(delay_s / T + 1e-9))
    return m, min(max(delay_s / T - m, 0.0), 1.0)


class _Problem:
    """The fit rows of a log and the drive increments, prepared once for the search over (tau_m, delay).

    ``actuator`` is "model" (commands through A(s) with a command delay) or "rpm" (rotor speeds advanced by the
    telemetry lag); ``select`` marks the log rows to fit (the excitation segments), None for all."""

    def __init__(self, log: FlightLog, cfg: IdentifyConfig, actuator: str, select: np.ndarray | None = None):
        T = log.sample_time_s
        self.T, self.cfg, self.actuator = T, cfg, actuator
        self.M = log.n_motors
        self.names = log.rotor_names if actuator == "rpm" else log.motor_names
        h_y, h_ydot, den = _filter_matrices(cfg, T)
        wn, zeta = cfg.filter.omega_n_rad_s, cfg.filter.zeta
        startup = cfg.startup_s or 5 * max(1 / (zeta * wn), cfg.tau_m_bounds_s[1])
        self.startup_samples = int(math.ceil(startup / T))
        # in rpm mode the regressor looks ahead by the lag: the last samples of a segment have no future
        self.lookahead = int(math.ceil(cfg.delay_max_s / T)) + 2 if actuator == "rpm" else 0
        drive = log.rotor_speeds if actuator == "rpm" else log.commands
        self.segments, ys, ts = [], [], []
        for start, stop in log.segments:
            n_inc = stop - start - 1
            idx = np.arange(self.startup_samples, n_inc - self.lookahead)
            if select is not None:
                idx = idx[select[start + 1 + idx]]  # increment k ends at sample k + 1
            if idx.size < 3:
                continue
            sl = slice(start, stop)
            # eq. (22): increments between consecutive samples of the filtered signals
            outputs = np.column_stack([_lfilter_steady(h_ydot, den, log.rates[sl]),
                                       _lfilter_steady(h_y, den, log.az[sl])])
            # G2's regressor is the increment of the filtered rotor acceleration (the derivative state of H on
            # the rotor speed) times T: the second difference of eq. (22) without its half-sample lag; rows are
            # signals (contiguous along time, where lfilter is fastest)
            filtered = np.hstack([_lfilter_steady(h_y, den, drive[sl]), T * _lfilter_steady(h_ydot, den, drive[sl])])
            du = np.ascontiguousarray(np.diff(filtered, axis=0).T)
            contiguous = idx[-1] - idx[0] + 1 == idx.size
            keep = slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx
            self.segments.append((du, keep))
            ys.append(np.diff(outputs, axis=0)[keep])
            ts.append(log.t[sl][1:][keep])
        usable = sum(len(y) for y in ys) * T
        if not ys or usable < cfg.min_duration_s:
            raise InputError(f"{log.source}: too short: {usable:.3g} s usable after the filter start-up "
                             f"({self.startup_samples * T:.3g} s per segment), need at least "
                             f"{cfg.min_duration_s:g} s (min_duration_s)")
        self.Y = np.vstack(ys)
        self.t = np.concatenate(ts)
        self.source = log.source
        self._check_finite(log, drive)
        self.yy = np.einsum("ij,ij->j", self.Y, self.Y)  # (numpy's sum over axis 0 of n x 4 is 3x slower)
        self._check_excited(log)
        self.evaluations = 0
        self._cache: tuple[float, list[np.ndarray]] | None = None
        self._gram_cache: tuple[float, int, np.ndarray] | None = None  # (tau_m, shift, unscaled Gram)
        # the fit rows as contiguous runs (segment, first, stop, first row of Y): at a whole-sample delay the
        # regressors of a run are a view of the recursion (see normal_equations)
        self._runs, offset = [], 0
        for j, (_, keep) in enumerate(self.segments):
            rows = np.arange(keep.start, keep.stop) if isinstance(keep, slice) else keep
            breaks = np.flatnonzero(np.diff(rows) != 1) + 1
            for first, last in zip(np.concatenate([[0], breaks]), np.concatenate([breaks, [rows.size]])):
                self._runs.append((j, int(rows[first]), int(rows[last - 1]) + 1, offset + int(first)))
            offset += rows.size

    def _check_finite(self, log: FlightLog, drive: np.ndarray) -> None:
        """An absurd value (1e200 in one row) overflows the regression: name its column, time and value."""
        signals = {log.field(n): log.rates[:, k] for k, n in enumerate("pqr")}
        signals[log.field("az")] = log.az
        signals.update({n: drive[:, j] for j, n in enumerate(self.names)})
        with np.errstate(over="ignore", invalid="ignore"):  # the regression squares the signals
            finite = np.isfinite(np.sum(self.Y ** 2)) and all(np.isfinite(np.sum(d ** 2)) for d, _ in self.segments)
        if finite:
            return
        name, x = max(signals.items(), key=lambda kv: np.nanmax(np.abs(kv[1])))
        i = int(np.nanargmax(np.abs(x)))
        raise InputError(f"{log.source}: column '{name}' has {x[i]:.4g} at t = {log.t[i]:.6g} s, so large that the "
                         f"regression overflows; drop or fix that sample")

    def _check_excited(self, log: FlightLog) -> None:
        for i, name in enumerate(("p", "q", "r", "az")):
            if not np.any(self.Y[:, i]):
                raise InputError(f"{log.source}: column '{log.field(name)}' does not change; nothing to identify "
                                 f"from it")
        du = np.hstack([d[:self.M, keep] for d, keep in self.segments]).T
        for j in range(self.M):
            if not np.any(du[:, j]):
                raise InputError(f"{log.source}: column '{self.names[j]}' does not change; the log is not excited")

    def _recursions(self, tau_m_s: float) -> list[np.ndarray]:
        """w = du / (1 - phi z^-1) per segment; every delay at this tau_m is a blend of two shifts of it."""
        if self._cache is None or self._cache[0] != tau_m_s:
            phi = math.exp(-self.T / tau_m_s)
            self._cache = (tau_m_s, [_first_order_blend(du, phi, 1.0, 0.0, 0, du.shape[1]) for du, _ in self.segments])
        return self._cache[1]

    @staticmethod
    def _rows(keep, shift: int) -> slice | np.ndarray:
        return slice(keep.start + shift, keep.stop + shift) if isinstance(keep, slice) else keep + shift

    def regressors_t(self, tau_m_s: float, delay_s: float) -> np.ndarray:
        """(2M, n) on the fit rows: the increments dw of the filtered actuator state (rows 0..M-1) and T times
        those of its derivative (rows M..2M-1, the regressor of G2)."""
        m, lam = _split(delay_s, self.T)
        parts = []
        if self.actuator == "rpm":  # advanced by the lag: x_k = (1 - lam) du_{k+m} + lam du_{k+m+1}
            for du, keep in self.segments:
                x = du[:, self._rows(keep, m)]
                if lam > 0:
                    x = (1 - lam) * x + lam * du[:, self._rows(keep, m + 1)]
                parts.append(x)
        else:  # x_k = (1 - rest) w_{k-m-1} + (rest - phi) w_{k-m-2}, w = du / (1 - phi z^-1); see _actuator
            phi = math.exp(-self.T / tau_m_s)
            rest = math.exp(-(1 - lam) * self.T / tau_m_s)
            for j, (du, keep) in enumerate(self.segments):
                if isinstance(keep, slice):
                    parts.append(_first_order_blend(du, phi, 1 - rest, rest - phi, keep.start - m - 1,
                                                    keep.stop - m - 1))
                else:
                    w = self._recursions(tau_m_s)[j]
                    parts.append((1 - rest) * w[:, keep - m - 1] + (rest - phi) * w[:, keep - m - 2])
        return parts[0] if len(parts) == 1 else np.hstack(parts)

    def regressors(self, tau_m_s: float, delay_s: float) -> tuple[np.ndarray, np.ndarray]:
        """dw and T dw' (the regressors of G1 and G2) on the fit rows, each (n, M)."""
        z = self.regressors_t(tau_m_s, delay_s)
        return z[:self.M].T, z[self.M:].T

    def coefficients_from(self, gram: np.ndarray, cross: np.ndarray, yy: np.ndarray,
                          g2: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Least squares of each output on its regressors from the normal equations (columns scaled to unit
        norm first); returns G1, G2 and the residual sums of squares."""
        M = self.M
        scale = 1 / np.sqrt(np.diag(gram) + 1e-300)
        gram_s, cross_s = gram * np.outer(scale, scale), cross * scale[:, None]
        G1, G2, rss = np.zeros((4, M)), np.zeros((4, M)), np.empty(4)
        beta4 = np.linalg.solve(gram_s[:M, :M], cross_s[:M])
        for i in range(4):
            if g2 and i == YAW:
                beta = np.linalg.solve(gram_s, cross_s[:, i])
            else:
                beta = beta4[:, i]
            rss[i] = yy[i] - cross_s[:len(beta), i] @ beta
            beta = beta * scale[:len(beta)]
            G1[i] = beta[:M]
            if len(beta) > M:
                G2[i] = beta[M:]
        return G1, G2, rss

    def _coefficients(self, Zt: np.ndarray, g2: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # numpy computes Zt @ Zt.T by a symmetric rank-k update (syrk), half the flops of a general product
        return self.coefficients_from(Zt @ Zt.T, Zt @ self.Y, self.yy, g2)

    def normal_equations(self, tau_m_s: float, delay_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Gram matrix (2M, 2M) and cross products with Y (2M, 4) of the regressors at (tau_m, delay).

        At a whole-sample delay (every point of the search's grid) the regressors are one shift of the
        recursion (model: x = (1 - phi) w shifted; rpm: du shifted), so the products are taken on views of it
        and scaled, with no regressor matrix built; elsewhere on ``regressors_t``."""
        m, lam = _split(delay_s, self.T)
        if lam > 1e-12 or len(self._runs) > 64:
            Zt = self.regressors_t(tau_m_s, delay_s)
            return Zt @ Zt.T, Zt @ self.Y
        if self.actuator == "rpm":
            sources, shift, scale = [du for du, _ in self.segments], m, 1.0
        else:  # _actuator at lam = 0: rest = phi, so x_k = (1 - phi) w_{k-m-1}
            sources, shift = self._recursions(tau_m_s), -m - 1
            scale = 1 - math.exp(-self.T / tau_m_s)
        gram, cross = 0.0, 0.0
        slide = self._gram_cache is not None and self._gram_cache[:2] == (tau_m_s, shift + 1)
        for j, first, stop, row in self._runs:
            W = sources[j][:, first + shift:stop + shift]
            cross = cross + W @ self.Y[row:row + stop - first]
            if slide:  # the window one sample earlier than the cached one: one column in, one out
                gained, lost = W[:, 0], sources[j][:, stop + shift]
                gram = gram + np.outer(gained, gained) - np.outer(lost, lost)
            else:
                gram = gram + W @ W.T
        if slide:
            gram = self._gram_cache[2] + gram
        self._gram_cache = (tau_m_s, shift, gram)
        return scale * scale * gram, scale * cross

    def solve(self, tau_m_s: float, delay_s: float, g2: bool | None = None) -> Fit:
        g2 = self.cfg.g2 == "yaw" if g2 is None else g2
        X, dX = self.regressors(tau_m_s, delay_s)
        G1, G2, _ = self._coefficients(np.vstack([X.T, dX.T]), g2)
        predicted = X @ G1.T + dX @ G2.T
        residual = self.Y - predicted
        return Fit(tau_m_s, delay_s, G1, G2, predicted, np.einsum("ij,ij->j", residual, residual))

    def likelihood(self, rss: np.ndarray, yy: np.ndarray) -> float:
        # four numbers: Python's math is 5x faster than numpy's calls on them (the same sum, in the same order)
        return sum(math.log(max(float(r), 1e-300 + 1e-12 * float(y))) for r, y in zip(rss, yy))

    def objective(self, tau_m_s: float, delay_s: float) -> float:
        """Concentrated Gaussian log-likelihood (up to constants): sum over the outputs of log RSS."""
        self.evaluations += 1
        gram, cross = self.normal_equations(tau_m_s, delay_s)
        rss, regular = _residual_sums(gram, cross, self.yy, self.M, YAW if self.cfg.g2 == "yaw" else -1)
        if not regular:  # an exactly singular regression (np.linalg.solve's LinAlgError)
            return math.inf
        return self.likelihood(rss, self.yy)


def _search(objective: Callable[[float, float], float], cfg: IdentifyConfig, T: float, source: str,
            tau_free: bool = True, start: tuple[float, float] | None = None) -> tuple[float, float]:
    """Global grid over (log tau_m, delay), then Nelder-Mead from its best point, inside the bounds. Without
    ``tau_free`` only the delay (or lag) is searched; from a known ``start`` (tau_m, delay) the grid is skipped."""
    lo, hi = (math.log(b) for b in cfg.tau_m_bounds_s)
    delays = np.arange(0.0, cfg.delay_max_s + 1e-12, T) if cfg.delay_max_s > 0 else np.array([0.0])
    taus = np.linspace(lo, hi, TAU_GRID) if tau_free else np.array([lo])
    if start is not None:
        grid = [(math.log(start[0]), min(start[1], cfg.delay_max_s))]
    else:  # tau outermost: one recursion per tau_m (see _Problem)
        grid = [(lt, d) for lt in taus for d in delays]
    values = [objective(math.exp(lt), d) for lt, d in grid]
    best = grid[int(np.argmin(values))]
    if not np.isfinite(min(values)):
        raise InputError(f"{source}: the regression is singular at every actuator time constant tried; "
                         f"the log is not excited")

    def cost(z: np.ndarray) -> float:
        lt, d = z[0], z[1] * T
        if not (lo <= lt <= hi and 0 <= d <= cfg.delay_max_s):
            return math.inf
        return objective(math.exp(lt), d)

    if not tau_free:
        if cfg.delay_max_s == 0:
            return math.exp(lo), 0.0
        k = best[1] / T
        res = optimize.minimize_scalar(lambda d: cost(np.array([lo, d])), bounds=(max(k - 1, 0),
                                       min(k + 1, cfg.delay_max_s / T)), method="bounded", options={"xatol": 1e-3})
        return math.exp(lo), float(res.x) * T
    if cfg.delay_max_s > 0:
        start = np.array([best[0], best[1] / T])
        simplex = np.array([start, start + [0.15, 0.0], start + [0.0, 0.5]])
        simplex[:, 1] = np.clip(simplex[:, 1], 0, cfg.delay_max_s / T)
        res = optimize.minimize(cost, start, method="Nelder-Mead",
                                options={"initial_simplex": simplex, "xatol": 1e-4, "fatol": 1e-7,
                                         "maxfev": 400})
        lt, d = res.x[0], min(max(res.x[1] * T, 0.0), cfg.delay_max_s)
    else:
        res = optimize.minimize_scalar(lambda lt: cost(np.array([lt, 0.0])), bounds=(lo, hi), method="bounded",
                                       options={"xatol": 1e-6})
        lt, d = res.x, 0.0
    return math.exp(lt), d


def _rotor_pieces(log: FlightLog, cfg: IdentifyConfig, select: np.ndarray | None):
    T = log.sample_time_s
    skip = int(math.ceil(5 * cfg.tau_m_bounds_s[1] / T))
    pieces = []
    for a, b in log.segments:
        if b - a <= skip + 2:
            continue
        rows = np.arange(skip, b - a)
        if select is not None:
            rows = rows[select[a + rows]]
        if rows.size > 2:
            pieces.append((log.commands[a:b], log.rotor_speeds[a:b], rows))
    return pieces


def _fit_rotor_model(log: FlightLog, cfg: IdentifyConfig, select: np.ndarray | None,
                     start: tuple[float, float] | None = None) -> tuple[float, float, int]:
    """With measured rotor speeds, tau_m and the command-to-rpm delay come from rpm_j = k_j A(s) u_j + c_j
    (eq. 23), per motor, on the fitted rows."""
    T = log.sample_time_s
    pieces = _rotor_pieces(log, cfg, select)
    if not pieces:
        raise InputError(f"{log.source}: no stretch long enough to fit the rotor model (rpm = k A(s) u + c)")
    evaluations = 0

    def objective(tau: float, delay: float) -> float:
        nonlocal evaluations
        evaluations += 1
        total = np.zeros(log.n_motors)
        for u, w, rows in pieces:
            x = _apply_actuator((u - u[0]).T, tau, delay, T).T[rows]
            y = w[rows]
            xm, ym = x - x.mean(axis=0), y - y.mean(axis=0)
            # the affine fit per motor in closed form: rss = |ym|^2 - (xm.ym)^2 / |xm|^2
            total += np.sum(ym ** 2, axis=0) - np.sum(xm * ym, axis=0) ** 2 / (np.sum(xm ** 2, axis=0) + 1e-300)
        return float(np.sum(np.log(np.maximum(total, 1e-300))))

    tau, delay = _search(objective, cfg, T, log.source, start=start)
    return tau, delay, evaluations


def _covariance(problem: _Problem, fit: Fit, cfg: IdentifyConfig,
                free_delay: bool) -> tuple[np.ndarray, int, list[int]]:
    """Sandwich covariance of (tau_m, [delay], the row coefficients), the score summed over blocks; also the
    number of nonlinear parameters in front and the number of coefficients per output row."""
    g2 = cfg.g2 == "yaw"
    Zt = problem.regressors_t(fit.tau_m_s, fit.delay_s)  # (2M, n): [dw, T dw'], rows contiguous along time
    n = Zt.shape[1]
    residual = (problem.Y - fit.predicted).T
    sigma2 = fit.rss / n
    coef = [np.concatenate([fit.G1[i], fit.G2[i]]) if (g2 and i == YAW) else fit.G1[i] for i in range(4)]

    def sensitivity(step_tau: float, step_delay: float) -> np.ndarray:
        plus = problem.regressors_t(fit.tau_m_s + step_tau, fit.delay_s + step_delay)
        minus = problem.regressors_t(fit.tau_m_s - step_tau, fit.delay_s - step_delay)
        return (plus - minus) / (2 * (step_tau + step_delay))

    nonlinear = []
    if problem.actuator == "model":
        nonlinear.append(sensitivity(1e-4 * fit.tau_m_s, 0.0))
    if free_delay:
        nonlinear.append(sensitivity(0.0, 0.05 * problem.T))
    n_nl = len(nonlinear)
    sizes = [len(c) for c in coef]
    p = n_nl + sum(sizes)
    block = max(1, int(round(cfg.block_s / problem.T)))
    starts = np.arange(0, n, block)
    bread, sums = np.zeros((p, p)), np.zeros((len(starts), p))
    offset = n_nl
    for i in range(4):
        # d y_hat_i / d theta is zero outside the shared nonlinear columns and row i's own coefficients, so each
        # row's Jacobian is built on those columns only ((n_nl + k) x n, not p x n; transposed, so that every
        # product runs along contiguous rows)
        k = sizes[i]
        cols = list(range(n_nl)) + list(range(offset, offset + k))
        jac_t = np.empty((n_nl + k, n))
        for j, dZt in enumerate(nonlinear):
            jac_t[j] = coef[i] @ dZt[:k]
        jac_t[n_nl:] = Zt[:k]
        w = 1 / sigma2[i]
        bread[np.ix_(cols, cols)] += w * (jac_t @ jac_t.T)
        sums[:, cols] += np.add.reduceat(jac_t * (w * residual[i]), starts, axis=1).T
        offset += k
    # small-sample correction of the block-sum estimator (G blocks)
    G = len(starts)
    meat = sums.T @ sums * (G / max(G - 1, 1))
    inv = linalg.pinvh(bread)
    return inv @ meat @ inv, n_nl, sizes
def _condition(Z: np.ndarray) -> float:
    """Condition number of Z with unit-norm columns, from the eigenvalues of its Gram matrix (an SVD of the
    n x M matrix costs 50x more; the square root keeps ratios to 1e6 exact to about 1e-4)."""
    gram = Z.T @ Z
    scale = 1 / (np.sqrt(np.diag(gram)) + 1e-300)
    ev = np.linalg.eigvalsh(gram * np.outer(scale, scale))
    return float(math.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else math.inf


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """MATLAB's ``compare``: 100 (1 - ||y - y_hat|| / ||y - mean(y)||), per column."""
    e, d = y - y_hat, y - y.mean(axis=0)
    return 100 * (1 - np.sqrt(np.einsum("ij,ij->j", e, e)) / np.sqrt(np.einsum("ij,ij->j", d, d)))


def _excitation_warnings(cond: float, fits: np.ndarray, cfg: IdentifyConfig, judged: str) -> list[str]:
    warnings = []
    if cond > cfg.max_condition:
        warnings.append(f"poorly excited log: condition number {cond:.3g} of the regression on {judged} exceeds "
                        f"{cfg.max_condition:g} (max_condition); G12 is uncertain, see its intervals")
    weak = [f"{OUTPUTS[i]} {fits[i]:.0f} %" for i in range(4) if fits[i] < cfg.min_fit_percent]
    if weak:
        warnings.append(f"poorly excited log: on {judged} the motor commands explain little of the measured "
                        f"accelerations ({', '.join(weak)}, below min_fit_percent {cfg.min_fit_percent:g} %), as "
                        f"in hover; the commands then mostly answer sensor noise, which biases a closed-loop fit. "
                        f"Fly steps on roll, pitch, yaw and thrust (configs/scenarios/identification-flight.yaml)")
    return warnings


def _bound_warnings(tau: float, delay: float, cfg: IdentifyConfig, what: str = "delay") -> list[str]:
    """A result on a search bound is a bound, not an estimate (a delay of 0 is a real answer)."""
    warnings = []
    lo, hi = cfg.tau_m_bounds_s
    margin = 1e-3 * (hi - lo)
    if not lo + margin < tau < hi - margin:
        warnings.append(f"tau_m = {tau:.4g} s sits at its search bound [{lo:g}, {hi:g}] s; widen tau_m_bounds_s")
    if cfg.delay_max_s > 0 and delay > (1 - 1e-3) * cfg.delay_max_s:
        warnings.append(f"{what} = {delay:.4g} s sits at delay_max_s = {cfg.delay_max_s:g} s; raise it")
    return warnings


@dataclass(frozen=True)
class _Errors:
    tau_m_s: float          # NaN where tau_m came from the rotor speeds
    delay_s: float | None   # None where the delay (or lag) is not a free parameter
    G12: np.ndarray
    G2: np.ndarray


def _standard_errors(problem: _Problem, fit: Fit, cfg: IdentifyConfig, free_delay: bool) -> _Errors:
    cov, n_nl, sizes = _covariance(problem, fit, cfg, free_delay)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    M = problem.M
    G12_se, G2_se = np.zeros((4, M)), np.zeros((4, M))
    offset = n_nl
    for i, k in enumerate(sizes):
        block = cov[offset:offset + k, offset:offset + k]
        if k == 2 * M:
            # var(G1 + G2) per motor, with their (strong, negative) correlation
            G12_se[i] = np.sqrt(np.maximum([block[j, j] + block[j + M, j + M] + 2 * block[j, j + M]
                                            for j in range(M)], 0.0))
            G2_se[i] = se[offset + M:offset + 2 * M]
        else:
            G12_se[i] = se[offset:offset + M]
        offset += k
    model = problem.actuator == "model"
    return _Errors(tau_m_s=float(se[0]) if model else math.nan,
                   delay_s=float(se[n_nl - 1]) if free_delay else None, G12=G12_se, G2=G2_se)


def _part_sums(problem: _Problem, parts: list[slice], yy: np.ndarray, tau: float, delay: float):
    """Per-part normal equations at (tau, delay): Gram (K, 2M, 2M), cross (K, 2M, 4), and the parts' y'y
    (K, 4), which does not depend on (tau, delay), passed through."""
    Zt = problem.regressors_t(tau, delay)
    grams = np.stack([Zt[:, p] @ Zt[:, p].T for p in parts])
    cross = np.stack([Zt[:, p] @ problem.Y[p] for p in parts])
    problem.evaluations += 1
    return grams, cross, yy


def _jackknife(problem: _Problem, fit: Fit, labels: np.ndarray, K: int, kind: str) -> Spread:
    """Leave-one-part-out jackknife of tau_m and G12. Each leave-out's tau_m is one Newton step on its own
    concentrated likelihood from the full fit (three evaluations in log tau_m shared by all leave-outs; the
    delay stays at the full fit's), then its G12 is re-solved there exactly."""
    if K < 3:
        return Spread(kind=kind, parts=K, tau_m_s=None, G12=None)
    g2 = problem.cfg.g2 == "yaw"
    h = 0.05
    taus = [fit.tau_m_s * math.exp(s * h) for s in (-1, 0, 1)] if problem.actuator == "model" else [fit.tau_m_s]
    # the parts are contiguous runs of the fit rows (labels never decrease), so each is a slice
    edges = np.searchsorted(labels, np.arange(K + 1))
    parts = [slice(edges[k], edges[k + 1]) for k in range(K)]
    yy = np.stack([np.einsum("ij,ij->j", problem.Y[p], problem.Y[p]) for p in parts])
    sums = [_part_sums(problem, parts, yy, t, fit.delay_s) for t in taus]
    lo, hi = (math.log(b) for b in problem.cfg.tau_m_bounds_s)
    tau_k, G12_k = np.empty(K), np.empty((K, 4, problem.M))
    for k in range(K):
        others = np.arange(K) != k
        try:
            if len(taus) == 3:
                f = [problem.likelihood(problem.coefficients_from(g[others].sum(0), c[others].sum(0),
                                                                  y[others].sum(0), g2)[2], y[others].sum(0))
                     for g, c, y in sums]
                curvature = f[0] - 2 * f[1] + f[2]
                step = -h * (f[2] - f[0]) / (2 * curvature) if curvature > 0 else 0.0
                lt = min(max(math.log(fit.tau_m_s) + max(min(step, 3 * h), -3 * h), lo), hi)
                tau_k[k] = math.exp(lt)
                g, c, y = _part_sums(problem, parts, yy, tau_k[k], fit.delay_s)
            else:
                tau_k[k] = fit.tau_m_s
                g, c, y = sums[0]
            G1, G2, _ = problem.coefficients_from(g[others].sum(0), c[others].sum(0), y[others].sum(0), g2)
        except np.linalg.LinAlgError:  # a part that alone excites a motor: leaving it out is singular
            return Spread(kind=kind, parts=K, tau_m_s=math.inf, G12=np.full((4, problem.M), math.inf))
        G12_k[k] = G1 + G2
    factor = (K - 1) / K
    tau_se = math.sqrt(factor * np.sum((tau_k - tau_k.mean()) ** 2)) if problem.actuator == "model" else None
    G12_se = np.sqrt(factor * np.sum((G12_k - G12_k.mean(axis=0)) ** 2, axis=0))
    return Spread(kind=kind, parts=K, tau_m_s=tau_se, G12=G12_se)


def _rotor_jackknife(log: FlightLog, cfg: IdentifyConfig, select: np.ndarray | None, parts_rows: np.ndarray,
                     K: int, tau: float, delay: float) -> float | None:
    """Leave-one-part-out spread of the rotor model's tau_m (each leave-out re-fitted by the local search from
    the full fit)."""
    if K < 3:
        return None
    taus = []
    for k in range(K):
        keep = parts_rows != k if select is None else select & (parts_rows != k)
        taus.append(_fit_rotor_model(log, cfg, keep, start=(tau, delay))[0])
    taus = np.array(taus)
    return float(math.sqrt((K - 1) / K * np.sum((taus - taus.mean()) ** 2)))


def identify(log: FlightLog, cfg: IdentifyConfig, *, use_segments: bool | None = None) -> Identification:
    """Fit tau_m, the command delay (or the rotor-speed lag), G1 and G2 of eqs. (22)-(24) to a log.

    Parameters
    ----------
    log : the checked log.
    cfg : the identification options.
    use_segments : fit only the excitation segments (None: ``cfg.segments``; ``auto`` finds them, and a log
        excited throughout is fitted whole).

    Returns
    -------
    Identification, with statistical and between-parts standard errors.
    """
    mode = cfg.segments if use_segments is None else ("auto" if use_segments else "whole")
    with np.errstate(over="ignore", invalid="ignore"):
        # an absurd command (1e200) is named by the problem's own check below, on the whole log
        sane = bool(np.isfinite(np.sum(log.commands ** 2)))
    found = excitation_segments(log, cfg) if mode == "auto" and sane else None
    select = None if found is None else found.mask
    actuator = "rpm" if log.rotor_speeds is not None and cfg.actuator in ("auto", "rpm") else "model"
    if cfg.actuator == "rpm" and log.rotor_speeds is None:
        raise InputError(f"{log.source}: actuator 'rpm' asked for, but the log has no rotor speeds (format "
                         f"{log.fmt})")
    squared = actuator == "rpm" and cfg.rotor_speed_regressor == "speed_squared"
    # the regression may take the squared speeds; the rotor model (tau_m, delay) is always on the speeds
    problem = _Problem(dataclasses.replace(log, rotor_speeds=log.rotor_speeds ** 2) if squared else log, cfg,
                       actuator, select)
    T = log.sample_time_s
    rotor_evaluations, rpm_lag, command_delay, rotor_se = 0, None, 0.0, None
    labels, K, kind = fit_parts(problem.t, found, T)
    if actuator == "rpm":
        _, lag = _search(problem.objective, cfg, T, problem.source, tau_free=False)
        tau, total_delay, rotor_evaluations = _fit_rotor_model(log, cfg, select)
        rpm_lag, command_delay = lag, max(total_delay - lag, 0.0)
        delay = lag
        part_of_row = np.full(len(log.t), -1)
        part_of_row[np.searchsorted(log.t, problem.t)] = labels
        rotor_se = _rotor_jackknife(log, cfg, select, part_of_row, K, tau, total_delay)
    else:
        tau, delay = _search(problem.objective, cfg, T, problem.source)
        command_delay = delay
    fit = problem.solve(tau, delay)
    X, dX = problem.regressors(tau, delay)
    cond = _condition(X)
    cond_g2 = _condition(np.hstack([X, dX])) if cfg.g2 == "yaw" else None
    if cond > UNEXCITED_CONDITION:
        raise InputError(f"{log.source}: the motor commands are not excited independently (condition number "
                         f"{cond:.3g}); fly steps on roll, pitch, yaw and thrust, e.g. "
                         f"configs/scenarios/identification-flight.yaml")
    fits = fit_percent(problem.Y, fit.predicted)
    judged = (f"the {len(found.ranges)} excitation segment(s) fitted ({len(problem.t) * T:.3g} s)"
              if found is not None and not found.whole else "the whole log")
    warnings = _excitation_warnings(cond, fits, cfg, judged) + list(found.notes if found is not None else ())
    warnings += _bound_warnings(tau, delay, cfg, "rpm lag" if actuator == "rpm" else "delay")
    if cond_g2 is not None and cond_g2 > cfg.max_condition:
        warnings.append(f"the yaw row's regression with G2 has condition number {cond_g2:.3g} (above "
                        f"{cfg.max_condition:g}): G1 and G2 of the yaw row are poorly separated; fly yaw steps")
    if command_delay > 0.2 * tau:
        warnings.append(f"the command delay ({command_delay * 1e3:.3g} ms) is not small against tau_m "
                        f"({tau * 1e3:.3g} ms): design configs take tau_m only (A(s) has no delay), so a design "
                        f"from it is optimistic")
    free_delay = 0.05 * T < delay < cfg.delay_max_s - 0.05 * T
    errors = _standard_errors(problem, fit, cfg, free_delay)
    spread = _jackknife(problem, fit, labels, K, kind)
    blocks = math.ceil(len(problem.t) / max(1, round(cfg.block_s / T)))
    parameters = 2 + 4 * log.n_motors + (log.n_motors if cfg.g2 == "yaw" else 0)
    if blocks < 3 * parameters:
        warnings.append(f"short fit: {blocks} blocks of {cfg.block_s:g} s for {parameters} parameters; the "
                        f"statistical intervals are too narrow below about {3 * parameters} blocks "
                        f"({3 * parameters * cfg.block_s:g} s); the between-parts intervals are wider")
    initial = problem.solve(cfg.tau_m_initial_s, 0.0, g2=False) if actuator == "model" else \
        problem.solve(tau, delay, g2=False)
    other = None
    if actuator == "rpm":
        other, note = _other_way(log, cfg, select, tau,
                                 None if rotor_se is None else rotor_se * _t_factor(K, cfg.interval_level))
        warnings += note
    return Identification(
        fit=fit, tau_m_se_s=errors.tau_m_s, delay_se_s=errors.delay_s, G12_se=errors.G12, G2_se=errors.G2,
        interval_level=cfg.interval_level, fit_percent=fits,
        condition_number=cond, condition_number_g2=cond_g2, initial=initial,
        initial_fit_percent=fit_percent(problem.Y, initial.predicted), measured=problem.Y, t=problem.t,
        sample_time_s=T, actuator=actuator, evaluations=problem.evaluations + rotor_evaluations,
        warnings=tuple(warnings), config=cfg,
        segments_s=tuple(found.ranges_s) if found is not None and not found.whole else
        ((float(problem.t[0]), float(problem.t[-1])),),
        spread=spread, command_delay_s=command_delay, rpm_lag_s=rpm_lag, rotor_tau_m_se_s=rotor_se,
        other_way=other, motor_names=problem.names)


def _other_way(log: FlightLog, cfg: IdentifyConfig, select: np.ndarray | None, tau_rpm: float,
               tau_rpm_se: float | None) -> tuple[OtherWay, list[str]]:
    """The command-mode fit of a log with rotor speeds, and a warning where its tau_m disagrees with the rotor
    model's beyond both intervals."""
    cmd_cfg = cfg.model_copy(update={"actuator": "model"})
    result = identify(dataclasses.replace(log, rotor_speeds=None), cmd_cfg,
                      use_segments=select is not None)
    lo, hi = result.interval(result.fit.tau_m_s, result.tau_m_interval_se_s)
    other = OtherWay(tau_m_s=result.fit.tau_m_s, tau_m_interval_s=(float(lo), float(hi)),
                     delay_s=result.fit.delay_s, G12=result.fit.G12, fit_percent=result.fit_percent)
    z = stats.norm.ppf(0.5 + cfg.interval_level / 2)
    half_rpm = z * tau_rpm_se if tau_rpm_se is not None else 0.0
    if abs(result.fit.tau_m_s - tau_rpm) > (hi - lo) / 2 + half_rpm:
        return other, [f"tau_m disagrees between the rotor-speed fit ({tau_rpm * 1e3:.3g} ms"
                       + (f" +/- {half_rpm * 1e3:.2g}" if tau_rpm_se is not None else "")
                       + f") and the command fit ({result.fit.tau_m_s * 1e3:.3g} ms, interval {lo * 1e3:.3g} to "
                       f"{hi * 1e3:.3g} ms) beyond their intervals: the motor response is not one first-order lag "
                       f"(nonlinear rotor speed, saturation), or the telemetry is filtered"]
    return other, []

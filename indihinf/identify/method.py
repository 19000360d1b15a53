"""Control effectiveness G12 and actuator time constant tau_m from a flight log (paper Sec. V-A, eqs. 22-24).

The model (eq. 22 with the actuator model of eq. 23), at the log's sample time T:

    y_k = G1 dw_k + G2 T dw'_k,    G12 = G1 + G2,
    y   = increments of [p_dot_f, q_dot_f, r_dot_f, az_f],  dw = increments of H(s) A(s) u  (or H(s) rpm),
    dw' = increments of s H(s) A(s) u  (T dw' is eq. (22)'s dw_k - dw_{k-1} without its half-sample lag),

where every signal passes through the same H(s) of eq. (15), p_dot_f is the derivative state of H(s) on the
gyro rates, A(s) = 1/(tau_m s + 1) with a command delay D in [0, delay_max], discretised exactly for commands
held over each sample. G2 (the rotor-inertia yaw reaction, per command increment per sample) acts on the yaw
row only (eq. 9); the paper drops it (``g2: off``), which leaves the yaw row of G12 at about G1.

Method, better than a generic fmincon over 17 variables:

* Variable projection: for fixed (tau_m, D) the model is linear in G1, G2, so they are eliminated by least
  squares and only (tau_m, D) are searched: a grid over the bounds (the global optimum up to the grid), then
  Nelder-Mead from the best grid point. The objective is the concentrated Gaussian likelihood sum_i log RSS_i,
  which does not depend on the outputs' units (the paper's ||y - y_hat|| would weight rad/s^2 against m/s^2).
* The LTI operations commute, so H(s) and the increments are applied to the commands once, and each trial
  (tau_m, D) costs one first-order recursion.
* Each segment's filters start at the steady state of its first sample, and its first ``startup_s`` are left
  out of the fit, so the filter transients do not bias it.
* Standard errors from the sandwich covariance of the whole parameter vector (tau_m, D, G1, G2), with the
  score summed over blocks of ``block_s``, since filtered residuals are strongly autocorrelated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import linalg, optimize, signal, stats

from indihinf.config.identification import IdentifyConfig
from indihinf.errors import InputError
from indihinf.identify.log import FlightLog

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
    """The least-squares fit at one (tau_m, delay); rows of ``G1`` and ``G2`` are ``OUTPUTS``."""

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

    def interval(self, value, se):
        z = stats.norm.ppf(0.5 + self.interval_level / 2)
        return np.asarray(value) - z * np.asarray(se), np.asarray(value) + z * np.asarray(se)


def _filter_matrices(cfg: IdentifyConfig, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H(s) of eq. (15), states (y, y_dot), ZOH-discretised: numerators of y and y_dot, common denominator."""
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
    """A(s) = 1/(tau s + 1) for commands held over each sample and delayed by delay_s (exact discretisation):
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


class _Problem:
    """The fit rows of a log and the command increments, prepared once for the search over (tau_m, delay)."""

    def __init__(self, log: FlightLog, cfg: IdentifyConfig):
        T = log.sample_time_s
        self.T, self.cfg = T, cfg
        h_y, h_ydot, den = _filter_matrices(cfg, T)
        wn, zeta = cfg.filter.omega_n_rad_s, cfg.filter.zeta
        startup = cfg.startup_s or 5 * max(1 / (zeta * wn), cfg.tau_m_bounds_s[1])
        self.startup_samples = int(math.ceil(startup / T))
        self.actuator = "rpm" if log.rotor_speeds is not None else "model"
        drive = log.rotor_speeds if log.rotor_speeds is not None else log.commands
        self.segments, ys, ts = [], [], []
        for start, stop in log.segments:
            if stop - start <= self.startup_samples + 2:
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
            keep = slice(self.startup_samples, None)
            self.segments.append((du, keep))
            ys.append(np.diff(outputs, axis=0)[keep])
            ts.append(log.t[sl][1:][keep])
        if not ys or sum(len(y) for y in ys) * T < cfg.min_duration_s:
            usable = sum(len(y) for y in ys) * T
            raise InputError(f"{log.source}: too short: {usable:.3g} s usable after the filter start-up "
                             f"({self.startup_samples * T:.3g} s per segment), need at least "
                             f"{cfg.min_duration_s:g} s (min_duration_s)")
        self.Y = np.vstack(ys)
        self.t = np.concatenate(ts)
        self.source = log.source
        self._check_finite(log, drive)
        self.yy = np.sum(self.Y ** 2, axis=0)
        self._check_excited(log)
        self.evaluations = 0

    def _check_finite(self, log: FlightLog, drive: np.ndarray) -> None:
        """An absurd value (1e200 in one row) overflows the regression: name its column, time and value."""
        signals = {"p": log.rates[:, 0], "q": log.rates[:, 1], "r": log.rates[:, 2], "az": log.az}
        names = ROTOR_NAMES if self.actuator == "rpm" else COMMAND_NAMES
        signals.update({n: drive[:, j] for j, n in enumerate(names)})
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
                raise InputError(f"{log.source}: column '{name}' does not change; nothing to identify from it")
        du = np.hstack([d[:4, keep] for d, keep in self.segments]).T
        names = ROTOR_NAMES if self.actuator == "rpm" else COMMAND_NAMES
        for j in range(4):
            if not np.any(du[:, j]):
                raise InputError(f"{log.source}: column '{names[j]}' does not change; the log is not excited")

    def regressors_t(self, tau_m_s: float, delay_s: float) -> np.ndarray:
        """(8, n) on the fit rows: the increments dw of the filtered actuator state (rows 0-3) and T times those
        of its derivative (rows 4-7, the regressor of G2)."""
        parts = []
        for du, keep in self.segments:
            if self.actuator == "rpm":
                x = du
            else:
                x = _apply_actuator(du, tau_m_s, delay_s, self.T)
            parts.append(x[:, keep])
        return parts[0] if len(parts) == 1 else np.hstack(parts)

    def regressors(self, tau_m_s: float, delay_s: float) -> tuple[np.ndarray, np.ndarray]:
        """dw and T dw' (the regressors of G1 and G2) on the fit rows, each (n, 4)."""
        z = self.regressors_t(tau_m_s, delay_s)
        return z[:4].T, z[4:].T

    def _coefficients(self, Zt: np.ndarray, g2: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Least squares of each output on its regressors ``Zt`` (8, n), from the normal equations (columns
        scaled to unit norm first); returns G1, G2 and the residual sums of squares."""
        gram, cross = Zt @ Zt.T, Zt @ self.Y
        scale = 1 / np.sqrt(np.diag(gram) + 1e-300)
        gram_s, cross_s = gram * np.outer(scale, scale), cross * scale[:, None]
        G1, G2, rss = np.zeros((4, 4)), np.zeros((4, 4)), np.empty(4)
        for i in range(4):
            k = 8 if (g2 and i == YAW) else 4
            beta = np.linalg.solve(gram_s[:k, :k], cross_s[:k, i])
            rss[i] = self.yy[i] - cross_s[:k, i] @ beta
            beta = beta * scale[:k]
            G1[i] = beta[:4]
            if k == 8:
                G2[i] = beta[4:]
        return G1, G2, rss

    def solve(self, tau_m_s: float, delay_s: float, g2: bool | None = None) -> Fit:
        g2 = self.cfg.g2 == "yaw" if g2 is None else g2
        X, dX = self.regressors(tau_m_s, delay_s)
        G1, G2, _ = self._coefficients(np.vstack([X.T, dX.T]), g2)
        predicted = X @ G1.T + dX @ G2.T
        return Fit(tau_m_s, delay_s, G1, G2, predicted, np.sum((self.Y - predicted) ** 2, axis=0))

    def objective(self, tau_m_s: float, delay_s: float) -> float:
        """Concentrated Gaussian log-likelihood (up to constants): sum over the outputs of log RSS."""
        self.evaluations += 1
        try:
            rss = self._coefficients(self.regressors_t(tau_m_s, delay_s), self.cfg.g2 == "yaw")[2]
        except np.linalg.LinAlgError:
            return math.inf
        return float(np.sum(np.log(np.maximum(rss, 1e-300 + 1e-12 * self.yy))))


COMMAND_NAMES = ("u1", "u2", "u3", "u4")
ROTOR_NAMES = ("rpm1", "rpm2", "rpm3", "rpm4")


def _search(objective: Callable[[float, float], float], cfg: IdentifyConfig, T: float,
            source: str) -> tuple[float, float]:
    """Global grid over (log tau_m, delay), then Nelder-Mead from its best point, inside the bounds."""
    lo, hi = (math.log(b) for b in cfg.tau_m_bounds_s)
    delays = np.arange(0.0, cfg.delay_max_s + 1e-12, T) if cfg.delay_max_s > 0 else np.array([0.0])
    grid = [(lt, d) for lt in np.linspace(lo, hi, TAU_GRID) for d in delays]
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


def _fit_rotor_model(log: FlightLog, cfg: IdentifyConfig) -> tuple[float, float, int]:
    """With measured rotor speeds, tau_m and the delay come from rpm_j = k_j A(s) u_j + c_j (eq. 23)."""
    T = log.sample_time_s
    skip = int(math.ceil(5 * cfg.tau_m_bounds_s[1] / T))
    pieces = [(log.commands[a:b], log.rotor_speeds[a:b]) for a, b in log.segments if b - a > skip + 2]
    evaluations = 0

    def objective(tau: float, delay: float) -> float:
        nonlocal evaluations
        evaluations += 1
        total = np.zeros(4)
        for u, w in pieces:
            x = _apply_actuator((u - u[0]).T, tau, delay, T).T[skip:] + u[0]
            for j in range(4):
                A = np.column_stack([x[:, j], np.ones(len(x))])
                total[j] += np.linalg.lstsq(A, w[skip:, j], rcond=None)[1].sum()
        return float(np.sum(np.log(np.maximum(total, 1e-300))))

    tau, delay = _search(objective, cfg, T, log.source)
    return tau, delay, evaluations


def _covariance(problem: _Problem, fit: Fit, cfg: IdentifyConfig,
                free_delay: bool) -> tuple[np.ndarray, int, list[int]]:
    """Sandwich covariance of (tau_m, [delay], the row coefficients), the score summed over blocks; also the
    number of nonlinear parameters in front and the number of coefficients per output row."""
    g2 = cfg.g2 == "yaw"
    X, dX = problem.regressors(fit.tau_m_s, fit.delay_s)
    Z = np.hstack([X, dX])
    n = Z.shape[0]
    residual = problem.Y - fit.predicted
    sigma2 = fit.rss / n
    coef = [np.concatenate([fit.G1[i], fit.G2[i]]) if (g2 and i == YAW) else fit.G1[i] for i in range(4)]

    def sensitivity(step_tau: float, step_delay: float) -> np.ndarray:
        Xp, dXp = problem.regressors(fit.tau_m_s + step_tau, fit.delay_s + step_delay)
        Xm, dXm = problem.regressors(fit.tau_m_s - step_tau, fit.delay_s - step_delay)
        return (np.hstack([Xp, dXp]) - np.hstack([Xm, dXm])) / (2 * (step_tau + step_delay))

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
        # row's Jacobian is built on those columns only (n x (n_nl + k), not n x p)
        k = sizes[i]
        cols = list(range(n_nl)) + list(range(offset, offset + k))
        jac = np.empty((n, n_nl + k))
        for j, dZ in enumerate(nonlinear):
            jac[:, j] = dZ[:, :k] @ coef[i]
        jac[:, n_nl:] = Z[:, :k]
        w = 1 / sigma2[i]
        bread[np.ix_(cols, cols)] += w * jac.T @ jac
        sums[:, cols] += np.add.reduceat(jac * (w * residual[:, i])[:, None], starts, axis=0)
        offset += k
    # small-sample correction of the block-sum estimator (G blocks)
    G = len(starts)
    meat = sums.T @ sums * (G / max(G - 1, 1))
    inv = linalg.pinvh(bread)
    return inv @ meat @ inv, n_nl, sizes


def _condition(Z: np.ndarray) -> float:
    s = np.linalg.svd(Z / (np.sqrt(np.sum(Z ** 2, axis=0)) + 1e-300), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """MATLAB's ``compare``: 100 (1 - ||y - y_hat|| / ||y - mean(y)||), per column."""
    return 100 * (1 - np.linalg.norm(y - y_hat, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0))


def _excitation_warnings(cond: float, fits: np.ndarray, cfg: IdentifyConfig) -> list[str]:
    warnings = []
    if cond > cfg.max_condition:
        warnings.append(f"poorly excited log: condition number {cond:.3g} of the regression exceeds "
                        f"{cfg.max_condition:g} (max_condition); G12 is uncertain, see its intervals")
    weak = [f"{OUTPUTS[i]} {fits[i]:.0f} %" for i in range(3) if fits[i] < cfg.min_fit_percent]
    if weak:
        warnings.append(f"poorly excited log: the motor commands explain little of the angular accelerations "
                        f"({', '.join(weak)}, below min_fit_percent {cfg.min_fit_percent:g} %), as in hover; the "
                        f"commands then mostly answer sensor noise, which biases a closed-loop fit. Fly steps on "
                        f"roll, pitch, yaw and thrust (configs/scenarios/identification-flight.yaml)")
    return warnings


def _bound_warnings(tau: float, delay: float, cfg: IdentifyConfig) -> list[str]:
    """A result on a search bound is a bound, not an estimate (a delay of 0 is a real answer)."""
    warnings = []
    lo, hi = cfg.tau_m_bounds_s
    margin = 1e-3 * (hi - lo)
    if not lo + margin < tau < hi - margin:
        warnings.append(f"tau_m = {tau:.4g} s sits at its search bound [{lo:g}, {hi:g}] s; widen tau_m_bounds_s")
    if cfg.delay_max_s > 0 and delay > (1 - 1e-3) * cfg.delay_max_s:
        warnings.append(f"delay = {delay:.4g} s sits at delay_max_s = {cfg.delay_max_s:g} s; raise it")
    return warnings


@dataclass(frozen=True)
class _Errors:
    tau_m_s: float          # NaN where tau_m came from the rotor speeds
    delay_s: float | None   # None where the delay is not a free parameter
    G12: np.ndarray
    G2: np.ndarray


def _standard_errors(problem: _Problem, fit: Fit, cfg: IdentifyConfig, free_delay: bool) -> _Errors:
    cov, n_nl, sizes = _covariance(problem, fit, cfg, free_delay)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    G12_se, G2_se = np.zeros((4, 4)), np.zeros((4, 4))
    offset = n_nl
    for i, k in enumerate(sizes):
        block = cov[offset:offset + k, offset:offset + k]
        if k == 8:
            # var(G1 + G2) per motor, with their (strong, negative) correlation
            G12_se[i] = np.sqrt(np.maximum([block[j, j] + block[j + 4, j + 4] + 2 * block[j, j + 4]
                                            for j in range(4)], 0.0))
            G2_se[i] = se[offset + 4:offset + 8]
        else:
            G12_se[i] = se[offset:offset + 4]
        offset += k
    return _Errors(tau_m_s=float(se[0]) if problem.actuator == "model" else math.nan,
                   delay_s=float(se[1]) if free_delay else None, G12=G12_se, G2=G2_se)


def identify(log: FlightLog, cfg: IdentifyConfig) -> Identification:
    """Fit tau_m, the command delay, G1 and G2 of eqs. (22)-(24) to a log, with their uncertainty."""
    problem = _Problem(log, cfg)
    rotor_evaluations = 0
    if problem.actuator == "rpm":
        tau, delay, rotor_evaluations = _fit_rotor_model(log, cfg)
    else:
        tau, delay = _search(problem.objective, cfg, problem.T, problem.source)
    fit = problem.solve(tau, delay)
    X, dX = problem.regressors(tau, delay)
    cond = _condition(X)
    cond_g2 = _condition(np.hstack([X, dX])) if cfg.g2 == "yaw" else None
    if cond > UNEXCITED_CONDITION:
        raise InputError(f"{log.source}: the motor commands are not excited independently (condition number "
                         f"{cond:.3g}); fly steps on roll, pitch, yaw and thrust, e.g. "
                         f"configs/scenarios/identification-flight.yaml")
    fits = fit_percent(problem.Y, fit.predicted)
    warnings = _excitation_warnings(cond, fits, cfg) + _bound_warnings(tau, delay, cfg)
    if cond_g2 is not None and cond_g2 > cfg.max_condition:
        warnings.append(f"the yaw row's regression with G2 has condition number {cond_g2:.3g} (above "
                        f"{cfg.max_condition:g}): G1 and G2 of the yaw row are poorly separated; fly yaw steps")
    if delay > 0.2 * tau:
        warnings.append(f"the command delay ({delay * 1e3:.3g} ms) is not small against tau_m ({tau * 1e3:.3g} ms): "
                        f"design configs take tau_m only (A(s) has no delay), so a design from it is optimistic")
    T = log.sample_time_s
    free_delay = problem.actuator == "model" and 0.05 * T < delay < cfg.delay_max_s - 0.05 * T
    errors = _standard_errors(problem, fit, cfg, free_delay)
    blocks = math.ceil(len(problem.t) / max(1, round(cfg.block_s / T)))
    parameters = 2 + 16 + (4 if cfg.g2 == "yaw" else 0)
    if blocks < 3 * parameters:
        warnings.append(f"short log: {blocks} blocks of {cfg.block_s:g} s for {parameters} parameters; the intervals "
                        f"are too narrow below about {3 * parameters} blocks ({3 * parameters * cfg.block_s:g} s)")
    initial = problem.solve(cfg.tau_m_initial_s, 0.0, g2=False) if problem.actuator == "model" else \
        problem.solve(tau, delay, g2=False)
    return Identification(
        fit=fit, tau_m_se_s=errors.tau_m_s, delay_se_s=errors.delay_s, G12_se=errors.G12, G2_se=errors.G2,
        interval_level=cfg.interval_level, fit_percent=fits,
        condition_number=cond, condition_number_g2=cond_g2, initial=initial,
        initial_fit_percent=fit_percent(problem.Y, initial.predicted), measured=problem.Y, t=problem.t,
        sample_time_s=T, actuator=problem.actuator, evaluations=problem.evaluations + rotor_evaluations,
        warnings=tuple(warnings), config=cfg)

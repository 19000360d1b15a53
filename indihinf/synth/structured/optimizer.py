"""Nonsmooth minimization of the goals: the max of many smooth pieces (each active peak of each goal).

The method, and the papers it follows:

* **Model of the max function**: at each iterate, every active peak frequency of every goal (and each
  block-pole constraint) is a piece phi_k with its gradient g_k (problem.py). The step solves the
  minimax QP of Polak's method of outer approximations with a quasi-Newton metric, as in the
  first-order model of Apkarian & Noll, "Nonsmooth H-infinity synthesis", IEEE TAC 51(1), 2006:

      min_d  max_k (phi_k + g_k' d) + 1/2 d' B d,

  solved in its dual (a QP over the simplex of piece multipliers lambda; d = -H sum lambda_k g_k).
* **Hard and soft goals**: Apkarian, Gahinet & Buhr's progress function ("Multi-model, multi-objective
  tuning of fixed-structure controllers", ECC 2014, the method behind systune): at x with soft maximum
  f and hard violation h+ = max(h, 0), the next point must decrease
      Phi(x+) = max( f(x+) - f - mu h+,  h(x+) - h+ ),
  which drives h <= 0 first and then lowers f while keeping it there.
* **Metric**: BFGS on the gradient of the QP's Lagrangian, as in Lewis & Overton, "Nonsmooth
  optimization via quasi-Newton methods", Math. Program. 141, 2013 (BFGS works on nonsmooth
  functions and is the engine of HIFOO, Burke, Henrion, Lewis & Overton 2006).
* **Stabilization phase** (HIFOO's): an unstable start first minimizes the closed-loop spectral
  abscissa with the same method (pieces: the rightmost eigenvalues, gradients from eigenvectors).
* **Certificate**: at the end, the minimum-norm element of the convex hull of the gradients of all
  active pieces (an element of the Clarke subdifferential of the max at x; 0 at a stationary point)
  and the last model decrease.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from indihinf.synth.structured.problem import Evaluation, TuningProblem


@dataclass(frozen=True)
class OptimizerOptions:
    max_iter: int = 300                # iterations of the H-infinity phase
    stabilize_iter: int = 200          # iterations of the stabilization phase
    tol: float = 1e-7                  # stop when the model decrease is below tol * max(1, f)
    stall_iter: int = 20               # stop when f improved by less than stall_tol (relative) in this many
    stall_tol: float = 1e-6
    penalty: float = 10.0              # mu of the progress function
    active: float = 0.1                # hard pieces within this of their limit take part in the step's model
    max_backtracks: int = 30           # step halvings before the metric is reset (then the run stops)
    certificate_window: float = 1e-3   # pieces within this (relative) of the maximum count as active
    gs_radius: float = 1e-4            # gradient sampling: first radius, relative to |x|
    gs_min_radius: float = 1e-9        # ... below which x counts as stationary
    gs_samples: int = 30               # ... at most this many sampled points per radius
    gs_tol: float = 1e-6               # ... a min-norm subgradient below this (relative) is stationary
    gs_max_steps: int = 10             # ... at most this many gradient-sampling steps per run
    gs_backtracks: int = 12            # ... and this many halvings of each
    # a start that ran out of iterations continues for this many more (tune.py); 0 where the caller's max_iter is
    # each start's whole budget (a config's max_iterations, the CLI's --max-iterations)
    continue_iter: int = 1000
    # screening of the starts (tune.py; 0 turns it off): every start first runs screen_iter iterations, and the
    # random ones whose value is then more than screen_factor times the lowest any start holds are abandoned
    screen_iter: int = 10
    screen_factor: float = 100.0


@dataclass(frozen=True)
class Certificate:
    """Stationarity at the returned point: ``min_norm_subgradient`` is the norm of the smallest convex
    combination of the active pieces' gradients (0 at a Clarke-stationary point of the max), also given
    relative to the largest such gradient; ``model_decrease`` is the decrease the last QP predicted."""

    min_norm_subgradient: float
    relative: float
    model_decrease: float
    active_pieces: int

    def to_dict(self) -> dict:
        return {"min_norm_subgradient": self.min_norm_subgradient, "relative": self.relative,
                "model_decrease": self.model_decrease, "active_pieces": self.active_pieces}


@dataclass(frozen=True, kw_only=True)
class LocalResult:
    """The end of one local run: its point, the evaluation there (None when it did not stabilize), the soft
    maximum and hard violation reached, the work done and why it stopped."""

    x: np.ndarray
    evaluation: Evaluation | None
    stable: bool
    abscissa: float
    soft: float
    hard: float
    iterations: int
    stabilize_iterations: int
    evaluations: int
    status: str
    certificate: Certificate | None
    time_s: float
    history: tuple[float, ...] = ()   # soft max (plus penalty) after each accepted step
    # seconds from the start of the run to each entry of ``history``: when the run first held a point at least
    # as good as a given value (benchmarks compare time to a reference gamma, not only time to stationarity)
    history_time_s: tuple[float, ...] = ()
    paused: PausedRun | None = None   # set when the run stopped at ``pause_after`` (status "paused")

    @property
    def merit(self) -> float:
        """The value the run descends (soft maximum plus the penalty of a hard violation) where it stands."""
        return self.history[-1] if self.history else np.inf


@dataclass(frozen=True, kw_only=True)
class PausedRun:
    """Everything the descent loop of ``minimize`` holds between two iterations: given back as ``resume``, the
    run goes on exactly as if it had never stopped (in this process or another: the evaluation is materialized)."""

    next_iteration: int
    evaluation: Evaluation
    metric: np.ndarray
    first: bool
    failures: int
    gs_steps: int
    radius: float
    decrease: float
    evaluations: int
    stabilize_iterations: int
    history: tuple[float, ...]
    history_time_s: tuple[float, ...]
    elapsed_s: float


def simplex_qp(Q: np.ndarray, c: np.ndarray, max_iter: int = 200) -> np.ndarray:
    """argmin 1/2 l' Q l - c' l over the simplex (l >= 0, sum l = 1), Q positive semidefinite.

    Primal active-set method; K is the number of pieces (tens at most)."""
    K = c.size
    if K == 1:
        return np.ones(1)
    lam = np.zeros(K)
    lam[int(np.argmax(c - 0.5 * np.diag(Q)))] = 1.0
    active = lam > 0
    reg = 1e-12 * max(1.0, float(np.trace(Q)))
    optimal = -1e-12 * max(1.0, float(np.abs(c).max()))
    for _ in range(max_iter):
        S = np.flatnonzero(active)
        m = S.size
        # the KKT system of the equality-constrained QP on S, Q[S, S] + reg I bordered by ones, written in place
        # (the same entries as np.ix_ and np.eye give, in fewer calls: this loop runs once per QP iteration)
        KKT = np.empty((m + 1, m + 1))
        KKT[:m, :m] = Q[S[:, None], S]
        KKT.reshape(-1)[: m * (m + 2): m + 2] += reg
        KKT[:m, m] = 1.0
        KKT[m] = 1.0
        KKT[m, m] = 0.0
        rhs = np.empty(m + 1)
        rhs[:m] = c[S]
        rhs[m] = 1.0
        try:  # regularized: as lstsq's solution, which only differs where singular values fall below 1e-16
            sol = np.linalg.solve(KKT, rhs)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(KKT, rhs, rcond=None)[0]
        target, nu = sol[:m], sol[m]
        if target.min() >= -1e-14:
            lam = np.zeros(K)
            lam[S] = np.maximum(target, 0.0)
            total = lam.sum()
            if total > 0:
                lam /= total
            else:  # degenerate KKT system (lstsq gave ~0): the centroid of S is feasible
                lam[S] = 1.0 / m
            mult = Q @ lam - c + nu
            mult[active] = np.inf
            j = int(np.argmin(mult))
            if mult[j] >= optimal:
                return lam
            active[j] = True
            continue
        # step from the current point towards the target until a multiplier reaches zero
        cur = lam[S]
        direction = target - cur
        neg = direction < 0
        steps = np.where(neg, cur / np.where(neg, -direction, 1.0), np.inf)
        t = float(min(1.0, steps.min()))
        new = cur + t * direction
        lam = np.zeros(K)
        lam[S] = np.maximum(new, 0.0)
        drop = S[new <= 1e-14]
        if drop.size == 0:
            drop = S[[int(np.argmin(new))]]
        active[drop] = False
        if not active.any():
            active[S[int(np.argmax(new))]] = True
        lam /= max(lam.sum(), 1e-300)
    return lam


def min_norm_element(G: np.ndarray) -> np.ndarray:
    """Smallest-norm point of the convex hull of the rows of G."""
    lam = simplex_qp(G @ G.T, np.zeros(G.shape[0]))
    return lam @ G


def _step(values: np.ndarray, grads: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Direction of the minimax QP (values are offsets: their max is 0 at the current point)."""
    HG = grads @ H
    lam = simplex_qp(HG @ grads.T, values)
    d = -lam @ HG
    decrease = -float(np.max(values + grads @ d))
    return d, lam, decrease


def _bfgs_update(H: np.ndarray, s: np.ndarray, y: np.ndarray, first: bool) -> np.ndarray:
    sy = float(s @ y)
    if sy <= 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
        return H
    if first:
        H = (sy / float(y @ y)) * np.eye(s.size)
    rho = 1.0 / sy
    V = np.eye(s.size) - rho * np.outer(s, y)
    return V @ H @ V.T + rho * np.outer(s, s)


def _initial_metric(x: np.ndarray, grads: np.ndarray) -> np.ndarray:
    """A first step of about 10 % of |x| (or 0.1 where x = 0)."""
    gnorm = max(float(np.linalg.norm(grads, axis=1).max()), 1e-12)
    return (0.1 * max(1.0, float(np.linalg.norm(x))) / gnorm) * np.eye(x.size)


def stabilize(problem: TuningProblem, x: np.ndarray, options: OptimizerOptions):
    """Minimize the closed-loop spectral abscissa until the loop is stable (decay included)."""
    vals, grads, target = problem.abscissa_pieces(x)
    H = _initial_metric(x, grads)
    first, evals = True, 1
    alpha = float(vals.max())
    for it in range(options.stabilize_iter):
        if alpha < target:
            return x, True, alpha, it, evals
        d, lam, decrease = _step(vals - alpha, grads, H)
        if decrease <= 0:
            H = _initial_metric(x, grads)
            d, lam, decrease = _step(vals - alpha, grads, H)
        t = 1.0
        for _ in range(40):
            x_new = x + t * d
            vals_new, grads_new, target_new = problem.abscissa_pieces(x_new)
            evals += 1
            if vals_new.size and vals_new.max() <= alpha - 1e-4 * t * decrease:
                break
            t *= 0.5
        else:
            return x, False, alpha, it, evals
        y = _aggregate_abscissa(lam, vals, grads, vals_new, grads_new)
        H = _bfgs_update(H, x_new - x, y, first)
        first = False
        x, vals, grads, alpha, target = x_new, vals_new, grads_new, float(vals_new.max()), target_new
    return x, alpha < target, alpha, options.stabilize_iter, evals


def _aggregate_abscissa(lam, vals, grads, vals_new, grads_new) -> np.ndarray:
    """Change of the Lagrangian gradient; the pieces (eigenvalues) are matched by their rank."""
    k = min(lam.size, grads_new.shape[0])
    old, new = np.argsort(-vals)[:k], np.argsort(-vals_new)[:k]
    return lam[old] @ (grads_new[new] - grads[old]) if k else np.zeros(grads.shape[1])


def _progress_pieces(ev: Evaluation, mu: float, window: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Offsets of the pieces in the model of the progress function, and which pieces take part: all soft
    ones, and the hard ones within ``window`` of their limit (a constraint far from active does not shape
    the step; in the model it would only cap the decrease of f at its distance)."""
    f, h = ev.soft_max, ev.hard_max
    hp = max(h, 0.0)
    offsets = np.where(ev.piece_hard, ev.piece_values - hp, ev.piece_values - f - mu * hp)
    used = ~ev.piece_hard | (ev.piece_values > -window)
    return offsets, used, f, hp


def _progress(ev_new: Evaluation, f: float, hp: float, mu: float) -> float:
    """Phi(x+) = max(f(x+) - f - mu h+, h(x+) - h+) with h+ = max(h, 0), where the hard term only counts
    while x+ violates a hard piece: lower f while feasible, reduce the violation otherwise."""
    if not ev_new.stable or ev_new.rejected:
        return np.inf
    soft_term = ev_new.soft_max - f - mu * hp
    return soft_term if ev_new.hard_max <= 0 else max(soft_term, ev_new.hard_max - hp)


def _lagrangian_gradient(ev: Evaluation, weights: dict) -> np.ndarray:
    g = np.zeros(ev.x.size)
    blocks = np.flatnonzero(ev.piece_goal < 0)
    for key, w in weights.items():
        if key[0] == "goal":
            g += w * ev.goal_grads[key[1]]
        elif key[1] < blocks.size:
            g += w * ev.piece_grads[blocks[key[1]]]
    return g


def _weights(ev: Evaluation, lam: np.ndarray) -> dict:
    out: dict = {}
    blocks = np.flatnonzero(ev.piece_goal < 0)
    for k, lk in enumerate(lam):
        if lk <= 0:
            continue
        if ev.piece_goal[k] >= 0:
            key = ("goal", int(ev.piece_goal[k]))
        else:
            key = ("block", int(np.flatnonzero(blocks == k)[0]))
        out[key] = out.get(key, 0.0) + float(lk)
    return out


def certificate(ev: Evaluation, active: float, decrease: float) -> Certificate:
    f, h = ev.soft_max, ev.hard_max
    level = f if np.any(~ev.piece_hard) else h
    vals = ev.piece_values
    window = active * max(abs(level), 1e-12)
    sel = (~ev.piece_hard & (vals >= f - window)) | (ev.piece_hard & (vals >= -window))
    G = ev.piece_grads[sel]
    if G.shape[0] == 0:
        return Certificate(0.0, 0.0, decrease, 0)
    g = min_norm_element(G)
    ref = max(float(np.linalg.norm(G, axis=1).max()), 1e-300)
    return Certificate(float(np.linalg.norm(g)), float(np.linalg.norm(g) / ref), decrease, int(G.shape[0]))


def _line_search(problem, current, d, decrease, f, hp, mu, warm, options):
    """Backtracking on the progress function. Unstable trials are cheap (no norm is computed), so they
    get a larger halving budget than stable ones that do not decrease enough."""
    x = current.x
    t, n, rejected, unstable = 1.0, 0, 0, 0
    order = np.argsort(-np.where(np.isfinite(current.goal_values), current.goal_values, 0.0), kind="stable")
    while rejected < options.max_backtracks and unstable < 3 * options.max_backtracks:
        # a trial whose soft maximum exceeds this is rejected whatever else it does (Phi >= its soft term)
        threshold = f + mu * hp - 1e-4 * t * decrease
        ev_new = problem.evaluate(x + t * d, warm, reject_above=threshold, goal_order=order)
        n += 1
        if _progress(ev_new, f, hp, mu) <= -1e-4 * t * decrease:
            return ev_new, n
        if ev_new.stable:
            rejected += 1
        else:
            unstable += 1
        t *= 0.5
    return None, n


def _gradient_sampling_step(problem, ev, f, hp, mu, warm, radius, it, options):
    """One step of gradient sampling (Burke, Lewis & Overton 2005, the second phase of HANSO): the
    gradients of the maximal piece at points sampled in a ball of ``radius`` around x, with those of the
    active pieces at x, approximate the Clarke subdifferential; minus its minimum-norm element is a
    descent direction unless x is stationary at this radius, in which case the radius shrinks."""
    rng = np.random.default_rng(it)  # deterministic along a run
    n_used = 0
    x = ev.x
    offsets, used, _, _ = _progress_pieces(ev, mu, options.active)
    while radius >= options.gs_min_radius:
        window = options.certificate_window * max(abs(f), 1e-300)
        grads = [ev.piece_grads[k] for k in np.flatnonzero(used & (offsets >= offsets.max() - window))]
        for _ in range(min(x.size + 1, options.gs_samples)):
            u = rng.normal(size=x.size)
            u *= radius * rng.uniform() ** (1.0 / x.size) / np.linalg.norm(u)
            ev_s = problem.evaluate(x + u, warm)
            n_used += 1
            if ev_s.stable and ev_s.piece_values.size:
                off_s, used_s, _, _ = _progress_pieces(ev_s, mu, options.active)
                k = int(np.argmax(np.where(used_s, off_s, -np.inf)))
                grads.append(ev_s.piece_grads[k])
        g = min_norm_element(np.array(grads))
        gnorm = float(np.linalg.norm(g))
        if gnorm <= options.gs_tol * max(abs(f), 1e-300):
            radius *= 0.1
            continue
        d = -g * (radius / gnorm)
        t = 1.0
        for _ in range(options.gs_backtracks):
            ev_new = problem.evaluate(x + t * d, warm)
            n_used += 1
            if _progress(ev_new, f, hp, mu) <= -1e-4 * t * radius * gnorm:
                return ev_new, n_used, radius
            t *= 0.5
        radius *= 0.1
    return None, n_used, radius


def minimize(problem: TuningProblem, x0: np.ndarray | None, options: OptimizerOptions = OptimizerOptions(), *,
             pause_after: int | None = None, resume: PausedRun | None = None) -> LocalResult:
    """One local run from ``x0``: stabilize if needed, then descend on the progress function.

    Parameters
    ----------
    problem : TuningProblem
        The goals and the structure.
    x0 : numpy.ndarray or None
        The start, in the optimizer's coordinates (None with ``resume``).
    options : OptimizerOptions
        The method's settings.
    pause_after : int, optional
        Stop after this many iterations of the descent, if the run has not ended by then, and return a result
        with status "paused" whose ``paused`` holds the run's state.
    resume : PausedRun, optional
        A paused run's state: go on from it (the iterates are those of a run that never paused).

    Returns
    -------
    LocalResult
        The end point, the evaluation there, the work done and why the run stopped.
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # wild trial points are rejected
        return _minimize(problem, x0, options, pause_after, resume)


def _minimize(problem: TuningProblem, x0: np.ndarray | None, options: OptimizerOptions, pause_after: int | None,
              resume: PausedRun | None) -> LocalResult:
    mu = options.penalty
    if resume is None:
        start = time.perf_counter()
        x = np.array(x0, dtype=float)
        ev = problem.evaluate(x)
        evals, stab_iters = 1, 0
        if not ev.stable:
            x, ok, alpha, stab_iters, n = stabilize(problem, x, options)
            evals += n
            if not ok:
                return _unstabilized(x, alpha, stab_iters, evals, start)
            ev = problem.evaluate(x)
            evals += 1
            if not ev.stable:  # the decay test of evaluate and the eigenvalue phase disagree at the boundary
                return _unstabilized(x, ev.abscissa, stab_iters, evals, start)
        H = _initial_metric(x, ev.piece_grads)
        first, failures, gs_steps = True, 0, 0
        radius = options.gs_radius * max(1.0, float(np.linalg.norm(x)))
        history = [ev.soft_max + mu * max(ev.hard_max, 0)]
        history_time = [time.perf_counter() - start]
        decrease, first_iteration = np.inf, 1
    else:
        start = time.perf_counter() - resume.elapsed_s
        ev = resume.evaluation
        x, H, first, failures, gs_steps = ev.x, resume.metric, resume.first, resume.failures, resume.gs_steps
        radius, decrease, evals, stab_iters = resume.radius, resume.decrease, resume.evaluations, \
            resume.stabilize_iterations
        history, history_time = list(resume.history), list(resume.history_time_s)
        first_iteration = resume.next_iteration
    offsets, used, f, hp = _progress_pieces(ev, mu, options.active)
    status, it = "max_iter", first_iteration - 1
    warm = ev.goal_peaks
    for it in range(first_iteration, options.max_iter + 1):
        if pause_after is not None and it > pause_after:
            ev.materialize()
            state = PausedRun(next_iteration=it, evaluation=ev, metric=H, first=first, failures=failures,
                              gs_steps=gs_steps, radius=radius, decrease=decrease, evaluations=evals,
                              stabilize_iterations=stab_iters, history=tuple(history),
                              history_time_s=tuple(history_time), elapsed_s=time.perf_counter() - start)
            return LocalResult(x=x, evaluation=ev, stable=True, abscissa=ev.abscissa, soft=ev.soft_max,
                               hard=ev.hard_max, iterations=it - 1, stabilize_iterations=stab_iters,
                               evaluations=evals, status="paused", certificate=None, time_s=state.elapsed_s,
                               history=state.history, history_time_s=state.history_time_s, paused=state)
        d, lam_used, decrease = _step(offsets[used], ev.piece_grads[used], H)
        lam = np.zeros(used.size)
        lam[used] = lam_used
        scale = max(abs(f), 1e-300)
        if decrease < options.tol * scale:
            if failures == 0 and not first:
                H, failures = _initial_metric(x, ev.piece_grads), 1
                continue
            status = "stationary"
            break
        accepted, n = _line_search(problem, ev, d, decrease, f, hp, mu, warm, options)
        evals += n
        if accepted is None:
            failures += 1
            if failures == 1:  # the quasi-Newton metric may be stale: start it afresh
                H = _initial_metric(x, ev.piece_grads)
                continue
            # the model keeps failing (a kink it does not resolve): a gradient-sampling step
            if gs_steps >= options.gs_max_steps:
                status = "line search failed"
                break
            gs_steps += 1
            accepted, n, radius = _gradient_sampling_step(problem, ev, f, hp, mu, warm, radius, it, options)
            evals += n
            if accepted is None:
                status = "stationary (gradient sampling)" if radius < options.gs_min_radius else "line search failed"
                break
            H = _initial_metric(accepted.x, accepted.piece_grads)
            first, decrease = True, np.nan  # no model decrease measured by a gradient-sampling step
            x, ev = accepted.x, accepted
            warm = ev.goal_peaks
            offsets, used, f, hp = _progress_pieces(ev, mu, options.active)
            history.append(ev.soft_max + mu * max(ev.hard_max, 0))
            history_time.append(time.perf_counter() - start)
            failures = 0
            continue
        failures = 0
        weights = _weights(ev, lam)
        y = _lagrangian_gradient(accepted, weights) - _lagrangian_gradient(ev, weights)
        H = _bfgs_update(H, accepted.x - x, y, first)
        first = False
        x, ev = accepted.x, accepted
        warm = ev.goal_peaks
        offsets, used, f, hp = _progress_pieces(ev, mu, options.active)
        history.append(ev.soft_max + mu * max(ev.hard_max, 0))
        history_time.append(time.perf_counter() - start)
        if len(history) > options.stall_iter and \
                history[-options.stall_iter - 1] - history[-1] < options.stall_tol * max(abs(history[-1]), 1e-300):
            status = "stalled"
            break
    cert = certificate(ev, options.certificate_window, decrease)
    ev.materialize()
    return LocalResult(x=x, evaluation=ev, stable=True, abscissa=ev.abscissa, soft=ev.soft_max, hard=ev.hard_max,
                       iterations=it, stabilize_iterations=stab_iters, evaluations=evals, status=status,
                       certificate=cert, time_s=time.perf_counter() - start, history=tuple(history),
                       history_time_s=tuple(history_time))


def _unstabilized(x: np.ndarray, abscissa: float, stab_iters: int, evals: int, start: float) -> LocalResult:
    return LocalResult(x=x, evaluation=None, stable=False, abscissa=abscissa, soft=np.inf, hard=np.inf, iterations=0,
                       stabilize_iterations=stab_iters, evaluations=evals, status="not stabilized", certificate=None,
                       time_s=time.perf_counter() - start)

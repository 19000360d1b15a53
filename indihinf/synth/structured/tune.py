"""Multi-start structured H-infinity tuning (what ``systune`` / ``hinfstruct`` do), verified independently.

``tune`` runs the local method of optimizer.py from the user's start and from seeded random starts, on
the available cores, abandons after a few iterations the random starts that stand far above the others
(screening, ``_run_starts``; the user's start always runs to its end), keeps the best point (ties broken by
start index, so the answer does not depend on scheduling), rebuilds the controller from its blocks and
recomputes every goal with the project's independent closed-loop and norm routines (lti.norms). The
recomputed values are the ones reported.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from indihinf.errors import DesignError
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant
from indihinf.lti.controller import Controller
from indihinf.synth.structured.optimizer import Certificate, LocalResult, OptimizerOptions, minimize
from indihinf.synth.structured.problem import Goal, MultiModelProblem, TuningProblem
from indihinf.synth.structured.shifted import load as load_compiled_solves
from indihinf.synth.structured.structure import ControllerStructure

# optimizer's and recomputed goal values may differ by this much (relative) before the result says so
AGREEMENT_RTOL = 1e-4


@dataclass(frozen=True)
class StartSummary:
    index: int
    kind: str                 # "given" or "random"
    stable: bool
    soft: float               # max of the soft goals at the end of this start (optimizer's value)
    hard: float               # max hard violation (<= 0 feasible)
    iterations: int
    stabilize_iterations: int
    evaluations: int
    status: str
    time_s: float
    # the optimizer's value after each accepted step and the seconds from this start's beginning to it (kept in
    # memory for time-to-value comparisons; not written to synth.json)
    history: tuple[float, ...] = ()
    history_time_s: tuple[float, ...] = ()

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("history", "history_time_s")}

    def time_to_reach(self, value: float) -> float | None:
        """Seconds from this start's beginning until it first held a point whose value is <= ``value``
        (None if it never did)."""
        for v, t in zip(self.history, self.history_time_s):
            if v <= value:
                return t
        return None


@dataclass(frozen=True)
class GoalResult:
    """A goal recomputed at the tuned controller: its worst value over the models, where it peaks, and on
    which model (0 is the nominal plant)."""

    value: float
    peak_frequency_rad_s: float
    hard: bool
    active: bool
    channel: str
    model: int = 0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class StructuredResult:
    controller: Controller
    theta: np.ndarray
    blocks: dict
    goals: dict[str, GoalResult]
    gamma: float                # max of the soft goals (recomputed); max of hard goals if there is no soft one
    hard_satisfied: bool
    best_start: int
    starts: tuple[StartSummary, ...]
    certificate: Certificate
    iterations: int
    time_s: float
    seed: int
    workers: int
    notes: tuple[str, ...] = field(default_factory=tuple)

    def summary(self) -> dict:
        return {"method": "nonsmooth minimax (Apkarian-Noll model, BFGS metric, progress function), multi-start",
                "gamma": self.gamma, "hard_satisfied": self.hard_satisfied, "seed": self.seed,
                "starts": len(self.starts), "workers": self.workers, "best_start": self.best_start,
                "iterations": self.iterations, "time_s": self.time_s, "certificate": self.certificate.to_dict(),
                "blocks": self.blocks, "goals": {k: g.to_dict() for k, g in self.goals.items()},
                "per_start": [s.to_dict() for s in self.starts], "notes": list(self.notes)}


_WORKER: dict = {}


def _init_worker(problem: TuningProblem, options: OptimizerOptions) -> None:
    _WORKER["problem"], _WORKER["options"] = problem, options


# A start's work comes in tasks: its first run (paused after the screening iterations), its resumption if it
# survives the screening, and its continuation if its iteration budget ran out while it was still descending.
def _first_run(problem: TuningProblem, x0: np.ndarray, options: OptimizerOptions) -> LocalResult:
    return _guarded(problem, x0, options, pause_after=options.screen_iter if _screens(options) else None)


def _resumed_run(problem: TuningProblem, paused: LocalResult, options: OptimizerOptions) -> LocalResult:
    return _guarded(problem, paused.x, options, resume=paused.paused)


def _continuation_run(problem: TuningProblem, first: LocalResult, options: OptimizerOptions) -> LocalResult:
    return _guarded(problem, first.x, _continuation_options(options))


_TASKS = {"first": _first_run, "resume": _resumed_run, "continuation": _continuation_run}


def _in_worker(kind: str, arg) -> LocalResult:
    return _TASKS[kind](_WORKER["problem"], arg, _WORKER["options"])


class _InProcess:
    """The pool's interface on one core: each task runs when submitted."""

    def __init__(self, problem: TuningProblem, options: OptimizerOptions):
        self.problem, self.options = problem, options

    def submit(self, kind: str, arg) -> Future:
        future: Future = Future()
        future.set_result(_TASKS[kind](self.problem, arg, self.options))
        return future


class _Pool:
    def __init__(self, executor: ProcessPoolExecutor):
        self.executor = executor

    def submit(self, kind: str, arg) -> Future:
        return self.executor.submit(_in_worker, kind, arg)


def _screens(options: OptimizerOptions) -> bool:
    return options.screen_iter >= 1 and np.isfinite(options.screen_factor)


def _needs_continuation(first: LocalResult, options: OptimizerOptions) -> bool:
    return first.status == "max_iter" and first.stable and options.continue_iter >= 1


def _continuation_options(options: OptimizerOptions) -> OptimizerOptions:
    return replace(options, max_iter=options.continue_iter)


def _continued(first: LocalResult, more: LocalResult) -> LocalResult:
    """A start's result from its first run and its continuation (kept if it ends no worse). The continuation
    starts with a fresh quasi-Newton metric: on ill-conditioned problems such as COMPleib AC12 and HE3 the method
    descends slowly for a thousand iterations, as HIFOO gives each of its starts, and a metric rebuilt at the
    end point descends faster than the old one."""
    if _rank(more, 0) > _rank(first, 0):
        return replace(first, iterations=first.iterations + more.iterations,
                       evaluations=first.evaluations + more.evaluations, time_s=first.time_s + more.time_s,
                       status=f"max_iter (continued {more.iterations} without a lower point)")
    return replace(more, iterations=first.iterations + more.iterations,
                   evaluations=first.evaluations + more.evaluations, stabilize_iterations=first.stabilize_iterations,
                   time_s=first.time_s + more.time_s, status=f"{more.status} (continued after {first.iterations})",
                   history=first.history + more.history,
                   history_time_s=first.history_time_s + tuple(first.time_s + t for t in more.history_time_s))


def _abandoned(paused: LocalResult, lowest: float) -> LocalResult:
    ratio = paused.merit / lowest if lowest > 0 else np.inf
    return replace(paused, paused=None, status=f"abandoned after {paused.iterations} iterations ({ratio:.3g} times "
                                               f"the lowest value a start held then, {lowest:.4g})")


def _guarded(problem: TuningProblem, x0: np.ndarray, options: OptimizerOptions, **run) -> LocalResult:
    """One local run; a numerical failure (a singular matrix at a wild point) ends that start, not the run."""
    try:
        return minimize(problem, x0, options, **run)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
        return LocalResult(x=np.asarray(x0), evaluation=None, stable=False, abscissa=np.inf, soft=np.inf, hard=np.inf,
                           iterations=0, stabilize_iterations=0, evaluations=0,
                           status=f"error: {type(exc).__name__}: {exc}", certificate=None, time_s=0.0)


def _run_starts(problem: TuningProblem, points: list[np.ndarray], options: OptimizerOptions,
                n_workers: int, kept: frozenset[int] = frozenset()) -> list[LocalResult]:
    """Every start, on ``n_workers`` processes (in this one for 1), with the same result per start whatever the
    number of workers; only the scheduling differs.

    Screening: each start's first run stops after ``options.screen_iter`` iterations (unless it ended before).
    When every first run is back, a paused start whose value (``LocalResult.merit``) is more than
    ``options.screen_factor`` times the lowest any start then holds is abandoned, unless its index is in ``kept``
    (the given starts: the config's own start is always run to its end); the others resume where they
    stopped, the lowest first (on the attitude ``reduced`` design the starts that begin lowest run longest, with
    many peaks equalized; those a hundred times higher after 10 iterations sit in a poor local minimum, about
    200 times gamma, and took 36 % of the time). A start that runs out of iterations while descending is
    continued (``_continued``). Resumptions and continuations, the longest tasks, are queued before the first
    runs still waiting, and only a worker's worth of tasks is queued ahead."""
    results: list[LocalResult | None] = [None] * len(points)
    paused: dict[int, LocalResult] = {}
    waiting = list(range(len(points)))          # first runs not yet queued
    urgent: list[tuple[str, int, object]] = []  # resumptions and continuations, queued first
    firsts_out = len(points)
    methods = multiprocessing.get_all_start_methods()
    # fork where the platform has it (no re-import of the package per worker; the problem is inherited)
    ctx = multiprocessing.get_context("fork" if "fork" in methods else methods[0])
    if n_workers > 1 and ctx.get_start_method() == "fork" and any(problem.solves_directly(x) for x in points):
        # once here, not once per forked worker; only where a start's loop needs them (about 0.4 s of numba's
        # start-up a design whose loops all have a modal form never pays; a worker that meets a loop without
        # one later loads them itself)
        load_compiled_solves()
    executor = ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker,
                                   initargs=(problem, options)) if n_workers > 1 else None
    pool = _Pool(executor) if executor else _InProcess(problem, options)
    try:
        running: dict[Future, tuple[str, int, LocalResult | None]] = {}
        while waiting or urgent or running:
            while len(running) <= n_workers and (urgent or waiting):
                if urgent:
                    kind, index, arg = urgent.pop(0)
                    running[pool.submit(kind, arg)] = (kind, index, arg)
                else:
                    index = waiting.pop(0)
                    running[pool.submit("first", points[index])] = ("first", index, None)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: running[f][1]):
                kind, index, arg = running.pop(future)
                result = future.result()
                if kind == "continuation":
                    results[index] = _continued(arg, result)
                elif result.paused is not None:
                    paused[index] = result
                elif _needs_continuation(result, options):
                    urgent.append(("continuation", index, result))
                    results[index] = result     # until its continuation is back (its value for the screening)
                else:
                    results[index] = result
                if kind == "first":
                    firsts_out -= 1
                    if firsts_out == 0 and paused:
                        urgent.extend(_screened(paused, results, options, kept))
    finally:
        if executor:
            executor.shutdown()
    return results


def _screened(paused: dict[int, LocalResult], results: list[LocalResult | None], options: OptimizerOptions,
              kept: frozenset[int]) -> list[tuple[str, int, LocalResult]]:
    """Abandon (in ``results``) the paused random starts far above the lowest value any start holds; the
    resumptions of the others (those in ``kept`` always), lowest first."""
    held = [r.merit for r in (*paused.values(), *(r for r in results if r is not None)) if r.stable]
    lowest = min(held, default=np.inf)
    resume = []
    for index, result in sorted(paused.items(), key=lambda item: (item[1].merit, item[0])):
        if index not in kept and result.merit > options.screen_factor * lowest:
            results[index] = _abandoned(result, lowest)
        else:
            resume.append(("resume", index, result))
    paused.clear()
    return resume


def start_points(structure: ControllerStructure, problem: TuningProblem, starts: int, seed: int,
                 initial: list[np.ndarray] | None = None) -> tuple[list[np.ndarray], list[str]]:
    """The given start(s) first, then random ones drawn from ``seed`` (one child seed per start)."""
    given = [structure.initial()] + [np.asarray(t, dtype=float) for t in (initial or [])]
    given = given[:starts]
    points, kinds = [problem.x_from_theta(t) for t in given], ["given"] * len(given)
    children = np.random.SeedSequence(seed).spawn(max(starts - len(given), 0))
    for child in children:
        rng = np.random.default_rng(child)
        theta = np.concatenate([b.random_start(rng) for b in structure.blocks])
        points.append(problem.x_from_theta(theta))
        kinds.append("random")
    return points, kinds


def _rank(r: LocalResult, index: int):
    return (not r.stable, max(r.hard, 0.0) > 1e-6, max(r.hard, 0.0), r.soft, index)


def tune(plant: GeneralizedPlant, structure: ControllerStructure, goals: list[Goal], *, starts: int = 10,
         seed: int = 0, initial: list[np.ndarray] | None = None, min_decay: float = 0.0,
         workers: int | None = None, options: OptimizerOptions = OptimizerOptions(),
         models: Sequence[GeneralizedPlant] = ()) -> StructuredResult:
    """Tune ``structure`` on ``plant`` against ``goals``; see the module docstring.

    Parameters
    ----------
    plant : GeneralizedPlant
        The nominal plant (its signal names resolve the structure and the goals).
    structure : ControllerStructure
        The tunable blocks and their wiring.
    goals : list of Goal
        Soft goals (their maximum is minimized) and hard ones (each kept <= 1).
    starts, seed : int
        The given start(s) and ``starts`` minus those random ones drawn from ``seed``.
    initial : list of numpy.ndarray, optional
        More given starts (block parameters).
    min_decay : float
        Closed-loop poles must have real part <= -min_decay (rad/s).
    workers : int, optional
        Processes for the starts (default: the cores).
    options : OptimizerOptions
        The local method's settings.
    models : sequence of GeneralizedPlant
        More plants with the signals of ``plant`` (multi-model tuning): every goal counts on each of them too, as
        its worst over the models.

    Returns
    -------
    StructuredResult
        The best start's controller, its goals recomputed independently (worst over the models), every start.
    """
    t0 = time.perf_counter()
    if starts < 1:
        raise DesignError("structured synthesis needs at least one start")
    # with hard goals only, their maximum is minimized (and must end <= 1): the optimizer needs an objective
    all_hard = all(g.hard for g in goals)
    tuned_goals = [replace(g, hard=False) for g in goals] if all_hard else goals
    plants = [plant, *models]
    problems = [TuningProblem(structure.augment(p), structure, _goals_of_model(tuned_goals, m), min_decay=min_decay)
                for m, p in enumerate(plants)]
    problem = problems[0] if len(problems) == 1 else MultiModelProblem(problems)
    _check_fixed_modes(problem)
    points, kinds = start_points(structure, problem, starts, seed, initial)
    n_workers = max(1, min(workers or (os.cpu_count() or 1), len(points)))
    given = frozenset(i for i, kind in enumerate(kinds) if kind == "given")
    results = _run_starts(problem, points, options, n_workers, kept=given)
    best_index = min(range(len(results)), key=lambda i: _rank(results[i], i))
    best = results[best_index]
    summaries = tuple(StartSummary(i, k, r.stable, r.soft, r.hard, r.iterations, r.stabilize_iterations,
                                   r.evaluations, r.status, r.time_s, r.history, r.history_time_s)
                      for i, (k, r) in enumerate(zip(kinds, results)))
    if not best.stable:
        closest = min(results, key=lambda r: r.abscissa)
        raise DesignError(
            f"no start of the structured synthesis stabilized the loop ({len(results)} starts, seed {seed}): the "
            f"best closed-loop spectral abscissa reached was {closest.abscissa:+.4g} rad/s"
            + (f" (a decay of {min_decay:g} rad/s was required)" if min_decay else "")
            + "; the structure may be too restrictive for this plant (raise the order, free fixed parameters, "
              "allow block poles with 'poles: any') or more starts are needed")
    controller = structure.controller(best.evaluation.theta, tuple(plant.u))
    goal_results, notes = _verify(plants, controller, goals, best)
    soft = [g.value for g, goal in zip(goal_results.values(), goals) if not goal.hard]
    hard = [g.value for g, goal in zip(goal_results.values(), goals) if goal.hard]
    gamma = max(soft) if soft else max(hard)
    blocks_ok = best.evaluation.block_abscissa <= 1e-6
    hard_ok = all(v <= 1 + 1e-6 for v in hard) and blocks_ok
    if not hard_ok:
        failing = [f"{g.name} = {r.value:.4g}" for g, r in zip(goals, goal_results.values()) if g.hard and r.value > 1]
        if not blocks_ok:
            failing.append(f"a block constraint (pole or parameter bound) by {best.evaluation.block_abscissa:.3g}")
        notes.append("hard goals not met at the best point: " + ", ".join(failing))
    blocks = {b.name: b.describe(th) for b, th in zip(structure.blocks, structure.split(best.evaluation.theta))}
    return StructuredResult(
        controller=controller, theta=best.evaluation.theta, blocks=blocks, goals=goal_results, gamma=gamma,
        hard_satisfied=hard_ok, best_start=best_index, starts=summaries, certificate=best.certificate,
        iterations=sum(s.iterations + s.stabilize_iterations for s in summaries), time_s=time.perf_counter() - t0,
        seed=seed, workers=n_workers, notes=tuple(notes))


def _goals_of_model(goals: list[Goal], model: int) -> list[Goal]:
    return [g for g in goals if model == 0 or not g.nominal_only]


def _verify(plants: list[GeneralizedPlant], K: Controller, goals: list[Goal], best: LocalResult):
    """Every goal recomputed on every model it applies to, from the assembled controller with lti.norms (AB13DD
    + level-set cross-check); a goal's value is its worst over those models."""
    level = best.soft if np.isfinite(best.soft) else 0.0
    claimed = iter(best.evaluation.goal_values)
    found: dict[str, list] = {g.name: [] for g in goals}   # (value, peak frequency, model, optimizer's value)
    for m, plant in enumerate(plants):
        cl = closed_loop_of(plant, K)
        for goal in _goals_of_model(goals, m):
            channel = goal.resolve(plant)
            zi, wi = list(channel.z), list(channel.w)
            norm = hinf_norm(cl.A, cl.B[:, wi], goal.scale * cl.C[zi], goal.scale * cl.D[np.ix_(zi, wi)])
            if not norm.stable:
                where = "" if len(plants) == 1 else f" on model {m}"
                raise DesignError("the tuned controller does not stabilize the plant when re-checked independently "
                                  f"(goal {goal.name}{where}); the optimizer's point is not trustworthy")
            found[goal.name].append((norm.value, norm.peak_frequency, m, float(next(claimed))))
    out, notes = {}, []
    for goal in goals:
        value, peak, m, _ = max(found[goal.name])
        optimizer = max(c for *_, c in found[goal.name])
        if abs(value - optimizer) > AGREEMENT_RTOL * max(value, 1e-12):
            notes.append(f"goal {goal.name}: optimizer value {optimizer:.6g}, recomputed {value:.6g}; the "
                         "recomputed value is reported")
        active = (goal.hard and value >= 1 - 1e-3) or (not goal.hard and value >= level * (1 - 1e-3))
        out[goal.name] = GoalResult(value, peak, goal.hard, bool(active), goal.channel, m)
    return out, notes


def _check_fixed_modes(problem: TuningProblem) -> None:
    """A plant mode no block can see or move stays a closed-loop pole: if it is unstable, no parameter
    value helps; say which one. (Stable fixed modes, e.g. a weight's pole, are exempt from min_decay.)"""
    for lam in problem.fixed_modes:
        if lam.real >= -1e-9 * max(1.0, abs(lam)):
            raise DesignError(f"plant pole {lam.real:+.4g}{lam.imag:+.4g}j is not reachable from the tuned blocks' "
                              "outputs or not seen by their inputs, so it stays in the closed loop and no "
                              "controller of this structure stabilizes it; if it is a weight's pole, move it into "
                              "the left half-plane, else change the structure's wiring")

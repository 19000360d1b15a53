"""Multi-start structured H-infinity tuning (what ``systune`` / ``hinfstruct`` do), verified independently.

``tune`` runs the local method of optimizer.py from the user's start and from seeded random starts, on
the available cores, keeps the best point (ties broken by start index, so the answer does not depend on
scheduling), rebuilds the controller from its blocks and recomputes every goal with the project's
independent closed-loop and norm routines (lti.norms). The recomputed values are the ones reported.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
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

    def to_dict(self) -> dict:
        return dict(self.__dict__)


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


def _run_start(x0: np.ndarray) -> LocalResult:
    return _one_start(_WORKER["problem"], x0, _WORKER["options"])


def _one_start(problem: TuningProblem, x0: np.ndarray, options: OptimizerOptions) -> LocalResult:
    """One start, continued from its end point with a fresh quasi-Newton metric for ``options.continue_iter``
    more iterations if its iteration budget ran out (it was still descending: on ill-conditioned problems such
    as COMPleib AC12 and HE3 the method descends slowly for a thousand iterations, as HIFOO gives each of its
    starts; a metric rebuilt at the end point descends faster than the old one). The continuation is kept if
    it ends no worse. Every start is treated alike, whatever the others do, so the answer does not depend on
    the number of workers."""
    first = _guarded(problem, x0, options)
    if first.status != "max_iter" or not first.stable or options.continue_iter < 1:
        return first
    more = _guarded(problem, first.x, replace(options, max_iter=options.continue_iter))
    if _rank(more, 0) > _rank(first, 0):
        return replace(first, iterations=first.iterations + more.iterations,
                       evaluations=first.evaluations + more.evaluations, time_s=first.time_s + more.time_s,
                       status=f"max_iter (continued {more.iterations} without a lower point)")
    return replace(more, iterations=first.iterations + more.iterations,
                   evaluations=first.evaluations + more.evaluations, stabilize_iterations=first.stabilize_iterations,
                   time_s=first.time_s + more.time_s, status=f"{more.status} (continued after {first.iterations})",
                   history=first.history + more.history)


def _guarded(problem: TuningProblem, x0: np.ndarray, options: OptimizerOptions) -> LocalResult:
    """One local run; a numerical failure (a singular matrix at a wild point) ends that start, not the run."""
    try:
        return minimize(problem, x0, options)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
        return LocalResult(x=np.asarray(x0), evaluation=None, stable=False, abscissa=np.inf, soft=np.inf, hard=np.inf,
                           iterations=0, stabilize_iterations=0, evaluations=0,
                           status=f"error: {type(exc).__name__}: {exc}", certificate=None, time_s=0.0)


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
    if n_workers > 1:
        # fork where the platform has it (no re-import of the package per worker)
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("fork" if "fork" in methods else methods[0])
        with ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(problem, options)) as pool:
            results = list(pool.map(_run_start, points))
    else:
        results = [_one_start(problem, x, options) for x in points]
    best_index = min(range(len(results)), key=lambda i: _rank(results[i], i))
    best = results[best_index]
    summaries = tuple(StartSummary(i, k, r.stable, r.soft, r.hard, r.iterations, r.stabilize_iterations,
                                   r.evaluations, r.status, r.time_s) for i, (k, r) in enumerate(zip(kinds, results)))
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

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
from dataclasses import dataclass, field, replace

import numpy as np

from indihinf.errors import DesignError
from indihinf.lti.norms import closed_loop, hinf_norm
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.controller import Controller
from indihinf.synth.structured.optimizer import Certificate, LocalResult, OptimizerOptions, minimize
from indihinf.synth.structured.problem import Goal, TuningProblem
from indihinf.synth.structured.structure import ControllerStructure

# optimiser's and recomputed goal values may differ by this much (relative) before the result says so
AGREEMENT_RTOL = 1e-4


@dataclass(frozen=True)
class StartSummary:
    index: int
    kind: str                 # "given" or "random"
    stable: bool
    soft: float               # max of the soft goals at the end of this start (optimiser's value)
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
    value: float
    peak_frequency_rad_s: float
    hard: bool
    active: bool
    channel: str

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
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER["problem"], _WORKER["options"] = problem, options


def _run_start(x0: np.ndarray) -> LocalResult:
    return minimize(_WORKER["problem"], x0, _WORKER["options"])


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
         workers: int | None = None, options: OptimizerOptions = OptimizerOptions()) -> StructuredResult:
    """Tune ``structure`` on ``plant`` against ``goals``; see the module docstring."""
    t0 = time.perf_counter()
    if starts < 1:
        raise DesignError("structured synthesis needs at least one start")
    # with hard goals only, their maximum is minimised (and must end <= 1): the optimiser needs an objective
    all_hard = all(g.hard for g in goals)
    tuned_goals = [replace(g, hard=False) for g in goals] if all_hard else goals
    problem = TuningProblem(structure.augment(plant), structure, tuned_goals, min_decay=min_decay)
    _check_fixed_modes(problem, plant, min_decay)
    points, kinds = start_points(structure, problem, starts, seed, initial)
    n_workers = max(1, min(workers or (os.cpu_count() or 1), len(points)))
    if n_workers > 1:
        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(problem, options)) as pool:
            results = list(pool.map(_run_start, points))
    else:
        results = [minimize(problem, x, options) for x in points]
    summaries = tuple(StartSummary(i, k, r.stable, r.soft, r.hard, r.iterations, r.stabilize_iterations,
                                   r.evaluations, r.status, r.time_s) for i, (k, r) in enumerate(zip(kinds, results)))
    best_index = min(range(len(results)), key=lambda i: _rank(results[i], i))
    best = results[best_index]
    if not best.stable:
        worst = min(results, key=lambda r: r.abscissa)
        raise DesignError(
            f"no start of the structured synthesis stabilised the loop ({len(results)} starts, seed {seed}): the "
            f"best closed-loop spectral abscissa reached was {worst.abscissa:+.4g} rad/s"
            + (f" (a decay of {min_decay:g} rad/s was required)" if min_decay else "")
            + "; the structure may be too restrictive for this plant (raise the order, free fixed parameters, "
              "allow block poles with 'poles: any') or more starts are needed")
    controller = structure.controller(best.evaluation.theta, tuple(plant.u))
    goal_results, notes = _verify(plant, controller, goals, best)
    soft = [g.value for g, goal in zip(goal_results.values(), goals) if not goal.hard]
    hard = [g.value for g, goal in zip(goal_results.values(), goals) if goal.hard]
    gamma = max(soft) if soft else max(hard)
    hard_ok = all(v <= 1 + 1e-6 for v in hard) and (all_hard or best.evaluation.hard_max <= 1e-6)
    if not hard_ok:
        failing = [f"{g.name} = {r.value:.4g}" for g, r in zip(goals, goal_results.values()) if g.hard and r.value > 1]
        notes.append("hard goals not met at the best point: " + ", ".join(failing or ["a block pole constraint"]))
    blocks = {b.name: b.describe(th) for b, th in zip(structure.blocks, structure.split(best.evaluation.theta))}
    return StructuredResult(
        controller=controller, theta=best.evaluation.theta, blocks=blocks, goals=goal_results, gamma=gamma,
        hard_satisfied=hard_ok, best_start=best_index, starts=summaries, certificate=best.certificate,
        iterations=sum(s.iterations + s.stabilize_iterations for s in summaries), time_s=time.perf_counter() - t0,
        seed=seed, workers=n_workers, notes=tuple(notes))


def _verify(plant: GeneralizedPlant, K: Controller, goals: list[Goal], best: LocalResult):
    """Every goal recomputed from the assembled controller with lti.norms (AB13DD + level-set cross-check)."""
    cl = closed_loop(*plant.matrices(), K.A, K.B, K.C, K.D)
    out, notes = {}, []
    level = best.soft if np.isfinite(best.soft) else 0.0
    for k, goal in enumerate(goals):
        zi, wi = list(goal.z), list(goal.w)
        norm = hinf_norm(cl.A, cl.B[:, wi], goal.scale * cl.C[zi], goal.scale * cl.D[np.ix_(zi, wi)])
        if not norm.stable:
            raise DesignError("the tuned controller does not stabilise the plant when re-checked independently "
                              f"(goal {goal.name}); the optimiser's point is not trustworthy")
        claimed = best.evaluation.goal_values[k]
        if abs(norm.value - claimed) > AGREEMENT_RTOL * max(norm.value, 1e-12):
            notes.append(f"goal {goal.name}: optimiser value {claimed:.6g}, recomputed {norm.value:.6g}; the "
                         "recomputed value is reported")
        active = (goal.hard and norm.value >= 1 - 1e-3) or (not goal.hard and norm.value >= level * (1 - 1e-3))
        out[goal.name] = GoalResult(norm.value, norm.peak_frequency, goal.hard, bool(active), goal.channel)
    return out, notes


def _check_fixed_modes(problem: TuningProblem, plant: GeneralizedPlant, min_decay: float) -> None:
    """A plant mode no block can see or move (uncontrollable from v or unobservable from the block inputs)
    stays a closed-loop pole: if it is not stable enough, no parameter value helps; say which one."""
    from scipy.linalg import matrix_balance

    aug = problem.plant
    n = aug.A.shape[0]
    if n == 0:
        return
    # PBH on the balanced plant: badly scaled plants (COMPleib PAS: entries 1 to 3e5) look uncontrollable otherwise
    _, (t, _) = matrix_balance(aug.A, permute=False, separate=True)
    A = aug.A * (1 / t)[:, None] * t[None, :]
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    B, C = aug.B2 / t[:, None], aug.C2 * t[None, :]
    B = B * (scale / max(np.linalg.norm(B, 2), 1e-300))
    C = C * (scale / max(np.linalg.norm(C, 2), 1e-300))
    for lam in np.linalg.eigvals(A):
        if lam.real < -min_decay:
            continue
        M = lam * np.eye(n) - A
        ctrb = np.linalg.svd(np.hstack([M, B]), compute_uv=False)[-1]
        obsv = np.linalg.svd(np.vstack([M, C]), compute_uv=False)[-1]
        if min(ctrb, obsv) < 1e-9 * scale:
            what = "not reachable from the tuned blocks' outputs" if ctrb < 1e-9 * scale else \
                "not seen by any tuned block's input"
            need = f"decay of {min_decay:g} rad/s" if min_decay else "stable closed loop"
            raise DesignError(f"plant pole {lam.real:+.4g}{lam.imag:+.4g}j is {what}, so it stays in the closed loop "
                              f"and no controller of this structure gives a {need}; if it is a weight's pole, "
                              "move it, else change the structure's wiring")

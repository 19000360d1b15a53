"""``make bench``, structured synthesis: wall time and gamma of the configs' ``reduced`` designs, and COMPleib.

* attitude ``reduced`` (10 starts on the machine's cores, as the config ships: the random starts screened after
  10 iterations): median wall time of several runs, and on one core; and without the screening, on the machine's
  cores, the runs taking turns with the default ones (the ratio of the two is the screening's gain);
* position ``reduced``: one run;
* COMPleib static output feedback (10 starts, seed 0) against HIFOO 3.5 (index.json: gamma and time on
  this project's machines); geometric mean of the gamma ratios, worst ratio, plants HIFOO stabilized and
  we did not, time per plant beside HIFOO's; the large plants again on one core (the time to HIFOO's gamma) and
  with HIFOO's 3 random starts and the zero controller (``HIFOO_RANDOM_STARTS``), on the machine's cores;
* full order on the regular COMPleib plants (D12, D21 full rank, so the LMI optimum is attained by a
  finite controller) against the LMI synthesis of the design core.

* ``reduced_robust`` of both configs (multi-model over the uncertainty box's vertices): one run each;
* with ``--front``: the front of the position ``reduced_robust`` (8 disk margins on the whole box, 8 box scales),
  each design checked on a 5 x 5 grid of the box (indihinf.synth.structured.front), written to
  front_position.json and front_position.png.

Every gamma is the one ``tune`` recomputes from the returned controller. Writes results/bench/structured.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
import warnings
from pathlib import Path

import numpy as np

from benchmarks.summary import LARGE_PLANT_STATES, SOF_WORST_RATIO
from indihinf.config import load_design_config
from indihinf.synth.inner import loop_model
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import load_plant_file
from indihinf.synth.lmi import lmi_hinf_synthesis
from indihinf.synth.structured import from_config
from indihinf.synth.structured.optimizer import OptimizerOptions
from indihinf.synth.structured.problem import Goal
from indihinf.synth.structured.shifted import load as load_compiled_solves
from indihinf.synth.structured.structure import output_feedback_structure
from indihinf.synth.structured.tune import tune

ROOT = Path(__file__).resolve().parents[1]
COMPLEIB = ROOT / "tests" / "data" / "compleib"
REGULAR_FULL_ORDER = ("AC4", "AC8", "DIS5")
FULL_ORDER_ITERATIONS = 1000
# large plants (LARGE_PLANT_STATES states or more) are also run on one core, for their time to HIFOO's gamma
# gammas below this are "zero" (exact disturbance decoupling, COMPleib AC1: HIFOO 1e-8, us 1e-19); their
# ratio is taken at this floor, or one such plant would dominate the geometric mean
GAMMA_FLOOR = 1e-6
# large plants are also run with HIFOO's default number of random starts (options.nrand; HIFOO_PEER in
# benchmarks/summary.py) besides the zero controller every run here starts from, so that the total time compares
# nearly the same number of starts (ours one more)
HIFOO_RANDOM_STARTS = 3
# a start within this (relative) of its final value has settled: what it does after is certify stationarity
SETTLED_RTOL = 1e-6
# runs of each large plant's designs; the times compared with HIFOO's are their medians (one run's time to within 1 %
# of HIFOO's gamma varied from 0.29 to 0.43 s on REA3, against HIFOO's 0.4 s)
LARGE_PLANT_RUNS = 3


def _config_design(name: str, workers: int | None, screen_iter: int | None = None):
    """The config's ``reduced`` design as ``indihinf synth`` runs it (``screen_iter``: instead of the config's)."""
    path = ROOT / "configs" / name
    cfg = load_design_config(path)
    plant = loop_model(cfg, path).design
    spec = cfg.controllers.structured["reduced"]
    built = from_config(spec, plant, cfg.residualize_above_rad_s)
    structure, goals = built.structure, built.goals
    screen = spec.screen_iterations if screen_iter is None else screen_iter
    t0 = time.perf_counter()
    result = tune(plant, structure, goals, starts=spec.starts, seed=spec.seed, workers=workers,
                  options=OptimizerOptions(max_iter=spec.max_iterations, continue_iter=0, screen_iter=screen,
                                           screen_factor=spec.screen_factor))
    return time.perf_counter() - t0, result


def _robust_design(config: str) -> dict:
    from indihinf.synth.design import tune_structured
    from indihinf.synth.inner import resolve_inner_loop

    path = ROOT / "configs" / config
    cfg = load_design_config(path)
    inner = resolve_inner_loop(cfg, path, None) if cfg.loop == "position" else None
    plant = loop_model(cfg, path).design
    t0 = time.perf_counter()
    result = tune_structured(cfg, "reduced_robust", plant, inner=inner)
    return {"wall_s": time.perf_counter() - t0, "gamma": result.gamma, "hard_satisfied": result.hard_satisfied,
            "goals": {k: {"value": g.value, "model": g.model} for k, g in result.goals.items()}}


FRONT_MARGINS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.76)
FRONT_SCALES = (0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.98, 1.0)


def position_front(out: Path) -> list[dict]:
    """The position reduced_robust's front (module docstring); writes its json and figure into ``out``."""
    from indihinf.synth.inner import resolve_inner_loop
    from indihinf.synth.structured.front import front_figure, robust_front

    path = ROOT / "configs" / "position.yaml"
    cfg = load_design_config(path)
    inner = resolve_inner_loop(cfg, path, None)
    settings = [{"box_scale": 1.0, "disk_margin": {"min": m, "kind": "hard"}} for m in FRONT_MARGINS] + \
        [{"box_scale": s} for s in FRONT_SCALES]
    front = robust_front(cfg, "reduced_robust", settings, inner, 5, path)
    out.mkdir(parents=True, exist_ok=True)
    front_figure(front, out / "front_position.png", "position reduced_robust: margin vs worst-case rejection")
    rows = [p.to_dict() for p in front]
    (out / "front_position.json").write_text(json.dumps(rows, indent=1) + "\n")
    return rows


def structure_params(plant) -> int:
    return output_feedback_structure(plant, plant.nx).n_params


def _goal(plant) -> list[Goal]:
    return [Goal("T_wz", outputs=plant.z, inputs=plant.w)]


def _static_design(plant, starts: int, **run):
    """COMPleib's static output feedback design, ||T_wz||_inf, seed 0 (``run``: tune's workers and options)."""
    return tune(plant, output_feedback_structure(plant, 0), _goal(plant), starts=starts, seed=0, **run)


class NotReproducible(RuntimeError):
    """The same design gave different gammas in two runs (``gammas``, with each run's wall time in ``times``)."""

    def __init__(self, gammas: list[float], times: list[float]):
        super().__init__(f"the same design gave different gammas in {len(gammas)} runs: {gammas}")
        self.gammas, self.times = gammas, times


def _timed_designs(plant, starts: int, runs: int):
    """``runs`` runs of the static design, timed; the last result and every run's wall time. Every run must give the
    same gamma (a run's answer does not depend on scheduling), or the benchmark says so instead of timing it."""
    results, times = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        results.append(_static_design(plant, starts))
        times.append(time.perf_counter() - t0)
    gammas = [r.gamma for r in results]
    if len(set(gammas)) > 1:
        raise NotReproducible(gammas, times)
    return results[-1], times


def time_to_reference(plant, reference_gamma: float, reference_time_s: float | None, starts: int,
                      design_gamma: float, runs: int = LARGE_PLANT_RUNS) -> dict:
    """``one_core_trace``'s figures over ``runs`` runs: each figure is its own median over the runs (so two figures
    may come from different runs; a figure that is None in a run, a value never reached, ranks above every number),
    and each run's time to within 1 % of ``reference_gamma``."""
    traces = [one_core_trace(plant, reference_gamma, reference_time_s, starts, design_gamma) for _ in range(runs)]
    out = {key: median_or_none([t[key] for t in traces]) for key in traces[0]}
    return {**out, "run_count": runs, "to_within_1pct_s_runs": [t["to_within_1pct_s"] for t in traces]}


def median_or_none(values: list[float | None]) -> float | None:
    """The median of ``values`` with None ranked above every number (so it is None when more than half are None, and
    with an even count when half are)."""
    if not values:
        raise ValueError("the median of no values")
    ranked = sorted((np.inf if v is None else float(v)) for v in values)
    middle = len(ranked) // 2
    value = ranked[middle] if len(ranked) % 2 else 0.5 * (ranked[middle - 1] + ranked[middle])
    return None if not np.isfinite(value) else value


def one_core_trace(plant, reference_gamma: float, reference_time_s: float | None, starts: int,
                   design_gamma: float) -> dict:
    """The starts run one after another on one core (as HIFOO runs; no screening), and from their traces: when the
    run first held a controller within 1 % of ``reference_gamma`` (``SOF_WORST_RATIO``) and at or below it, and the best
    value it held at ``reference_time_s``. The time before the first start and after the last (problem set-up,
    verification) is counted as set-up, before the first start: the figures are upper bounds of the time to each
    value. The compiled solves are loaded first (numba's start-up, about 0.2 to 0.4 s once per process, which a
    design pays wherever it meets a loop with no modal form): a process start-up cost like the package's imports,
    which are not counted either. And ``start_bounds`` of the starts, against ``design_gamma``."""
    load_compiled_solves()
    # unscreened, so that each start runs whole before the next (the traces then give times on one clock)
    r = _static_design(plant, starts, workers=1, options=OptimizerOptions(screen_iter=0))
    setup_s = max(r.time_s - sum(s.time_s for s in r.starts), 0.0)
    offsets = np.concatenate([[setup_s], setup_s + np.cumsum([s.time_s for s in r.starts])])

    def first_time(value: float) -> float | None:
        # starts run in order, so the first start that reaches the value reaches it first
        for offset, start in zip(offsets, r.starts):
            t = start.time_to_reach(value)
            if t is not None:
                return float(offset + t)
        return None

    best_at = None
    if reference_time_s:
        held = [v for offset, start in zip(offsets, r.starts)
                for v, t in zip(start.history, start.history_time_s) if offset + t <= reference_time_s]
        best_at = min(held) if held else None
    return {"one_core_s": r.time_s, "gamma": r.gamma, "setup_s": setup_s,
            "to_within_1pct_s": first_time(reference_gamma * SOF_WORST_RATIO),
            "to_reference_s": first_time(reference_gamma),
            "value_at_reference_time": best_at, **start_bounds(r.starts, design_gamma)}


def start_bounds(starts, design_gamma: float) -> dict:
    """Two measured figures of what a schedule or a stopping rule could save with these starts and this method.

    ``own_within_1pct_s``: the soonest any one start, timed from its own beginning on one core, first holds a value
    within 1 % of ``design_gamma`` (None if none does). A start runs on one core, so a run of these starts that ends
    within 1 % of that gamma takes at least about this long in wall time, whatever the number of cores, the order of
    the starts or the stopping rule.
    ``settled_share``: the part of the starts' time spent after each first held a value within ``SETTLED_RTOL``
    (relative) of where it ends, certifying stationarity rather than descending: what a stop that kept each start's
    value to that tolerance would save (a looser stop saves more), as a share of the starts' summed time."""
    traced = [s for s in starts if s.history and np.isfinite(s.history[-1])]
    within = design_gamma + (SOF_WORST_RATIO - 1) * abs(design_gamma)
    own = [t for t in (s.time_to_reach(within) for s in traced) if t is not None]
    settled = sum(s.time_s - s.time_to_reach(s.history[-1] + SETTLED_RTOL * abs(s.history[-1])) for s in traced)
    work = sum(s.time_s for s in starts)
    return {"own_within_1pct_s": min(own) if own else None, "settled_share": settled / work if work > 0 else 0.0}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--compleib", nargs="*", help="COMPleib plants (default: all in index.json)")
    parser.add_argument("--starts", type=int, default=10)
    parser.add_argument("--front", action="store_true", help="also compute the position reduced_robust front")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    report = {"machine": {"python": platform.python_version(), "processor": platform.machine(),
                          "cores": os.cpu_count()}, "repeats": args.repeats}

    _config_design("attitude.yaml", None)   # untimed: the first design of a process loads what it needs once
    runs, unscreened = [], []
    for _ in range(args.repeats):   # taking turns, so that the two medians see the same machine
        runs.append(_config_design("attitude.yaml", None))
        unscreened.append(_config_design("attitude.yaml", None, screen_iter=0))
    serial = [_config_design("attitude.yaml", 1) for _ in range(max(1, args.repeats // 2))]
    best = runs[0][1]
    spec = load_design_config(ROOT / "configs" / "attitude.yaml").controllers.structured["reduced"]
    report["attitude_reduced"] = {
        "starts": len(best.starts), "workers": best.workers,
        "wall_s_median": statistics.median(t for t, _ in runs), "wall_s_runs": [t for t, _ in runs],
        "wall_s_one_core_median": statistics.median(t for t, _ in serial),
        "gamma": best.gamma, "goals": {k: g.value for k, g in best.goals.items()},
        "blocks": best.blocks, "iterations": best.iterations,
        "screening": {"screen_iter": spec.screen_iterations, "screen_factor": spec.screen_factor,
                      "abandoned_starts": [s.index for s in best.starts if s.status.startswith("abandoned")]},
        "unscreened": {"wall_s_median": statistics.median(t for t, _ in unscreened),
                       "wall_s_runs": [t for t, _ in unscreened], "gamma": unscreened[0][1].gamma,
                       "same_answer": bool(np.array_equal(unscreened[0][1].theta, best.theta))},
        "certificate": best.certificate.to_dict(),
        "reference": "restarted Nelder-Mead 1.1069; 20-start Nelder-Mead 1.1445 in 460 s (docs/conventions.md)",
    }
    print(f"attitude reduced: gamma {best.gamma:.6g}, {len(best.starts)} starts, median "
          f"{report['attitude_reduced']['wall_s_median']:.2f} s on {best.workers} cores, "
          f"{report['attitude_reduced']['wall_s_one_core_median']:.2f} s on one")
    t_pos, pos = _config_design("position.yaml", None)
    report["position_reduced"] = {"wall_s": t_pos, "gamma": pos.gamma,
                                  "goals": {k: g.value for k, g in pos.goals.items()}, "blocks": pos.blocks}
    print(f"position reduced: gamma {pos.gamma:.6g} in {t_pos:.2f} s")
    for config in ("attitude.yaml", "position.yaml"):
        entry = report[f"{config.split('.')[0]}_reduced_robust"] = _robust_design(config)
        print(f"{config} reduced_robust: gamma {entry['gamma']:.6g} in {entry['wall_s']:.2f} s")
    if args.front:
        report["position_front"] = position_front(args.out)

    index = json.loads((COMPLEIB / "index.json").read_text())["plants"]
    sof, ratios = {}, []
    for name in args.compleib or index:
        plant = load_plant_file(COMPLEIB / f"{name}.npz")
        ref = index[name]
        entry = {"hifoo_gamma": ref.get("hifoo_static_gamma"), "hifoo_time_s": ref.get("hifoo_time_s")}
        large, started = plant.nx >= LARGE_PLANT_STATES, time.perf_counter()
        try:
            # a large plant's total time is judged against HIFOO's: the median of a few runs, each checked to give
            # the same gamma (the starts' results do not depend on scheduling)
            r, times = _timed_designs(plant, args.starts, LARGE_PLANT_RUNS if large else 1)
            entry.update(gamma=r.gamma, stabilizing=True,
                         abandoned_starts=sum(s.status.startswith("abandoned") for s in r.starts))
        except NotReproducible as exc:  # reported with what each run gave
            times = exc.times
            entry.update(gamma=None, stabilizing=True, gamma_runs=exc.gammas, error=str(exc))
        except Exception as exc:  # a benchmark reports failures, it does not stop on them
            times = [time.perf_counter() - started]   # the time to the failure counts in the total
            entry.update(gamma=None, stabilizing=False, error=str(exc))
        entry["time_s"] = statistics.median(times)
        if large:
            entry["time_s_runs"] = times
        if entry["gamma"] is not None and entry["hifoo_gamma"]:
            entry["ratio"] = max(entry["gamma"], GAMMA_FLOOR) / max(entry["hifoo_gamma"], GAMMA_FLOOR)
            ratios.append(entry["ratio"])
        if entry["hifoo_time_s"]:
            entry["time_ratio"] = entry["time_s"] / entry["hifoo_time_s"]
        entry["states"] = plant.nx
        sof[name] = entry
        print(f"SOF {name:6s} gamma {entry['gamma']} HIFOO {entry['hifoo_gamma']} ratio {entry.get('ratio')} "
              f"time {entry['time_s']:.2f} s {entry.get('time_s_runs', '')} (HIFOO {entry['hifoo_time_s']} s)")
        if large and entry["gamma"] is not None and entry["hifoo_gamma"]:
            try:
                reach = entry["one_core"] = time_to_reference(plant, entry["hifoo_gamma"], entry["hifoo_time_s"],
                                                              args.starts, entry["gamma"])
                print(f"    one core, medians of {reach['run_count']} runs (to within 1 % of HIFOO's gamma: "
                      f"{reach['to_within_1pct_s_runs']} s): {reach['one_core_s']:.2f} s in all; within 1 % after "
                      f"{reach['to_within_1pct_s']} s, at or below it after {reach['to_reference_s']} s; at HIFOO's "
                      f"time: {reach['value_at_reference_time']}; the quickest start within 1 % of the design's gamma "
                      f"after {reach['own_within_1pct_s']} s; {100 * reach['settled_share']:.0f} % of the time settled")
            except Exception as exc:  # reported, as the main run's failures are
                entry["one_core"] = {"error": str(exc)}
            starts = 1 + HIFOO_RANDOM_STARTS
            try:
                few, few_times = _timed_designs(plant, starts, LARGE_PLANT_RUNS)
                entry["hifoo_start_count"] = {
                    "starts": starts, "time_s": statistics.median(few_times), "time_s_runs": few_times,
                    "gamma": few.gamma, "ratio": max(few.gamma, GAMMA_FLOOR) / max(entry["hifoo_gamma"], GAMMA_FLOOR)}
                print(f"    {starts} starts: gamma {few.gamma} in {few_times} s")
            except Exception as exc:  # reported, as the main run's failures are
                entry["hifoo_start_count"] = {"starts": starts, "error": str(exc)}
    missed = [n for n, e in sof.items() if e["hifoo_gamma"] is not None and not e["stabilizing"]]
    time_ratios = [e["time_ratio"] for e in sof.values() if "time_ratio" in e]
    report["compleib_static"] = {
        "starts": args.starts, "seed": 0, "gamma_floor": GAMMA_FLOOR, "plants": sof,
        "geomean_ratio": float(np.exp(np.mean(np.log(ratios)))) if ratios else None,
        "worst_ratio": max(ratios) if ratios else None,
        "worse_than_1.05": [n for n, e in sof.items() if e.get("ratio", 0) > 1.05],
        "hifoo_stabilized_we_did_not": missed,
        "median_time_ratio_over_hifoo": statistics.median(time_ratios) if time_ratios else None,
        "total_time_s": sum(e["time_s"] for e in sof.values()),
        "hifoo_total_time_s": sum(e["hifoo_time_s"] or 0 for e in sof.values()),
    }
    print(f"SOF geomean ratio {report['compleib_static']['geomean_ratio']}, worst "
          f"{report['compleib_static']['worst_ratio']}, missed {missed}")

    full = {}
    for name in REGULAR_FULL_ORDER:
        plant = load_plant_file(COMPLEIB / f"{name}.npz")
        t0 = time.perf_counter()
        lmi = lmi_hinf_synthesis(plant)
        t_lmi = time.perf_counter() - t0
        g_lmi = hinf_norm(*closed_loop_of(plant, lmi.controller)).value
        t0 = time.perf_counter()
        # full order has many parameters (26 for DIS5, 80 for AC8): BFGS needs more iterations to build its metric
        r = tune(plant, output_feedback_structure(plant, plant.nx), _goal(plant), starts=6, seed=0,
                 options=OptimizerOptions(max_iter=FULL_ORDER_ITERATIONS, continue_iter=0))
        full[name] = {"nx": plant.nx, "params": structure_params(plant), "max_iter": FULL_ORDER_ITERATIONS,
                      "gamma_structured": r.gamma, "time_s": time.perf_counter() - t0,
                      "gamma_lmi": g_lmi, "lmi_s": t_lmi, "ratio": r.gamma / g_lmi}
        print(f"full order {name}: structured {r.gamma:.6g} vs LMI {g_lmi:.6g} (ratio {r.gamma / g_lmi:.4f})")
    report["compleib_full_order_regular"] = full
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "structured.json").write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out / 'structured.json'}")


if __name__ == "__main__":
    main()

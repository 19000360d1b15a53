"""``make bench``: synthesis time and gamma, LMI (ours) against the Riccati peer (python-control hinfsyn).

Per shipped config: the whole ``synth`` pipeline, the LMI synthesis alone, and hinfsyn on the same plant
with a fictitious 1e-4 noise on the noise-free rate (hinfsyn refuses the singular problem otherwise).
The paper's attitude plant (tests/data/paper_attitude_plant.npz, noise-free rate: singular) the same way: its
Riccati optimum with the 1e-4 noise, 1.4155, bounds the noise-free infimum from above.
Per COMPleib plant: the LMI synthesis, and hinfsyn where the plant is regular (D12 full column rank, D21
full row rank; on singular plants SB10AD may never return).  Every gamma is recomputed from the returned
controller.  Medians of several runs (the machines are noisy). Writes results/bench/synth.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import warnings
from pathlib import Path

import control as ct
import numpy as np

from indihinf.config import load_design_config
from indihinf.errors import DesignError
from indihinf.synth.inner import loop_model
from indihinf.lti.loops import full_order_plant
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant, load_plant_file
from indihinf.synth.design import synthesize_config
from indihinf.synth.lmi import lmi_hinf_synthesis

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ["attitude.yaml", "position.yaml", "experimental/attitude.yaml", "experimental/position.yaml"]
COMPLEIB_INDEX = ROOT / "tests" / "data" / "compleib" / "index.json"
PAPER_ATTITUDE_PLANT = ROOT / "tests" / "data" / "paper_attitude_plant.npz"
SLOW_PLANTS = {"REA3", "NN11"}
BOUND_SWEEP = (1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10)  # > 30 s per LMI synthesis: timed once


def _median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _riccati(plant: GeneralizedPlant, rate_noise: float = 0.0):
    """hinfsyn on the plant; ``rate_noise`` adds a fictitious noise on every noise-free measurement."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
    if rate_noise:
        free = np.where(np.abs(D21).sum(axis=1) == 0)[0]
        extra = np.zeros((plant.ny, free.size))
        extra[free, np.arange(free.size)] = rate_noise
        B1, D11, D21 = np.hstack([B1, np.zeros((plant.nx, free.size))]), np.hstack(
            [D11, np.zeros((plant.nz, free.size))]), np.hstack([D21, extra])
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]]))
    K, *_ = ct.hinfsyn(P, plant.ny, plant.nu)
    return hinf_norm(*closed_loop_of(plant, K)).value


def _lmi(plant: GeneralizedPlant) -> float:
    return hinf_norm(*closed_loop_of(plant, lmi_hinf_synthesis(plant).controller)).value


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--compleib", nargs="*", help="COMPleib plants to time (default: all)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    report = {"machine": {"python": platform.python_version(), "processor": platform.machine()},
              "repeats": args.repeats, "configs": {}, "compleib": {}}
    for name in CONFIGS:
        path = ROOT / "configs" / name
        cfg = load_design_config(path)
        t_pipeline, result = _median_time(lambda: synthesize_config(cfg, path), max(1, args.repeats // 2))
        # the plant the full-order controller is synthesized on (with KS_corner_rad_s where configured)
        plant = full_order_plant(cfg, loop_model(cfg, path))
        try:
            t_lmi, g_lmi = _median_time(lambda: _lmi(plant), args.repeats)
        except DesignError as exc:  # reported, not fatal: the benchmark shows where the LMI route fails
            t_lmi, g_lmi = None, None
            lmi_failure = f"DesignError: {exc}"
        else:
            lmi_failure = None
        t_ric, g_ric = _median_time(lambda: _riccati(plant, rate_noise=1e-4), args.repeats)
        # the configs carry Wn_rate (a noise on the rate): regular, solved by hinfsyn as they are
        regular = bool(np.all(np.abs(plant.D21).sum(axis=1) > 0))
        report["configs"][name] = {
            "pipeline_s": t_pipeline, "full_solver": cfg.controllers.full.solver, "lmi_s": t_lmi,
            "gamma_lmi_recomputed": g_lmi, "lmi_failure": lmi_failure,
            "riccati_s": t_ric, "gamma_riccati": g_ric,
            "riccati_plant": "as configured (regular)" if regular else "with 1e-4 noise on the noise-free rate",
            "gamma_ratio_lmi_over_riccati": g_lmi / g_ric if g_lmi else None,
            "time_ratio_lmi_over_riccati": t_lmi / t_ric if t_lmi else None,
            "full_in_pipeline": {"gamma": result.controllers["full"].analysis.gamma_stacked,
                                 "discrete_stable": result.controllers["full"].discrete_check.stable}
            if "full" in result.controllers else None,
            "pd_goals": {k: g.value for k, g in result.controllers["pd"].analysis.goals.items()},
        }
        lmi_text = f"LMI {t_lmi:6.2f} s gamma {g_lmi:.5g}" if g_lmi else "LMI failed"
        print(f"{name:28s} pipeline {t_pipeline:6.2f} s | {lmi_text} | "
              f"Riccati {t_ric:6.3f} s gamma {g_ric:.5g} ({'as is' if regular else '1e-4 rate noise'})")
    plant = load_plant_file(PAPER_ATTITUDE_PLANT)
    t_lmi, g_lmi = _median_time(lambda: _lmi(plant), args.repeats)
    t_ric, g_ric = _median_time(lambda: _riccati(plant, rate_noise=1e-4), args.repeats)
    report["paper_attitude_plant"] = {
        "lmi_s": t_lmi, "gamma_lmi_recomputed": g_lmi, "riccati_s": t_ric, "gamma_riccati_1e-4_rate_noise": g_ric,
        "gamma_ratio_lmi_over_riccati": g_lmi / g_ric, "time_ratio_lmi_over_riccati": t_lmi / t_ric}
    print(f"{'paper attitude plant':28s} LMI {t_lmi:6.2f} s gamma {g_lmi:.5g} ({100 * (g_lmi / g_ric - 1):+.2f} %) | "
          f"Riccati {t_ric:6.3f} s gamma {g_ric:.5g} (1e-4 rate noise)")
    # the bounded-variable formulation alone (no projection stage): gamma at each single bound on the variables
    sweep = {}
    for rho in BOUND_SWEEP:
        try:
            one = lmi_hinf_synthesis(plant, rhos=(rho,), backoffs=(), rebalance_steps=0, projection=False)
        except DesignError as exc:
            sweep[f"{rho:g}"] = f"DesignError: {exc}"[:200]
        else:
            sweep[f"{rho:g}"] = {"gamma_lmi": one.gamma_lmi, "gamma": one.gamma, "above_riccati": one.gamma / g_ric - 1}
    report["paper_attitude_plant"]["gamma_by_variable_bound"] = sweep
    print("  gamma by bound on the LMI variables: " + ", ".join(
        f"{k}: {v['gamma']:.5g}" if isinstance(v, dict) else f"{k}: failed" for k, v in sweep.items()))
    index = json.loads(COMPLEIB_INDEX.read_text())["plants"]
    for name in args.compleib or index:
        plant = load_plant_file(COMPLEIB_INDEX.parent / f"{name}.npz")
        repeats = 1 if name in SLOW_PLANTS else max(1, args.repeats // 2)
        entry = {"nx": plant.nx, "hifoo_static_gamma": index[name].get("hifoo_static_gamma")}
        try:
            entry["lmi_s"], entry["gamma_lmi"] = _median_time(lambda: _lmi(plant), repeats)
        except Exception as exc:  # a benchmark reports failures, it does not stop on them
            entry["lmi_s"], entry["gamma_lmi"] = None, f"{type(exc).__name__}: {exc}"
        A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
        regular = np.linalg.matrix_rank(D12) == D12.shape[1] and np.linalg.matrix_rank(D21) == D21.shape[0]
        entry["regular"] = bool(regular)
        if regular:
            try:
                entry["riccati_s"], entry["gamma_riccati"] = _median_time(lambda: _riccati(plant), args.repeats)
            except Exception as exc:
                entry["riccati_s"], entry["gamma_riccati"] = None, f"{type(exc).__name__}: {exc}"
        report["compleib"][name] = entry
        print(f"{name:6s} nx={plant.nx:2d} LMI {entry['lmi_s'] or float('nan'):6.2f} s gamma {entry['gamma_lmi']} | "
              f"Riccati {entry.get('riccati_s')} gamma {entry.get('gamma_riccati', 'singular: not run')}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "synth.json").write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out / 'synth.json'}")


if __name__ == "__main__":
    main()

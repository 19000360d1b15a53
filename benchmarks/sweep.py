"""``make bench``, sweeps: samples/s and vehicle-steps/s of the shipped Monte-Carlo sweep
(configs/sweeps/attitude-robustness.yaml: 3 controllers, 8 s flights at 500 Hz) on the embedded Dask cluster.

Each run flies ``--fraction`` of the sweep's samples (the same box, seed and chunk size) into a fresh folder
and is timed end to end as ``indihinf sweep`` runs it: planning, the cluster's start, every chunk, the outputs.
The median of ``--repeats`` runs is reported, with the full sweep's time projected from it (the per-run
overhead, measured on a sweep of 8 samples, is added once rather than scaled). On cores shared with other work
a wall time says little, so the kernel's CPU time per vehicle-step is measured too (in this process, one
thread, on 100 samples of the sweep) and the full sweep's time on idle cores projected from it: CPU time of
all its flights / cores + the overhead. The acceptance: 10,000 samples x 3 controllers of 8 s in under
3 minutes on 2 cores. Writes results/bench/sweep.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "configs" / "sweeps" / "attitude-robustness.yaml"
ACCEPTANCE_S = 180.0


def _ensure_synth() -> None:
    synth = ROOT / "results" / "attitude" / "synth.json"
    if not synth.is_file():
        cmd = [str(Path(sys.executable).parent / "indihinf"), "synth", str(ROOT / "configs" / "attitude.yaml"),
               "--out", str(synth.parent)]
        print(f"missing {synth}: {' '.join(cmd)}")
        subprocess.run(cmd, check=True, cwd=ROOT)


def _cpu_per_vehicle_step(samples: int = 100) -> float:
    from indihinf.config import load_sweep_config
    from indihinf.sweep.engine import fly_chunk, plan_sweep

    plan = plan_sweep(load_sweep_config(SWEEP, {"samples": samples}), SWEEP)
    s, f = plan.samples, plan.config.failure
    fly_chunk(plan.batch, s.names, s.values[:1], s.seeds[:1], f.max_tilt_rad, f.max_saturated_s, 1)  # compile
    t0 = time.process_time()
    fly_chunk(plan.batch, s.names, s.values, s.seeds, f.max_tilt_rad, f.max_saturated_s, 1)
    return (time.process_time() - t0) / (samples * len(plan.controllers) * plan.batch.n_steps)


def _timed(samples: int, workers: int | None, chunk_size: int | None = None) -> dict:
    from indihinf.config import load_sweep_config
    from indihinf.sweep.engine import run_sweep
    from indihinf.sweep.output import write_sweep_outputs

    cfg = load_sweep_config(SWEEP, {"samples": samples, **({"chunk_size": chunk_size} if chunk_size else {})})
    with tempfile.TemporaryDirectory(prefix="indihinf-bench-sweep-") as tmp:
        t0 = time.perf_counter()
        run = run_sweep(cfg, SWEEP, Path(tmp), workers=workers)
        summary = write_sweep_outputs(run, Path(tmp))
        wall = time.perf_counter() - t0
    return {"samples": samples, "wall_time_s": wall, "vehicle_steps": summary["vehicle_steps"],
            "engine": run.engine, "failures": {c: v["failure_rate"]["failures"]
                                               for c, v in summary["controllers"].items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--fraction", type=float, default=0.1, help="of the sweep's samples flown per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=None, help="embedded cluster (default: one per core)")
    args = parser.parse_args()
    _ensure_synth()
    from indihinf.config import load_sweep_config

    full = load_sweep_config(SWEEP)
    samples = max(1, int(round(args.fraction * full.samples)))
    cores = args.workers or os.cpu_count() or 1
    cpu_step = _cpu_per_vehicle_step()
    overhead = _timed(8, args.workers, chunk_size=4)      # the cluster's start, the cache load, the outputs
    runs = [_timed(samples, args.workers) for _ in range(args.repeats)]
    wall = statistics.median(r["wall_time_s"] for r in runs)
    steps_per_sample = runs[0]["vehicle_steps"] / samples
    per_sample = max(wall - overhead["wall_time_s"], 1e-9) / samples   # the overhead is paid once per sweep
    projected = overhead["wall_time_s"] + per_sample * full.samples
    projected_idle = overhead["wall_time_s"] + full.samples * steps_per_sample * cpu_step / cores
    result = {
        "sweep": str(SWEEP.relative_to(ROOT)), "controllers": len(runs[0]["failures"]),
        "samples_full": full.samples, "samples_per_run": samples, "fraction": samples / full.samples,
        "repeats": args.repeats, "engine": runs[0]["engine"], "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0], "python": platform.python_version(),
        "wall_time_s": [r["wall_time_s"] for r in runs], "median_wall_time_s": wall,
        "overhead_wall_time_s": overhead["wall_time_s"],
        "cpu_s_per_vehicle_step": cpu_step, "vehicle_steps_per_cpu_s": 1 / cpu_step,
        "samples_per_s": samples / wall, "vehicle_steps_per_s": runs[0]["vehicle_steps"] / wall,
        "steady_samples_per_s": 1 / per_sample, "steady_vehicle_steps_per_s": steps_per_sample / per_sample,
        "projected_full_sweep_s": projected, "projected_full_sweep_idle_cores_s": projected_idle,
        "acceptance_s": ACCEPTANCE_S, "meets_acceptance_measured": projected < ACCEPTANCE_S,
        "meets_acceptance_idle_cores": projected_idle < ACCEPTANCE_S,
        "failures_per_run": runs[0]["failures"],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"sweep {result['sweep']}: {samples} of {full.samples} samples x {result['controllers']} controllers, "
          f"median of {args.repeats}: {wall:.1f} s = {result['samples_per_s']:.1f} samples/s, "
          f"{result['vehicle_steps_per_s']:.3g} vehicle-steps/s (load average {result['load_average_1min']:.1f})")
    print(f"  steady state {result['steady_samples_per_s']:.1f} samples/s; overhead {overhead['wall_time_s']:.1f} s; "
          f"full sweep projected {projected:.0f} s as measured, {projected_idle:.0f} s on {cores} idle cores "
          f"({1 / cpu_step:.3g} vehicle-steps per CPU-second; acceptance < {ACCEPTANCE_S:.0f} s)")
    print(f"wrote {args.out / 'sweep.json'}")


if __name__ == "__main__":
    main()

"""``make bench``, sweeps: samples/s and vehicle-steps/s of the shipped Monte-Carlo sweep
(configs/sweeps/attitude-robustness.yaml: 3 controllers, 8 s flights at 500 Hz) on the embedded Dask cluster.

Each run flies ``--fraction`` of the sweep's samples (the same box, seed and chunk size) into a fresh folder
and is timed end to end as ``indihinf sweep`` runs it: planning, the cluster's start, every chunk, the outputs.
The median of ``--repeats`` runs is reported, with the full sweep's time projected from it (the per-run
overhead, measured on a one-chunk sweep, is added once rather than scaled). The acceptance: 10,000 samples x 3
controllers of 8 s in under 3 minutes on 2 cores. Writes results/bench/sweep.json.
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


def _timed(samples: int, workers: int | None) -> dict:
    from indihinf.config import load_sweep_config
    from indihinf.sweep.engine import run_sweep
    from indihinf.sweep.output import write_sweep_outputs

    cfg = load_sweep_config(SWEEP, {"samples": samples})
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
    parser.add_argument("--fraction", type=float, default=0.2, help="of the sweep's samples flown per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=None, help="embedded cluster (default: one per core)")
    args = parser.parse_args()
    _ensure_synth()
    from indihinf.config import load_sweep_config

    full = load_sweep_config(SWEEP)
    samples = max(full.chunk_size, int(round(args.fraction * full.samples)))
    overhead = _timed(full.chunk_size, args.workers)      # one chunk: the cluster's start and the compile/cache
    runs = [_timed(samples, args.workers) for _ in range(args.repeats)]
    wall = statistics.median(r["wall_time_s"] for r in runs)
    steps_per_sample = runs[0]["vehicle_steps"] / samples
    # chunks after the first cost (wall - overhead) / (samples - chunk) each; the overhead is paid once
    per_sample = max(wall - overhead["wall_time_s"], 1e-9) / max(samples - full.chunk_size, 1)
    projected = overhead["wall_time_s"] + per_sample * (full.samples - full.chunk_size)
    result = {
        "sweep": str(SWEEP.relative_to(ROOT)), "controllers": len(runs[0]["failures"]),
        "samples_full": full.samples, "samples_per_run": samples, "fraction": samples / full.samples,
        "repeats": args.repeats, "engine": runs[0]["engine"], "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0], "python": platform.python_version(),
        "wall_time_s": [r["wall_time_s"] for r in runs], "median_wall_time_s": wall,
        "one_chunk_wall_time_s": overhead["wall_time_s"],
        "samples_per_s": samples / wall, "vehicle_steps_per_s": runs[0]["vehicle_steps"] / wall,
        "steady_samples_per_s": 1 / per_sample, "steady_vehicle_steps_per_s": steps_per_sample / per_sample,
        "projected_full_sweep_s": projected, "acceptance_s": ACCEPTANCE_S, "meets_acceptance": projected < ACCEPTANCE_S,
        "failures_per_run": runs[0]["failures"],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"sweep {result['sweep']}: {samples} of {full.samples} samples x {result['controllers']} controllers, "
          f"median of {args.repeats}: {wall:.1f} s = {result['samples_per_s']:.1f} samples/s, "
          f"{result['vehicle_steps_per_s']:.3g} vehicle-steps/s (load average {result['load_average_1min']:.1f})")
    print(f"  steady state {result['steady_samples_per_s']:.1f} samples/s; one chunk {overhead['wall_time_s']:.1f} s; "
          f"full sweep projected {projected:.0f} s (acceptance < {ACCEPTANCE_S:.0f} s: "
          f"{'met' if result['meets_acceptance'] else 'NOT met'})")
    print(f"wrote {args.out / 'sweep.json'}")


if __name__ == "__main__":
    main()

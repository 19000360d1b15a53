"""``make bench``, identification: wall time of ``identify`` on a 60 s log at 500 Hz (target under 0.3 s).

* ours: read the CSV and fit (variable projection over tau_m and the delay, G1 and G2 by least squares,
  covariance), median of several runs, on the exact linear generator's log (60 s, 500 Hz, 6 ms delay, noise
  of bebop.yaml) and, when results/attitude/synth.json exists, on a log of the simulator's identification
  flight;
* the peer: the paper's formulation handed to a generic solver (on the same filtered increments and the same
  regressor code, so it gains from the same compiled recursion), as fmincon would be: the 17 variables
  (tau_m and G12) of eq. (24) at once, no delay, no G2, started from the pseudo-inverse solution, by
  ``scipy.optimize.least_squares`` (trust-region reflective) on the same filtered increments. Its time and its
  errors against the truth show what the separable search and the extra model terms buy.

Writes results/bench/identify.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.sim import _loadavg, _machine

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 7
# the peer's wall time on an idle machine of this type (measured before this benchmark's speed-up work)
PEER_IDLE_S = 1.41


def _rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def _ours(path: Path, truth_G12, truth_tau) -> dict:
    from indihinf.config.identification import DEFAULT
    from indihinf.identify.log import read_log
    from indihinf.identify.method import identify

    times, cpu, result = [], [], None
    identify(read_log(path), DEFAULT)  # compiles the numba kernels once (cached on disk afterwards)
    for _ in range(REPEATS):
        t0, c0 = time.perf_counter(), time.process_time()
        result = identify(read_log(path), DEFAULT)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"median_s": statistics.median(times), "times_s": times, "cpu_median_s": statistics.median(cpu),
            "evaluations": result.evaluations,
            "tau_m_error": result.fit.tau_m_s / truth_tau - 1, "delay_s": result.fit.delay_s,
            "G12_relative_error": _rel(result.fit.G12, truth_G12),
            "fit_percent": result.fit_percent.round(2).tolist()}


def _generic(path: Path, truth_G12, truth_tau) -> dict:
    """eq. (24) over (tau_m, G12) jointly, as a generic NLP solver sees it."""
    from scipy import optimize

    from indihinf.config.identification import DEFAULT
    from indihinf.identify.log import read_log
    from indihinf.identify.method import _Problem

    times, cpu, res = [], [], None
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        problem = _Problem(read_log(path), DEFAULT, "model")
        start = problem.solve(DEFAULT.tau_m_initial_s, 0.0, g2=False)  # the pseudo-inverse initial point
        Y = problem.Y

        def residual(theta):
            X, _ = problem.regressors(theta[0], 0.0)
            return (Y - X @ theta[1:].reshape(4, 4).T).ravel()

        theta0 = np.concatenate([[DEFAULT.tau_m_initial_s], start.G1.ravel()])
        lo = np.concatenate([[DEFAULT.tau_m_bounds_s[0]], np.full(16, -np.inf)])
        hi = np.concatenate([[DEFAULT.tau_m_bounds_s[1]], np.full(16, np.inf)])
        res = optimize.least_squares(residual, theta0, bounds=(lo, hi), method="trf", x_scale="jac")
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    G12 = res.x[1:].reshape(4, 4)
    return {"median_s": statistics.median(times), "times_s": times, "cpu_median_s": statistics.median(cpu),
            "function_evaluations": int(res.nfev),
            "tau_m_error": res.x[0] / truth_tau - 1, "G12_relative_error": _rel(G12, truth_G12)}


def _simulator_log(tmp: Path) -> tuple[Path, np.ndarray, float] | None:
    if not (ROOT / "results" / "attitude" / "synth.json").is_file():
        return None
    out = tmp / "sim"
    cmd = [str(Path(sys.executable).parent / "indihinf"), "simulate",
           str(ROOT / "configs" / "scenarios" / "identification-flight.yaml"), "--out", str(out), "--log",
           str(tmp / "flight.csv")]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    model = json.loads((out / "metrics.json").read_text())["controller_model"]
    return tmp / "flight.csv", np.array(model["G12_truth"]), model["tau_m_truth_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    args = parser.parse_args()
    from indihinf.identify.synthetic import generate

    report = {"machine": {**_machine(), "loadavg_start": _loadavg()}, "target_s": 0.3, "repeats": REPEATS}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        gen = generate(duration_s=60.0, delay_samples=3, seed=0)
        logs = {"generator_60s_500Hz_delay_6ms": (gen.write_csv(tmp / "gen.csv"), gen.G12, gen.tau_m_s)}
        flight = _simulator_log(tmp)
        if flight is not None:
            logs["simulator_identification_flight_60s_500Hz"] = flight
        for name, (path, G12, tau) in logs.items():
            report[name] = {"ours": _ours(path, G12, tau), "generic_17_variables": _generic(path, G12, tau)}
            ours, peer = report[name]["ours"], report[name]["generic_17_variables"]
            peer["time_ratio_to_ours"] = peer["median_s"] / ours["median_s"]
            peer["cpu_ratio_to_ours"] = peer["cpu_median_s"] / ours["cpu_median_s"]
            # on a loaded machine the wall times stretch; the ratio to the peer of the same run is the figure
            ours["idle_equivalent_s"] = PEER_IDLE_S / peer["time_ratio_to_ours"]
            print(f"{name}: ours {ours['median_s']:.3f} s (cpu {ours['cpu_median_s']:.3f} s; "
                  f"tau {ours['tau_m_error']:+.2%}, G12 {ours['G12_relative_error']:.2%}); "
                  f"generic {peer['median_s']:.3f} s (tau {peer['tau_m_error']:+.2%}, "
                  f"G12 {peer['G12_relative_error']:.2%}); ratio "
                  f"{peer['time_ratio_to_ours']:.1f}x: ours at the peer's idle {PEER_IDLE_S} s is "
                  f"{ours['idle_equivalent_s']:.3f} s")
    report["machine"]["loadavg_end"] = _loadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "identify.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out / 'identify.json'}")


if __name__ == "__main__":
    main()

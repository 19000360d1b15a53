"""``make bench``, simulator: wall time of the nonlinear quadrotor kernel (one vehicle, batches) and plain Python.

* one vehicle (scenario position-disturbance, ``pd`` only: all loops, guidance and stabilization INDI, noise
  on), a 60 s flight at 500 Hz with recording on, as ``indihinf simulate`` flies it: the first call (numba
  compile or cache load) and the median of several calls after it, and the real-time factor;
* batches of 1, 10, 100 and 1000 copies of that vehicle, a 10 s flight, recording off (metrics only):
  vehicle-steps per second;
* the baseline: the very same kernel source run uncompiled (a subprocess with ``NUMBA_DISABLE_JIT=1``, where
  every ``@njit`` function is plain Python and ``prange`` is ``range``) on a short flight, extrapolated per
  step to 60 s; its metrics are checked against the compiled kernel's on the same flight;
* the peers' published figures (not measured here).

Only ``fly`` is timed (the batch is built before). Writes results/bench/sim.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "configs" / "scenarios" / "position-disturbance.yaml"
SINGLE_S, BATCH_S = 60.0, 10.0
BATCH_SIZES = (1, 10, 100, 1000)
PEERS = {
    "note": "published figures, simpler 12-state quadrotor with PD; not measured here",
    "rotorpy_real_time_factor": [0.5, 0.8],
    "python_control_input_output_response_real_time_factor": 14.0,
    "crazyflow_jax_cpu_1000_vehicles_vehicle_steps_per_s": {"euler": 1.8e6, "rk4": 8.8e5},
}
OUR_MODEL = "17 states + motors + 14 filters + INDI + six linear controllers, RK4"


def _ensure_synth(cfg) -> list[str]:
    """Run ``indihinf synth`` for every synth.json the scenario reads and that is missing; returns what ran."""
    from indihinf.config.models import resolve_relative

    ran = []
    for rel in (cfg.synth.attitude, cfg.synth.position):
        synth = resolve_relative(SCENARIO, rel).resolve() if rel is not None else None
        if synth is None or synth.is_file():
            continue
        out = synth.parent  # results/<name>/synth.json <- configs/<name>.yaml
        config = ROOT / "configs" / f"{out.relative_to(ROOT / 'results')}.yaml"
        cmd = [str(Path(sys.executable).parent / "indihinf"), "synth", str(config), "--out", str(out)]
        print(f"missing {synth}: {' '.join(cmd)}")
        subprocess.run(cmd, check=True, cwd=ROOT)
        ran.append(" ".join(cmd))
    return ran


def _batch(duration_s: float):
    from indihinf.config import load_scenario_config
    from indihinf.sim.scenario import build_batch

    cfg = load_scenario_config(SCENARIO)
    # shortened flights keep the scenario's waypoints and forces up to duration_s; the metrics cover all of it
    metrics = cfg.metrics.model_copy(update={"windows": [[0.0, duration_s]]})
    cfg = cfg.model_copy(update={"controllers": ["pd"], "duration_s": duration_s, "metrics": metrics})
    return build_batch(cfg, SCENARIO).batch


def _times(fn, repeats: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (all threads of the process) seconds of each call."""
    wall, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def _with_threads(n: int, fn):
    """``fn()`` with numba's parallel loops on ``n`` threads."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        return fn()
    finally:
        numba.set_num_threads(before)


def _baseline_child(duration_s: float, repeats: int) -> None:
    """Subprocess body (NUMBA_DISABLE_JIT=1): time the uncompiled kernel, print times and metrics as JSON."""
    import numba

    from indihinf.sim.scenario import fly

    assert numba.config.DISABLE_JIT, "the baseline must run with NUMBA_DISABLE_JIT=1"
    warnings.simplefilter("ignore")  # the counter-based RNG wraps uint64 on purpose (overflow warnings in Python)
    batch = _batch(duration_s)
    met = None
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        met, _ = fly(batch)
        times.append(time.perf_counter() - t0)
    print(json.dumps({"n_steps": batch.n_steps, "times_s": times, "met": met.tolist()}))


def noise_tails(n_draws: int = 20_000_000, n_flights: int = 2000) -> dict:
    """The quantile table against the exact normal on tail statistics: the fraction of draws beyond 4 and 4.5
    sigma (theory: 2 Q(x)), and the p99 / p99.9 of the peak roll deviation of noise-driven hovers (the
    attitude-disturbance scenario without its torque steps, ``n_flights`` seeds, 4 s)."""
    import numpy as np
    from scipy.special import ndtr

    from indihinf.config import load_scenario_config
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import build_batch, fly

    out = {"draws": n_draws}
    for name, code in (("table", K.NOISE_TABLE), ("exact", K.NOISE_EXACT)):
        z = np.abs(K.normal_samples(n_draws, 12345, code, K.NORMAL_TABLE))
        out[name] = {"max_abs": float(z.max()), **{f"beyond_{x}": float((z > x).mean()) for x in (4.0, 4.5)}}
    out["theory"] = {f"beyond_{x}": float(2 * ndtr(-x)) for x in (4.0, 4.5)}
    path = ROOT / "configs" / "scenarios" / "attitude-disturbance.yaml"
    cfg = load_scenario_config(path)
    cfg = cfg.model_copy(update={"controllers": ["pd"], "duration_s": 4.0, "disturbances": [],
                                 "metrics": cfg.metrics.model_copy(update={"windows": [[1.0, 4.0]]})})
    flights = {}
    for name in ("table", "exact"):
        batch = build_batch(cfg.model_copy(update={"noise": name}), path, record=False).batch
        met, _ = fly(batch.repeated(n_flights, seed=7))
        peak = met[:, K.M_PEAK]
        flights[name] = {q: float(np.quantile(peak, float(q) / 100)) for q in ("50", "99", "99.9")}
    out["peak_roll_deviation_rad"] = {"flights": n_flights, **flights}
    return out


MAIN_KERNEL = "440dbfb"   # main's kernel before the lock-step groups: one vehicle per parallel iteration, scalar RK4


def kernel_at(rev: str):
    """The kernel module of git revision ``rev``, imported from a copy in a folder of its own (kept across runs,
    so numba's cache of it is too)."""
    import tempfile

    source = subprocess.run(["git", "show", f"{rev}:indihinf/sim/kernel.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    name = f"kernel_{rev}"
    folder = Path(tempfile.gettempdir()) / f"indihinf-{name}"
    folder.mkdir(exist_ok=True)
    path = folder / f"{name}.py"
    if not path.is_file() or path.read_text() != source:
        path.write_text(source)
    return _import_kernel_file(name, path)


def _import_kernel_file(name: str, path: Path):
    """The module at ``path``, imported as ``name``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module    # numba's cache rebuilds the compiled functions' environment by module name
    spec.loader.exec_module(module)
    return module


def fly_with(kernel, batch):
    """``scenario.fly`` with another kernel module (one with the named-tuple ``simulate_batch``)."""
    from indihinf.sim.scenario import fly

    return fly(batch, kernel)


def identity_cases():
    """Every shipped scenario as ``indihinf simulate`` flies it (all its controllers, recording on), and
    variants of position-disturbance and attitude-disturbance that reach the other branches of the kernel:
    command delays of 3 ms (between samples) and 4 ms (a whole number of samples), exact-normal noise, eq.
    (19)'s norm thrust increment, f_Bf from the accelerometer, rotor-speed feedback, no G2, the position
    sampled every 5 steps. Yields (name, batch)."""
    from indihinf.config import load_scenario_config
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import build_batch

    scenarios = sorted((ROOT / "configs" / "scenarios").glob("*.yaml"))
    for path in scenarios:
        cfg = load_scenario_config(path)
        yield path.stem, build_batch(cfg, path).batch
    for stem in ("position-disturbance", "attitude-disturbance"):
        path = ROOT / "configs" / "scenarios" / f"{stem}.yaml"
        base = build_batch(load_scenario_config(path), path).batch
        for delay in (0.003, 0.004):
            par = base.fleet.par.copy()
            par[:, K.P_DELAY] = delay
            yield f"{stem} delay {delay * 1e3:g} ms", replace(base, fleet=base.fleet._replace(par=par))
        for name, change in (("noise exact", {"noise": K.NOISE_EXACT}),
                             ("increment norm", {"thrust_increment": K.INCREMENT_NORM}),
                             ("thrust from accelerometer", {"thrust_estimate": K.THRUST_ACCELEROMETER}),
                             ("rpm feedback", {"rpm_feedback": 1}), ("no G2", {"use_g2": 0}),
                             ("position every 5", {"pos_every": 5})):
            yield f"{stem} {name}", base.with_options(**change)
        yield f"{stem} 40 seeds", base.repeated(40, seed=3).with_options(rec_every=0)


def identity(rev: str = MAIN_KERNEL, now_kernel: str = "current") -> list[dict]:
    """Fly every case of ``identity_cases`` with the kernel of ``rev`` and ``now_kernel`` (see
    ``_kernel_module``): whether metrics and records are identical bit for bit (NaN where both are), and the
    largest relative difference."""
    import numpy as np

    old, now = _kernel_module(rev), _kernel_module(now_kernel)
    rows = []
    for name, batch in identity_cases():
        a, b = fly_with(old, batch), fly_with(now, batch)
        same = all(np.array_equal(x, y, equal_nan=True) for x, y in ((a.met, b.met), (a.rec, b.rec)))
        scale = max(1e-300, float(np.nanmax(np.abs(a.rec)))) if a.rec.size else 1.0
        rel = float(np.nanmax(np.abs(a.rec - b.rec)) / scale) if a.rec.size else 0.0
        rows.append({"case": name, "vehicles": len(batch.names), "steps": batch.n_steps, "identical": same,
                     "record_max_rel_diff": rel,
                     "diverged": int((a.met[:, old.M_DIVERGED_STEP] >= 0).sum())})
    return rows


def _kernel_module(which: str):
    """The kernel ``which`` names: "current", a git revision, or a path to a kernel.py (imported under a name
    of its own)."""
    if which == "current":
        from indihinf.sim import kernel

        return kernel
    path = Path(which)
    if path.suffix != ".py":
        return kernel_at(which)
    import hashlib

    # a name of its own per file, the same in every process (numba's cache finds the module by name)
    return _import_kernel_file(f"kernel_{hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]}", path)


def _compile_child(which: str) -> None:
    """Subprocess body (an empty NUMBA_CACHE_DIR of its own): the CPU and wall seconds of the first flight of
    kernel ``which`` (its compile; the flight itself, 1 s of one vehicle, takes milliseconds), as JSON."""
    import numba

    assert os.environ.get("NUMBA_CACHE_DIR"), "the compile is measured in a cache of its own"
    assert not any(Path(os.environ["NUMBA_CACHE_DIR"]).iterdir()), "the cache must start empty"
    batch = _batch(1.0)
    kernel = _kernel_module(which)
    c0, t0 = time.process_time(), time.perf_counter()
    fly_with(kernel, batch)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    print(json.dumps({"kernel": which, "cpu_s": cpu, "wall_s": wall, "numba": numba.__version__}))


def compile_side_by_side(kernels: list[str]) -> dict:
    """The first compile of each kernel of ``kernels`` (see ``_kernel_module``), all at once in subprocesses
    with empty caches of their own, so that whatever else loads the cores loads them alike: CPU seconds of
    each (the compile is single-threaded, so CPU seconds are what it costs; wall seconds depend on the share
    of the cores it got)."""
    import tempfile

    result = {"loadavg": _loadavg()}
    with tempfile.TemporaryDirectory(prefix="indihinf-compile-") as tmp:
        children = []
        for i, which in enumerate(kernels):
            cache = Path(tmp) / f"cache{i}"
            cache.mkdir()
            env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
            cmd = [sys.executable, "-m", "benchmarks.sim", "--compile-child", which]
            children.append(subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, text=True))
        runs = []
        for child in children:
            out, _ = child.communicate()
            if child.returncode != 0:
                raise RuntimeError(f"compile child failed: {child.args}")
            runs.append(json.loads(out.strip().splitlines()[-1]))
    result["runs"] = runs
    result["loadavg_end"] = _loadavg()
    base = runs[0]["cpu_s"]
    for run in runs:
        run["cpu_ratio_to_first"] = run["cpu_s"] / base
    return result


def against_kernel(rev: str, n_vehicles: int = 200, repeats: int = 3, now_kernel: str = "current") -> dict:
    """The kernel of git revision ``rev`` (one with the named-tuple ``simulate_batch``) against ``now_kernel``
    (see ``_kernel_module``; default the current one), interleaved in this process on the same batch: the ratio
    is what the changes since bought, whatever else loads the cores."""
    import numba
    import numpy as np

    old, new = _kernel_module(rev), _kernel_module(now_kernel)
    batch = _batch(BATCH_S).with_options(rec_every=0).repeated(n_vehicles)

    def before():
        return fly_with(old, batch).met

    def now():
        return fly_with(new, batch).met

    same = bool(np.array_equal(before(), now()))
    result = {"revision": rev, "kernel": now_kernel, "vehicles": n_vehicles, "flight_s": BATCH_S,
              "metrics_identical": same, "loadavg": _loadavg()}
    steps = n_vehicles * batch.n_steps
    for threads in (1, 2):
        wall, cpu = {"before": [], "now": []}, {"before": [], "now": []}
        for _ in range(repeats):
            for name, fn in (("before", before), ("now", now)):
                w, c = _with_threads(threads, lambda: _times(fn, 1))
                wall[name].append(w[0])
                cpu[name].append(c[0])
        rates = {k: steps / statistics.median(v) for k, v in wall.items()}
        # per CPU-second of the process: what the kernel does with the share of the cores it got
        per_cpu = {k: steps / statistics.median(v) for k, v in cpu.items()}
        result[f"{threads}_threads"] = {"vehicle_steps_per_s": rates, "ratio": rates["now"] / rates["before"],
                                        "vehicle_steps_per_cpu_s": per_cpu,
                                        "ratio_per_cpu_s": per_cpu["now"] / per_cpu["before"],
                                        "wall_s_runs": wall, "cpu_s_runs": cpu}
    result["loadavg_end"] = _loadavg()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return result


def _loadavg() -> list[float] | None:
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def _machine() -> dict:
    import numba
    import numpy as np

    cpu = platform.processor()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"python": platform.python_version(), "processor": platform.machine(), "cpu": cpu,
            "cores": os.cpu_count(), "numba": numba.__version__, "numpy": np.__version__,
            "NUMBA_NUM_THREADS": numba.config.NUMBA_NUM_THREADS, "numba_get_num_threads": numba.get_num_threads()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--repeats", type=int, default=7, help="timed runs of the single vehicle")
    parser.add_argument("--batch-repeats", type=int, default=3)
    parser.add_argument("--baseline-s", type=float, default=2.0, help="flight of the plain-Python baseline")
    parser.add_argument("--baseline-repeats", type=int, default=3)
    parser.add_argument("--baseline-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--noise-only", action="store_true", help="only the noise-table tail statistics")
    parser.add_argument("--against", default=MAIN_KERNEL, help="git revision (or path to a kernel.py) whose "
                                                               "kernel the batch speed is compared with, "
                                                               "interleaved in one process")
    parser.add_argument("--against-only", action="store_true", help="only the comparison with --against")
    parser.add_argument("--kernel", default="current", help="the kernel --against-only and --identity compare "
                                                            "with --against: 'current', a git revision or a "
                                                            "path to a kernel.py")
    parser.add_argument("--against-vehicles", type=int, default=200)
    parser.add_argument("--compile", nargs="*", metavar="KERNEL",
                        help="only: the first compile (CPU s) of each kernel, all at once with empty caches of "
                             "their own; KERNEL is 'current', a git revision or a path to a kernel.py (default: "
                             "--against and current)")
    parser.add_argument("--compile-child", help=argparse.SUPPRESS)
    parser.add_argument("--identity", action="store_true", help="only: every scenario flown with the kernel of "
                                                                 "--against and the current one, compared exactly")
    args = parser.parse_args()
    if args.noise_only:
        print(json.dumps(noise_tails(), indent=1))
        return
    if args.baseline_child:
        _baseline_child(args.baseline_s, args.baseline_repeats)
        return
    if args.compile_child:
        _compile_child(args.compile_child)
        return
    if args.compile is not None:
        print(json.dumps(compile_side_by_side(args.compile or [args.against, "current"]), indent=1))
        return
    if args.identity:
        rows = identity(args.against, args.kernel)
        for row in rows:
            print(json.dumps(row))
        print(f"{sum(r['identical'] for r in rows)} of {len(rows)} cases bit-identical")
        return
    if args.against_only:
        print(json.dumps(against_kernel(args.against, args.against_vehicles, args.batch_repeats, args.kernel),
                         indent=1))
        return

    import numba
    import numpy as np

    from indihinf.config import load_scenario_config
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import fly

    synth_ran = _ensure_synth(load_scenario_config(SCENARIO))
    machine = {**_machine(), "loadavg_start": _loadavg()}  # other processes on the cores skew every figure
    report = {"machine": machine, "scenario": str(SCENARIO.relative_to(ROOT)), "controller": "pd",
              "mode": "position (all loops, guidance + stabilization INDI, noise on)", "model": OUR_MODEL,
              "synth_created": synth_ran}

    # 1. one vehicle, 60 s, recording on
    single = _batch(SINGLE_S)
    t0 = time.perf_counter()
    fly(single)
    first = time.perf_counter() - t0
    stats = K.simulate_batch.stats
    first_source = "cache load" if sum(stats.cache_hits.values()) else "compile"
    runs, _ = _times(lambda: fly(single), args.repeats)
    t_single = statistics.median(runs)
    # one vehicle keeps one thread busy: without the others' wake-up (ms on some VMs) the time per step shows
    runs_1, _ = _with_threads(1, lambda: _times(lambda: fly(single), args.repeats))
    t_single_1 = statistics.median(runs_1)
    report["single"] = {
        "flight_s": SINGLE_S, "n_steps": single.n_steps, "dt_s": single.dt, "recording": True,
        "record_every": single.options.rec_every, "first_call_s": first, "first_call": first_source,
        "threads": numba.get_num_threads(), "wall_s_median": t_single, "wall_s_runs": runs, "repeats": args.repeats,
        "real_time_factor": SINGLE_S / t_single, "target_s": 1.0, "meets_target": t_single < 1.0,
        "us_per_step": 1e6 * t_single / single.n_steps,
        "one_thread": {"wall_s_median": t_single_1, "wall_s_runs": runs_1, "real_time_factor": SINGLE_S / t_single_1,
                       "us_per_step": 1e6 * t_single_1 / single.n_steps},
    }
    report["machine"]["numba_threading_layer"] = numba.threading_layer()
    print(f"one vehicle, {SINGLE_S:g} s ({single.n_steps} steps, recording on): first call {first:.3f} s "
          f"({first_source}); median of {args.repeats}: {t_single:.4f} s on {numba.get_num_threads()} threads "
          f"-> {SINGLE_S / t_single:.0f}x real time (target < 1 s); {t_single_1:.4f} s on one thread "
          f"({SINGLE_S / t_single_1:.0f}x)")

    # 2. batches, 10 s, recording off
    base = _batch(BATCH_S).with_options(rec_every=0)
    report["batch"] = {"flight_s": BATCH_S, "n_steps": base.n_steps, "recording": False,
                       "repeats": args.batch_repeats, "target_vehicle_steps_per_s_at_1000": 5e6, "sizes": {}}
    print(f"\nbatch, {BATCH_S:g} s ({base.n_steps} steps), recording off, {numba.get_num_threads()} threads "
          f"(and one thread)")
    print(f"{'vehicles':>9s} {'median s':>10s} {'vehicle-steps/s':>16s} {'real time x':>12s} {'cores busy':>11s} "
          f"{'1 thread v-steps/s':>19s} {'threads speed-up':>17s}")
    for n in BATCH_SIZES:
        batch = base.repeated(n)
        # one untimed flight first at each size and thread count: the first flight of a new batch, or the first
        # after numba's thread count changed, runs up to 1.4x slower (fresh output pages, threads waking); a sweep
        # flies many batches in a row, so the steady state is the figure (the cold first runs are kept beside it)
        cold = _times(lambda: fly(batch), 1)[0]
        runs, cpu = _times(lambda: fly(batch), args.batch_repeats)
        cold_1 = _with_threads(1, lambda: _times(lambda: fly(batch), 1)[0])
        runs_1, _ = _with_threads(1, lambda: _times(lambda: fly(batch), args.batch_repeats))
        t, t_1 = statistics.median(runs), statistics.median(runs_1)
        rate = n * base.n_steps / t
        # cpu / wall: the cores the batch actually kept busy (below the thread count on a loaded machine)
        entry = {"wall_s_median": t, "wall_s_runs": runs, "cpu_s_runs": cpu, "cold_first_run_s": cold[0],
                 "cold_first_run_one_thread_s": cold_1[0],
                 "cores_busy": statistics.median(c / w for c, w in zip(cpu, runs)),
                 "vehicle_steps_per_s": rate, "vehicle_real_time_factor": rate * base.dt,
                 "one_thread": {"wall_s_median": t_1, "wall_s_runs": runs_1,
                                "vehicle_steps_per_s": n * base.n_steps / t_1},
                 "thread_speedup": t_1 / t}
        report["batch"]["sizes"][str(n)] = entry
        print(f"{n:9d} {t:10.4f} {rate:16.3e} {rate * base.dt:12.0f} {entry['cores_busy']:11.2f} "
              f"{entry['one_thread']['vehicle_steps_per_s']:19.3e} {t_1 / t:17.2f}")
    rate_1000 = report["batch"]["sizes"][str(BATCH_SIZES[-1])]["vehicle_steps_per_s"]
    report["batch"]["meets_target"] = rate_1000 >= 5e6
    speedup = report["batch"]["sizes"][str(BATCH_SIZES[-1])]["thread_speedup"]
    if numba.get_num_threads() > 1 and speedup < 0.75 * numba.get_num_threads():
        print(f"note: {numba.get_num_threads()} threads ran the batch only {speedup:.2f}x faster than one: the cores "
              f"are shared with other work (load average {_loadavg()}), the batch figures understate the machine")

    # 3. plain-Python baseline: the same source, uncompiled, in a subprocess
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    cmd = [sys.executable, "-m", "benchmarks.sim", "--baseline-child", "--baseline-s", str(args.baseline_s),
           "--baseline-repeats", str(args.baseline_repeats)]
    t0 = time.perf_counter()
    child = json.loads(subprocess.run(cmd, env=env, cwd=ROOT, check=True, capture_output=True,
                                      text=True).stdout.strip().splitlines()[-1])
    t_child = time.perf_counter() - t0
    short = _batch(args.baseline_s)
    met_compiled, _ = fly(short)
    met_python = np.array(child["met"])
    t_py = statistics.median(child["times_s"])
    per_step_py = t_py / child["n_steps"]
    per_step_jit, per_step_jit_1 = t_single / single.n_steps, t_single_1 / single.n_steps
    per_step_batch = 1.0 / rate_1000
    report["baseline_python"] = {
        "how": "the same kernel source uncompiled (subprocess, NUMBA_DISABLE_JIT=1: @njit functions run as Python, "
               "prange as range), one vehicle, recording on",
        "extrapolated": f"the 60 s figure is extrapolated from {child['n_steps']} steps ({args.baseline_s:g} s of "
                        f"flight) at the median time per step",
        "flight_s": args.baseline_s, "n_steps": child["n_steps"], "repeats": args.baseline_repeats,
        "wall_s_median": t_py, "wall_s_runs": child["times_s"], "subprocess_wall_s": t_child,
        "us_per_step": 1e6 * per_step_py, "extrapolated_60s_wall_s": per_step_py * SINGLE_S / short.dt,
        "real_time_factor": short.dt / per_step_py,
        "speedup_compiled_single_per_vehicle_step": per_step_py / per_step_jit,
        "speedup_compiled_single_one_thread_per_vehicle_step": per_step_py / per_step_jit_1,
        "speedup_compiled_batch_1000_per_vehicle_step": per_step_py / per_step_batch,
        "metrics_max_abs_diff_vs_compiled": float(np.max(np.abs(met_python - met_compiled))),
    }
    b = report["baseline_python"]
    print(f"\nplain Python (same source, NUMBA_DISABLE_JIT=1): {child['n_steps']} steps in {t_py:.3f} s "
          f"({b['us_per_step']:.1f} us/step) -> {b['extrapolated_60s_wall_s']:.1f} s for 60 s (extrapolated), "
          f"{b['real_time_factor']:.2f}x real time; metrics differ from compiled by "
          f"{b['metrics_max_abs_diff_vs_compiled']:.2g}")
    print(f"speed-up compiled / plain Python per vehicle-step: {b['speedup_compiled_single_per_vehicle_step']:.0f}x "
          f"(one vehicle; {b['speedup_compiled_single_one_thread_per_vehicle_step']:.0f}x on one thread), "
          f"{b['speedup_compiled_batch_1000_per_vehicle_step']:.0f}x (batch of 1000)")

    # 4. peers, as published
    report["peers"] = PEERS
    print(f"\npeers ({PEERS['note']}): rotorpy 0.5-0.8x real time; python-control input_output_response ~14x; "
          f"crazyflow (JAX CPU) 1.8e6 (Euler) / 8.8e5 (RK4) vehicle-steps/s for 1000 vehicles")
    print(f"ours ({OUR_MODEL}): {SINGLE_S / t_single:.0f}x real time for one vehicle, {rate_1000:.3g} "
          f"vehicle-steps/s for 1000")

    # 5. the kernel before the speed-up, interleaved with the current one
    report["against"] = against_kernel(args.against, args.against_vehicles, args.batch_repeats)
    print(f"\nagainst the kernel of {args.against}: {json.dumps(report['against'])}")

    # 6. noise tails: the quantile table against the exact normal
    report["noise_tails"] = noise_tails()
    print(f"\nnoise tails: {json.dumps(report['noise_tails'])}")

    report["machine"]["loadavg_end"] = _loadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim.json").write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out / 'sim.json'}")


if __name__ == "__main__":
    main()

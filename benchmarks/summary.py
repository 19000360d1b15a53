"""The speed and exactness targets in one table, read from the other benchmarks' outputs.

``python -m benchmarks.summary --out results/bench`` (the last step of ``make bench``) reads
``results/bench/{sim,structured,synth,identify,tests}.json`` and writes ``summary.json`` and ``summary.md``:
one row per target with what was measured, the peer measured in the same benchmark (or, where the peer cannot
run here, its figure and where it comes from), the target and whether it is met. Nothing in the table is typed
in: a row whose benchmark has not run says so, and a missed target is shown with its measured best.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMPLEIB = ROOT / "tests" / "data" / "compleib"
LARGE_PLANT_STATES = 10      # "large" COMPleib plants: at least this many states
SOF_WORST_RATIO = 1.01       # no plant more than 1 % above HIFOO's gamma
# where HIFOO's figures come from (tests/data/compleib/index.json): HIFOO 3.501 with its default options, which
# give it 3 random starts (options.nrand) and stop each at a 1e-3 norm of the smallest convex combination of its
# recent gradients (options.normtol), or after 1000 iterations; run in GNU Octave, not here
HIFOO_PEER = "HIFOO 3.501, default options (3 random starts, each stopped at a 1e-3 gradient-hull norm), recorded in " \
             "GNU Octave on a 2-core machine of this kind (not run here)"


@dataclass(frozen=True)
class TargetRow:
    """One target: what was measured against what was asked."""
    work: str
    measured: str
    peer: str
    target: str
    met: bool | None        # None: the benchmark behind the row has not run


def _load(folder: Path, name: str) -> dict | None:
    path = folder / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _missing(work: str, target: str, benchmark: str) -> TargetRow:
    return TargetRow(work, f"not measured (run `python -m benchmarks.{benchmark}`)", "", target, None)


def _simulation(sim: dict | None) -> TargetRow:
    work, target = "batch simulation, 1000 vehicles, float64, RK4", ">= 5e6 vehicle-steps/s"
    if sim is None:
        return _missing(work, target, "sim")
    size = sim["batch"]["sizes"]["1000"]
    rate = size["vehicle_steps_per_s"]
    load = sim["machine"].get("loadavg_start", [math.nan])[0]
    return TargetRow(work, f"{rate:.3g} vehicle-steps/s (2 threads, load {load:.1f}; one thread "
                           f"{size['one_thread']['vehicle_steps_per_s']:.3g})",
                     "crazyflow (JAX, CPU, float32, 12 states, no motors or filters), published for this machine "
                     "type: 2.4e6 Euler, 1.3e6 RK4 (JAX is not a dependency, so it is not run here)",
                     target, rate >= 5e6)


def _structured_attitude(structured: dict | None) -> TargetRow:
    work, target = "attitude structured design `reduced`, 10 starts", "< 1 s"
    if structured is None:
        return _missing(work, target, "structured")
    design = structured["attitude_reduced"]
    wall = design["wall_s_median"]
    screening, unscreened = design.get("screening"), design.get("unscreened")
    how = "" if not screening else (
        f", the random starts screened after {screening['screen_iter']} iterations as the config ships "
        f"({len(screening['abandoned_starts'])} abandoned)")
    without = "" if not unscreened else (
        f"; unscreened {unscreened['wall_s_median']:.2f} s, "
        + ("the same answer" if unscreened["same_answer"] else f"gamma {unscreened['gamma']:.6f}"))
    return TargetRow(work, f"{wall:.2f} s median on {design['workers']} cores "
                           f"({design['wall_s_one_core_median']:.2f} s on one), gamma {design['gamma']:.6f}"
                           f"{how}{without}",
                     "MATLAB systune: seconds (not run here); restarted Nelder-Mead on the same goals: 460 s, "
                     "gamma 1.1069 (docs/conventions.md)", target, wall < 1.0)


def _position_lmi(synth: dict | None) -> TargetRow:
    work, target = "position full-order LMI", "< 3 s, the LMI route solving the problem"
    if synth is None:
        return _missing(work, target, "run")
    row = synth["configs"]["position.yaml"]
    solved = row["lmi_failure"] is None
    return TargetRow(work, f"{row['lmi_s']:.2f} s, gamma {row['gamma_lmi_recomputed']:.5f}"
                           + ("" if solved else f", failed: {row['lmi_failure']}"),
                     f"Riccati (SLICOT via python-control hinfsyn) {row['riccati_s']:.2f} s, gamma "
                     f"{row['gamma_riccati']:.5f}", target, solved and row["lmi_s"] < 3.0)


def _paper_attitude_lmi(synth: dict | None) -> TargetRow:
    work, target = "attitude full-order LMI on the paper's plant", "within 0.1 % of the Riccati optimum"
    if synth is None or "paper_attitude_plant" not in synth:
        return _missing(work, target, "run")
    row = synth["paper_attitude_plant"]
    above = row["gamma_ratio_lmi_over_riccati"] - 1
    return TargetRow(work, f"gamma {row['gamma_lmi_recomputed']:.5f}, {100 * above:+.3f} % "
                           f"({row['lmi_s']:.2f} s)",
                     f"hinfsyn with a 1e-4 fictitious rate noise: {row['gamma_riccati_1e-4_rate_noise']:.5f}",
                     target, above <= 1e-3)


def _plant_states(name: str) -> int | None:
    path = COMPLEIB / f"{name}.npz"
    return int(np.load(path)["A"].shape[0]) if path.exists() else None


def _compleib(structured: dict | None) -> list[TargetRow]:
    work = "structured static output feedback, COMPleib"
    target = f"no plant above {SOF_WORST_RATIO:g} x HIFOO's gamma"
    large_target = f"plants with >= {LARGE_PLANT_STATES} states no slower than HIFOO"
    if structured is None:
        return [_missing(work, target, "structured"), _missing(work + ", large plants", large_target, "structured"),
                _time_to_hifoo(work + ", large plants, time to HIFOO's gamma", {})]
    sof = structured["compleib_static"]
    plants = {name: p for name, p in sof["plants"].items() if p.get("ratio") is not None}
    above = sorted(((p["ratio"], name) for name, p in plants.items() if p["ratio"] > SOF_WORST_RATIO), reverse=True)
    worst_ratio, worst = max((p["ratio"], name) for name, p in plants.items())
    measured = (f"{len(plants)} plants, geometric mean {sof['geomean_ratio']:.3f}, worst {worst} "
                f"{worst_ratio:.4f}" + ("; above the target: " + ", ".join(f"{n} {r:.4f}" for r, n in above)
                                        if above else ""))
    rows = [TargetRow(work, measured, f"{HIFOO_PEER}: {sof['hifoo_total_time_s']:.0f} s in total against our "
                                      f"{sof['total_time_s']:.0f} s", target, not above)]
    large = {name: p for name, p in plants.items() if (_plant_states(name) or 0) >= LARGE_PLANT_STATES
             and p.get("time_ratio") is not None}
    slower = sorted(((p["time_ratio"], name) for name, p in large.items() if p["time_ratio"] > 1), reverse=True)
    listed = ", ".join(f"{n} ({_plant_states(n)} states) {large[n]['time_s']:.1f} s against "
                       f"{large[n]['hifoo_time_s']:.1f} s{_bound(large[n])}" for _, n in slower)
    run_counts = {len(p["time_s_runs"]) for p in large.values() if "time_s_runs" in p}
    medians = f", medians of {run_counts.pop()} runs" if len(run_counts) == 1 else ""
    # a large plant whose design failed or was not reproducible has no time: it cannot count as "no slower"
    failed = sorted(name for name, p in sof["plants"].items()
                    if (_plant_states(name) or 0) >= LARGE_PLANT_STATES and p.get("error"))
    not_timed = "; failed: " + ", ".join(f"{n} ({sof['plants'][n]['error']})" for n in failed) if failed else ""
    few = {n: p["hifoo_start_count"] for n, p in large.items() if "time_s" in p.get("hifoo_start_count", {})}
    with_few = ""
    if few:
        timed = ", ".join(f"{n} {f['time_s']:.2f} s (gamma {f['ratio']:.4f} x)" for n, f in sorted(few.items()))
        with_few = f"; with HIFOO's 3 random starts and the zero controller ({timed})"
    starts = f", {sof['starts']} starts" if "starts" in sof else ""
    rows.append(TargetRow(work + ", large plants",
                          f"{len(large)} plants{starts}{medians}; " + (f"slower: {listed}" if slower else "none slower")
                          + with_few + not_timed, HIFOO_PEER, large_target, not slower and not failed))
    rows.append(_time_to_hifoo(work + ", large plants, time to HIFOO's gamma", large))
    return rows


def _bound(plant: dict) -> str:
    """What bounds a large plant's total time, from its one-core traces (benchmarks/structured.py, start_bounds):
    the quickest start's time to within 1 % of the design's gamma, which no run of these starts ending that close
    can beat, and the share of the starts' time spent after each had settled, which only a looser stop saves."""
    r = plant.get("one_core", {})
    if "own_within_1pct_s" not in r:
        return ""
    quickest = ("no single start comes within 1 % of the design's gamma" if r["own_within_1pct_s"] is None else
                f"the quickest start needs {r['own_within_1pct_s']:.2f} s of one core to come within 1 % of the "
                "design's gamma")
    return f" ({quickest}; {100 * r['settled_share']:.0f} % of the starts' time is spent settled, certifying)"


def _time_to_hifoo(work: str, large: dict) -> TargetRow:
    """HIFOO's time is the time to its own answer; ours runs on to a lower gamma. This row asks when our starts,
    run one after another on one core as HIFOO runs, first held a controller within 1 % of HIFOO's gamma."""
    target = f"within {SOF_WORST_RATIO:g} x HIFOO's gamma no later than HIFOO's time"
    runs = {name: p["one_core"] for name, p in large.items() if "one_core_s" in p.get("one_core", {})}
    failed = sorted(name for name, p in large.items() if "error" in p.get("one_core", {}))
    if not runs and not failed:
        return _missing(work, target, "structured")
    late = failed + [name for name, r in runs.items()
                     if r["to_within_1pct_s"] is None or r["to_within_1pct_s"] > large[name]["hifoo_time_s"]]

    def reached(t: float | None) -> str:
        return "never" if t is None else f"{t:.2f} s"

    def spread(r: dict) -> str:
        times = r.get("to_within_1pct_s_runs")
        return "" if not times else " (median of " + ", ".join(reached(t) for t in times) + ")"

    def held(r: dict, hifoo_gamma: float) -> str:
        # what a run stopped at HIFOO's time would return: the trade-off of stopping as early as HIFOO does
        value = r.get("value_at_reference_time")
        return "" if value is None else f"; held at HIFOO's time: {value / hifoo_gamma:.4f} x"

    listed = "; ".join(f"{n} {reached(r['to_within_1pct_s'])}{spread(r)} against {large[n]['hifoo_time_s']:.1f} s "
                       f"({r['one_core_s']:.1f} s to the end, gamma {r['gamma'] / large[n]['hifoo_gamma']:.4f} x"
                       f"{held(r, large[n]['hifoo_gamma'])})" for n, r in sorted(runs.items()))
    listed += "".join(f"; {n}: the one-core run failed ({large[n]['one_core']['error']})" for n in failed)
    return TargetRow(work, f"one core, the compiled code loaded as at start-up: {listed}",
                     HIFOO_PEER, target, not late)


def _identification(identify: dict | None) -> TargetRow:
    work, target = "identification of a 60 s log at 500 Hz", "< 0.3 s"
    if identify is None:
        return _missing(work, target, "identify")
    case = identify["generator_60s_500Hz_delay_6ms"]
    ours, peer = case["ours"], case["generic_17_variables"]
    return TargetRow(work, f"{ours['median_s']:.3f} s median ({ours['cpu_median_s']:.3f} s CPU, load "
                           f"{identify['machine']['loadavg_start'][0]:.1f})",
                     f"the paper's formulation in scipy least_squares: {peer['median_s']:.2f} s "
                     f"({peer['time_ratio_to_ours']:.1f} x ours)", target, ours["median_s"] < 0.3)


def _tests(tests: dict | None) -> list[TargetRow]:
    works = {"fast": "the test suite, fast tier", "full": "the test suite, all tests"}
    targets = {"fast": "< 60 s", "full": "< 360 s idle"}
    rows = []
    for tier in ("fast", "full"):
        run = (tests or {}).get("tiers", {}).get(tier)
        if run is None:
            rows.append(_missing(works[tier], targets[tier], "tests"))
            continue
        rows.append(TargetRow(works[tier], f"{run['wall_s']:.0f} s wall, {run['cpu_s']:.0f} s CPU, "
                                           f"{run['counts'].get('passed', 0)} passed, exit {run['exit_code']} "
                                           f"(load {run['load_average_start'][0]:.1f})",
                              "", targets[tier], bool(run["within_target"]) and run["exit_code"] == 0))
    return rows


def summarize(folder: Path) -> list[TargetRow]:
    """Every target row from the benchmark outputs in ``folder``.

    Parameters
    ----------
    folder : pathlib.Path
        Where ``make bench`` wrote its JSON files.

    Returns
    -------
    list of TargetRow
    """
    structured, synth = _load(folder, "structured"), _load(folder, "synth")
    return [_simulation(_load(folder, "sim")), _structured_attitude(structured), _position_lmi(synth),
            _paper_attitude_lmi(synth), *_compleib(structured), _identification(_load(folder, "identify")),
            *_tests(_load(folder, "tests"))]


def _markdown(rows: list[TargetRow]) -> str:
    verdict = {True: "met", False: "**not met**", None: "not run"}
    lines = ["| work | measured | peer | target | |", "|---|---|---|---|---|"]
    lines += [f"| {r.work} | {r.measured} | {r.peer} | {r.target} | {verdict[r.met]} |" for r in rows]
    return "\n".join(lines) + "\n"


def _machine_note(identify: dict | None) -> str:
    """How fast this machine is, read off a peer whose code never changes: the generic solver of the
    identification benchmark, against its time on the machine the targets were set on."""
    if identify is None:
        return ""
    from benchmarks.identify import PEER_IDLE_S

    peer = identify["generator_60s_500Hz_delay_6ms"]["generic_17_variables"]["median_s"]
    return (f"\nMachine speed: the identification peer (scipy least_squares, code that never changes here) took "
            f"{peer:.2f} s on this machine against {PEER_IDLE_S} s on the machine the targets were set on "
            f"({peer / PEER_IDLE_S:.2f}x its time). Every row is judged on this machine's own measurement.\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    args = parser.parse_args()
    rows = summarize(args.out)
    (args.out / "summary.json").write_text(json.dumps([asdict(r) for r in rows], indent=1))
    table = _markdown(rows) + _machine_note(_load(args.out, "identify"))
    (args.out / "summary.md").write_text(table)
    print(table, end="")


if __name__ == "__main__":
    main()

"""``make bench``, the test suite: wall and CPU time of both tiers, each run once in a subprocess.

* the fast tier, ``pytest -m "not slow" -n 2`` as ``make test-fast`` runs it (target under 60 s);
* the full suite, ``pytest -n 2 --dist loadgroup`` as ``make test`` runs it (target under 360 s on an idle machine).

CPU time is that of the pytest process and every process it waited for (``resource.RUSAGE_CHILDREN``: the
design workers and subprocesses the tests start count too). The load average at the start and end of each run
says whether the machine was idle (timings of a loaded machine are not comparable). Test counts come from
pytest's summary line. Writes results/bench/tests.json.
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.sim import _loadavg, _machine

ROOT = Path(__file__).resolve().parents[1]
TIERS = {"fast": {"args": ["-m", "not slow", "-n", "2"], "target_s": 60.0},
         "full": {"args": ["-n", "2", "--dist", "loadgroup"], "target_s": 360.0}}
RAN = ("passed", "failed", "skipped", "error", "errors", "xfailed", "xpassed")   # words of tests that were run


def _counts(text: str) -> dict[str, int]:
    """``{"passed": 306, "skipped": 1, ...}`` from pytest's last summary line."""
    lines = [line for line in text.splitlines() if re.search(r"\d+ (passed|failed|error)", line)]
    return {word: int(n) for n, word in re.findall(r"(\d+) (\w+)", lines[-1])} if lines else {}


def run_tier(name: str) -> dict:
    """One run of a tier: wall and CPU seconds, counts, exit code, load average before and after."""
    tier = TIERS[name]
    cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *tier["args"]]
    load_start = _loadavg()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    counts = _counts(proc.stdout)
    print(f"{name}: {wall:.1f} s wall, {cpu:.1f} s CPU, {counts} (target {tier['target_s']:g} s), "
          f"exit {proc.returncode}")
    return {"command": " ".join(["python", *cmd[1:]]), "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "tests": sum(n for word, n in counts.items() if word in RAN), "counts": counts,
            "exit_code": proc.returncode, "target_wall_s": tier["target_s"], "within_target": wall < tier["target_s"],
            "load_average_start": load_start, "load_average_end": _loadavg(),
            "summary": proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--tier", choices=[*TIERS, "both"], default="both")
    args = parser.parse_args()
    names = list(TIERS) if args.tier == "both" else [args.tier]
    report = {"machine": _machine(), "tiers": {name: run_tier(name) for name in names},
              "targets_s": {name: TIERS[name]["target_s"] for name in TIERS}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "tests.json").write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {args.out / 'tests.json'}")
    if any(t["exit_code"] != 0 for t in report["tiers"].values()):
        sys.exit(1)


if __name__ == "__main__":
    main()

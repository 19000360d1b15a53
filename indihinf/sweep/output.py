"""What a sweep writes: ``sweep.json`` (per controller: failure rate with its interval, percentiles, the worst
sample), ``samples.csv`` (every flight), ``junit.xml`` (one test case per controller, for CI) and two figures."""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from indihinf.config import canonical_dump
from indihinf.sweep.engine import FIELDS, SweepRun
from indihinf.sweep.stats import clopper_pearson, percentiles

METRICS = ("peak_deviation", "max_tilt_rad", "saturation_s")


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summarize(run: SweepRun) -> dict:
    """The ``sweep.json`` document: everything in it is a function of the config and the code only (no times,
    no engine), so that any engine and any number of workers write the same file."""
    plan, flights = run.plan, run.flights
    cfg = plan.config
    col = {f: i for i, f in enumerate(FIELDS)}
    names, values = plan.samples.names, plan.samples.values
    controllers = {}
    for c, name in enumerate(plan.controllers):
        rows = flights[:, c, :]
        failed = rows[:, col["failed"]].astype(bool)
        diverged = rows[:, col["diverged"]].astype(bool)
        rate = clopper_pearson(int(failed.sum()), len(rows), cfg.check.confidence)
        peak = rows[:, col["peak_deviation"]]
        worst = int(np.argmax(np.where(np.isfinite(peak), peak, np.inf)))
        entry = {
            "failure_rate": rate.to_dict(),
            "causes": {"diverged": int(diverged.sum()),
                       "saturated": int((rows[:, col["saturation_s"]] > cfg.failure.max_saturated_s).sum()),
                       "tilt": int((rows[:, col["max_tilt_rad"]] > cfg.failure.max_tilt_rad).sum())},
            "metrics": {m: percentiles(rows[:, col[m]]) for m in METRICS},
            "worst_sample": {"index": worst, "parameters": dict(zip(names, map(float, values[worst]))),
                             "seed": int(plan.samples.seeds[worst]),
                             **{m: _finite(float(rows[worst, col[m]])) for m in METRICS},
                             "diverged": bool(diverged[worst])},
        }
        limit = cfg.check.max_failure_rate.get(name)
        if limit is not None:
            entry["check"] = {"max_failure_rate": limit, "passed": rate.upper <= limit}
        controllers[name] = entry
    return {
        "format_version": 1, "kind": "indihinf.sweep", "name": cfg.name, "key": plan.key,
        "scenario": plan.scenario.name, "samples": len(plan.samples), "seed": cfg.seed, "sampler": cfg.sampler,
        "chunk_size": cfg.chunk_size, "flights": int(flights.shape[0] * flights.shape[1]),
        "vehicle_steps": int(flights.shape[0] * flights.shape[1] * plan.batch.n_steps),
        "parameters": {p.name: p.to_dict() for p in plan.parameters},
        "failure": canonical_dump(cfg.failure), "controllers": controllers, "config": canonical_dump(cfg),
    }


def failed_checks(summary: dict) -> list[str]:
    return [f"{name}: failure rate up to {c['failure_rate']['upper']:.3g} (at {c['failure_rate']['confidence']:.0%}) "
            f"above the allowed {c['check']['max_failure_rate']:.3g}"
            for name, c in summary["controllers"].items() if c.get("check") and not c["check"]["passed"]]


def _csv(run: SweepRun) -> str:
    plan = run.plan
    buf = io.StringIO()
    header = ["sample", "seed", *plan.samples.names] + [f"{c}.{f}" for c in plan.controllers for f in FIELDS]
    buf.write(",".join(header) + "\n")
    flat = run.flights.reshape(len(plan.samples), -1)
    for i in range(len(plan.samples)):
        cells = [str(i), str(int(plan.samples.seeds[i]))] + [repr(float(v)) for v in plan.samples.values[i]]
        cells += ["" if not math.isfinite(v) else repr(float(v)) for v in flat[i]]
        buf.write(",".join(cells) + "\n")
    return buf.getvalue()


def _junit(summary: dict) -> str:
    cases = []
    for name, c in summary["controllers"].items():
        r = c["failure_rate"]
        text = (f"{r['failures']} of {r['flights']} flights failed: rate {r['rate']:.4g}, "
                f"{r['confidence']:.0%} interval [{r['lower']:.4g}, {r['upper']:.4g}]")
        body = ""
        if c.get("check") and not c["check"]["passed"]:
            message = f"upper bound {r['upper']:.4g} > {c['check']['max_failure_rate']}"
            body = f"<failure message={quoteattr(message)}>{escape(text)}</failure>"
        elif not c.get("check"):
            body = "<skipped message=\"no max_failure_rate set for this controller\"/>"
        cases.append(f"  <testcase classname={quoteattr('indihinf.sweep.' + summary['name'])} "
                     f"name={quoteattr(name)}>{body}<system-out>{escape(text)}</system-out></testcase>")
    failures = sum("<failure" in c for c in cases)
    skipped = sum("<skipped" in c for c in cases)
    return (f"<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<testsuite name={quoteattr(summary['name'])} "
            f"tests=\"{len(cases)}\" failures=\"{failures}\" skipped=\"{skipped}\" errors=\"0\">\n"
            + "\n".join(cases) + "\n</testsuite>\n")


def _figures(run: SweepRun, folder: Path) -> None:
    import matplotlib.pyplot as plt

    from indihinf.plotting import COLORS, LABELS

    plan = run.plan
    col = {f: i for i, f in enumerate(FIELDS)}
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for c, name in enumerate(plan.controllers):
        peak = np.sort(run.flights[:, c, col["peak_deviation"]])
        ax.step(peak, np.arange(1, peak.size + 1) / peak.size, where="post", color=COLORS.get(name),
                label=LABELS.get(name, name))
    ax.set_xscale("log")
    ax.set_xlabel(f"peak deviation ({plan.scenario.metrics.axis})")
    ax.set_ylabel("fraction of flights at or below")
    ax.set_title(f"{plan.config.name}: {len(plan.samples)} samples (diverged flights at the right, off scale)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(folder / "cdf.png", dpi=110)
    plt.close(fig)

    names = plan.samples.names
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 3.8), squeeze=False)
    edges_n = 12
    for j, (ax, pname) in enumerate(zip(axes[0], names)):
        x = plan.samples.values[:, j]
        edges = np.linspace(x.min(), x.max(), edges_n + 1)
        which = np.clip(np.digitize(x, edges) - 1, 0, edges_n - 1)
        centres = (edges[:-1] + edges[1:]) / 2
        for c, name in enumerate(plan.controllers):
            failed = run.flights[:, c, col["failed"]]
            rate = [failed[which == b].mean() if np.any(which == b) else np.nan for b in range(edges_n)]
            ax.plot(centres, rate, "o-", color=COLORS.get(name), label=LABELS.get(name, name), ms=3)
        ax.set_xlabel(pname)
        ax.set_ylabel("failure rate")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "failure_vs_parameters.png", dpi=110)
    plt.close(fig)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_sweep_outputs(run: SweepRun, out: Path) -> dict:
    """Write sweep.json, samples.csv, junit.xml and the figures into ``out``; returns the summary."""
    out = Path(out)
    summary = summarize(run)
    _write_atomic(out / "samples.csv", _csv(run))
    _write_atomic(out / "junit.xml", _junit(summary))
    _figures(run, out)
    _write_atomic(out / "sweep.json", json.dumps(summary, indent=1) + "\n")
    return summary

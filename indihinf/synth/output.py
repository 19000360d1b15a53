"""Writing the results of ``indihinf synth``: synth.json, figures and a Markdown summary.

Everything is written to a scratch folder beside ``out_dir`` that replaces it in one step when complete, so
a failure or a kill never leaves partial files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from indihinf.outdir import atomic_folder
from indihinf.synth.design import DesignResult, result_to_dict


def _jsonable(value):
    """JSON has no inf/NaN: they are written as null (an infinite margin, an unstable loop's norm)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item"):  # numpy scalars
        return _jsonable(value.item())
    return value


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return "inf" if math.isinf(x) else f"{x:.4g}"
    return str(x)


def _structured_lines(name: str, dc) -> list[str]:
    """What a structured design did: each goal (soft/hard, active), gamma, effort, the certificate."""
    info = dc.synthesis
    cert = info["certificate"]
    ok = sum(1 for s in info["per_start"] if s["stable"])
    abandoned = sum(1 for s in info["per_start"] if s["status"].startswith("abandoned"))
    screened = f", {abandoned} abandoned by the screening" if abandoned else ""
    lines = [f"- `{name}` ({info['structure']}): gamma {info['gamma']:.6g} (max of the soft goals, recomputed); "
             f"{info['starts']} starts (seed {info['seed']}, {ok} stabilizing{screened}, best: start "
             f"{info['best_start']}), "
             f"{info['iterations']} iterations in {info['time_s']:.2f} s on {info['workers']} worker(s); "
             f"certificate: min-norm subgradient {cert['min_norm_subgradient']:.2e} "
             f"(relative {cert['relative']:.1e}) over {cert['active_pieces']} active pieces"]
    goals = ", ".join(f"{g} = {v['value']:.5g} ({'hard' if v['hard'] else 'soft'}{', active' if v['active'] else ''})"
                      for g, v in info["goals"].items())
    lines.append(f"  - goals: {goals}")
    blocks = "; ".join(f"{b} = {v['transfer']}" if "transfer" in v else
                       f"{b}: " + ", ".join(f"{k} = {x:.6g}" for k, x in v.items()) for b, v in info["blocks"].items())
    lines.append(f"  - blocks: {blocks}")
    return lines


def summary_markdown(result: DesignResult) -> str:
    lines = [f"# indihinf synth: {result.source}", ""]
    if result.model is not None:
        lines += [f"Loop: **{result.model.loop}**; design plant G(s) of order {result.model.design_plant_order}, "
                  f"generalized plant P(s) of order {result.plant.nx}.", ""]
    goal_names = sorted({g for dc in result.controllers.values() for g in dc.analysis.goals})
    head = ["controller", "order", "stacked gamma", *goal_names, "GM (dB)", "PM (deg)", "disk margin",
            "discrete stable"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, dc in result.controllers.items():
        a, m = dc.analysis, dc.analysis.margins
        row = [name, str(dc.continuous.order), _fmt(a.gamma_stacked), *(_fmt(a.goals[g].value) for g in goal_names),
               _fmt(m.gain_margin_db) if m else "-", _fmt(m.phase_margin_deg) if m else "-",
               _fmt(m.disk_margin) if m else "-",
               _fmt(dc.discrete_check.stable) if dc.discrete_check else "-"]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    for name, dc in result.controllers.items():
        if dc.residualization:
            r = dc.residualization
            poles = ", ".join(f"{p.real:.3g}" for p in r.removed_poles)
            lines.append(f"- `{name}`: residualized poles faster than {r.max_frequency_rad_s:.4g} rad/s ({poles}); "
                         f"stacked gamma {r.gamma_before:.5g} -> {r.gamma_after:.5g}.")
        if dc.discrete_check:
            d = dc.discrete_check
            lines.append(f"- `{name}` at dt = {dc.discrete.dt:g} s (Tustin): sampled loop "
                         f"{'stable' if d.stable else 'UNSTABLE'}, stacked gamma {_fmt(d.gamma_stacked)}.")
        if dc.structure == "structured":
            lines += _structured_lines(name, dc)
        for note in dc.synthesis.get("notes", []):
            lines.append(f"- `{name}` synthesis: {note}")
        for w in dc.warnings:
            lines.append(f"- **warning** `{name}`: {w}")
    lines.append("")
    lines.append("Goal values are H-infinity norms of single channels of the weighted closed loop (eq. 5), "
                 "recomputed from the returned controllers; a value <= 1 meets the template.")
    return "\n".join(lines) + "\n"


SYNTH_FILES = ("synth.json", "summary.md", "sensitivities.png")


def write_synth_outputs(result: DesignResult, out_dir: Path) -> list[Path]:
    """Write synth.json, summary.md and (for configs) the sensitivity figure into ``out_dir``.

    The files are written to a scratch folder that then replaces ``out_dir`` in one step
    (``indihinf.outdir.atomic_folder``): a failure or a kill leaves the previous result; other files in
    ``out_dir`` are kept.
    """
    from indihinf.synth.figures import sensitivity_figure

    out_dir = Path(out_dir)
    with atomic_folder(out_dir, owned=SYNTH_FILES) as tmp:
        (tmp / "synth.json").write_text(json.dumps(_jsonable(result_to_dict(result)), indent=1) + "\n")
        (tmp / "summary.md").write_text(summary_markdown(result))
        if result.config is not None:
            sensitivity_figure(result, tmp / "sensitivities.png")
        written = sorted(out_dir / f.name for f in tmp.iterdir())
    return written

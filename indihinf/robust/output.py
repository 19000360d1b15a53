"""Writing ``indihinf robust``'s results: robust.json, summary.md and the worst-case |S_di| figure, moved into
the output folder only when all are complete."""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path

from indihinf.errors import InputError
from indihinf.robust.analysis import RobustResult
from indihinf.synth.output import _jsonable


def _fmt(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{x:.4g}"


def summary_markdown(result: RobustResult) -> str:
    """One line per controller: disk margin, robust stability margin bracket, worst goals."""
    box = ", ".join(f"{p.name} [{p.low:g}, {p.high:g}]" for p in result.box.parameters)
    lines = [f"# Robustness of {result.config.name} over {box}", "",
             "| controller | disk margin (input) | phase margin (deg) | stability margin (certified .. found) | "
             "destabilizing point | worst We_S | worst Wd_S_di | worst KS | worst S_n |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, c in result.controllers.items():
        m, d = c.margins.input, c.destabilizing
        point = ", ".join(f"{k} {v:.3g}" for k, v in d.point.items()) if d.point else "none found"
        worst = " | ".join(_fmt(c.worst_case[g].value) for g in ("We_S", "Wd_S_di", "KS", "S_n"))
        lines.append(f"| {name} | {m.disk_margin:.3f} | {m.phase_margin_deg:.1f} | {_fmt(c.certified_scaling)} .. "
                     f"{_fmt(d.scaling)} | {point} | {worst} |")
    flights = [(name, f) for name, c in result.controllers.items() for f in c.flights]
    if flights:
        lines += ["", "Nonlinear flights at the points that carry the verdicts:", ""]
        for name, f in flights:
            point = ", ".join(f"{k} {v:.3g}" for k, v in f.flight.point.items())
            verdict = "lost stability" if f.flight.lost_stability else "stable"
            lines.append(f"- {name} at {point} ({f.why}): predicted {'stable' if f.predicted_stable else 'unstable'}"
                         f", flew {verdict} (peak roll {f.flight.peak_roll_rad:.3g} rad, saturated "
                         f"{f.flight.saturation_s:.2f} s){'' if f.agrees else ' - DISAGREES'}")
    lines += ["", "Stability margin: the largest scaling of the box about the nominal point with every point stable; "
              "certified by the mixed mu upper bound, bounded above by the destabilizing point found. A worst case "
              "'inf' means the box holds an unstable point."]
    return "\n".join(lines) + "\n"


def write_robust_outputs(result: RobustResult, out_dir: Path) -> list[Path]:
    """robust.json, summary.md and s_di_worst_case.png into ``out_dir``."""
    from indihinf.robust.figures import worst_case_s_di_figure

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: is a file, not a folder")
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out_dir.parent, prefix=f".{out_dir.name}.tmp") as tmp:
            tmp = Path(tmp)
            (tmp / "robust.json").write_text(json.dumps(_jsonable(result.to_dict()), indent=1) + "\n")
            (tmp / "summary.md").write_text(summary_markdown(result))
            worst_case_s_di_figure(result, tmp / "s_di_worst_case.png")
            out_dir.mkdir(exist_ok=True)
            written = []
            for f in sorted(tmp.iterdir()):
                shutil.move(str(f), out_dir / f.name)
                written.append(out_dir / f.name)
    except OSError as exc:
        raise InputError(f"--out {out_dir}: cannot write there ({exc.strerror or exc})") from None
    return written

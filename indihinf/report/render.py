"""The report of a run (``indihinf report DIR``): one self-contained HTML file (figures embedded) and its Markdown
twin (figures linked), from the run's files only; with ``check``, also summary.json for CI."""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path


from indihinf.errors import InputError
from indihinf.runfolder import load_run
from indihinf.report.claims import Check, RunFiles, claim_checks, goal_checks, identification_check

GOALS = ("We_S", "Wd_S_di", "KS", "S_n")


@dataclass(frozen=True)
class Figure:
    path: Path      # relative to the run folder
    caption: str


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]
    verdict_column: int | None = None   # coloured holds / does not hold in HTML


@dataclass(frozen=True)
class Section:
    title: str
    text: str = ""
    tables: tuple[Table, ...] = ()
    figures: tuple[Figure, ...] = ()
    details: str = ""   # long material (discrete coefficients), folded in HTML


def _fmt(x, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        return "inf" if x == float("inf") else f"{x:.{digits}g}"
    return str(x)


def _discrete_transfer(transfer: dict) -> list[str]:
    """K(z) per input as numerator/denominator in powers of z (the discrete Tustin form flown at 500 Hz), as
    synth.json gives it."""
    return [f"{name}: [{', '.join(f'{c:.6g}' for c in tf['num'])}] / [{', '.join(f'{c:.6g}' for c in tf['den'])}]"
            for name, tf in transfer.items()]


def _check_rows(checks: list[Check]) -> list[list[str]]:
    rows = []
    for c in checks:
        unit = f" {c.unit}" if c.unit else ""
        if len(c.measured) > 4:  # a bound over many flights: the one nearest to it says whether it holds
            measured = f"worst {c.worst}: {_fmt(c.measured[c.worst])}{unit} (of {len(c.measured)} flights)"
        else:
            measured = ", ".join(f"{k} {_fmt(v)}{unit}" for k, v in c.measured.items())
        verdict = ("holds" if c.passed else "does not hold") + (" by construction" if c.by_construction else "") \
            + (" (required)" if c.required else "")
        threshold = c.threshold + (f" (tolerance: {c.tolerance})" if c.tolerance else "")
        rows.append([c.statement, c.paper_value, measured, threshold, verdict, c.note])
    return rows


def _design_section(files: RunFiles, design: str) -> Section:
    doc = files.synth(design)
    rows, details = [], []
    for name, c in doc["controllers"].items():
        m, bw = c.get("margins") or {}, c.get("bandwidth") or {}
        rows.append([name, c["structure"], str(c["order"]), _fmt(c["gamma"])]
                    + [_fmt(c["goals"].get(g, {}).get("value")) for g in GOALS]
                    + [_fmt(m.get("gain_margin_db"), 3), _fmt(m.get("phase_margin_deg"), 3),
                       _fmt(m.get("disk_margin"), 3), _fmt(bw.get("omega_B_S_rad_s"), 3),
                       _fmt((c.get("discrete_check") or {}).get("stable"))])
        if c.get("discrete_transfer"):
            details += [f"{design} / {name} (order {c['order']}, dt = {c['discrete']['dt']} s):"] + \
                       [f"    {line}" for line in _discrete_transfer(c["discrete_transfer"])]
    table = Table(["controller", "structure", "order", "stacked gamma", *GOALS, "GM (dB)", "PM (deg)", "disk margin",
                   "omega_B (rad/s)", "sampled loop stable"], rows)
    inner = f", attitude loop `{doc['inner_controller']}` closed inside" if doc.get("inner_controller") else ""
    plant = (doc.get("config") or {}).get("plant") or {}
    if plant.get("identified") and plant.get("tau_m_s"):
        inner += f", tau_m = {plant['tau_m_s']:.5g} s from this run's identification"
    text = (f"Loop `{doc['loop']}`, design plant order {doc.get('design_plant_order')}{inner}. Goal values are "
            f"the H-infinity norms of eq. (5), recomputed from each returned controller (<= 1 meets the template).")
    paper_figure = {"attitude": "Fig. 6", "position": "Fig. 9"}.get(doc["loop"], "")
    like = f"the paper's {paper_figure}" if design.startswith("simulation/") else \
        f"laid out as the paper's {paper_figure}; the paper shows no figure of this design"
    fig = Figure(Path("designs") / design / "sensitivities.png", f"{design}: closed-loop sensitivities ({like})")
    return Section(f"Design {design}", text, (table,), (fig,), "\n".join(details))


def _scenario_section(files: RunFiles, scenario: str) -> Section:
    m = files.metrics(scenario)
    gain = m.get("improvement_percent", {})
    rows = [[name, _fmt(c["peak_deviation"]), _fmt(c["rms_deviation"]), _fmt(gain.get(name), 3),
             _fmt(c["max_pitch_cmd_rad"], 3), _fmt(c["max_tilt_rad"], 3), _fmt(c["saturation_s"], 3)]
            for name, c in m["controllers"].items()]
    unit = m["unit"]
    table = Table(["controller", f"peak deviation ({unit})", f"rms deviation ({unit})", "vs pd (%)",
                   "max pitch cmd (rad)", "max tilt (rad)", "saturated (s)"], rows)
    text = f"{m['figure'] or ''}: deviation of `{m['axis']}` in the disturbance windows; seed {m['seed']}."
    return Section(f"Scenario {scenario}", text, (table,),
                   (Figure(Path("scenarios") / scenario / "figure.png", f"{scenario} ({m['figure']})"),))


def _identification_section(files: RunFiles) -> Section | None:
    result = identification_check(files)
    if result is None:
        return None
    rows = [["tau_m (s)", _fmt(result["tau_m_s"], 5), _fmt(result["tau_m_truth_s"], 5),
             f"{result['tau_m_error_percent']:+.2f} %"],
            ["G12 (relative Frobenius error)", "", "", f"{result['G12_error_percent']:.2f} %"],
            ["command delay (s)", _fmt(result["delay_s"], 3), "0 (the simulator's)", ""]]
    fits = ", ".join(f"{k} {v:.1f} %" for k, v in result["fit_percent"].items())
    warn = ("; warnings: " + "; ".join(result["warnings"])) if result["warnings"] else ""
    return Section("Identification (Sec. V-A)", f"An identification flight of the simulator, identified from its "
                   f"onboard-style log and compared with the simulator's truth. Fit: {fits}{warn}.",
                   (Table(["quantity", "identified", "truth", "error"], rows),),
                   (Figure(Path("identification") / "fit.png", "measured against predicted increments (eq. 22)"),
                    Figure(Path("identification") / "residual_spectrum.png", "residual spectrum")))


def _unbounded(x):
    """robust.json writes inf as null."""
    return float("inf") if x is None else x


def _point_text(point: dict | None) -> str:
    return ", ".join(f"{k} {_fmt(v, 3)}" for k, v in point.items()) if point else "none found"


def _coverage_text(cert: dict | None) -> str:
    """How the mu certificate covers the frequency axis (robust.json's stability_margin.certificate)."""
    if not cert:
        return "grid points only"
    if not cert.get("covered", False):
        return f"not covered ({cert.get('reason', 'interval left')})"
    return (f"0 to infinity (grid {_fmt(cert['omega_min_rad_s'], 2)}-{_fmt(cert['omega_max_rad_s'], 2)} rad/s, "
            f"{cert['grid_points']} points; LMI solves in the last step: {cert['lmi_solves']}, the other scalings "
            f"reused; {cert['eigenvalue_checks']} eigenvalue checks, frequencies at most "
            f"{_fmt(100 * (cert['max_step_ratio'] - 1), 2)} % apart; largest bound {_fmt(cert['worst_bound'], 4)})")


def _front_section(design: str, folder: Path, out: Path) -> tuple[str, Figure] | None:
    """The robust front a robust stage copied (``front/front.json`` and ``.png``), as a sentence and a figure."""
    path = out / folder / "front" / "front.json"
    if not path.is_file():
        return None
    try:
        rows = json.loads(path.read_text())
        meets = [r for r in rows if r.get("meets")]
        margins = [r["nominal_disk_margin"] for r in rows]
        peaks = [_unbounded(r["worst_peak_ratio"]) for r in rows]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a robust front ({type(exc).__name__})") from None
    text = (f" The robust front of {design} (`{folder / 'front' / 'front.png'}`, computed by `python -m "
            f"benchmarks.structured --front`, not by this run, and copied by the stage): {len(rows)} designs, nominal "
            f"disk margin {_fmt(min(margins), 3)}-{_fmt(max(margins), 3)}, worst peak over the box "
            f"{_fmt(min(peaks), 3)}-{_fmt(max(peaks), 3)} times the PD's; {len(meets)} meet every requirement.")
    return text, Figure(folder / "front" / "front.png", f"{design}: robust front, nominal disk margin against "
                        f"the worst-case disturbance rejection over the box")


def _robustness_section(out: Path, design: str) -> Section | None:
    """Per controller: margins, worst-case goals, robust stability margin (both bounds, gap and how the mu
    certificate covers the frequency axis), the worst-case |S_di| figure and the robust front, from
    ``robust/<design>/`` (the robust stage, or ``indihinf robust --out``) when the run has one."""
    folder = Path("robust") / design
    path = Path(out) / folder / "robust.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
        box = ", ".join(f"{k} [{_fmt(v['min'], 3)}, {_fmt(v['max'], 3)}]" for k, v in doc["box"]["parameters"].items())
        margin_rows, worst_rows = [], []
        for name, c in doc["controllers"].items():
            m, sm = c["margins"]["input"], c["stability_margin"]
            lower, upper = _unbounded(sm["lower"]), _unbounded(sm["upper"])
            margin_rows.append([name, _fmt(m["disk_margin"], 3), _fmt(m["disk_gain_margin_db"], 3),
                                _fmt(m["disk_phase_margin_deg"], 3), _fmt(m["phase_margin_deg"], 3),
                                _fmt(lower, 3), _fmt(upper, 3), _fmt(_unbounded(sm["gap"]), 2),
                                _fmt(sm["robustly_stable_over_box"]), _point_text(sm["destabilizing_point"]["point"]),
                                _coverage_text(sm.get("certificate"))])
            cells = []
            for g in GOALS:
                w = c["worst_case"][g]
                value = _fmt(_unbounded(w["value"]), 3) if w["stable_at_point"] else "inf (unstable)"
                freq = "" if w["peak_frequency_rad_s"] is None else f", {_fmt(w['peak_frequency_rad_s'], 3)} rad/s"
                cells.append(f"{_fmt(w['nominal_value'], 3)} -> {value} at {_point_text(w['point'])}{freq}")
            worst_rows.append([name, *cells])
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a robust.json of 'indihinf robust' ({type(exc).__name__})") from None
    margins = Table(["controller", "disk margin (input)", "disk GM (dB)", "disk PM (deg)", "PM (deg)",
                     "stability margin, certified", "stability margin, found", "gap", "robustly stable over the box",
                     "destabilizing point", "certificate over frequency"], margin_rows)
    worst = Table(["controller", *[f"{g}: nominal -> worst, where, peak" for g in GOALS]], worst_rows)
    text = (f"Over the box {box}. The stability margin is the largest scaling of the box about its nominal point "
            f"with every point stable: certified (lower bound) by the mixed mu upper bound with D-G scalings, found "
            f"(upper bound) at the destabilizing point, the smallest scaling with an unstable point; the gap is their "
            f"difference. Worst cases of the eq. (5) goals are maximized over the box (inf: the box holds an "
            f"unstable point). Computed by this run's robust stage (`indihinf robust` on the design's synth.json).")
    figures = [Figure(folder / "s_di_worst_case.png", f"{design}: |S_di| at the nominal point and its worst case "
                      f"over the box (or the part of it the mu bound certifies), and the mu upper bound")]
    front = _front_section(design, folder, Path(out))
    if front is not None:
        text += front[0]
        figures.append(front[1])
    return Section(f"Robustness {design}", text, (margins, worst), tuple(figures))


def _claims_summary(claims: list[Check]) -> str:
    """How many of the reproduced claims hold; claims fixed by the configuration are counted apart."""
    measured = [c for c in claims if not c.by_construction]
    fixed = [c for c in claims if c.by_construction]
    return (f"{sum(c.passed for c in measured)} of {len(measured)} reproduced claims hold"
            + (f"; {len(fixed)} more rows follow from the configuration (the block types, the order of P(s)) and "
               f"are not counted as reproduced: {sum(c.passed for c in fixed)} of them hold by construction"
               if fixed else "") + ". Rise times are 10-90 % unless a row says 0-100 %.")


def _setup_text(config: dict) -> str:
    """The disturbance and the INDI options of a flown scenario, from its resolved config."""
    steps = config.get("disturbances") or []
    kinds = sorted({d["kind"] for d in steps})
    units = {"force": "N", "torque": "N m", "attitude_input": "rad/s^2", "position_input": "m/s^2"}
    amplitudes = [max(abs(v) for v in d["value"]) for d in steps]
    text = (f"{'/'.join(kinds)} {min(amplitudes):.3g}-{max(amplitudes):.3g} {units.get(kinds[0], '')}"
            if steps else "wind")
    indi = config.get("indi") or {}
    options = [f"{k} {indi[k]}" for k in ("thrust_estimate", "thrust_increment", "actuator_feedback") if k in indi]
    return text + (f"; {', '.join(options)}" if options else "")


def _ablation_section(files: RunFiles, table: dict) -> Section:
    """One claim of the paper on variants of its scenario: each row a flight of this run."""
    rows = []
    for row in table["rows"]:
        m = files.metrics(row["scenario"])
        flown = m["controllers"]
        c, ref = flown.get(row["controller"]), flown.get(row["reference"])
        if c is None or ref is None:
            raise InputError(f"ablation '{table['title']}': scenario {row['scenario']} has no controller "
                             f"'{row['controller'] if c is None else row['reference']}'")
        gain = 100 * (1 - c["peak_deviation"] / ref["peak_deviation"]) if ref["peak_deviation"] > 0 else None
        rows.append([row["label"], f"`{row['scenario']}`", _setup_text(m.get("config") or {}), m["vehicle"],
                     f"{_fmt(ref['peak_deviation'], 3)} {m['unit']}", f"{_fmt(c['peak_deviation'], 3)} {m['unit']}",
                     _fmt(gain, 3), _fmt(max(ref["max_pitch_cmd_rad"], c["max_pitch_cmd_rad"]), 3),
                     _fmt(max(ref["tilt_limit_s"], c["tilt_limit_s"]), 3)])
    header = ["set-up", "scenario", "disturbance; INDI options", "vehicle", "peak deviation, reference",
              "peak deviation, controller", "improvement (%)", "max pitch cmd (rad)", "time at the tilt clamp (s)"]
    text = (f"The paper: {table['paper_value']}. Each row is a flight of this run, the controller against the "
            f"reference ({table['rows'][0]['controller']} against {table['rows'][0]['reference']}, peak deviation "
            f"over the disturbance windows)." + (f" {table['note']}" if table.get("note") else ""))
    return Section(f"Ablation: {table['title']}", text, (Table(header, rows),))
def _sweep_section(out: Path, name: str) -> Section:
    """A Monte-Carlo sweep: failure rates with their exact intervals, percentiles, the worst sample, two figures."""
    path = out / "sweeps" / name / "sweep.json"
    try:
        doc = json.loads(path.read_text())
        controllers = doc["controllers"]
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: unreadable sweep result ({type(exc).__name__}); run the pipeline again") from None
    rows = []
    for ctrl, c in controllers.items():
        r, peak = c["failure_rate"], c["metrics"]["peak_deviation"]
        verdict = "" if "check" not in c else ("holds" if c["check"]["passed"] else "does not hold")
        rows.append([ctrl, f"{r['failures']} of {r['flights']}", _fmt(r["rate"], 3),
                     f"[{_fmt(r['lower'], 3)}, {_fmt(r['upper'], 3)}]",
                     *(_fmt(peak[q], 3) for q in ("p50", "p95", "p99", "max")),
                     "" if "check" not in c else f"upper <= {c['check']['max_failure_rate']}", verdict])
    confidence = next(iter(controllers.values()))["failure_rate"]["confidence"] if controllers else 0.95
    table = Table(["controller", "failed", "rate", f"{confidence:.0%} interval (Clopper-Pearson)", "peak p50",
                   "peak p95", "peak p99", "peak max", "check", "verdict"], rows, verdict_column=9)
    box = ", ".join(f"{k} [{_fmt(v['min'], 3)}, {_fmt(v['max'], 3)}]" for k, v in doc["parameters"].items())
    f = doc["failure"]
    worst = "; ".join(f"{ctrl}: sample {c['worst_sample']['index']} ("
                      + ", ".join(f"{k} {_fmt(v, 3)}" for k, v in c["worst_sample"]["parameters"].items()) + ")"
                      for ctrl, c in controllers.items())
    text = (f"{doc['samples']} {doc['sampler']} samples (seed {doc['seed']}) of `{doc['scenario']}` over {box}; "
            f"every sample flies every controller with the same noise. A flight fails when it diverges, tilts above "
            f"{_fmt(f['max_tilt_rad'], 3)} rad or is saturated longer than {_fmt(f['max_saturated_s'], 3)} s "
            f"(peak deviation percentiles over the flights that did not diverge). Worst samples: {worst}.")
    folder = Path("sweeps") / name
    return Section(f"Sweep {name}", text, (table,),
                   (Figure(folder / "cdf.png", f"{name}: distribution of the peak deviation per controller"),
                    Figure(folder / "failure_vs_parameters.png", f"{name}: failure rate against each parameter")))


@dataclass(frozen=True)
class Report:
    title: str
    intro: str
    checks: list[Check]
    sections: list[Section]


def build_report(out: Path) -> Report:
    run = load_run(out)
    manifest, pipeline = run.manifest, run.pipeline
    files = RunFiles(out, pipeline)
    checks = claim_checks(files) + goal_checks(files)
    claims = [c for c in checks if c.kind == "claim"]
    goals = [c for c in checks if c.kind == "goal"]
    stages = manifest["stages"]
    reused = [s["name"] for s in stages if s["reused"]]
    intro = (f"{pipeline.get('description', '')} Run of `{manifest['source']}` on {manifest['started']}, "
             f"{manifest['wall_time_s']:.0f} s wall time, code {manifest['code_version']}; "
             f"{len(stages)} design, identification and flight stages"
             + (f", {len(reused)} reused from an earlier run" if reused else "") +
             ". Every number below is computed from this run's files.")
    header = ["the paper says", "paper", "measured here", "check", "verdict", "why it may differ"]
    sections = [Section("Claims of the paper", _claims_summary(claims),
                        (Table(header, _check_rows(claims), verdict_column=4),)),
                Section("Design goals", f"{sum(c.passed for c in goals)} of {len(goals)} controllers meet every "
                        f"template they were designed for (the structured ones: their active goals; pd, whose "
                        f"gains come from [13], and full: all four).",
                        (Table(header, _check_rows(goals), verdict_column=4),))]
    sections += [_ablation_section(files, t) for t in pipeline.get("ablations", [])]
    sections += [_design_section(files, d) for d in pipeline["designs"]]
    sections += [s for s in (_robustness_section(out, d) for d in pipeline["designs"]) if s is not None]
    ident = _identification_section(files)
    if ident is not None:
        sections.append(ident)
    sections += [_scenario_section(files, s) for s in pipeline["scenarios"]]
    sections += [_sweep_section(out, s) for s in pipeline.get("sweeps", {})]
    stage_rows = [[s["name"], "reused" if s["reused"] else "computed", f"{s['wall_time_s']:.2f}", s["key"]]
                  for s in stages]  # the report itself is not a stage: it is rendered every time
    sections.append(Section("Stages", "", (Table(["stage", "status", "wall time (s)", "input key"], stage_rows),)))
    return Report(f"indihinf: {pipeline['name']}", intro, checks, sections)


def _md_table(t: Table) -> str:
    def cell(x: str) -> str:
        return x.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(map(cell, t.header)) + " |", "|" + "---|" * len(t.header)]
    lines += ["| " + " | ".join(map(cell, row)) + " |" for row in t.rows]
    return "\n".join(lines)


def render_markdown(report: Report) -> str:
    parts = [f"# {report.title}", "", report.intro, ""]
    for s in report.sections:
        parts += [f"## {s.title}", ""]
        if s.text:
            parts += [s.text, ""]
        for t in s.tables:
            parts += [_md_table(t), ""]
        for f in s.figures:
            parts += [f"![{f.caption}]({f.path.as_posix()})", ""]
        if s.details:
            parts += ["Discrete controllers (Tustin, as flown):", "", "```", s.details, "```", ""]
    return "\n".join(parts)


CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}td:first-child{min-width:16em}
td,th{border:1px solid #ccc;padding:4px 8px;text-align:left;vertical-align:top}th{background:#f2f2f2}
img{max-width:100%;border:1px solid #eee}
.holds{color:#1a7f37;font-weight:600}.fails{color:#b42318;font-weight:600}figure{margin:1em 0}
figcaption{font-size:0.85em;color:#555}pre{background:#f7f7f7;padding:0.5em;overflow-x:auto;font-size:0.8em}"""

# the test in headless Chromium reads this attribute: every image decoded
IMAGE_CHECK = """<script>window.addEventListener('load',function(){var im=document.images,ok=0;
for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){ok++;}}
document.body.setAttribute('data-images-loaded',ok+'/'+im.length);});</script>"""


def _html_text(text: str) -> str:
    """Escaped, with the Markdown `code` spans of the shared texts as <code>."""
    return re.sub(r"`([^`]*)`", r"<code>\1</code>", html.escape(text))


def _html_table(t: Table) -> str:
    def cell(x: str, column: int) -> str:
        if column == t.verdict_column and x:   # an empty verdict: nothing was checked
            return f'<td class="{"holds" if x.startswith("holds") else "fails"}">{html.escape(x)}</td>'
        return f"<td>{_html_text(x)}</td>"

    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
    body = "".join("<tr>" + "".join(cell(c, j) for j, c in enumerate(row)) + "</tr>" for row in t.rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def render_html(report: Report, out: Path) -> str:
    parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(report.title)}</title>"
             f"<style>{CSS}</style></head><body><h1>{html.escape(report.title)}</h1><p>{_html_text(report.intro)}</p>"]
    for s in report.sections:
        parts.append(f"<h2>{html.escape(s.title)}</h2>")
        if s.text:
            parts.append(f"<p>{_html_text(s.text)}</p>")
        parts += [_html_table(t) for t in s.tables]
        for f in s.figures:
            data = base64.b64encode((out / f.path).read_bytes()).decode()
            parts.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(f.caption)}'>"
                         f"<figcaption>{html.escape(f.caption)}</figcaption></figure>")
        if s.details:
            parts.append(f"<details><summary>Discrete controllers (Tustin, as flown)</summary>"
                         f"<pre>{html.escape(s.details)}</pre></details>")
    parts.append(IMAGE_CHECK + "</body></html>")
    return "".join(parts)


def summary_document(report: Report) -> dict:
    failed = [c.id for c in report.checks if c.required and not c.passed]
    return {"checks": [c.to_dict() for c in report.checks], "required_failed": failed, "pass": not failed}


def write_report(out: Path, *, check: bool = False) -> Report:
    """report.html and report.md (and summary.json with ``check``) in the run folder ``out``."""
    out = Path(out)
    report = build_report(out)
    for s in report.sections:
        for f in s.figures:
            if not (out / f.path).is_file():
                raise InputError(f"{out / f.path}: missing figure; rerun 'indihinf run' for this folder")
    with tempfile.TemporaryDirectory(dir=out, prefix=".report.") as tmp:
        tmp = Path(tmp)
        (tmp / "report.html").write_text(render_html(report, out))
        (tmp / "report.md").write_text(render_markdown(report))
        if check:
            (tmp / "summary.json").write_text(json.dumps(summary_document(report), indent=2))
        else:
            (out / "summary.json").unlink(missing_ok=True)  # a summary of an earlier check would be stale
        for f in tmp.iterdir():
            shutil.move(str(f), out / f.name)
    return report

"""The ``indihinf`` command: a thin shell over the library (parse, call once, write, map errors)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import typer

from indihinf.errors import IndihinfError, InputError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="INDI + H-infinity flight-control design and verification: identify -> synth -> simulate -> report.",
)


MAX_ORDER = 20  # the largest structured order, as a config's state_space block allows


def _fail(exc: IndihinfError) -> None:
    # one line whatever the message holds (a solver's multi-line diagnostic included)
    typer.echo(f"error: {' '.join(str(exc).split())}", err=True)
    raise typer.Exit(code=exc.exit_code)


def _print_version(value: bool) -> None:
    if value:
        from indihinf import __version__

        typer.echo(f"indihinf {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="print the version and exit"),
) -> None:
    """INDI + H-infinity flight-control design and verification toolchain."""


@app.command()
def synth(
    source: Path = typer.Argument(..., help="design config (.yaml) or generalized plant file (.npz / .mat with "
                                            "A, B1, B2, C1, C2, D11, D12, D21[, D22]; convention u = K y)"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder for synth.json, summary.md and figures"),
    order: str = typer.Option("full", help="plant files: 'full' (full-order LMI synthesis) or an integer order "
                                           "for the structured synthesis (0 = static output feedback u = K y)"),
    starts: int = typer.Option(10, min=1, max=1000, help="plant files, structured synthesis: number of starts "
                                                         "(the first is K = 0, the others random)"),
    seed: int = typer.Option(0, min=0, help="plant files, structured synthesis: seed of the random starts"),
    max_iterations: int = typer.Option(300, min=1, max=100000, help="plant files, structured synthesis: iterations "
                                                                    "per start (full-order controllers with many "
                                                                    "parameters need more)"),
) -> None:
    """Synthesize and verify the controllers of a design config, or an H-infinity controller for a plant file.

    Every reported gamma is recomputed from the returned controller's closed loop. Exit codes: 0 success,
    2 bad input, 3 design failed.
    """
    from indihinf.config import load_design_config
    from indihinf.lti.plant import load_plant_file
    from indihinf.outdir import check_out_folder
    from indihinf.synth.design import synthesize_config, synthesize_plant
    from indihinf.synth.output import summary_markdown, write_synth_outputs

    try:
        check_out_folder(out)
        if order != "full" and not (re.fullmatch(r"[0-9]{1,3}", order) and int(order) <= MAX_ORDER):
            raise InputError(f"--order {order[:20]!r}: give 'full' or an integer from 0 to {MAX_ORDER} (the "
                             f"structured controller's order; 'full' for the plant's order)")
        if source.suffix not in (".npz", ".mat") and (order != "full" or starts != 10 or seed != 0
                                                      or max_iterations != 300):
            raise InputError("--order, --starts, --seed and --max-iterations are for plant files; a config sets "
                             "them in controllers.structured.<name> (starts, seed, max_iterations)")
        if source.suffix in (".npz", ".mat"):
            result = synthesize_plant(load_plant_file(source), str(source),
                                      order=order if order == "full" else int(order), starts=starts, seed=seed,
                                      max_iterations=max_iterations)
        else:
            result = synthesize_config(load_design_config(source), source)
        write_synth_outputs(result, out)
    except IndihinfError as exc:
        _fail(exc)
    typer.echo(summary_markdown(result))
    typer.echo(f"wrote {out}/synth.json")


@app.command()
def simulate(
    scenario: Path = typer.Argument(..., help="scenario config (.yaml), e.g. configs/scenarios/attitude-step.yaml"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder: <controller>.csv, metrics.json, figure.png"),
    log: Path = typer.Option(None, "--log", help="also write an onboard-style log (t, gyro p q r, accelerometer az, "
                                                 "motor commands u1..u4) that 'indihinf identify' reads"),
    log_controller: str = typer.Option(None, help="the flight --log writes (default: the first controller)"),
    g12_scale: float = typer.Option(None, min=0.01, help="override indi.model.G12_scale: the controller's G12 is "
                                                         "the truth times this (robustness to modelling error)"),
    tau_m_scale: float = typer.Option(None, min=0.01, help="override indi.model.tau_m_scale"),
    force: bool = typer.Option(False, "--force", help="write into an --out that holds other files (they are "
                                                      "kept) and replace an existing --log"),
) -> None:
    """Fly every controller of a scenario through the nonlinear 6-DoF quadrotor with INDI at 500 Hz.

    Every output path is checked before flying; files simulate did not write are never removed. Exit codes:
    0 success, 2 bad input, 4 the simulation diverged or broke an invariant (nothing written).
    """
    from indihinf.config import load_scenario_config
    from indihinf.outdir import check_out_folder
    from indihinf.sim.output import check_outputs, write_simulation_outputs
    from indihinf.sim.scenario import run_scenario, scenario_inputs

    try:
        check_out_folder(out)
        overrides = {k: v for k, v in (("G12_scale", g12_scale), ("tau_m_scale", tau_m_scale)) if v is not None}
        cfg = load_scenario_config(scenario, {"indi": {"model": overrides}} if overrides else None)
        check_outputs(cfg, scenario_inputs(cfg, scenario), out, log, log_controller, force=force)
        if log is None and log_controller is not None:
            raise InputError("--log-controller needs --log")
        result = run_scenario(cfg, scenario, on_compile=lambda note: typer.echo(note, err=True))
        write_simulation_outputs(result, out, log=log, log_controller=log_controller, force=force)
    except IndihinfError as exc:
        _fail(exc)
    metrics = result.metrics()
    unit = metrics["unit"]
    typer.echo(f"{cfg.name} ({cfg.figure or cfg.mode}): peak / rms deviation of {metrics['axis']} in the "
               f"disturbance windows")
    for name, m in metrics["controllers"].items():
        gain = metrics.get("improvement_percent", {}).get(name)
        typer.echo(f"  {name:10s} peak {m['peak_deviation']:.4g} {unit}  rms {m['rms_deviation']:.4g} {unit}  "
                   f"max tilt {m['max_tilt_rad']:.3f} rad  max pitch cmd {m['max_pitch_cmd_rad']:.3f} rad  "
                   f"saturated {m['saturation_s']:.2f} s" + (f"  {gain:+.1f} % vs pd" if gain is not None else ""))
    typer.echo(f"wrote {out}/metrics.json" + (f" and {log}" if log else ""))


@app.command()
def identify(
    log: Path = typer.Argument(..., help="flight log: indihinf CSV (t, p, q, r, az, u1..uN [, rpm1..rpmN]), "
                                         "Betaflight/INDIflight blackbox (.BFL/.BBL) or PX4 ULog (.ulg)"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder: identified.yaml, fit.png, "
                                                      "residual_spectrum.png"),
    config: Path = typer.Option(None, "--config", help="identification options (.yaml, see "
                                                       "configs/identify.yaml); default: the paper's filter"),
    t_from: float = typer.Option(None, "--from", help="start of the time window, s (skip the take-off)"),
    t_to: float = typer.Option(None, "--to", help="end of the time window, s (skip the landing)"),
    drop_nan: bool = typer.Option(False, "--drop-nan", help="drop rows with NaN or inf and split the log there"),
    resample: bool = typer.Option(False, "--resample", help="interpolate an irregularly sampled log onto a "
                                                            "uniform grid at its mean period"),
    fmt: str = typer.Option(None, "--format", help="csv, blackbox or ulog (default: from the file)"),
    frame: str = typer.Option("auto", "--frame", help="body frame of the log's IMU: auto (from the hover "
                                                      "specific force), frd or flu"),
    imu_rotation: str = typer.Option(None, "--imu-rotation", help="ROLL,PITCH,YAW in deg: the body-from-IMU "
                                                                  "rotation of a rotated IMU mounting"),
    whole: bool = typer.Option(False, "--whole", help="fit every sample of the window, not only the "
                                                      "excitation segments"),
) -> None:
    """Estimate the control effectiveness G12 and the actuator time constant tau_m from a flight log.

    Exit codes: 0 success, 2 bad input (the message names the column, row or option; nothing is written).
    """
    from indihinf.config import load_identify_config
    from indihinf.identify.log import read_log
    from indihinf.identify.method import identify as fit_log
    from indihinf.identify.output import summary_lines, write_identification_outputs
    from indihinf.outdir import check_out_folder

    try:
        check_out_folder(out)
        rotation = None
        if imu_rotation is not None:
            try:
                rotation = tuple(float(v) for v in imu_rotation.split(","))
            except ValueError:
                rotation = ()
            if len(rotation) != 3:
                raise InputError(f"--imu-rotation {imu_rotation!r}: give ROLL,PITCH,YAW in degrees, e.g. 0,0,45")
        options = load_identify_config(config)
        flight = read_log(log, t_from, t_to, drop_nan=drop_nan, resample=resample, fmt=fmt, frame=frame,
                          imu_rotation=rotation, min_rate_hz=options.min_topic_rate_hz)
        result = fit_log(flight, options, use_segments=False if whole else None)
        write_identification_outputs(result, flight, out)
    except IndihinfError as exc:
        _fail(exc)
    for line in summary_lines(result, flight):
        typer.echo(line)
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)
    typer.echo(f"wrote {out}/identified.yaml")


@app.command("export")
def export_command(
    synth_json: Path = typer.Argument(..., help="a design's synth.json"),
    controller: str = typer.Option(..., "--controller", help="the controller to export (controllers.<name>)"),
    target: str = typer.Option(..., "--target", help="paparazzi (airframe fragment for stabilization_indi_hinf / "
                                                     "guidance_indi_hinf), c-header (C99) or json"),
    out: Path = typer.Option(..., "--out", "-o", help="the file to write"),
    rate_hz: float = typer.Option(None, "--rate-hz", help="the autopilot's loop rate (default: the design's); "
                                                          "discretized from the continuous controller"),
    identified: Path = typer.Option(None, "--identified", help="paparazzi, attitude: identified.yaml for the "
                                                               "STABILIZATION_INDI section (G1, G2, actuator, filter)"),
    command_max: float = typer.Option(9600.0, "--command-max", help="full-scale motor command of the log the "
                                                                    "identification used (Paparazzi: 9600)"),
    vertical: str = typer.Option("pd", "--vertical", help="paparazzi, position: the controller for the vertical "
                                                          "blocks Apz..Ddz"),
) -> None:
    """Write a controller for an autopilot and replay the written numbers in float32 against the design.

    Exit codes: 0 success, 2 bad input (e.g. a controller the target cannot run; nothing is written).
    """
    from indihinf.export import export_controller, write_export

    try:
        result = export_controller(synth_json, controller, target, rate_hz=rate_hz, identified=identified,
                                   command_max=command_max, vertical=vertical)
        written = write_export(result, out)
    except IndihinfError as exc:
        _fail(exc)
    for c in result.checks:
        typer.echo(f"  {c.what}: float32 replay vs {c.reference}: max relative error "
                   f"{c.max_relative_error_float32:.2e} over {c.samples} samples "
                   f"({'within' if c.passed else 'ABOVE'} {c.tolerance:g})")
    if result.guidance_defect is not None:
        b = result.guidance_defect.balanced
        typer.echo(f"  guidance x axis as written (Bd for Bp): a balanced export would overshoot "
                   f"{b.as_written.overshoot_percent:.1f} % instead of {b.as_meant.overshoot_percent:.1f} % on a "
                   f"{result.guidance_defect.step_m:g} m step; this export differs by "
                   f"{result.guidance_defect.exported.max_difference_m:.2g} m")
    typer.echo("wrote " + " and ".join(str(p) for p in written))


class _RichProgress:
    """The pipeline's progress as a rich bar: stages done of all, the current stage and what it flies."""

    def __init__(self, progress):
        self.progress, self.task = progress, None

    def start(self, total: int) -> None:
        self.task = self.progress.add_task("starting", total=total)

    def stage(self, name: str, detail: str) -> None:
        self.progress.update(self.task, description=f"{name}: {detail}")

    def done(self, record) -> None:
        status = "reused" if record.reused else f"{record.wall_time_s:.1f} s"
        self.progress.console.print(f"  {record.name:40s} {status}")
        self.progress.advance(self.task)


@app.command("run")
def run_command(
    config: Path = typer.Argument(..., help="pipeline config (.yaml), e.g. configs/paper.yaml"),
    out: Path = typer.Option(..., "--out", "-o", help="run folder: designs/, scenarios/, report.html, manifest.json"),
    force: bool = typer.Option(False, "--force", help="recompute every stage, even those whose inputs did not change"),
    check: bool = typer.Option(False, "--check", help="also write summary.json and exit with 5 when a required "
                                                      "claim or design goal fails (for CI)"),
) -> None:
    """Design every controller, fly every scenario and write the report: the paper end to end.

    Stages whose inputs (config, upstream files, code) did not change are reused. Exit codes: 0 success,
    2 bad input, 3 design failed, 4 simulation diverged, 5 a required check failed (with --check).
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from indihinf.config import load_pipeline_config
    from indihinf.errors import CheckFailed
    from indihinf.outdir import check_out_folder
    from indihinf.pipeline import run_pipeline
    from indihinf.report.render import write_report

    try:
        check_out_folder(out)
        cfg = load_pipeline_config(config)
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        with Progress(*columns, transient=True) as bar:
            result = run_pipeline(cfg, config, out, force=force, progress=_RichProgress(bar))
        reused = result.reused
        typer.echo(f"{len(result.stages)} stages in {result.wall_time_s:.1f} s"
                   + (f"; reused {len(reused)}: {', '.join(reused)}" if reused else "; none reused"))
        report = write_report(out, check=check)
        claims = [c for c in report.checks if c.kind == "claim"]
        typer.echo(f"claims: {sum(c.passed for c in claims)} of {len(claims)} hold; wrote {out}/report.html")
        failed = [c for c in report.checks if c.required and not c.passed]
        if check and failed:
            raise CheckFailed(f"{len(failed)} required check(s) failed: "
                              + "; ".join(f"{c.id} ({c.statement})" for c in failed) + f"; see {out}/summary.json")
    except IndihinfError as exc:
        _fail(exc)


class _SweepBar:
    """A sweep's progress as a rich bar: chunks done of all, and the engine flying them."""

    def __init__(self, progress):
        self.progress, self.task = progress, None

    def start(self, total: int, done: int, engine: str) -> None:
        self.task = self.progress.add_task(f"sweep on {engine}", total=total, completed=done)

    def advance(self, chunk: int) -> None:
        self.progress.advance(self.task)


@app.command()
def sweep(
    config: Path = typer.Argument(..., help="sweep config (.yaml), e.g. configs/sweeps/attitude-robustness.yaml"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder: sweep.json, samples.csv, junit.xml, "
                                                      "figures, chunks/ (kept for a resumed run)"),
    scheduler: str = typer.Option(None, "--scheduler", help="address of a running Dask scheduler "
                                                             "(tcp://HOST:PORT); default: an embedded local cluster"),
    workers: int = typer.Option(None, "--workers", min=1, help="worker processes of the embedded cluster "
                                                                "(default: one per core)"),
    check: bool = typer.Option(False, "--check", help="exit with 5 when a controller's failure rate (upper "
                                                      "confidence bound) exceeds the config's check.max_failure_rate"),
) -> None:
    """Fly every controller of a scenario on many uncertain vehicles, on Dask, and report failure rates.

    The numbers do not depend on the engine or the number of workers. Finished chunks are kept: an interrupted
    sweep (Ctrl-C, exit 130) or a failed one resumes where it stopped when run again. Exit codes: 0 success,
    2 bad input (unreachable scheduler included), 4 simulation error, 5 a check failed (with --check),
    130 interrupted.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from indihinf.config import load_sweep_config
    from indihinf.errors import CheckFailed
    from indihinf.sweep.engine import run_sweep
    from indihinf.sweep.output import failed_checks, write_sweep_outputs

    try:
        if scheduler is not None and workers is not None:
            raise InputError("--workers sizes the embedded cluster; with --scheduler the cluster's own workers fly")
        cfg = load_sweep_config(config)
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("chunks"),
                   TimeElapsedColumn())
        with Progress(*columns, transient=True) as bar:
            result = run_sweep(cfg, config, out, scheduler=scheduler, workers=workers, progress=_SweepBar(bar))
        summary = write_sweep_outputs(result, out)
        flown = len(result.plan.chunks) - result.chunks_kept
        typer.echo(f"{cfg.name}: {summary['samples']} samples x {len(summary['controllers'])} controllers in "
                   f"{result.wall_time_s:.1f} s on {result.engine}; {flown} chunks flown, {result.chunks_kept} kept")
        for name, c in summary["controllers"].items():
            r = c["failure_rate"]
            peak = c["metrics"]["peak_deviation"]
            p99 = "-" if peak["p99"] is None else f"{peak['p99']:.4g}"
            typer.echo(f"  {name:16s} failed {r['failures']:6d} of {r['flights']}  rate {r['rate']:.4f}  "
                       f"{r['confidence']:.0%} [{r['lower']:.4f}, {r['upper']:.4f}]  peak p99 {p99}")
        typer.echo(f"wrote {out}/sweep.json, samples.csv, junit.xml")
        failed = failed_checks(summary)
        if check and failed:
            raise CheckFailed("; ".join(failed) + f"; see {out}/junit.xml")
    except KeyboardInterrupt:
        typer.echo("error: interrupted (finished chunks are kept; run the same command again)", err=True)
        raise typer.Exit(code=130) from None
    except IndihinfError as exc:
        _fail(exc)


@app.command()
def robust(
    source: Path = typer.Argument(..., help="design config (.yaml) with an uncertainty: section, or a synth.json "
                                            "made from one"),
    out: Path = typer.Option(..., "--out", "-o", help="output folder for robust.json, summary.md and the figure"),
    controller: list[str] = typer.Option(None, "--controller", "-c", help="analyse only these controllers"),
    scenario: Path = typer.Option(None, "--scenario", help="attitude scenario in which the verdicts are flown "
                                                           "(nonlinear simulator), e.g. "
                                                           "configs/scenarios/attitude-input-disturbance.yaml"),
) -> None:
    """Margins, worst-case goals and robust stability margin of each controller over the uncertainty box.

    Exit codes: 0 success, 2 bad input, 3 a design or the analysis failed.
    """
    from indihinf.robust.analysis import robust_analysis
    from indihinf.robust.output import summary_markdown, write_robust_outputs

    try:
        result = robust_analysis(source, controller or None, scenario=scenario)
        write_robust_outputs(result, out)
    except IndihinfError as exc:
        _fail(exc)
    typer.echo(summary_markdown(result))
    typer.echo(f"wrote {out}/robust.json")


@app.command()
def report(
    run_dir: Path = typer.Argument(..., help="the folder of an 'indihinf run'"),
    check: bool = typer.Option(False, "--check", help="also write summary.json"),
) -> None:
    """Render report.html (self-contained, figures embedded) and report.md from a run folder's files."""
    from indihinf.report.render import write_report

    try:
        result = write_report(run_dir, check=check)
    except IndihinfError as exc:
        _fail(exc)
    claims = [c for c in result.checks if c.kind == "claim"]
    typer.echo(f"claims: {sum(c.passed for c in claims)} of {len(claims)} hold; wrote {run_dir}/report.html and "
               f"{run_dir}/report.md")


def run() -> None:  # pragma: no cover - console entry point
    sys.exit(app())

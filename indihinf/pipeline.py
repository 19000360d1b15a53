"""The main job (``indihinf run configs/paper.yaml``): designs, identification flight, flights, report.

Every stage config is loaded and validated first (a typo in the last scenario fails before anything is
computed). Each stage writes into its own folder under the run folder and, last, a ``stage.json`` with the
stage's key and the hash of every file it wrote. The key hashes what the stage's result depends on, each by
content rather than by path or bytes: its resolved config, the configs and files it reads (the inner attitude
loop of a position design, the vehicle, the upstream synth.json without its timing fields, identified files,
identify options) and the code of the library (not of the report). A stage whose key is unchanged and whose
outputs are intact is reused; ``force`` recomputes. ``manifest.json`` records versions, keys, seeds, times and
what was reused; it is removed when a run starts and written when it ends, so a report never mixes runs.

The layout of a run folder and its bookkeeping files are in ``indihinf.runfolder``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from indihinf.config import (canonical_dump, load_design_config, load_identified, load_identify_config,
                             load_scenario_config, load_vehicle_config, merge)
from indihinf.config.models import resolve_relative
from indihinf.config.pipeline import PipelineConfig, RobustStage, ScenarioStage, SweepStage
from indihinf.errors import IndihinfError, InputError
from indihinf.outdir import atomic_folder
from indihinf.runfolder import (PIPELINE_FILE, MANIFEST_FILE, STAGE_FILE, StageRecord, code_version, content_key,
                                is_cached, now, output_hashes, sha, synth_hash, write_json_atomic, write_manifest,
                                write_stage_record)

LOCK_FILE = ".indihinf-run.lock"  # held (flock) by the run writing the folder

@dataclass(frozen=True)
class PipelineResult:
    """What ``run_pipeline`` did: every stage's record (computed or reused) and the run's times."""

    out: Path
    stages: list[StageRecord]
    started: str
    ended: str
    wall_time_s: float

    @property
    def reused(self) -> list[str]:
        return [s.name for s in self.stages if s.reused]


class Progress:
    """What the pipeline reports while it runs; the CLI draws it (the library never prints)."""

    def start(self, total: int) -> None: ...
    def stage(self, name: str, detail: str) -> None: ...
    def done(self, record: StageRecord) -> None: ...


@dataclass
class Stage:
    """One planned stage: what it is, where it writes, and how its key is made (inputs may be upstream files
    written by an earlier stage of the same run, so they are hashed when the stage comes up)."""

    name: str
    folder: Path
    detail: str
    inputs: Callable[[], dict[str, str]]
    work: Callable[[Path], None]  # writes the stage's files into the (empty) folder it is given
    seeds: dict[str, int]


def _execute(stage: Stage, out: Path, code: str, force: bool) -> StageRecord:
    started, t0 = now(), time.perf_counter()
    inputs = stage.inputs()
    key = content_key(code, inputs)
    reused = not force and is_cached(stage.folder, key)

    def record(folder: Path) -> StageRecord:
        return StageRecord(name=stage.name, folder=str(stage.folder.relative_to(out)), key=key, reused=reused,
                           wall_time_s=time.perf_counter() - t0, started=started, ended=now(), inputs=inputs,
                           seeds=stage.seeds, outputs=output_hashes(folder))

    if reused:
        return record(stage.folder)
    # the stage is written into a scratch folder that replaces its folder in one step, stage.json included: a
    # failed or killed stage leaves the previous one whole
    with atomic_folder(stage.folder, owned=_stage_entries(stage.folder), option=f"stage {stage.name}") as tmp:
        try:
            stage.work(tmp)
        except IndihinfError as exc:
            raise type(exc)(f"stage {stage.name}: {exc}") from None
        done = record(tmp)
        write_stage_record(tmp, done)
    return done


def _stage_entries(folder: Path) -> set[str]:
    """The entries of a stage folder that the pipeline wrote (its stage.json lists them); others are kept."""
    try:
        outputs = json.loads((folder / STAGE_FILE).read_text()).get("outputs", {})
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
        outputs = {}
    return {STAGE_FILE} | {Path(name).parts[0] for name in outputs if isinstance(name, str) and name}


def _identified_file(out: Path) -> Path:
    return out / "identification" / "identified.yaml"


def _design_stage(key: str, stage, path: Path, out: Path, designs: dict[str, Path]) -> Stage:
    from indihinf.synth.design import synthesize_config
    from indihinf.synth.output import write_synth_outputs

    config_path = resolve_relative(path, stage.config)
    design = load_design_config(config_path, stage.override)   # validated as written, before any stage runs
    if stage.identified:
        # tau_m from this run's identification stage: read when the stage comes up (the file is written then)
        late = merge(stage.override, {"plant": {"tau_m_s": None, "identified": str(_identified_file(out))}})
        resolved: dict = {}

        def loaded():
            if "design" not in resolved:
                resolved["design"] = load_design_config(config_path, late)
            return resolved["design"]
    else:
        def loaded():
            return design
    folder = out / "designs" / key
    inner = design.plant.inner_loop
    if stage.inner_loop is not None and inner is None:
        raise InputError(f"designs.{key}.inner_loop: {stage.config} is an {design.loop} design; only position "
                         f"designs hold an inner loop")
    inner_synth = designs[stage.inner_loop] / "synth.json" if stage.inner_loop is not None else None

    def inputs() -> dict[str, str]:
        dump = canonical_dump(loaded())
        dump["plant"].pop("identified", None)   # a path into the run folder: its tau_m_s is in the dump
        found = {"config": content_key(dump)}
        if inner is not None:
            inner_path = resolve_relative(config_path, inner.config)
            found["inner_loop"] = content_key(canonical_dump(load_design_config(inner_path)))
            synth = inner_synth or (resolve_relative(config_path, inner.synth) if inner.synth else None)
            if synth is not None:
                found["inner_loop_synth"] = synth_hash(synth)
        return found

    controllers = ["pd"] + (["full"] if design.controllers.full.enabled else []) + list(design.controllers.structured)
    return Stage(f"design:{key}", folder, ", ".join(controllers), inputs,
                 lambda into: write_synth_outputs(synthesize_config(loaded(), config_path, inner_synth), into),
                 {name: s.seed for name, s in design.controllers.structured.items()})


def _scenario_config(name: str, stage: ScenarioStage, base: Path, out: Path, designs: dict[str, Path]):
    """The scenario as flown in this run: its synth files are the run's design stages, its vehicle absolute."""
    path = resolve_relative(base, stage.config)
    override = stage.override
    if stage.identified:  # INDI's model from this run's identification stage, not the vehicle's truth
        override = merge(override, {"indi": {"model": {"identified": str(_identified_file(out))}}})
    cfg = load_scenario_config(path, override)
    if cfg.mode == "position" and stage.position is None:
        raise InputError(f"scenarios.{name}: {stage.config} flies the position loop; name its design in "
                         f"'position:'")
    synth = {"attitude": str(designs[stage.attitude] / "synth.json"),
             "position": str(designs[stage.position] / "synth.json") if stage.position else None}
    cfg = cfg.model_copy(update={"synth": cfg.synth.model_copy(update=synth),
                                 "vehicle": str(resolve_relative(path, cfg.vehicle).resolve())})
    return cfg, path


def _scenario_inputs(cfg, path: Path) -> Callable[[], dict[str, str]]:
    def inputs() -> dict[str, str]:
        # the scenario without its file paths (they enter as contents), so a moved run folder keeps its keys
        dump = {k: v for k, v in canonical_dump(cfg).items() if k not in ("synth", "vehicle")}
        dump["indi"]["model"].pop("identified", None)   # a path: its contents enter below
        vehicle = load_vehicle_config(Path(cfg.vehicle))
        found = {"config": content_key(dump), "vehicle": content_key(canonical_dump(vehicle))}
        for loop in ("attitude", "position"):
            synth = getattr(cfg.synth, loop)
            if synth is not None:
                found[f"synth_{loop}"] = synth_hash(Path(synth))
        if cfg.indi.model.identified is not None:
            found["identified"] = content_key(canonical_dump(load_identified(resolve_relative(path,
                                                                                       cfg.indi.model.identified))))
        return found

    return inputs


def _flight_stage(name: str, stage: ScenarioStage, path: Path, out: Path, designs: dict[str, Path]) -> Stage:
    from indihinf.sim.output import write_simulation_outputs
    from indihinf.sim.scenario import run_scenario

    cfg, scenario_path = _scenario_config(name, stage, path, out, designs)
    folder = out / "scenarios" / name
    return Stage(f"scenario:{name}", folder, ", ".join(cfg.pairs()), _scenario_inputs(cfg, scenario_path),
                 lambda into: write_simulation_outputs(run_scenario(cfg, scenario_path), into), {"seed": cfg.seed})


def _identification_stage(cfg: PipelineConfig, path: Path, out: Path, designs: dict[str, Path]) -> Stage:
    ident = cfg.identification
    scenario, scenario_path = _scenario_config("identification", ident.scenario, path, out, designs)
    options = load_identify_config(resolve_relative(path, ident.options) if ident.options else None)
    folder = out / "identification"
    flight_inputs = _scenario_inputs(scenario, scenario_path)

    def inputs() -> dict[str, str]:
        return {**flight_inputs(), "options": content_key(canonical_dump(options))}

    def work(into: Path) -> None:
        from indihinf.identify.log import read_log
        from indihinf.identify.method import identify
        from indihinf.identify.output import write_identification_outputs
        from indihinf.sim.output import write_simulation_outputs
        from indihinf.sim.scenario import run_scenario

        write_simulation_outputs(run_scenario(scenario, scenario_path), into / "flight", log=into / "flight-log.csv")
        log = read_log(into / "flight-log.csv")
        write_identification_outputs(identify(log, options), log, into)

    return Stage("identification", folder, f"{scenario.name} -> identify", inputs, work, {"seed": scenario.seed})


def _sweep_stage(name: str, stage: SweepStage, path: Path, out: Path, designs: dict[str, Path]) -> Stage:
    """A Monte-Carlo sweep on the run's designs; its chunks stay in the folder (an interrupted run resumes)."""
    from indihinf.config import load_sweep_config
    from indihinf.sweep.engine import run_sweep, sweep_scenario
    from indihinf.sweep.output import write_sweep_outputs

    sweep_path = resolve_relative(path, stage.config)
    synth = {"attitude": str(designs[stage.attitude] / "synth.json"),
             "position": str(designs[stage.position] / "synth.json") if stage.position else None}
    cfg = load_sweep_config(sweep_path, {**stage.override, "synth": synth})
    scenario, scenario_path = sweep_scenario(cfg, sweep_path)
    scenario = scenario.model_copy(update={"vehicle": str(resolve_relative(scenario_path, scenario.vehicle).resolve())})
    flight_inputs = _scenario_inputs(scenario, scenario_path)
    folder = out / "sweeps" / name

    def inputs() -> dict[str, str]:
        dump = {k: v for k, v in canonical_dump(cfg).items() if k not in ("synth", "scenario")}
        return {**flight_inputs(), "sweep": content_key(dump)}

    def work(into: Path) -> None:
        # the chunks stay in the stage's own folder (not the scratch one), so an interrupted run resumes; the
        # results are written into the scratch folder that replaces it
        write_sweep_outputs(run_sweep(cfg, sweep_path, folder), into)

    return Stage(f"sweep:{name}", folder, f"{cfg.samples} samples x {', '.join(list(scenario.controllers))}", inputs,
                 work, {"seed": cfg.seed})


FRONT_FOLDER = "front"   # a robust stage's copy of its robust front (json and figure)


def _robust_stage(key: str, stage: RobustStage, cfg: PipelineConfig, path: Path, out: Path,
                  designs: dict[str, Path]) -> Stage:
    """``indihinf robust`` on the synth.json of design stage ``key`` (the position design's inner loop is the
    attitude stage it was designed around), into ``robust/<key>/``; a robust front named by ``front`` is copied
    into its ``front/`` folder."""
    import shutil

    from indihinf.robust.analysis import RobustOptions, robust_analysis
    from indihinf.robust.output import write_robust_outputs

    design_stage = cfg.designs[key]
    config_path = resolve_relative(path, design_stage.config)
    design = load_design_config(config_path, design_stage.override)
    if design.uncertainty is None:
        raise InputError(f"robust.{key}: {design_stage.config} has no uncertainty: section (the box to analyse)")
    synth = designs[key] / "synth.json"
    inner_synth = designs[design_stage.inner_loop] / "synth.json" if design_stage.inner_loop else None
    front = resolve_relative(path, stage.front) if stage.front else None
    if front is not None and not (front.is_file() and front.with_suffix(".png").is_file()):
        raise InputError(f"robust.{key}.front: {stage.front} (and its .png) not found; write it with "
                         f"'python -m benchmarks.structured --front'")
    options = RobustOptions(stage.random_starts, stage.random_rays, stage.points_per_decade)

    def inputs() -> dict[str, str]:
        found = {"synth": synth_hash(synth), "options": content_key({**options.to_dict(),
                                                                     "controllers": stage.controllers})}
        if inner_synth is not None:
            found["inner_loop_synth"] = synth_hash(inner_synth)
        if front is not None:
            found["front"] = sha(front.read_bytes() + front.with_suffix(".png").read_bytes())
        return found

    def work(into: Path) -> None:
        result = robust_analysis(synth, stage.controllers, options, config_path=config_path, inner_synth=inner_synth)
        write_robust_outputs(result, into)
        if front is not None:
            (into / FRONT_FOLDER).mkdir()
            for f in (front, front.with_suffix(".png")):
                shutil.copyfile(f, into / FRONT_FOLDER / f"front{f.suffix}")

    return Stage(f"robust:{key}", out / "robust" / key, ", ".join(stage.controllers or ["every controller"]),
                 inputs, work, {"seed": design.uncertainty.seed})


def plan(cfg: PipelineConfig, path: Path, out: Path) -> list[Stage]:
    """Every stage of ``cfg``, its config loaded and validated, in the order they run."""
    path, out = Path(path), Path(out).resolve()
    designs = {key: out / "designs" / key for key in cfg.designs}
    late: set[str] = set()   # designs made from the identification (or around such a design) run after it
    for key, stage in cfg.designs.items():
        if stage.identified or stage.inner_loop in late:
            late.add(key)
    stages = [_design_stage(key, stage, path, out, designs) for key, stage in cfg.designs.items() if key not in late]
    if cfg.identification is not None:
        stages.append(_identification_stage(cfg, path, out, designs))
    stages += [_design_stage(key, stage, path, out, designs) for key, stage in cfg.designs.items() if key in late]
    stages += [_flight_stage(name, stage, path, out, designs) for name, stage in cfg.scenarios.items()]
    stages += [_sweep_stage(name, stage, path, out, designs) for name, stage in cfg.sweeps.items()]
    stages += [_robust_stage(key, stage, cfg, path, out, designs) for key, stage in cfg.robust.items()]
    return stages


def stage_keys(cfg: PipelineConfig, path: Path, out: Path) -> dict[str, str]:
    """The key each stage would have now (upstream files as they are in ``out``): what a run would reuse."""
    code = code_version()
    return {stage.name: content_key(code, stage.inputs()) for stage in plan(cfg, path, out)}


def run_pipeline(cfg: PipelineConfig, path: Path, out: Path, *, force: bool = False,
                 progress: Progress | None = None) -> PipelineResult:
    """Run (or reuse) every stage of ``cfg`` into ``out``; the report is rendered from the folder afterwards
    (``indihinf.report.write_report``).

    Parameters
    ----------
    cfg : PipelineConfig
        The validated pipeline (``indihinf.config.load_pipeline_config``).
    path : Path
        Its file (the stage configs are relative to it).
    out : Path
        The run folder; stages whose key and files are unchanged are reused.
    force : bool
        Recompute every stage.
    progress : Progress, optional
        Told of each stage as it starts and ends (the CLI draws a progress bar).

    Returns
    -------
    PipelineResult
    """
    progress = progress or Progress()
    path, out = Path(path), Path(out).resolve()
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder")
    stages = plan(cfg, path, out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    try:
        return _run_locked(cfg, path, out, stages, force, progress)
    except OSError as exc:  # a read-only or full run folder, met while writing its bookkeeping files
        raise InputError(f"--out {out}: cannot write {exc.filename or out} ({exc.strerror or exc})") from None


def _run_locked(cfg: PipelineConfig, path: Path, out: Path, stages: list[Stage], force: bool,
                progress: Progress) -> PipelineResult:
    with lock_run_folder(out):
        (out / MANIFEST_FILE).unlink(missing_ok=True)  # until this run is complete, the folder holds no run
        code = code_version()
        started, t0 = now(), time.perf_counter()
        progress.start(len(stages))
        records = []
        for stage in stages:
            progress.stage(stage.name.replace(":", " "), stage.detail)
            records.append(_execute(stage, out, code, force))
            progress.done(records[-1])

        write_json_atomic(out / PIPELINE_FILE, {"source": str(path), **canonical_dump(cfg)})
        result = PipelineResult(out=out, stages=records, started=started, ended=now(),
                                wall_time_s=time.perf_counter() - t0)
        write_manifest(out, pipeline=cfg.name, source=path, started=result.started, ended=result.ended,
                       wall_time_s=result.wall_time_s, code=code, stages=records)
    return result


@contextmanager
def lock_run_folder(out: Path) -> Iterator[None]:
    """Hold the run folder ``out`` for this process: a second run into it is refused at once, naming the pid
    that holds it. The lock is the operating system's (``flock`` on ``LOCK_FILE``), so it ends with its
    process, a killed one included.

    Raises
    ------
    InputError
        Another process holds the folder.
    """
    import fcntl

    lock = out / LOCK_FILE
    try:
        handle = open(lock, "a+")  # noqa: SIM115 - held until the block ends
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "unknown"
            raise InputError(f"--out {out}: another 'indihinf run' (pid {holder}) is writing this run folder; "
                             f"wait for it to end or give another --out") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)

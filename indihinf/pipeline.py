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

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from indihinf.config import (canonical_dump, load_design_config, load_identified, load_identify_config,
                             load_scenario_config, load_vehicle_config)
from indihinf.config.models import resolve_relative
from indihinf.config.pipeline import PipelineConfig, ScenarioStage, SweepStage
from indihinf.errors import IndihinfError, InputError
from indihinf.runfolder import (PIPELINE_FILE, MANIFEST_FILE, STAGE_FILE, StageRecord, code_version, content_key,
                                is_cached, now, output_hashes, synth_hash, write_json_atomic, write_manifest,
                                write_stage_record)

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
    work: Callable[[], None]
    seeds: dict[str, int]


def _execute(stage: Stage, out: Path, code: str, force: bool) -> StageRecord:
    started, t0 = now(), time.perf_counter()
    inputs = stage.inputs()
    key = content_key(code, inputs)
    reused = not force and is_cached(stage.folder, key)
    if not reused:
        stale = stage.folder / STAGE_FILE
        if stale.exists():
            stale.unlink()  # a half-rerun stage must not look complete
        try:
            stage.work()
        except IndihinfError as exc:
            raise type(exc)(f"stage {stage.name}: {exc}") from None
    record = StageRecord(name=stage.name, folder=str(stage.folder.relative_to(out)), key=key, reused=reused,
                         wall_time_s=time.perf_counter() - t0, started=started, ended=now(), inputs=inputs,
                         seeds=stage.seeds, outputs=output_hashes(stage.folder))
    if not reused:
        write_stage_record(stage.folder, record)
    return record


def _design_stage(key: str, stage, path: Path, out: Path, designs: dict[str, Path]) -> Stage:
    from indihinf.synth.design import synthesize_config
    from indihinf.synth.output import write_synth_outputs

    config_path = resolve_relative(path, stage.config)
    design = load_design_config(config_path, stage.override)
    folder = out / "designs" / key
    inner = design.plant.inner_loop
    if stage.inner_loop is not None and inner is None:
        raise InputError(f"designs.{key}.inner_loop: {stage.config} is an {design.loop} design; only position "
                         f"designs hold an inner loop")
    inner_synth = designs[stage.inner_loop] / "synth.json" if stage.inner_loop is not None else None

    def inputs() -> dict[str, str]:
        found = {"config": content_key(canonical_dump(design))}
        if inner is not None:
            inner_path = resolve_relative(config_path, inner.config)
            found["inner_loop"] = content_key(canonical_dump(load_design_config(inner_path)))
            synth = inner_synth or (resolve_relative(config_path, inner.synth) if inner.synth else None)
            if synth is not None:
                found["inner_loop_synth"] = synth_hash(synth)
        return found

    controllers = ["pd"] + (["full"] if design.controllers.full.enabled else []) + list(design.controllers.structured)
    return Stage(f"design:{key}", folder, ", ".join(controllers), inputs,
                 lambda: write_synth_outputs(synthesize_config(design, config_path, inner_synth), folder),
                 {name: s.seed for name, s in design.controllers.structured.items()})


def _scenario_config(name: str, stage: ScenarioStage, base: Path, designs: dict[str, Path]):
    """The scenario as flown in this run: its synth files are the run's design stages, its vehicle absolute."""
    path = resolve_relative(base, stage.config)
    cfg = load_scenario_config(path, stage.override)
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

    cfg, scenario_path = _scenario_config(name, stage, path, designs)
    folder = out / "scenarios" / name
    return Stage(f"scenario:{name}", folder, ", ".join(cfg.pairs()), _scenario_inputs(cfg, scenario_path),
                 lambda: write_simulation_outputs(run_scenario(cfg, scenario_path), folder), {"seed": cfg.seed})


def _identification_stage(cfg: PipelineConfig, path: Path, out: Path, designs: dict[str, Path]) -> Stage:
    ident = cfg.identification
    scenario, scenario_path = _scenario_config("identification", ident.scenario, path, designs)
    options = load_identify_config(resolve_relative(path, ident.options) if ident.options else None)
    folder = out / "identification"
    flight_inputs = _scenario_inputs(scenario, scenario_path)

    def inputs() -> dict[str, str]:
        return {**flight_inputs(), "options": content_key(canonical_dump(options))}

    def work() -> None:
        import shutil
        import tempfile

        from indihinf.identify.log import read_log
        from indihinf.identify.method import identify
        from indihinf.identify.output import write_identification_outputs
        from indihinf.sim.output import write_simulation_outputs
        from indihinf.sim.scenario import run_scenario

        folder.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".identification.") as tmp:
            tmp = Path(tmp)
            write_simulation_outputs(run_scenario(scenario, scenario_path), tmp / "flight", log=tmp / "flight-log.csv")
            log = read_log(tmp / "flight-log.csv")
            write_identification_outputs(identify(log, options), log, tmp / "identified")
            shutil.move(str(tmp / "flight"), tmp / "identified" / "flight")
            shutil.move(str(tmp / "flight-log.csv"), tmp / "identified" / "flight-log.csv")
            if folder.exists():
                shutil.rmtree(folder)
            shutil.move(str(tmp / "identified"), folder)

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

    def work() -> None:
        write_sweep_outputs(run_sweep(cfg, sweep_path, folder), folder)

    return Stage(f"sweep:{name}", folder, f"{cfg.samples} samples x {', '.join(list(scenario.controllers))}", inputs,
                 work, {"seed": cfg.seed})


def plan(cfg: PipelineConfig, path: Path, out: Path) -> list[Stage]:
    """Every stage of ``cfg``, its config loaded and validated, in the order they run."""
    path, out = Path(path), Path(out).resolve()
    designs = {key: out / "designs" / key for key in cfg.designs}
    stages = [_design_stage(key, stage, path, out, designs) for key, stage in cfg.designs.items()]
    if cfg.identification is not None:
        stages.append(_identification_stage(cfg, path, out, designs))
    stages += [_flight_stage(name, stage, path, out, designs) for name, stage in cfg.scenarios.items()]
    stages += [_sweep_stage(name, stage, path, out, designs) for name, stage in cfg.sweeps.items()]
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
    out.mkdir(parents=True, exist_ok=True)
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

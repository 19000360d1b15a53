"""The main job (``indihinf run configs/paper.yaml``): designs, identification flight, flights, report.

Every stage config is loaded and validated first (a typo in the last scenario fails before anything is
computed). Each stage writes into its own folder under the run folder and, last, a ``stage.json`` with the
stage's key and the hash of every file it wrote. The key hashes what the stage's result depends on, each by
content rather than by path or bytes: its resolved config, the configs and files it reads (the inner attitude
loop of a position design, the vehicle, the upstream synth.json without its timing fields, identified files,
identify options) and the code of the library (not of the report). A stage whose key is unchanged and whose
outputs are intact is reused; ``force`` recomputes. ``manifest.json`` records versions, keys, seeds, times and
what was reused; it is removed when a run starts and written when it ends, so a report never mixes runs.

Layout of a run folder::

    designs/<setup>/<loop>/    synth.json, summary.md, sensitivities.png       (indihinf synth)
    identification/            identified.yaml, fit.png, ..., flight/, flight-log.csv   (optional)
    scenarios/<name>/          metrics.json, <controller>.csv, figure.png        (indihinf simulate)
    report.html, report.md     the report (indihinf report), summary.json with --check
    pipeline.json              the resolved pipeline config;  manifest.json
"""

from __future__ import annotations

import hashlib
import json
import platform
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Callable

from indihinf.config import (canonical_dump, load_design_config, load_identified, load_identify_config,
                             load_scenario_config, load_vehicle_config)
from indihinf.config.models import resolve_relative
from indihinf.config.pipeline import PipelineConfig, ScenarioStage
from indihinf.errors import IndihinfError, InputError

PACKAGES = ("indihinf", "numpy", "scipy", "control", "slycot", "cvxpy", "clarabel", "numba", "pydantic", "pyyaml",
            "matplotlib", "typer", "rich")
STAGE_FILE = "stage.json"
# the report's own modules (the figure modules draw stage outputs and count as stage code)
REPORT_ONLY = {"claims.py", "render.py"}
# fields of synth.json that say how long a design took, not what it is
TIMING_KEYS = {"wall_time_s", "solve_time_s", "time_s"}


def code_version() -> str:
    """The package version and a hash of the library's source, the report excluded (rewording a report must
    not recompute designs and flights)."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] == "report" and path.name in REPORT_ONLY:
            continue
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return f"{_version('indihinf')}+{digest.hexdigest()[:12]}"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _key(*parts) -> str:
    return _sha(json.dumps(parts, sort_keys=True, default=str).encode())


def _without_timing(doc):
    if isinstance(doc, dict):
        return {k: _without_timing(v) for k, v in doc.items() if k not in TIMING_KEYS}
    if isinstance(doc, list):
        return [_without_timing(v) for v in doc]
    return doc


def _synth_hash(path: Path) -> str:
    """A synth.json by what it designed: a recomputed design that came out the same keeps downstream keys."""
    try:
        return _key(_without_timing(json.loads(Path(path).read_text())))
    except (OSError, json.JSONDecodeError):
        return "missing"  # an upstream stage of this run writes it; the key is taken again after it ran


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@dataclass
class StageRecord:
    name: str
    folder: str
    key: str
    reused: bool
    wall_time_s: float
    started: str
    ended: str
    inputs: dict[str, str] = field(default_factory=dict)
    seeds: dict[str, int] = field(default_factory=dict)
    outputs: dict[str, str] = field(default_factory=dict)


@dataclass
class PipelineResult:
    out: Path
    stages: list[StageRecord]
    started: str
    ended: str
    wall_time_s: float
    report: object = None   # the rendered Report (indihinf.report.render)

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


def _outputs(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): _sha(p.read_bytes()) for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != STAGE_FILE}


def _cached(folder: Path, key: str) -> bool:
    """Reusable: stage.json has this key and every file it lists is there, unchanged."""
    try:
        record = json.loads((folder / STAGE_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return False
    if record.get("key") != key or not record.get("outputs"):
        return False
    return all((folder / name).is_file() and _sha((folder / name).read_bytes()) == digest
               for name, digest in record["outputs"].items())


def _execute(stage: Stage, out: Path, code: str, force: bool) -> StageRecord:
    started, t0 = _now(), time.perf_counter()
    inputs = stage.inputs()
    key = _key(code, inputs)
    reused = not force and _cached(stage.folder, key)
    if not reused:
        stale = stage.folder / STAGE_FILE
        if stale.exists():
            stale.unlink()  # a half-rerun stage must not look complete
        try:
            stage.work()
        except IndihinfError as exc:
            raise type(exc)(f"stage {stage.name}: {exc}") from None
    record = StageRecord(name=stage.name, folder=str(stage.folder.relative_to(out)), key=key, reused=reused,
                         wall_time_s=time.perf_counter() - t0, started=started, ended=_now(), inputs=inputs,
                         seeds=stage.seeds, outputs=_outputs(stage.folder))
    if not reused:
        (stage.folder / STAGE_FILE).write_text(json.dumps(asdict(record), indent=2))
    return record


def _design_stage(key: str, stage, path: Path, out: Path) -> Stage:
    from indihinf.synth.design import synthesize_config
    from indihinf.synth.output import write_synth_outputs

    config_path = resolve_relative(path, stage.config)
    design = load_design_config(config_path, stage.override)
    folder = out / "designs" / key
    inner = design.plant.inner_loop

    def inputs() -> dict[str, str]:
        found = {"config": _key(canonical_dump(design))}
        if inner is not None:
            inner_path = resolve_relative(config_path, inner.config)
            found["inner_loop"] = _key(canonical_dump(load_design_config(inner_path)))
            if inner.synth is not None:
                found["inner_loop_synth"] = _synth_hash(resolve_relative(config_path, inner.synth))
        return found

    controllers = ["pd"] + (["full"] if design.controllers.full.enabled else []) + list(design.controllers.structured)
    return Stage(f"design:{key}", folder, ", ".join(controllers), inputs,
                 lambda: write_synth_outputs(synthesize_config(design, config_path), folder),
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
        found = {"config": _key(dump), "vehicle": _key(canonical_dump(load_vehicle_config(Path(cfg.vehicle))))}
        for loop in ("attitude", "position"):
            synth = getattr(cfg.synth, loop)
            if synth is not None:
                found[f"synth_{loop}"] = _synth_hash(Path(synth))
        if cfg.indi.model.identified is not None:
            found["identified"] = _key(canonical_dump(load_identified(resolve_relative(path,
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
        return {**flight_inputs(), "options": _key(canonical_dump(options))}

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


def plan(cfg: PipelineConfig, path: Path, out: Path) -> list[Stage]:
    """Every stage of ``cfg``, its config loaded and validated, in the order they run."""
    path, out = Path(path), Path(out).resolve()
    stages = [_design_stage(key, stage, path, out) for key, stage in cfg.designs.items()]
    designs = {key: out / "designs" / key for key in cfg.designs}
    if cfg.identification is not None:
        stages.append(_identification_stage(cfg, path, out, designs))
    stages += [_flight_stage(name, stage, path, out, designs) for name, stage in cfg.scenarios.items()]
    return stages


def stage_keys(cfg: PipelineConfig, path: Path, out: Path) -> dict[str, str]:
    """The key each stage would have now (upstream files as they are in ``out``): what a run would reuse."""
    code = code_version()
    return {stage.name: _key(code, stage.inputs()) for stage in plan(cfg, path, out)}


def run_pipeline(cfg: PipelineConfig, path: Path, out: Path, *, force: bool = False, check: bool = False,
                 progress: Progress | None = None) -> PipelineResult:
    """Run (or reuse) every stage of ``cfg`` into ``out`` and render the report there."""
    from indihinf.report.render import write_report

    progress = progress or Progress()
    path, out = Path(path), Path(out).resolve()
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder")
    stages = plan(cfg, path, out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").unlink(missing_ok=True)  # until this run is complete, the folder holds no run
    code = code_version()
    started, t0 = _now(), time.perf_counter()
    progress.start(len(stages) + 1)
    records = []
    for stage in stages:
        progress.stage(stage.name.replace(":", " "), stage.detail)
        records.append(_execute(stage, out, code, force))
        progress.done(records[-1])

    (out / "pipeline.json").write_text(json.dumps({"source": str(path), **canonical_dump(cfg)}, indent=2))
    progress.stage("report", "report.html, report.md" + (", summary.json" if check else ""))
    result = PipelineResult(out=out, stages=records, started=started, ended=_now(),
                            wall_time_s=time.perf_counter() - t0)
    write_manifest(result, cfg, path, code)
    t_report = time.perf_counter()
    result.report = write_report(out, check=check)
    progress.done(StageRecord(name="report", folder=".", key="", reused=False,
                              wall_time_s=time.perf_counter() - t_report, started=result.ended, ended=_now()))
    return result


def write_manifest(result: PipelineResult, cfg: PipelineConfig, path: Path, code: str) -> None:
    manifest = {
        "pipeline": cfg.name, "source": str(path), "pipeline_hash": _sha(Path(path).read_bytes()),
        "started": result.started, "ended": result.ended, "wall_time_s": result.wall_time_s,
        "code_version": code, "python": platform.python_version(), "machine": platform.machine(),
        "packages": {p: _version(p) for p in PACKAGES},
        "stages": [asdict(s) for s in result.stages],
        "reused": result.reused,
    }
    (result.out / "manifest.json").write_text(json.dumps(manifest, indent=2))


def load_run(out: Path) -> tuple[dict, dict]:
    """The manifest and the resolved pipeline config of a complete run folder (for ``indihinf report``)."""
    out = Path(out)
    docs = []
    for name in ("manifest.json", "pipeline.json"):
        try:
            doc = json.loads((out / name).read_text())
        except FileNotFoundError:
            raise InputError(f"{out}: no {name}; is this the folder of a complete 'indihinf run'?") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{out / name}: unreadable ({exc})") from None
        if not isinstance(doc, dict) or not doc:
            raise InputError(f"{out / name}: not an indihinf run file")
        docs.append(doc)
    manifest, pipeline = docs
    for key in ("stages", "designs", "scenarios"):
        if key not in (manifest if key == "stages" else pipeline):
            raise InputError(f"{out}: {'manifest' if key == 'stages' else 'pipeline'}.json has no '{key}'; rerun "
                             f"'indihinf run'")
    for stage in manifest["stages"]:
        try:
            key = json.loads((out / stage["folder"] / STAGE_FILE).read_text()).get("key")
        except (OSError, json.JSONDecodeError):
            key = None
        if key != stage["key"]:
            raise InputError(f"{out}: stage {stage['name']} is incomplete or from another run; rerun 'indihinf run'")
    return manifest, pipeline

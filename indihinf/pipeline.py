"""The main job (``indihinf run configs/paper.yaml``): designs -> identification -> flights -> report.

Each stage writes into its own folder under the run folder and, last, a ``stage.json`` holding the stage's key:
the hash of its resolved config, of every file it reads (upstream synth.json, vehicle, identify options) and of
the code. A stage whose key is unchanged and whose stage.json is there is reused, not recomputed; ``force``
reruns everything. ``manifest.json`` records versions, hashes, seeds, times and what was reused.

Layout of a run folder::

    designs/<setup>/<loop>/    synth.json, summary.md, sensitivities.png       (indihinf synth)
    identification/            flight/ (the logged flight), identified.yaml, fit.png, ...  (optional)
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

from indihinf.config import canonical_dump, load_design_config, load_identify_config, load_scenario_config
from indihinf.config.models import resolve_relative
from indihinf.config.pipeline import PipelineConfig, ScenarioStage
from indihinf.errors import IndihinfError, InputError

PACKAGES = ("indihinf", "numpy", "scipy", "control", "slycot", "cvxpy", "clarabel", "numba", "pydantic", "pyyaml",
            "matplotlib", "typer", "rich")
STAGE_FILE = "stage.json"


def code_version() -> str:
    """The package version and a hash of its source: a code change invalidates every cached stage."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return f"{_version('indihinf')}+{digest.hexdigest()[:12]}"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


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


@dataclass
class PipelineResult:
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


def _cached(folder: Path, key: str) -> bool:
    stage = folder / STAGE_FILE
    if not stage.is_file():
        return False
    try:
        return json.loads(stage.read_text()).get("key") == key
    except json.JSONDecodeError:
        return False


def _run_stage(name: str, folder: Path, out: Path, key: str, force: bool, work: Callable[[], None],
               inputs: dict[str, str], seeds: dict[str, int]) -> StageRecord:
    started, t0 = _now(), time.perf_counter()
    reused = not force and _cached(folder, key)
    if not reused:
        stale = folder / STAGE_FILE
        if stale.exists():
            stale.unlink()  # a half-rerun stage must not look complete
        try:
            work()
        except IndihinfError as exc:
            raise type(exc)(f"stage {name}: {exc}") from None
    record = StageRecord(name=name, folder=str(folder.relative_to(out)), key=key, reused=reused,
                         wall_time_s=time.perf_counter() - t0, started=started, ended=_now(), inputs=inputs,
                         seeds=seeds)
    if not reused:
        (folder / STAGE_FILE).write_text(json.dumps(asdict(record), indent=2))
    return record


def _design_seeds(config) -> dict[str, int]:
    return {name: s.seed for name, s in config.controllers.structured.items()}


def _scenario_key_dump(scenario) -> dict:
    """The scenario without its file paths (they enter the key as file hashes), so that a run folder that moves
    or is copied keeps its keys."""
    return {k: v for k, v in canonical_dump(scenario).items() if k not in ("synth", "vehicle")}


def _scenario_config(stage: ScenarioStage, base: Path, out: Path, designs: dict[str, Path]):
    """The scenario as flown in this run: its synth files are the run's design stages, its vehicle absolute."""
    path = resolve_relative(base, stage.config)
    cfg = load_scenario_config(path, stage.override)
    synth = {"attitude": str(designs[stage.attitude] / "synth.json"),
             "position": str(designs[stage.position] / "synth.json") if stage.position else None}
    cfg = cfg.model_copy(update={"synth": cfg.synth.model_copy(update=synth),
                                 "vehicle": str(resolve_relative(path, cfg.vehicle).resolve())})
    return cfg, path


def run_pipeline(cfg: PipelineConfig, path: Path, out: Path, *, force: bool = False, check: bool = False,
                 progress: Progress | None = None) -> PipelineResult:
    """Run (or reuse) every stage of ``cfg`` into ``out`` and render the report there."""
    from indihinf.report.render import write_report

    progress = progress or Progress()
    path, out = Path(path), Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    code = code_version()
    started, t0 = _now(), time.perf_counter()
    total = len(cfg.designs) + len(cfg.scenarios) + (cfg.identification is not None) + 1
    progress.start(total)
    records = []
    designs: dict[str, Path] = {}

    for key_name, stage in cfg.designs.items():
        config_path = resolve_relative(path, stage.config)
        design = load_design_config(config_path, stage.override)
        folder = out / "designs" / key_name
        inputs = {"config": _key(canonical_dump(design))}
        if design.plant.inner_loop is not None:
            inner = resolve_relative(config_path, design.plant.inner_loop.config)
            inputs["inner_loop"] = _file_hash(inner)
        progress.stage(f"design {key_name}", ", ".join(["pd"] + (["full"] if design.controllers.full.enabled
                                                                  else []) + list(design.controllers.structured)))

        def work(design=design, config_path=config_path, folder=folder):
            from indihinf.synth.design import synthesize_config
            from indihinf.synth.output import write_synth_outputs

            write_synth_outputs(synthesize_config(design, config_path), folder)

        records.append(_run_stage(f"design:{key_name}", folder, out, _key(code, inputs), force, work, inputs,
                                  _design_seeds(design)))
        progress.done(records[-1])
        designs[key_name] = folder

    if cfg.identification is not None:
        records.append(_identification_stage(cfg, path, out, designs, code, force, progress))
        progress.done(records[-1])

    for name, stage in cfg.scenarios.items():
        scenario, scenario_path = _scenario_config(stage, path, out, designs)
        folder = out / "scenarios" / name
        inputs = {"config": _key(_scenario_key_dump(scenario)), "vehicle": _file_hash(Path(scenario.vehicle)),
                  **{f"synth_{loop}": _file_hash(Path(f)) for loop, f in (("attitude", scenario.synth.attitude),
                                                                          ("position", scenario.synth.position))
                     if f is not None}}
        progress.stage(f"scenario {name}", ", ".join(scenario.pairs()))

        def work(scenario=scenario, scenario_path=scenario_path, folder=folder):
            from indihinf.sim.output import write_simulation_outputs
            from indihinf.sim.scenario import run_scenario

            write_simulation_outputs(run_scenario(scenario, scenario_path), folder)

        records.append(_run_stage(f"scenario:{name}", folder, out, _key(code, inputs), force, work, inputs,
                                  {"seed": scenario.seed}))
        progress.done(records[-1])

    (out / "pipeline.json").write_text(json.dumps({"source": str(path), **canonical_dump(cfg)}, indent=2))
    progress.stage("report", "report.html, report.md" + (", summary.json" if check else ""))
    t_report, report_started = time.perf_counter(), _now()
    # the report shows the stages' times and reuse: a manifest of the stages so far goes first
    result = PipelineResult(out=out, stages=records, started=started, ended=_now(),
                            wall_time_s=time.perf_counter() - t0)
    write_manifest(result, cfg, path, code)
    write_report(out, check=check)
    report = StageRecord(name="report", folder=".", key="", reused=False, wall_time_s=time.perf_counter() - t_report,
                         started=report_started, ended=_now())
    records.append(report)
    result = PipelineResult(out=out, stages=records, started=started, ended=_now(),
                            wall_time_s=time.perf_counter() - t0)
    write_manifest(result, cfg, path, code)
    progress.done(report)
    return result


def _identification_stage(cfg: PipelineConfig, path: Path, out: Path, designs: dict[str, Path], code: str,
                          force: bool, progress: Progress) -> StageRecord:
    ident = cfg.identification
    scenario, scenario_path = _scenario_config(ident.scenario, path, out, designs)
    options_path = resolve_relative(path, ident.options) if ident.options else None
    options = load_identify_config(options_path)
    folder = out / "identification"
    inputs = {"scenario": _key(_scenario_key_dump(scenario)), "vehicle": _file_hash(Path(scenario.vehicle)),
              "synth_attitude": _file_hash(Path(scenario.synth.attitude)), "options": _key(canonical_dump(options))}
    progress.stage("identification", f"{scenario.name} -> identify")

    def work():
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
            if folder.exists():
                shutil.rmtree(folder)
            shutil.move(str(tmp / "identified"), folder)
            shutil.move(str(tmp / "flight"), folder / "flight")
            shutil.move(str(tmp / "flight-log.csv"), folder / "flight-log.csv")

    return _run_stage("identification", folder, out, _key(code, inputs), force, work, inputs,
                      {"seed": scenario.seed})


def write_manifest(result: PipelineResult, cfg: PipelineConfig, path: Path, code: str) -> None:
    manifest = {
        "pipeline": cfg.name, "source": str(path), "pipeline_hash": _file_hash(path),
        "started": result.started, "ended": result.ended, "wall_time_s": result.wall_time_s,
        "code_version": code, "python": platform.python_version(), "machine": platform.machine(),
        "packages": {p: _version(p) for p in PACKAGES},
        "stages": [asdict(s) for s in result.stages],
        "reused": result.reused,
    }
    (result.out / "manifest.json").write_text(json.dumps(manifest, indent=2))


def load_run(out: Path) -> tuple[dict, dict]:
    """The manifest and the resolved pipeline config of a run folder (for ``indihinf report``)."""
    out = Path(out)
    for name in ("manifest.json", "pipeline.json"):
        if not (out / name).is_file():
            raise InputError(f"{out}: no {name}; is this the folder of an 'indihinf run'?")
    return json.loads((out / "manifest.json").read_text()), json.loads((out / "pipeline.json").read_text())


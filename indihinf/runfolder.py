"""The run folder of ``indihinf run``: its layout, the per-stage records, the manifest, and reading it back.

Both the pipeline (which writes a run) and the report (which reads one) use this module; neither imports the
other.

Layout of a run folder::

    designs/<setup>/<loop>/    synth.json, summary.md, sensitivities.png       (indihinf synth)
    identification/            identified.yaml, fit.png, ..., flight/, flight-log.csv   (optional)
    scenarios/<name>/          metrics.json, <controller>.csv, figure.png        (indihinf simulate)
    report.html, report.md     the report (indihinf report), summary.json with --check
    pipeline.json              the resolved pipeline config;  manifest.json

Every stage folder ends with a ``stage.json`` (a ``StageRecord``): the stage's key and the hash of every file
it wrote. ``manifest.json`` is written last, so a folder without one holds no complete run.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from indihinf.errors import InputError

STAGE_FILE = "stage.json"
MANIFEST_FILE = "manifest.json"
PIPELINE_FILE = "pipeline.json"
PACKAGES = ("indihinf", "numpy", "scipy", "control", "slycot", "cvxpy", "clarabel", "numba", "pydantic", "pyyaml",
            "matplotlib", "typer", "rich")
# fields of synth.json that say how long a design took, not what it is
TIMING_KEYS = {"wall_time_s", "solve_time_s", "time_s"}


def code_version() -> str:
    """The package version and a hash of the library's source, the ``report`` package excluded (rewording a
    report must not recompute designs and flights)."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if path.relative_to(root).parts[0] == "report":
            continue
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return f"{package_version('indihinf')}+{digest.hexdigest()[:12]}"


def package_version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def sha(data: bytes) -> str:
    """A short content hash (16 hex digits of SHA-256)."""
    return hashlib.sha256(data).hexdigest()[:16]


def content_key(*parts) -> str:
    """A hash of JSON-able ``parts`` (key order ignored): stage keys are made of these."""
    return sha(json.dumps(parts, sort_keys=True, default=str).encode())


def _without_timing(doc):
    if isinstance(doc, dict):
        return {k: _without_timing(v) for k, v in doc.items() if k not in TIMING_KEYS}
    if isinstance(doc, list):
        return [_without_timing(v) for v in doc]
    return doc


def synth_hash(path: Path) -> str:
    """A synth.json by what it designed: a recomputed design that came out the same keeps downstream keys."""
    try:
        return content_key(_without_timing(json.loads(Path(path).read_text())))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return "missing"  # an upstream stage of this run writes it; the key is taken again after it ran


def now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@dataclass
class StageRecord:
    """``stage.json``: what one stage was, how long it took and what it wrote (file -> hash)."""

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


def output_hashes(folder: Path) -> dict[str, str]:
    """Every file of a stage folder (``stage.json`` excepted) with its hash."""
    return {str(p.relative_to(folder)): sha(p.read_bytes()) for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != STAGE_FILE}


def _changed_outputs(folder: Path, outputs: dict[str, str]) -> list[str]:
    return [name for name, digest in outputs.items()
            if not (folder / name).is_file() or sha((folder / name).read_bytes()) != digest]


def is_cached(folder: Path, key: str) -> bool:
    """Reusable: stage.json has this key and every file it lists is there, unchanged."""
    try:
        record = json.loads((folder / STAGE_FILE).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    if not isinstance(record, dict) or record.get("key") != key or not record.get("outputs"):
        return False
    return not _changed_outputs(folder, record["outputs"])


def write_json_atomic(path: Path, document: dict) -> None:
    """Write ``document`` to ``path`` through a temporary file and a rename: a kill leaves the old file or the
    new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(document, indent=2))
    os.replace(tmp, path)


def write_stage_record(folder: Path, record: StageRecord) -> None:
    write_json_atomic(Path(folder) / STAGE_FILE, asdict(record))


def write_manifest(out: Path, *, pipeline: str, source: Path, started: str, ended: str, wall_time_s: float,
                   code: str, stages: list[StageRecord]) -> None:
    """``manifest.json``: versions, code, every stage's record; written last, it marks the run complete."""
    manifest = {
        "pipeline": pipeline, "source": str(source), "pipeline_hash": sha(Path(source).read_bytes()),
        "started": started, "ended": ended, "wall_time_s": wall_time_s,
        "code_version": code, "python": platform.python_version(), "machine": platform.machine(),
        "packages": {p: package_version(p) for p in PACKAGES},
        "stages": [asdict(s) for s in stages],
        "reused": [s.name for s in stages if s.reused],
    }
    write_json_atomic(Path(out) / MANIFEST_FILE, manifest)


@dataclass(frozen=True)
class RunRecord:
    """A complete run folder, as ``load_run`` found it.

    Parameters
    ----------
    folder : Path
        The run folder.
    manifest : dict
        ``manifest.json`` (versions, code version, the stages' records).
    pipeline : dict
        ``pipeline.json``: the resolved pipeline config of the run.
    """

    folder: Path
    manifest: dict
    pipeline: dict


def load_run(out: Path) -> RunRecord:
    """Read a complete run folder and check that every stage's files are the ones the run wrote.

    Raises
    ------
    InputError
        One line: no manifest (no complete run), an unreadable bookkeeping file, a stage from another run, or a
        stage file edited or removed since the run (named).
    """
    out = Path(out)
    docs = []
    for name in (MANIFEST_FILE, PIPELINE_FILE):
        try:
            doc = json.loads((out / name).read_text())
        except FileNotFoundError:
            raise InputError(f"{out}: no {name}; is this the folder of a complete 'indihinf run'?") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{out / name}: unreadable ({type(exc).__name__})") from None
        if not isinstance(doc, dict) or not doc:
            raise InputError(f"{out / name}: not an indihinf run file")
        docs.append(doc)
    manifest, pipeline = docs
    for key in ("stages", "designs", "scenarios"):
        if key not in (manifest if key == "stages" else pipeline):
            raise InputError(f"{out}: {'manifest' if key == 'stages' else 'pipeline'}.json has no '{key}'; rerun "
                             f"'indihinf run'")
    for stage in manifest["stages"]:
        folder = out / stage["folder"]
        try:
            record = json.loads((folder / STAGE_FILE).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            record = {}
        if not isinstance(record, dict) or record.get("key") != stage["key"]:
            raise InputError(f"{out}: stage {stage['name']} is incomplete or from another run; rerun 'indihinf run'")
        changed = _changed_outputs(folder, record.get("outputs", {}))
        if changed:
            raise InputError(f"{folder / changed[0]}: changed or removed since the run wrote it (stage "
                             f"{stage['name']}); rerun 'indihinf run' (it recomputes that stage)")
    return RunRecord(folder=out, manifest=manifest, pipeline=pipeline)

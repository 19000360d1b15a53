"""Files a simulation writes: time series per controller, metrics.json, figures, and the onboard-style log.

A simulation never removes or overwrites a file it did not write. Every output folder holds ``outputs.json``,
the record of the files ``simulate`` wrote there (name and content hash) and of the log it wrote last; a
folder holding anything else (a user's file, or one of ours edited since) is refused unless ``force`` is
given, and even then only our own files are replaced. Every output path is checked before anything is flown
(``check_outputs``), and the files are built in a temporary folder and moved in at the end, so that a
failure leaves the previous results as they were.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from indihinf.config.simulation import ScenarioConfig
from indihinf.errors import InputError
from indihinf.sim import kernel as K
from indihinf.sim.scenario import AXIS_UNIT, ScenarioResult

# the columns `indihinf identify` reads
LOG_COLUMNS = (("t", "t"), ("p", "gyro_p"), ("q", "gyro_q"), ("r", "gyro_r"), ("az", "acc_z"),
               ("u1", "u1"), ("u2", "u2"), ("u3", "u3"), ("u4", "u4"))
MANIFEST = "outputs.json"
MANIFEST_KIND = "indihinf.simulate.outputs"
FIXED_FILES = ("metrics.json", "figure.png")
# a controller's name becomes a file name: no folders, no hidden files
_FILE_STEM = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")
_LISTED = 5  # foreign files named in a refusal


@dataclass(frozen=True)
class OutputTargets:
    """Where one simulation writes, checked: the folder, the files it will hold, the optional log."""

    out: Path
    files: tuple[str, ...]
    log: Path | None
    log_controller: str | None
    force: bool


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_csv(path: Path, header: list[str], data: np.ndarray) -> None:
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.9g")


def write_timeseries(result: ScenarioResult, name: str, path: Path) -> None:
    """All recorded channels of one flight; the header names each column with its unit, ``x [m]``."""
    header = [f"{c} [{u}]" for c, u in K.CHANNELS]
    header[-1] = f"deviation [{AXIS_UNIT[result.config.metrics.axis]}]"
    _write_csv(path, header, result.flights[name].record)


def write_log(result: ScenarioResult, name: str, path: Path) -> None:
    """Onboard-style log of one flight: t (s), gyro p q r (rad/s), accelerometer az (m/s^2, body z, NED: about
    -9.81 in hover), motor commands u1..u4 (command units); the format ``indihinf identify`` reads."""
    flight = result.flights[name]
    data = np.column_stack([flight.channel(ch) for _, ch in LOG_COLUMNS])
    _write_csv(path, [c for c, _ in LOG_COLUMNS], data)


def check_log_request(cfg: ScenarioConfig, log_controller: str | None) -> None:
    """Refuse a --log that could not be written, before anything is flown."""
    if log_controller is not None and log_controller not in cfg.pairs():
        raise InputError(f"--log-controller '{log_controller}' is not flown by {cfg.name} (controllers: "
                         f"{list(cfg.pairs())})")
    if cfg.record_rate_hz != cfg.indi.rate_hz:
        raise InputError(f"--log needs every control step: record_rate_hz ({cfg.record_rate_hz:g}) must equal "
                         f"indi.rate_hz ({cfg.indi.rate_hz:g})")


def read_manifest(out: Path) -> dict:
    """The record of what ``simulate`` wrote into ``out``: ``{"files": {name: sha256}, "log": {...} | None}``;
    empty for a folder without one (or with one that is not ours)."""
    try:
        doc = json.loads((Path(out) / MANIFEST).read_text())
    except (OSError, ValueError):
        return {"files": {}, "log": None}
    if not isinstance(doc, dict) or doc.get("kind") != MANIFEST_KIND or not isinstance(doc.get("files"), dict):
        return {"files": {}, "log": None}
    log = doc.get("log")
    return {"files": {str(k): str(v) for k, v in doc["files"].items()},
            "log": log if isinstance(log, dict) and {"path", "sha256"} <= set(log) else None}


def _creatable(path: Path, what: str) -> None:
    """``path`` can be made: its nearest existing ancestor is a writable folder."""
    anc = path
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(f"{what} {path}: cannot be created, {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path}: cannot be created, {anc} is not writable")


def _same(a: Path, b: Path) -> bool:
    return a.resolve() == b.resolve()


def foreign_entries(out: Path) -> list[str]:
    """The entries of folder ``out`` that ``simulate`` did not write, or that changed since it wrote them."""
    own = read_manifest(out)["files"]
    found = []
    for entry in sorted(Path(out).iterdir()):
        if entry.name == MANIFEST:
            continue
        if entry.name not in own or not entry.is_file() or entry.is_symlink():
            found.append(entry.name)
        elif _digest(entry) != own[entry.name]:
            found.append(f"{entry.name} (changed since simulate wrote it)")
    return found


def check_outputs(cfg: ScenarioConfig, inputs: Sequence[Path], out: Path, log: Path | None = None,
                  log_controller: str | None = None, *, force: bool = False) -> OutputTargets:
    """Check every path a simulation of ``cfg`` would write, before anything is flown or written.

    Parameters
    ----------
    cfg : ScenarioConfig
        The scenario (its controllers name the time-series files).
    inputs : sequence of Path
        The files the run reads (``scenario.scenario_inputs``): never written, whatever ``force`` says.
    out : Path
        The output folder: new, empty, or holding only files a previous ``simulate`` wrote and left unchanged.
    log : Path, optional
        The onboard-style log: a new file, or the one a previous ``simulate`` into ``out`` wrote.
    log_controller : str, optional
        The flight the log records (default: the first).
    force : bool
        Write even though ``out`` holds other files (they are kept; ours of the same name are replaced), or
        ``log`` exists and was not written by ``simulate`` (it is replaced).

    Returns
    -------
    OutputTargets

    Raises
    ------
    InputError
        A path that is a folder where a file is needed (or the reverse), cannot be created, is an input of the
        run, or holds files the tool did not write (without ``force``).
    """
    out, log = Path(out), (Path(log) if log is not None else None)
    names = list(cfg.pairs())
    for name in names:
        if not _FILE_STEM.fullmatch(name):
            raise InputError(f"controllers: '{name}' cannot name an output file (letters, digits, '_', '.', '+', "
                             f"'-'; not starting with '.')")
    files = tuple(f"{n}.csv" for n in names) + FIXED_FILES
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder")
    _creatable(out, "--out")
    if out.exists():
        _creatable(out.parent, "--out")   # the new results are built beside it, then swapped in
    for path in inputs:
        if _same(out, path):
            raise InputError(f"--out {out}: is an input of this run")
        for name in files + (MANIFEST,):
            if _same(out / name, path):
                raise InputError(f"--out {out}: writing {name} there would overwrite {path}, an input of this run")
    manifest = read_manifest(out) if out.is_dir() else {"files": {}, "log": None}
    if out.is_dir() and not force:
        foreign = foreign_entries(out)
        if foreign:
            more = f" and {len(foreign) - _LISTED} more" if len(foreign) > _LISTED else ""
            raise InputError(f"--out {out}: holds files simulate did not write ({', '.join(foreign[:_LISTED])}{more}); "
                             f"give a new or empty folder, or --force to write beside them (they are kept)")
    if log is not None:
        check_log_request(cfg, log_controller)
        if _same(log, out):
            raise InputError(f"--log {log}: is the --out folder; give a file name")
        if log.is_dir():
            raise InputError(f"--log {log}: is a folder; give a file name")
        for path in inputs:
            if _same(log, path):
                raise InputError(f"--log {log}: is an input of this run; give another file name")
        if log.resolve().parent != out.resolve() and log.resolve().is_relative_to(out.resolve()):
            raise InputError(f"--log {log}: is in a subfolder of --out; put it in --out itself or outside it")
        if log.resolve().parent == out.resolve() and log.name in files + (MANIFEST,):
            raise InputError(f"--log {log}: {log.name} is one of the files simulate writes into --out")
        _creatable(log.parent, "--log")
        if log.exists():
            previous = manifest["log"]
            ours = (previous is not None and previous["path"] == str(log.resolve())
                    and _digest(log) == previous["sha256"])
            if not ours and not force:
                raise InputError(f"--log {log}: exists and was not written by simulate into {out} (or changed "
                                 f"since); give a new file name, or --force to replace it")
    return OutputTargets(out=out, files=files, log=log, log_controller=log_controller, force=force)


def _install_folder(tmp: Path, targets: OutputTargets, previous: dict) -> None:
    """Move the files built in ``tmp`` into ``targets.out``, removing only what an earlier ``simulate`` wrote."""
    out = targets.out
    if not out.exists():
        os.rename(tmp, out)
        return
    if not targets.force or not foreign_entries(out):
        # swap the whole folder: a kill in between leaves the previous results in the hidden backup
        backup = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.previous."))
        os.rename(out, backup / "old")
        os.rename(tmp, out)
        shutil.rmtree(backup)   # only simulate's own files, checked by check_outputs
        return
    # --force beside other files: replace ours one by one (each atomically), keep everything else
    for name in sorted(os.listdir(tmp)):
        if name != MANIFEST:
            os.replace(tmp / name, out / name)
    new = set(os.listdir(tmp)) | set(targets.files)
    for name, digest in previous["files"].items():
        stale = out / name
        if name not in new and stale.is_file() and _digest(stale) == digest:
            stale.unlink()   # a flight of an earlier run with other controllers
    os.replace(tmp / MANIFEST, out / MANIFEST)
    tmp.rmdir()


def write_simulation_outputs(result: ScenarioResult, out: Path, log: Path | None = None,
                             log_controller: str | None = None, *, force: bool = False) -> OutputTargets:
    """Write every file of ``result`` into ``out`` (and the log), as checked by ``check_outputs``.

    Parameters
    ----------
    result : ScenarioResult
        The flights.
    out, log, log_controller, force
        As for ``check_outputs``, which is called again here (the CLI calls it before flying too).

    Returns
    -------
    OutputTargets
        What was written.
    """
    from indihinf.sim.figures import plot_scenario

    targets = check_outputs(result.config, result.inputs, out, log, log_controller, force=force)
    out = targets.out
    previous = read_manifest(out) if out.is_dir() else {"files": {}, "log": None}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    log_tmp = None
    try:
        for name in result.flights:
            write_timeseries(result, name, tmp / f"{name}.csv")
        (tmp / "metrics.json").write_text(json.dumps(result.metrics(), indent=2) + "\n")
        plot_scenario(result, tmp / "figure.png")
        log_entry = None
        if targets.log is not None:
            flight = targets.log_controller or next(iter(result.flights))
            inside = targets.log.resolve().parent == out.resolve()
            targets.log.parent.mkdir(parents=True, exist_ok=True)
            log_tmp = tmp / targets.log.name if inside else Path(
                tempfile.mkstemp(dir=targets.log.parent, prefix=f".{targets.log.name}.")[1])
            write_log(result, flight, log_tmp)
            log_entry = {"path": str(targets.log.resolve()), "sha256": _digest(log_tmp), "controller": flight}
            if inside:
                log_tmp = None   # moves in with the folder
        manifest = {"format_version": 1, "kind": MANIFEST_KIND,
                    "files": {p.name: _digest(p) for p in sorted(tmp.iterdir())}, "log": log_entry}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
        _install_folder(tmp, targets, previous)
        if log_tmp is not None:
            os.replace(log_tmp, targets.log)
            log_tmp = None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
        if log_tmp is not None and log_tmp.exists():
            log_tmp.unlink()
    return targets

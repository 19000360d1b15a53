"""Flying a sweep: the samples are cut into fixed chunks, each chunk flies ``chunk_size x controllers`` vehicles
in one batched kernel call on a Dask worker, and every finished chunk is kept on disk at once.

The numbers do not depend on the engine: a chunk's flights are fixed by the sweep's seed and the indices of its
samples (never by the worker, the order of completion or the number of workers), and the aggregates are
computed from the chunks in index order. A sweep interrupted (Ctrl-C, a killed worker, a lost scheduler) keeps
every chunk it finished; the same command again flies only the missing ones.
"""

from __future__ import annotations

import json
import os
import sys
import time
import types
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from indihinf.config import canonical_dump, load_scenario_config, load_vehicle_config
from indihinf.config.models import resolve_relative
from indihinf.config.simulation import ScenarioConfig
from indihinf.config.sweep import SweepConfig
from indihinf.config.uncertainty import ParameterRange, resolve_uncertainty
from indihinf.errors import IndihinfError, InputError
from indihinf.runfolder import code_version, content_key, synth_hash
from indihinf.sim import kernel as K
from indihinf.sim.scenario import Batch, build_batch, fly
from indihinf.sim.uncertain import check_flight_parameters, uncertain_batch
from indihinf.sweep.sampling import SampleSet, draw_samples

# what each flight of a sweep keeps: one row of these per (sample, controller)
FIELDS = ("peak_deviation", "max_tilt_rad", "saturation_s", "diverged", "failed")
CHUNKS = "chunks"
KEY_FILE = "sweep-key.json"


class SweepInterrupted(IndihinfError):
    """Ctrl-C during a sweep: the finished chunks are kept (exit code 130, as for any interrupted command)."""

    exit_code = 130


class SweepIncomplete(IndihinfError):
    """The engine failed part-way (a lost scheduler, a chunk that killed its workers); finished chunks are kept."""

    exit_code = 1


@dataclass(frozen=True)
class SweepPlan:
    """Everything a sweep flies, resolved and checked before anything runs.

    Parameters
    ----------
    config : SweepConfig
        The sweep file's contents.
    scenario : ScenarioConfig
        The scenario as flown (override and synth files applied).
    controllers : tuple of str
        The controllers flown, in batch order.
    parameters : list of ParameterRange
        The uncertainty box.
    samples : SampleSet
        Every sample's parameters and noise seed.
    batch : Batch
        The nominal flight of every controller, metrics only (the chunks perturb it).
    key : str
        A hash of all of the above that the flights depend on, and of the code: chunks of another key are never
        reused.
    """

    config: SweepConfig
    scenario: ScenarioConfig
    controllers: tuple[str, ...]
    parameters: list[ParameterRange]
    samples: SampleSet
    batch: Batch
    key: str

    @property
    def chunks(self) -> list[tuple[int, int]]:
        n, size = len(self.samples), self.config.chunk_size
        return [(a, min(a + size, n)) for a in range(0, n, size)]


def sweep_scenario(config: SweepConfig, path: Path) -> tuple[ScenarioConfig, Path]:
    """The scenario a sweep flies (its override, controllers and synth files applied) and the scenario's file."""
    scenario_path = resolve_relative(path, config.scenario)
    if config.uncertainty is not None:  # refused before the scenario and its designs are read
        check_flight_parameters(tuple(resolve_uncertainty(config.uncertainty, path)), path)
    override = dict(config.override)
    if config.controllers is not None:
        override["controllers"] = list(config.controllers)
    synth = {k: str(resolve_relative(path, v).resolve()) for k, v in canonical_dump(config.synth).items()
             if v is not None}
    if synth:
        override["synth"] = synth
    return load_scenario_config(scenario_path, override), scenario_path


def plan_sweep(config: SweepConfig, path: Path) -> SweepPlan:
    """Resolve the scenario, the box and the samples of ``config`` (read from ``path``)."""
    scenario, scenario_path = sweep_scenario(config, path)
    box = config.uncertainty if config.uncertainty is not None else scenario.uncertainty
    where = path if config.uncertainty is not None else scenario_path
    flat = resolve_uncertainty(box, where)
    if not flat:
        raise InputError(f"{path}: no uncertainty to sweep over: give an uncertainty: section here or in "
                         f"{scenario_path}")
    parameters = [flat[name] for name in sorted(flat)]
    check_flight_parameters(tuple(p.name for p in parameters), where)
    batch = build_batch(scenario, scenario_path, record=False).batch.with_options(rec_every=0)
    samples = draw_samples(parameters, config.samples, config.sampler, config.seed)
    synth_files = {loop: synth_hash(resolve_relative(scenario_path, getattr(scenario.synth, loop)))
                   for loop in ("attitude", "position") if getattr(scenario.synth, loop)}
    # what the flights depend on, files by content (a moved folder, a new check limit or description keeps
    # the chunks)
    flown = {k: v for k, v in canonical_dump(config).items() if k not in ("check", "description", "synth",
                                                                          "scenario")}
    vehicle = load_vehicle_config(resolve_relative(scenario_path, scenario.vehicle))
    key = content_key(code_version(), flown, {k: v for k, v in canonical_dump(scenario).items()
                                              if k not in ("synth", "vehicle")},
                      canonical_dump(vehicle), synth_files, [p.to_dict() for p in parameters])
    return SweepPlan(config=config, scenario=scenario, controllers=batch.names, parameters=parameters,
                     samples=samples, batch=batch, key=key)


def fly_chunk(batch: Batch, names: tuple[str, ...], values: np.ndarray, seeds: np.ndarray, max_tilt_rad: float,
              max_saturated_s: float, threads: int = 0) -> np.ndarray:
    """Fly one chunk; returns (n_samples, n_controllers, len(FIELDS)). Runs on a worker."""
    if threads:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    flights = uncertain_batch(batch, names, values, seeds)
    met = fly(flights).met
    diverged = met[:, K.M_DIVERGED_STEP] >= 0
    saturated = met[:, K.M_SAT_STEPS] * flights.dt
    tilt = np.where(diverged, np.inf, met[:, K.M_MAX_TILT])
    peak = np.where(diverged, np.inf, met[:, K.M_PEAK])
    failed = diverged | (saturated > max_saturated_s) | (tilt > max_tilt_rad)
    rows = np.column_stack([peak, tilt, saturated, diverged, failed])
    return rows.reshape(len(seeds), len(batch.names), len(FIELDS))


class Progress:
    """What a sweep reports while it runs; the CLI draws it (the library never prints)."""

    def start(self, total: int, done: int, engine: str) -> None: ...
    def advance(self, chunk: int) -> None: ...


def _chunk_path(out: Path, index: int) -> Path:
    return out / CHUNKS / f"chunk-{index:05d}.npy"


def _prepare(out: Path, plan: SweepPlan) -> list[int]:
    """The chunk folder for this key (chunks of another key, which this command wrote, are removed); returns the
    indices of the chunks still to fly."""
    folder = out / CHUNKS
    key_file = folder / KEY_FILE
    try:
        old = json.loads(key_file.read_text()).get("key") if key_file.is_file() else None
    except (OSError, ValueError):
        old = None
    if old != plan.key and folder.is_dir():
        for f in folder.glob("chunk-*.npy"):
            f.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    key_file.write_text(json.dumps({"key": plan.key, "chunks": len(plan.chunks)}))
    shape = (None, len(plan.controllers), len(FIELDS))
    missing = []
    for index, (a, b) in enumerate(plan.chunks):
        path = _chunk_path(out, index)
        try:
            ok = np.load(path).shape == (b - a,) + shape[1:]
        except (OSError, ValueError):
            ok = False
        if not ok:
            missing.append(index)
    return missing


def _save_chunk(out: Path, index: int, rows: np.ndarray) -> None:
    path = _chunk_path(out, index)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.save(f, rows)
    os.replace(tmp, path)  # a kill leaves the chunk whole or absent


def _probe(scheduler: str) -> None:
    """Refuse at once an address nothing listens on (Dask itself retries a refused connection until its timeout)."""
    import socket
    from urllib.parse import urlsplit

    if "://" not in scheduler:
        raise InputError(f"--scheduler {scheduler}: give a Dask address, e.g. tcp://127.0.0.1:8786")
    parts = urlsplit(scheduler)
    if parts.scheme != "tcp":
        return  # tls://, ucx://, inproc://: left to Dask
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None:
        raise InputError(f"--scheduler {scheduler}: give host and port, e.g. tcp://127.0.0.1:8786")
    try:
        socket.create_connection((parts.hostname, port), timeout=5).close()
    except OSError as exc:
        raise InputError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc.strerror or exc})"
                         ) from None


def _client(scheduler: str | None, workers: int | None):
    from distributed import Client, LocalCluster

    if scheduler is not None:
        _probe(scheduler)
        try:
            return Client(scheduler, timeout="20s"), None, f"Dask scheduler {scheduler}"
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                             f"({type(exc).__name__}: {str(exc).splitlines()[0][:160] if str(exc) else 'timed out'})"
                             ) from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=50)
    return Client(cluster), cluster, f"Dask local cluster, {n} worker process{'es' if n > 1 else ''}"


@contextmanager
def _main_module_hidden(hide: bool):
    """The embedded cluster's worker processes are started by the spawn method, which imports the parent's main
    script again in each of them: a script calling ``run_sweep`` at its top level, without an
    ``if __name__ == "__main__":`` guard, would start a sweep in every worker. A chunk needs only indihinf, so
    the main module is hidden from multiprocessing while the cluster lives (workers restarted after a crash
    included) and any script works, guarded or not."""
    main = sys.modules.get("__main__")
    if hide and main is not None:
        sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        if hide and main is not None:
            sys.modules["__main__"] = main


def fly_missing(plan: SweepPlan, out: Path, missing: list[int], *, scheduler: str | None = None,
                workers: int | None = None, progress: Progress | None = None) -> str:
    """Fly the ``missing`` chunks on Dask, saving each as it finishes; returns a description of the engine."""
    progress = progress or Progress()
    if not missing:
        progress.start(len(plan.chunks), len(plan.chunks), "none needed")
        return "none (every chunk was kept from an earlier run)"
    from distributed import as_completed

    client = cluster = None
    futures = []
    with _main_module_hidden(scheduler is None):
        try:
            client, cluster, engine = _client(scheduler, workers)
            n_workers = max(1, len(client.scheduler_info().get("workers", {})) or 1)
            threads = max(1, (os.cpu_count() or 1) // n_workers) if scheduler is None else 0
            progress.start(len(plan.chunks), len(plan.chunks) - len(missing), engine)
            # the batch (a few hundred kB) goes with every task rather than scattered once: scattered data lost
            # with a killed worker cannot be recomputed, and every task needing it would be cancelled
            cfg, s = plan.config, plan.samples
            for index in missing:
                a, b = plan.chunks[index]
                futures.append(client.submit(fly_chunk, plan.batch, s.names, s.values[a:b], s.seeds[a:b],
                                             cfg.failure.max_tilt_rad, cfg.failure.max_saturated_s, threads,
                                             key=f"indihinf-sweep-{plan.key}-{index}", retries=2))
            index_of = {f.key: i for f, i in zip(futures, missing)}
            for future in as_completed(futures):
                index = index_of[future.key]
                _save_chunk(out, index, future.result())
                progress.advance(index)
        except KeyboardInterrupt:
            raise SweepInterrupted(f"interrupted: {_kept(out, plan)}; run the same command again to fly the "
                                   f"rest") from None
        except IndihinfError:
            raise
        except Exception as exc:  # a lost scheduler, a chunk that killed every worker it ran on
            first = str(exc).splitlines()[0][:200] if str(exc) else ""
            raise SweepIncomplete(f"the Dask engine failed ({type(exc).__name__}: {first}); {_kept(out, plan)}; "
                                  f"run the same command again to fly the rest") from None
        finally:
            for f in futures:
                f.cancel()
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
    return engine


def _kept(out: Path, plan: SweepPlan) -> str:
    done = len(plan.chunks) - len(_prepare_missing(out, plan))
    return f"{done} of {len(plan.chunks)} chunks are kept in {out / CHUNKS}"


def _prepare_missing(out: Path, plan: SweepPlan) -> list[int]:
    return [i for i in range(len(plan.chunks)) if not _chunk_path(out, i).is_file()]


def load_chunks(plan: SweepPlan, out: Path) -> np.ndarray:
    """Every flight of the sweep, (n_samples, n_controllers, len(FIELDS)), in sample order."""
    return np.concatenate([np.load(_chunk_path(out, i)) for i in range(len(plan.chunks))])


@dataclass(frozen=True)
class SweepRun:
    """What ``run_sweep`` did: the plan, every flight's row, the engine and the time it took."""

    plan: SweepPlan
    flights: np.ndarray
    engine: str
    chunks_kept: int
    wall_time_s: float


def run_sweep(config: SweepConfig, path: Path, out: Path, *, scheduler: str | None = None,
              workers: int | None = None, progress: Progress | None = None) -> SweepRun:
    """Plan, fly (or reuse) every chunk, and gather the flights of a sweep.

    Parameters
    ----------
    config : SweepConfig
        The sweep (``indihinf.config.load_sweep_config``).
    path : Path
        Its file (the scenario and synth files are relative to it).
    out : Path
        The output folder; its ``chunks/`` keeps finished chunks between runs.
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:port``); default: an embedded local cluster.
    workers : int, optional
        Worker processes of the embedded cluster (default: one per core).
    progress : Progress, optional
        Told of each finished chunk.

    Returns
    -------
    SweepRun
    """
    t0 = time.perf_counter()
    plan = plan_sweep(config, path)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder")
    if scheduler is not None:
        _probe(scheduler)   # before anything is written
    missing = _prepare(out, plan)
    engine = fly_missing(plan, out, missing, scheduler=scheduler, workers=workers, progress=progress)
    return SweepRun(plan=plan, flights=load_chunks(plan, out), engine=engine,
                    chunks_kept=len(plan.chunks) - len(missing), wall_time_s=time.perf_counter() - t0)

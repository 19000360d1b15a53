"""Monte-Carlo sweeps (``indihinf sweep``): the statistics, bad input, and the same sweep.json whatever the engine
(an embedded cluster of one or two workers, a real Dask scheduler and worker on 127.0.0.1, a worker killed in
the middle, a run interrupted and resumed)."""

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ROOT, SCENARIOS
from indihinf_cli.main import app
from typer.testing import CliRunner

from indihinf.config import load_sweep_config
from indihinf.errors import InputError
from indihinf.sweep.engine import Progress, run_sweep
from indihinf.sweep.output import write_sweep_outputs
from indihinf.sweep.sampling import draw_samples
from indihinf.sweep.stats import clopper_pearson

runner = CliRunner()


def _one_line(result, code, *needles):
    assert result.exit_code == code, result.output
    message = result.output.strip()
    assert "\n" not in message and "Traceback" not in message, message
    for needle in needles:
        assert needle in message, message


# ---- statistics ------------------------------------------------------------------------------------------

def _binomial_tail(k: int, n: int, p: float) -> float:
    """P(X >= k) for X ~ Binomial(n, p), summed exactly (no scipy)."""
    return sum(math.comb(n, j) * p ** j * (1 - p) ** (n - j) for j in range(k, n + 1))


@pytest.mark.parametrize("failures, flights, lower, upper", [
    (0, 10, 0.0, 0.3085),        # closed form 1 - 0.025^(1/10) = 0.30850
    (5, 10, 0.1871, 0.8129),     # tables of the exact binomial interval
    (10, 10, 0.6915, 1.0),
])
def test_clopper_pearson_against_known_values(failures, flights, lower, upper):
    r = clopper_pearson(failures, flights, 0.95)
    assert r.lower == pytest.approx(lower, abs=5e-5) and r.upper == pytest.approx(upper, abs=5e-5)
    # second route: the interval ends are where a binomial tail holds 2.5 % (each side), summed by hand
    if failures > 0:
        assert _binomial_tail(failures, flights, r.lower) == pytest.approx(0.025, abs=1e-9)
    if failures < flights:
        assert 1 - _binomial_tail(failures + 1, flights, r.upper) == pytest.approx(0.025, abs=1e-9)


def test_zero_failures_in_ten_thousand_is_a_bound_not_never():
    r = clopper_pearson(0, 10_000, 0.95)
    assert r.rate == 0.0
    assert r.upper == pytest.approx(1 - 0.025 ** (1 / 10_000), rel=1e-9)   # ~3.7e-4, the rule of three's 3/n
    assert 3.6e-4 < r.upper < 3.8e-4


def test_samples_depend_on_seed_and_index_only():
    from indihinf.config.uncertainty import ParameterRange

    box = [ParameterRange("tau_m_ratio", 1.0, 2.0, 1.0), ParameterRange("effectiveness_scale.roll", 0.7, 1.3, 1.0)]
    a, b = draw_samples(box, 64, "sobol", 3), draw_samples(box, 64, "sobol", 3)
    assert np.array_equal(a.values, b.values) and np.array_equal(a.seeds, b.seeds)
    assert a.values[:, 0].min() >= 1.0 and a.values[:, 0].max() <= 2.0
    # a scrambled Sobol fill of 64 points puts exactly 8 in each eighth of every axis
    assert np.all(np.histogram(a.values[:, 1], bins=8, range=(0.7, 1.3))[0] == 8)
    assert len(set(a.seeds.tolist())) == 64
    assert not np.array_equal(draw_samples(box, 64, "sobol", 4).seeds, a.seeds)


# ---- bad sweep configs: one line naming the key, exit 2, before anything is flown ------------------------

def _sweep_doc(synth: str, **changes) -> dict:
    doc = {
        "format_version": 1, "name": "small", "scenario": str(SCENARIOS / "attitude-input-disturbance.yaml"),
        "synth": {"attitude": synth}, "controllers": ["pd", "full", "reduced"],
        "override": {"duration_s": 2.0, "disturbances": [
            {"kind": "attitude_input", "start_s": 0.5, "end_s": 1.5, "value": [25.0, 0.0, 0.0]}]},
        "samples": 24, "seed": 1, "chunk_size": 6,
        "uncertainty": {"effectiveness_scale": {"roll": [0.7, 1.3], "pitch": [0.7, 1.3]}, "tau_m_ratio": [1.0, 2.0]},
        "check": {"max_failure_rate": {"pd": 0.5}},
    }
    doc.update(changes)
    return doc


@pytest.mark.parametrize("changes, needles", [
    ({"sampels": 10}, ("unknown key 'sampels'", "did you mean 'samples'")),
    ({"uncertainty": {"tau_m_ratio": [1.5, 1.5]}}, ("uncertainty.tau_m_ratio", "empty")),
    ({"uncertainty": {"gyro_filter_omega_n_ratio": [0.8, 1.2]}},
     ("uncertainty.gyro_filter_omega_n_ratio", "cannot vary")),
    ({"chunk_size": 0}, ("chunk_size",)),
    ({"controllers": ["pd", "pd"]}, ("controllers",)),
])
def test_bad_sweep_config_one_line_exit_2(tmp_path, changes, needles):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_sweep_doc(str(tmp_path / "no-such-synth.json"), **changes)))
    out = tmp_path / "out"
    _one_line(runner.invoke(app, ["sweep", str(path), "--out", str(out)]), 2, str(path), *needles)
    assert not out.exists()


# ---- engines: the same sweep.json, byte for byte ----------------------------------------------------------

@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory, attitude_synth_dir) -> Path:
    """24 samples x 3 controllers of 2 s flights with an input disturbance inside, in 4 chunks."""
    path = tmp_path_factory.mktemp("sweep") / "small.yaml"
    path.write_text(yaml.safe_dump(_sweep_doc(str(attitude_synth_dir / "synth.json"))))
    return path


@pytest.fixture(scope="module")
def reference(small_sweep, tmp_path_factory) -> Path:
    """The small sweep on an embedded cluster of two workers."""
    out = tmp_path_factory.mktemp("reference")
    run = run_sweep(load_sweep_config(small_sweep), small_sweep, out, workers=2)
    write_sweep_outputs(run, out)
    assert run.chunks_kept == 0 and "local cluster, 2 worker processes" in run.engine
    return out


class _Recorder(Progress):
    def __init__(self, on_advance=None):
        self.started, self.advanced, self.on_advance = None, [], on_advance

    def start(self, total, done, engine):
        self.started = (total, done, engine)

    def advance(self, chunk):
        self.advanced.append(chunk)
        if self.on_advance is not None:
            self.on_advance(len(self.advanced))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, "test set-up: the dask scheduler exited"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.3)
    raise AssertionError(f"test set-up: no scheduler on port {port} after {timeout} s")


@pytest.fixture
def dask_scheduler(tmp_path):
    """A real ``dask scheduler`` on 127.0.0.1 (a free port) and ``start_worker()`` to add real ``dask worker``
    processes to it (no nanny: a killed worker stays dead); every process is killed at teardown."""
    from distributed import Client

    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    procs = []
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "dask.log", "w")
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", str(port), "--no-dashboard"], stdout=log, stderr=log, env=env, cwd=ROOT)
    procs.append(scheduler)

    def start_worker(name: str) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", name],
                                stdout=log, stderr=log, env=env, cwd=ROOT)
        procs.append(proc)
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(sum(p.poll() is None for p in procs[1:]), timeout=120)
        return proc

    try:
        _wait_listening(port, scheduler)
        yield address, start_worker
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=30)
        log.close()


@pytest.mark.slow
def test_real_scheduler_and_a_killed_worker_give_the_local_sweep_json(small_sweep, reference, dask_scheduler,
                                                                       tmp_path):
    from distributed import Client

    address, start_worker = dask_scheduler
    survivor, doomed = start_worker("survivor"), start_worker("doomed")
    killed = threading.Event()

    def kill_doomed_while_it_holds_a_chunk() -> None:
        with Client(address, timeout="60s") as client:
            deadline = time.monotonic() + 300
            while time.monotonic() < deadline:
                workers = client.scheduler_info()["workers"]
                mine = next((a for a, w in workers.items() if w.get("name") == "doomed"), None)
                if mine is not None and client.processing().get(mine):
                    doomed.send_signal(signal.SIGKILL)   # its chunk is lost and flown again on the survivor
                    killed.set()
                    return
                time.sleep(0.05)

    watcher = threading.Thread(target=kill_doomed_while_it_holds_a_chunk, daemon=True)
    watcher.start()
    progress = _Recorder()
    out = tmp_path / "remote"
    run = run_sweep(load_sweep_config(small_sweep), small_sweep, out, scheduler=address, progress=progress)
    write_sweep_outputs(run, out)
    watcher.join(timeout=60)
    assert killed.is_set() and doomed.wait(timeout=30) == -signal.SIGKILL and survivor.poll() is None
    assert progress.started == (4, 0, f"Dask scheduler {address}") and sorted(progress.advanced) == [0, 1, 2, 3]
    assert (out / "sweep.json").read_bytes() == (reference / "sweep.json").read_bytes()
    assert (out / "samples.csv").read_bytes() == (reference / "samples.csv").read_bytes()


UNGUARDED_SCRIPT = """\
import json, sys
from pathlib import Path
from indihinf.config import load_sweep_config
from indihinf.sweep.engine import Progress, SweepInterrupted, run_sweep
from indihinf.sweep.output import write_sweep_outputs

# no `if __name__ == "__main__":` guard on purpose: the worker processes must not run this file again
path, out = Path(sys.argv[1]), Path(sys.argv[2])
class Interrupt(Progress):
    def __init__(self):
        self.done = 0
    def advance(self, chunk):
        self.done += 1
        if self.done == 2:
            raise KeyboardInterrupt
class Count(Progress):
    def start(self, total, done, engine):
        self.started, self.flown = (total, done), 0
    def advance(self, chunk):
        self.flown += 1
cfg = load_sweep_config(path)
try:
    run_sweep(cfg, path, out, workers=1, progress=Interrupt())
    interrupted = None
except SweepInterrupted as exc:
    interrupted = [str(exc), exc.exit_code, len(list((out / "chunks").glob("chunk-*.npy")))]
count = Count()
run = run_sweep(cfg, path, out, workers=1, progress=count)
write_sweep_outputs(run, out)
print(json.dumps({"interrupted": interrupted, "started": count.started, "flown": count.flown,
                  "kept": run.chunks_kept}))
"""


@pytest.mark.slow
def test_one_worker_interrupted_and_resumed_from_an_unguarded_script(small_sweep, reference, tmp_path):
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED_SCRIPT)
    out = tmp_path / "one-worker"
    done = subprocess.run([sys.executable, str(script), str(small_sweep), str(out)], capture_output=True,
                          text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    message, code, chunks_on_disk = report["interrupted"]
    assert code == 130 and chunks_on_disk == 2 and "2 of 4 chunks are kept" in message
    assert report["started"] == [4, 2] and report["flown"] == 2 and report["kept"] == 2
    assert (out / "sweep.json").read_bytes() == (reference / "sweep.json").read_bytes()


@pytest.mark.slow
def test_cli_check_exit_5_junit_and_kept_chunks(small_sweep, reference, tmp_path):
    out = tmp_path / "cli"
    shutil.copytree(reference, out)
    summary = json.loads((reference / "sweep.json").read_text())["controllers"]
    assert summary["reduced"]["failure_rate"]["failures"] > 0, "the small box must make reduced fail sometimes"
    doc = yaml.safe_load(small_sweep.read_text())
    doc["check"] = {"max_failure_rate": {"pd": 0.5, "reduced": 0.01}}   # a check changes no flight: chunks kept
    path = tmp_path / "checked.yaml"
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["sweep", str(path), "--out", str(out), "--check"])
    assert result.exit_code == 5, result.output
    assert "0 chunks flown, 4 kept" in result.output
    assert "error: reduced: failure rate up to" in result.output and "pd:" not in result.output.splitlines()[-1]
    junit = (out / "junit.xml").read_text()
    assert junit.count("<testcase") == 3 and 'failures="1"' in junit and 'skipped="1"' in junit
    assert (out / "sweep.json").read_bytes() != (reference / "sweep.json").read_bytes()  # the check is recorded
    again = runner.invoke(app, ["sweep", str(small_sweep), "--out", str(out), "--check"])
    assert again.exit_code == 0, again.output
    assert (out / "sweep.json").read_bytes() == (reference / "sweep.json").read_bytes()


@pytest.mark.slow
def test_unreachable_scheduler_one_line_exit_2(small_sweep, tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(InputError, match=f"--scheduler {address}: no Dask scheduler answers there"):
        run_sweep(load_sweep_config(small_sweep), small_sweep, tmp_path / "lib", scheduler=address)
    _one_line(runner.invoke(app, ["sweep", str(small_sweep), "--out", str(tmp_path / "o"), "--scheduler", address]),
              2, address)
    assert not (tmp_path / "o").exists() and not (tmp_path / "lib").exists()


# ---- the command delay the sweeps vary: a second route through the identification ------------------------

@pytest.mark.slow
def test_command_delay_is_what_the_identification_measures(synth_dirs, tmp_path):
    """The identification flight (PD, the noise of bebop.yaml, 30 s) flown with no delay, 2 ms (one control
    period) and 3 ms (one and a half: the fractional part held as the period's mean); ``identify`` fits the
    delay of the logged commands independently of the kernel. Bounds: a quarter of a period (0.5 ms)."""
    from conftest import resolved_scenario

    from indihinf.config import load_identify_config, load_scenario_config
    from indihinf.identify.log import read_log
    from indihinf.identify.method import identify
    from indihinf.sim import kernel as K
    from indihinf.sim.output import LOG_COLUMNS
    from indihinf.sim.scenario import build_batch, fly

    doc = resolved_scenario("identification-flight", synth_dirs)
    doc["duration_s"] = 30.0
    path = tmp_path / "identification-flight.yaml"
    path.write_text(yaml.safe_dump(doc))
    batch = build_batch(load_scenario_config(path), path).batch.repeated(3)
    delays = np.array([0.0, 0.002, 0.003])
    par = batch.fleet.par.copy()
    par[:, K.P_DELAY] = delays
    rec = fly(replace(batch, fleet=batch.fleet._replace(par=par))).rec
    channels = [c for c, _ in K.CHANNELS]
    for v, delay in enumerate(delays):
        log = tmp_path / f"log-{v}.csv"
        data = np.column_stack([rec[v, :, channels.index(ch)] for _, ch in LOG_COLUMNS])
        np.savetxt(log, data, delimiter=",", header=",".join(c for c, _ in LOG_COLUMNS), comments="")
        fit = identify(read_log(log), load_identify_config(None)).fit
        assert fit.delay_s == pytest.approx(delay, abs=0.5e-3), (delay, fit.delay_s)


# ---- the sweep stage of the main job and its report section ----------------------------------------------

@pytest.mark.slow
def test_pipeline_stage_reuses_chunks_by_content_and_the_report_reads_it(small_sweep, reference, attitude_synth_dir,
                                                                         tmp_path):
    from indihinf.config.pipeline import SweepStage
    from indihinf.pipeline import _sweep_stage
    from indihinf.report.render import _sweep_section

    design = tmp_path / "run" / "designs" / "simulation" / "attitude"
    shutil.copytree(attitude_synth_dir, design)          # the same design at another path
    stage = _sweep_stage("small", SweepStage(config=str(small_sweep), attitude="simulation/attitude"), small_sweep,
                         tmp_path / "run", {"simulation/attitude": design})
    assert stage.folder == tmp_path / "run" / "sweeps" / "small" and stage.detail == "24 samples x pd, full, reduced"
    shutil.copytree(reference / "chunks", stage.folder / "chunks")   # the key ignores paths: nothing is flown
    stage.work(stage.folder)   # the pipeline passes a scratch folder; the results go where it says
    doc, ref = (json.loads((d / "sweep.json").read_text()) for d in (stage.folder, reference))
    assert doc["key"] == ref["key"] and doc["controllers"] == ref["controllers"]
    section = _sweep_section(tmp_path / "run", "small")
    rows = {row[0]: row for row in section.tables[0].rows}
    for name, c in ref["controllers"].items():
        assert rows[name][1] == f"{c['failure_rate']['failures']} of 24"
    assert rows["pd"][-1] in ("holds", "does not hold") and rows["reduced"][-1] == ""
    assert [f.path.name for f in section.figures] == ["cdf.png", "failure_vs_parameters.png"]
    assert all((tmp_path / "run" / f.path).stat().st_size > 10_000 for f in section.figures)


def test_pipeline_sweep_names_an_unknown_design(tmp_path):
    from indihinf.config import load_pipeline_config

    doc = yaml.safe_load((ROOT / "configs" / "paper.yaml").read_text())
    doc["sweeps"]["attitude-robustness"]["attitude"] = "simulation/nope"
    path = tmp_path / "paper.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match="sweeps.attitude-robustness: design 'simulation/nope' is not among"):
        load_pipeline_config(path)


def test_the_shipped_sweep_is_the_box_of_the_robustness_requirements():
    cfg = load_sweep_config(ROOT / "configs" / "sweeps" / "attitude-robustness.yaml")
    u = cfg.uncertainty
    assert cfg.samples == 10_000 and cfg.controllers == ["pd", "reduced", "reduced_robust"] and cfg.override == {}
    assert (u.effectiveness_scale.roll.min, u.effectiveness_scale.roll.max) == (0.7, 1.3)
    assert (u.effectiveness_scale.pitch.min, u.effectiveness_scale.pitch.max) == (0.7, 1.3)
    assert (u.tau_m_ratio.min, u.tau_m_ratio.max) == (1.0, 2.0)
    assert (u.command_delay_s.min, u.command_delay_s.max) == (0.0, 0.004)


# ---- failure rates against the simulator's noise tails -----------------------------------------------------

@pytest.mark.slow
def test_failures_do_not_depend_on_the_truncated_noise_tails(attitude_synth_dir, monkeypatch):
    """The kernel's normal draws are the 65536 quantiles of a table, cut at 4.33 sigma: the mass beyond
    +/-4.17 sigma (1/65536 each side) sits in the two outer entries. Paired flights (same samples, same random
    bits) with those two entries moved out to +/-8 sigma, far beyond where an exact normal puts that mass
    (its mean there is 4.4 sigma), change no failure: what fails is decided by the vehicle, not by the noise's
    tail. Measured on 200 samples x 3 controllers of the shipped sweep: 0 flags changed, peak deviation by at
    most 9e-4 (relative); clipping every draw at 3 sigma (180 times the mass) changed 1 flag of 600. The
    sweep therefore keeps the table (the cheaper draw)."""
    from indihinf.sim import kernel as K
    from indihinf.sweep.engine import fly_chunk, plan_sweep

    path = ROOT / "configs" / "sweeps" / "attitude-robustness.yaml"
    plan = plan_sweep(load_sweep_config(path, {"samples": 48, "synth": {"attitude": str(attitude_synth_dir /
                                                                                         "synth.json")}}), path)
    s, f = plan.samples, plan.config.failure
    rows = {}
    far = K.NORMAL_TABLE.copy()
    far[0], far[-1] = -8.0, 8.0
    for name, table in (("table", K.NORMAL_TABLE), ("far tails", far)):
        monkeypatch.setattr(K, "NORMAL_TABLE", table)
        rows[name] = fly_chunk(plan.batch, s.names, s.values, s.seeds, f.max_tilt_rad, f.max_saturated_s)
    a, b = rows["table"], rows["far tails"]
    failed = a[:, :, 4].astype(bool)
    assert failed[:, 1].any() and not failed[:, 2].any()       # reduced fails in this box, reduced_robust not
    assert np.array_equal(failed, b[:, :, 4].astype(bool))
    ok = ~failed
    change = np.abs(b[:, :, 0][ok] / a[:, :, 0][ok] - 1)
    assert 0 < change.max() < 1e-2      # the tails were drawn (the flights differ), and matter this little

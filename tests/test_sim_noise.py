"""The simulator's normal draws: the 16-bit quantile table (default) and the exact normal (``noise: exact``),
against the standard normal's tails (theory: P(|Z| > x) = 2 Q(x), scipy.special.ndtr); and the notice the
CLI prints before the kernel compiles, and the lock that lets one process compile while the others wait."""

import numpy as np
import pytest
from scipy.special import ndtr


def _draws(noise: str, n: int) -> np.ndarray:
    from indihinf.sim import kernel as K

    code = K.NOISE_EXACT if noise == "exact" else K.NOISE_TABLE
    return K.normal_samples(n, 2024, code, K.NORMAL_TABLE)


def test_exact_normal_has_the_tails_the_table_cuts():
    n = 4_000_000
    exact, table = np.abs(_draws("exact", n)), np.abs(_draws("table", n))
    for x in (3.0, 4.0):
        expected = 2 * ndtr(-x) * n            # 10799 and 253 draws
        # binomial counts: within 5 standard deviations
        assert abs((exact > x).sum() - expected) < 5 * np.sqrt(expected), x
    assert (exact > 4.5).sum() > 5             # 27 expected
    # the table never goes past its last quantile, ndtri(1 - 0.5 / 65536) = 4.325
    assert table.max() == pytest.approx(4.3249, abs=1e-4) and (table > 4.5).sum() == 0
    assert np.var(_draws("exact", n)) == pytest.approx(1.0, abs=0.005)


def test_exact_noise_flies_other_draws_of_the_same_distribution(scenario):
    from indihinf.config import load_scenario_config
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import build_batch, fly

    def edit(noise):
        def _edit(doc):
            doc.update(controllers=["pd"], duration_s=2.0, disturbances=[], noise=noise)
            doc["metrics"]["windows"] = [[0.5, 2.0]]
        return _edit

    rms = {}
    for noise in ("table", "exact"):
        path = scenario("attitude-disturbance", edit(noise))
        met, _ = fly(build_batch(load_scenario_config(path), path, record=False).batch.repeated(200, seed=1))
        rms[noise] = np.sqrt(met[:, K.M_SUMSQ] / met[:, K.M_N])
    assert not np.array_equal(rms["table"], rms["exact"])
    # the mean rms roll deviation of 200 noise-driven hovers agrees to 5 % (its spread over seeds is ~10 %)
    assert rms["exact"].mean() == pytest.approx(rms["table"].mean(), rel=0.05)


def test_cli_says_when_it_compiles(scenario, tmp_path, monkeypatch):
    from indihinf.sim import scenario as sc
    from indihinf_cli.main import app
    from typer.testing import CliRunner

    def edit(doc):
        doc.update(controllers=["pd"], duration_s=1.0)
        doc["metrics"]["windows"] = [[0.5, 1.0]]

    path = scenario("attitude-step", edit)
    monkeypatch.setattr(sc, "kernel_needs_compiling", lambda: True)
    result = CliRunner().invoke(app, ["simulate", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "compiling the simulator kernel" in result.output
    monkeypatch.undo()
    assert sc.kernel_needs_compiling() is False     # compiled in this process now


def test_a_second_process_waits_for_the_first_compilation(tmp_path, monkeypatch):
    """While one process holds the compile lock (here a child process), a flight that would compile waits for it
    instead of compiling alongside; once the lock is released it goes on."""
    import subprocess
    import sys
    import threading

    from indihinf.sim import kernel as K
    from indihinf.sim import scenario as sc

    monkeypatch.setattr(sc, "kernel_needs_compiling", lambda: True)
    monkeypatch.setattr(K.simulate_batch._cache, "_cache_path", str(tmp_path))
    holder = subprocess.Popen([sys.executable, "-c", f"""
import fcntl, sys
with open({str(tmp_path / "simulate_batch.compile-lock")!r}, "a") as f:
    fcntl.flock(f, fcntl.LOCK_EX)
    print("held", flush=True)
    sys.stdin.readline()
"""], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    entered = threading.Event()

    def waiter():
        with sc._one_compilation_at_a_time(K):
            entered.set()

    thread = threading.Thread(target=waiter)
    thread.start()
    assert not entered.wait(1.0), "entered while another process held the compile lock"
    holder.stdin.write("\n")
    holder.stdin.flush()
    assert entered.wait(30.0), "still waiting after the other process released the lock"
    thread.join()
    assert holder.wait(10) == 0
    with sc._one_compilation_at_a_time(object()):   # another kernel module: never locks
        pass


def test_nothing_compiles_or_locks_when_numba_runs_the_kernel_as_plain_python(monkeypatch, tmp_path):
    """NUMBA_DISABLE_JIT=1 makes the kernel's functions plain Python (no dispatcher, no cache)."""
    from indihinf.sim import kernel as K
    from indihinf.sim import scenario as sc

    monkeypatch.setattr(K, "simulate_batch", K.simulate_batch.py_func)
    assert sc.kernel_needs_compiling() is False
    with sc._one_compilation_at_a_time(K):
        pass

"""The simulator kernel against the kernel it replaced: the one-loop kernel (no array views in the step loop)
must fly every flight bit for bit as main's step-function kernel of revision 4cfe2c2 did (metrics and every
recorded channel), on the branches a flight can take: position and attitude mode, command delays between
samples and of whole samples, exact-normal noise, the norm thrust increment, f_Bf from the accelerometer,
rotor-speed feedback. When the kernel's results change on purpose, this reference revision must move with
them (and the commit say what changed)."""

import importlib.util
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = "4cfe2c2"


@pytest.fixture(scope="module")
def bench():
    """benchmarks/sim.py (its loader of a revision's kernel; the benchmarks are not an installed package)."""
    spec = importlib.util.spec_from_file_location("benchmarks_sim", ROOT / "benchmarks" / "sim.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def reference_kernel(bench):
    try:
        return bench.kernel_at(REFERENCE)
    except (subprocess.CalledProcessError, FileNotFoundError):
        pytest.skip(f"revision {REFERENCE} is not in this checkout's history")


def _short(doc):
    """3 s of flight, the disturbances moved in proportion (they still act)."""
    scale = 3.0 / doc["duration_s"]
    for d in doc.get("disturbances", []):
        d["start_s"], d["end_s"] = d["start_s"] * scale, d["end_s"] * scale
    doc.update(duration_s=3.0)
    doc["metrics"]["windows"] = [[0.5, 3.0]]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["position-disturbance", "attitude-disturbance"])
def test_every_branch_flies_bit_identical_to_the_step_function_kernel(scenario, reference_kernel, name):
    from indihinf.config import load_scenario_config
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import build_batch, fly

    path = scenario(name, _short)
    base = build_batch(load_scenario_config(path), path).batch
    delayed = [replace(base, fleet=base.fleet._replace(par=base.fleet.par.copy())) for _ in range(2)]
    for batch, delay in zip(delayed, (0.003, 0.004)):   # 1.5 and 2 control periods
        batch.fleet.par[:, K.P_DELAY] = delay
    variants = {"as shipped": base, "delay 3 ms": delayed[0], "delay 4 ms": delayed[1],
                "exact noise": base.with_options(noise=K.NOISE_EXACT),
                "norm increment": base.with_options(thrust_increment=K.INCREMENT_NORM),
                "f_Bf from the accelerometer": base.with_options(thrust_estimate=K.THRUST_ACCELEROMETER),
                "rpm feedback": base.with_options(rpm_feedback=1),
                "8 seeds": base.repeated(8, seed=5).with_options(rec_every=0)}
    for what, batch in variants.items():
        now, before = fly(batch), fly(batch, reference_kernel)
        assert np.array_equal(now.met, before.met, equal_nan=True), what
        assert np.array_equal(now.rec, before.rec, equal_nan=True), what
        if what != "norm increment":   # eq. (19)'s norm cannot ask for less thrust: it may diverge (identically)
            # the flights are real ones: every recorded row filled, nothing diverged
            assert np.isfinite(now.rec).all() and (now.met[:, K.M_DIVERGED_STEP] == -1).all(), what

"""The simulator kernel against pinned flights: the one-loop kernel (no array views in the step loop) must fly
every flight bit for bit as main's step-function kernel of revision 4cfe2c2 did (metrics and every recorded
channel), on the branches a flight can take: position and attitude mode, command delays between samples and
of whole samples, exact-normal noise, the norm thrust increment, f_Bf from the accelerometer, rotor-speed
feedback, eight noise seeds. The flights' inputs and the reference kernel's outputs are stored in
tests/data/sim_kernel_reference.npz (tests/sim_kernel_reference.py made it with that revision's kernel and
describes the format); when the kernel's results change on purpose, regenerate it with the current kernel
(and say in the commit what changed)."""

import numpy as np
import pytest

from sim_kernel_reference import CASES, load, rec_digests


@pytest.fixture(scope="module")
def reference():
    return load()


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name", ["position-disturbance", "attitude-disturbance"])
def test_every_branch_flies_bit_identical_to_the_step_function_kernel(reference, scenario_name):
    from indihinf.sim import kernel as K
    from indihinf.sim.scenario import fly

    cases = [c for c in CASES if c.startswith(f"{scenario_name}: ")]
    assert len(cases) == 8
    for case in cases:
        pinned = reference[case]
        now = fly(pinned["batch"])
        assert np.array_equal(now.met, pinned["met"], equal_nan=True), case
        changed = [K.CHANNELS[c][0] for c, (a, b) in enumerate(zip(rec_digests(now.rec), pinned["rec_sha256"],
                                                                      strict=True)) if a != b]
        assert not changed, (case, changed)
        if case.endswith(": 8 seeds"):
            assert now.rec.shape[1] == 0 and len(now.met) == 24, case   # metrics only, 8 x 3 vehicles
        else:
            assert now.rec.shape[:2] == (3, 1500), case
        if not case.endswith(": norm increment"):   # eq. (19)'s norm cannot ask for less thrust: it may diverge
            # the flights are real ones: every recorded row filled, nothing diverged
            assert np.isfinite(now.rec).all() and (now.met[:, K.M_DIVERGED_STEP] == -1).all(), case

"""Full-order LMI synthesis against references.

* Regular plants: python-control ``hinfsyn`` (SLICOT SB10AD, Riccati); both controllers are re-verified
  with the project's norm routine and must agree within 0.5 %.
  hinfsyn's controller is only a reference where it stabilizes its own closed loop (checked).
* Singular plants (D21 = 0, which hinfsyn refuses): the full-order optimum cannot exceed the optimum of
  static output feedback, so gamma <= 1.005 x HIFOO's static gamma from COMPleib's reference table
  (tests/data/compleib/index.json, F. Leibfritz, COMPleib 1.1).
"""

import json

import control as ct
import numpy as np
import pytest

from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.lmi import lmi_hinf_synthesis

from conftest import DATA

# each synthesis takes seconds (several LMI solves, 30 s for the largest): the whole module is the slow tier
pytestmark = pytest.mark.slow

AGREEMENT_RTOL = 5e-3
INDEX = json.loads((DATA / "compleib" / "index.json").read_text())["plants"]
NAMES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21")


def compleib(name):
    data = np.load(DATA / "compleib" / f"{name}.npz")
    return plant_of([data[k] for k in NAMES])


def plant_of(mats, D22=None):
    nu, ny = mats[2].shape[1], mats[4].shape[0]
    return GeneralizedPlant(*mats, np.zeros((ny, nu)) if D22 is None else D22)


def random_regular_plant(seed):
    """Random plant with full-rank D12 (column) and D21 (row): the regular case hinfsyn solves."""
    rng = np.random.default_rng(seed)
    n, nw, nz, nu, ny = rng.integers(2, 6), 3, 3, rng.integers(1, 3), rng.integers(1, 3)
    A = rng.normal(size=(n, n))
    B1, B2 = rng.normal(size=(n, nw)), rng.normal(size=(n, nu))
    C1, C2 = rng.normal(size=(nz, n)), rng.normal(size=(ny, n))
    D11 = 0.1 * rng.normal(size=(nz, nw))
    D12 = np.vstack([np.zeros((nz - nu, nu)), np.eye(nu)])
    D21 = np.hstack([np.zeros((ny, nw - ny)), np.eye(ny)])
    return plant_of([A, B1, B2, C1, C2, D11, D12, D21])


def riccati_gamma(plant):
    A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
    P = ct.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]]))
    K, *_ = ct.hinfsyn(P, plant.ny, plant.nu)
    return hinf_norm(*closed_loop_of(plant, K))


def lmi_gamma(plant):
    result = lmi_hinf_synthesis(plant)
    norm = hinf_norm(*closed_loop_of(plant, result.controller))  # independent of the synthesis' own check
    assert norm.stable
    assert norm.value == pytest.approx(result.gamma, rel=1e-6)
    return norm.value


# DIS5 is regular too, but hinfsyn's own controller leaves a closed-loop pole on the imaginary axis there
# Random seeds whose hinfsyn controller stabilizes its own closed loop: for seeds 2, 3, 4, 8 (of 0..29,
# half of them) SB10AD returns a gamma but a destabilizing controller, so it is no reference there.
RANDOM_SEEDS = (0, 1, 5, 6, 7, 9, 10, 11, 14)
REGULAR = [("compleib", "AC4"), ("compleib", "AC8")] + [("random", s) for s in RANDOM_SEEDS]


@pytest.mark.parametrize("kind,key", REGULAR, ids=[f"{k}-{v}" for k, v in REGULAR])
def test_lmi_agrees_with_riccati_on_regular_plants(kind, key):
    plant = compleib(key) if kind == "compleib" else random_regular_plant(key)
    ric = riccati_gamma(plant)
    assert ric.stable
    assert lmi_gamma(plant) == pytest.approx(ric.value, rel=AGREEMENT_RTOL)


SINGULAR = ["AC2", "AC3", "AC11", "HE1", "HE2", "REA1", "REA2", "DIS2", "NN2", "NN4", "NN8", "NN15"]


@pytest.mark.parametrize("name", SINGULAR)
def test_lmi_solves_singular_compleib_plants(name):
    plant = compleib(name)
    assert np.linalg.matrix_rank(plant.D21) < plant.ny  # hinfsyn's rank condition fails: it refuses these
    assert lmi_gamma(plant) <= 1.005 * INDEX[name]["hifoo_static_gamma"]


def test_lmi_with_d22_matches_riccati():
    """D22 != 0 is removed by loop shifting; hinfsyn handles D22 itself, so the two must still agree."""
    base = random_regular_plant(0)
    rng = np.random.default_rng(100)
    plant = plant_of(base.matrices()[:8], 0.5 * rng.normal(size=(base.ny, base.nu)))
    ric = riccati_gamma(plant)
    lmi = hinf_norm(*closed_loop_of(plant, lmi_hinf_synthesis(plant).controller))
    assert ric.stable and lmi.stable
    assert lmi.value == pytest.approx(ric.value, rel=AGREEMENT_RTOL)

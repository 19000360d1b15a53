"""Tests of indihinf.synth.lmi (Gahinet-Apkarian LMI H-infinity synthesis).

Sources: reference attitude plant from the project brief (python-control hinfsyn
with 1e-4 / 1e-5 fictitious rate noise gives 1.41551 / 1.41542, so the noise-free
infimum is about 1.4154); COMPleib 1.1 plants in tests/data/compleib.
Agreement with hinfsyn and COMPleib is in test_lmi_reference.py.
"""


import numpy as np
import pytest

from indihinf.errors import DesignError, InputError
from indihinf.synth.lmi import lmi_hinf_synthesis


def attitude_plant():
    tau = 1 / 53.94; Ms = 2; wb = 2 * np.pi * 1.8; eps = 1e-4; Md = 400; Wu = 800; Wn = 0.1
    A = np.zeros((4, 4)); A[0, 0] = -1 / tau; A[1, 0] = 1; A[2, 1] = 1
    aw = -wb * eps; cw = wb - wb * eps / Ms; dw = 1 / Ms
    A[3, 3] = aw; A[3, 2] = -1.0
    B1 = np.zeros((4, 3)); B1[0, 1] = Md / tau; B1[3, 0] = 1; B1[3, 2] = -1
    B2 = np.zeros((4, 1)); B2[0, 0] = 1 / tau
    C1 = np.zeros((3, 4)); C1[0, 3] = cw; C1[0, 2] = -dw; C1[2, 2] = Wn
    D11 = np.zeros((3, 3)); D11[0, 0] = dw; D11[0, 2] = -dw; D11[2, 2] = Wn
    D12 = np.zeros((3, 1)); D12[1, 0] = 1 / Wu
    C2 = np.zeros((2, 4)); C2[0, 2] = -1; C2[1, 1] = 1
    D21 = np.zeros((2, 3)); D21[0, 0] = 1; D21[0, 2] = -1
    return A, B1, B2, C1, C2, D11, D12, D21


def test_input_error_names_matrix():
    p = list(attitude_plant())
    p[6] = np.zeros((2, 1))  # D12 with wrong number of rows
    with pytest.raises(InputError, match=r"D12 must have as many rows as C1 \(3\), has 2"):
        lmi_hinf_synthesis(*p)


def test_design_error_unstabilisable():
    A = np.diag([1.0, -1.0]); B1 = np.eye(2); B2 = np.array([[0.0], [1.0]])
    C1 = np.eye(2); C2 = np.eye(2); D11 = np.zeros((2, 2)); D12 = np.array([[0.0], [1.0]])
    D21 = np.eye(2)
    with pytest.raises(DesignError, match="not controllable from u"):
        lmi_hinf_synthesis(A, B1, B2, C1, C2, D11, D12, D21)


# Acceptance of the design-core issue: within 0.5 % of the Riccati value 1.4155 (1e-4 rate noise); the
# noise-free infimum is no larger (about 1.4154), so 1.4155 * 1.005 bounds what we must reach.
ATTITUDE_REFERENCE_GAMMA = 1.4155


def test_attitude_full_order_near_the_riccati_value():
    result = lmi_hinf_synthesis(*attitude_plant())
    assert result.gamma <= ATTITUDE_REFERENCE_GAMMA * 1.005
    # cannot beat the infimum (hinfsyn with 1e-5 rate noise: 1.41542, so no less than ~1.4154)
    assert result.gamma >= 1.4150
    assert result.AK.shape == (4, 4)
    # every candidate was re-verified; the returned one is the recomputed value, not the solver's
    assert any(c.gamma == result.gamma for c in result.candidates)


def test_infeasible_plant_is_a_design_error_naming_the_mode():
    # an integrator in the weight that u cannot reach: the classic "imaginary-axis pole no weight sees"
    A = np.array([[0.0, 0.0], [0.0, -1.0]]); B1 = np.eye(2); B2 = np.array([[0.0], [1.0]])
    C1 = np.eye(2); C2 = np.eye(2); D11 = np.zeros((2, 2)); D12 = np.array([[0.0], [1.0]]); D21 = np.eye(2)
    with pytest.raises(DesignError, match=r"s = 0\+0j.*not controllable from u"):
        lmi_hinf_synthesis(A, B1, B2, C1, C2, D11, D12, D21)

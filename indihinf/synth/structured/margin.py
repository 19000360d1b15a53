"""The disk-margin goal at a plant input, as systune's margin goal (TuningGoal.Margins), SISO loop-at-a-time.

Break the loop at the plant input u and add a disturbance there: the plant sees u_p = u_c + d, the controller
gives u_c = K y and y = G u_p, so u_p = (1 - K G)^-1 d = S d with S = 1 / (1 + L), L = -K G (negative-feedback
convention, the loop ``indihinf.lti.analysis.input_margins`` breaks). The balanced disk margin of Seiler, Packard
and Gahinet ("An introduction to disk margins", IEEE CSM 40(5), 2020; skew sigma = 0) is

    alpha = 1 / ||S - 1/2||_inf,    S - 1/2 = (S - T)/2 = (1 - L) / (2 (1 + L)),

the largest alpha for which every gain/phase variation f in the disk |(f - 1)/(f + 1)| <= alpha/2 at u keeps the
loop stable. So alpha >= alpha_min is the H-infinity goal alpha_min ||S - 1/2||_inf <= 1 on the channel

    d -> u_p - d/2 = u_c + d/2,

which this module adds to the generalized plant as one exogenous input and one performance output: the
disturbance enters wherever u does (B2, D12, D22 columns), the output reads u_c directly (D12 row e_u) plus d/2
(D11). A hard goal keeps the margin; a soft one trades it against the other soft goals at the level 1/alpha_min.
"""

from __future__ import annotations

import numpy as np

from indihinf.errors import InputError
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.structured.problem import Goal


def margin_signals(u: str) -> tuple[str, str]:
    """Names of the channel added for the disk margin at plant input ``u``: (disturbance input, output)."""
    return f"dm_{u}", f"zm_{u}"


def with_input_margin_channel(plant: GeneralizedPlant, u: str) -> GeneralizedPlant:
    """``plant`` with the channel d -> u_c + d/2 at its input ``u`` (module docstring).

    Parameters
    ----------
    plant : GeneralizedPlant
        A generalized plant holding ``u`` among its control inputs.
    u : str
        The plant input where the loop is broken.

    Returns
    -------
    GeneralizedPlant
        The same plant with one more exogenous input and performance output (``margin_signals(u)``); the
        other channels are unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> P = GeneralizedPlant(A=[[-1.0]], B1=[[1.0]], B2=[[1.0]], C1=[[1.0]], C2=[[1.0]], D11=[[0.0]],
    ...                      D12=[[0.0]], D21=[[0.0]], D22=[[0.0]])
    >>> with_input_margin_channel(P, "u1").w, with_input_margin_channel(P, "u1").z
    (('w1', 'dm_u1'), ('z1', 'zm_u1'))
    """
    if u not in plant.u:
        raise InputError(f"disk margin: the plant has no input {u!r} (inputs: {', '.join(plant.u)})")
    d_name, z_name = margin_signals(u)
    if d_name in plant.w or z_name in plant.z:
        raise InputError(f"disk margin: the plant already has the margin channel of {u!r}")
    j = plant.u.index(u)
    row = np.zeros((1, plant.nu))
    row[0, j] = 1.0
    D11 = np.block([[plant.D11, plant.D12[:, [j]]], [np.zeros((1, plant.nw)), np.full((1, 1), 0.5)]])
    return GeneralizedPlant(A=plant.A, B1=np.hstack([plant.B1, plant.B2[:, [j]]]), B2=plant.B2,
                            C1=np.vstack([plant.C1, np.zeros((1, plant.nx))]), C2=plant.C2, D11=D11,
                            D12=np.vstack([plant.D12, row]), D21=np.hstack([plant.D21, plant.D22[:, [j]]]),
                            D22=plant.D22, w=plant.w + (d_name,), u=plant.u, z=plant.z + (z_name,), y=plant.y)


def disk_margin_goal(u: str, minimum: float, hard: bool, name: str = "disk_margin", nominal_only: bool = False) -> Goal:
    """The goal alpha >= ``minimum`` at plant input ``u``: ``minimum * ||S - 1/2||_inf <= 1``.

    Parameters
    ----------
    u : str
        The plant input (the plant must carry ``with_input_margin_channel(plant, u)``).
    minimum : float
        The balanced disk margin wanted, alpha_min > 0.
    hard : bool
        A hard goal (kept) or a soft one (minimized with the others).
    name : str
        The goal's name.
    nominal_only : bool
        In a multi-model design, keep the margin on the nominal model alone.

    Returns
    -------
    Goal
        Its value is alpha_min / alpha: <= 1 where the margin is met.
    """
    if not minimum > 0:
        raise InputError(f"disk_margin.min must be > 0, got {minimum}")
    d_name, z_name = margin_signals(u)
    return Goal(name, outputs=(z_name,), inputs=(d_name,), hard=hard, scale=float(minimum),
                channel=f"{u}: alpha_min (S - 1/2)", nominal_only=nominal_only)


def disk_margin_of(goal_value: float, minimum: float) -> float:
    """The disk margin alpha a margin goal's value stands for (value = alpha_min / alpha)."""
    return float(minimum / goal_value) if goal_value > 0 else float("inf")

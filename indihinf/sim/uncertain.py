"""Flights of an uncertain vehicle: one batch row per (sample, controller), the vehicle of each sample drawn from
an ``uncertainty:`` box while INDI and the controllers keep their model.

What each parameter changes (k = truth / model throughout):

* ``effectiveness_scale.<axis>``: INDI's model of that row of G12 (and of G2) is the truth divided by k, so each
  increment INDI commands moves the vehicle k times as much as it expects (the loop gain is k);
* ``tau_m_ratio``: the true motor time constant is the modelled one times the ratio (INDI's actuator model,
  the one its increments are computed with, is kept);
* ``command_delay_s``: a transport delay between the motor commands and the motors, s (the kernel's
  ``P_DELAY``; INDI's actuator model does not know it, as the filter-synchronized INDI of the paper assumes
  none);
* ``mass_scale``, ``inertia_scale``: the true mass and inertia (the guidance law's mass model is kept).

The samples are the rows of ``values`` in the order of ``names``; every controller of a sample flies the same
vehicle with the same noise sequence (``seeds``), so controllers are compared on equal terms.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from indihinf.errors import InputError
from indihinf.sim import kernel as K
from indihinf.sim.scenario import Batch

ROWS = {"roll": 0, "pitch": 1, "yaw": 2, "thrust": 3}   # rows p_dot, q_dot, r_dot, a_z of G12
FLIGHT_PARAMETERS = tuple(f"effectiveness_scale.{a}" for a in ROWS) + ("tau_m_ratio", "command_delay_s",
                                                                        "mass_scale", "inertia_scale")


def check_flight_parameters(names: tuple[str, ...], where: object = None) -> None:
    """Refuse a parameter the simulator cannot vary (one line naming it and, if given, the file ``where``)."""
    for name in names:
        if name not in FLIGHT_PARAMETERS:
            raise InputError(f"{where}: " * (where is not None) + f"uncertainty.{name}: the simulator cannot vary "
                             f"it per flight (it varies {', '.join(FLIGHT_PARAMETERS)})")


def uncertain_batch(batch: Batch, names: tuple[str, ...], values: np.ndarray, seeds: np.ndarray) -> Batch:
    """``batch`` (one row per controller) flown once per sample: ``len(values) x len(batch.names)`` rows.

    Parameters
    ----------
    batch : Batch
        The nominal flights of every controller (``indihinf.sim.scenario.build_batch``).
    names : tuple of str
        The uncertain parameters, the columns of ``values`` (see ``FLIGHT_PARAMETERS``).
    values : ndarray, shape (n_samples, len(names))
        One vehicle per row, in the parameters' own units (ratios truth / model; the delay in s).
    seeds : ndarray of uint64, shape (n_samples,)
        The noise seed of each sample (shared by its controllers).

    Returns
    -------
    Batch
        Row ``i * n_controllers + c`` is sample ``i`` flown by controller ``c``.
    """
    check_flight_parameters(names)
    values = np.asarray(values, dtype=float).reshape(len(seeds), len(names))
    n_ctrl = len(batch.names)
    out = batch.repeated(len(seeds))
    per_vehicle = np.repeat(values, n_ctrl, axis=0)          # (n_samples * n_ctrl, n_params)
    fleet = out.fleet
    par, G12inv, G2 = fleet.par.copy(), fleet.G12inv.copy(), fleet.G2.copy()
    for j, name in enumerate(names):
        k = per_vehicle[:, j]
        if name.startswith("effectiveness_scale."):
            row = ROWS[name.split(".", 1)[1]]
            # the model row is truth / k: (diag(1/k) G)^-1 = G^-1 diag(k) scales column ``row`` of the inverse
            G12inv[:, :, row] *= k[:, None]
            G2[:, row, :] /= k[:, None]
        elif name == "tau_m_ratio":
            par[:, K.P_TAU] *= k
        elif name == "command_delay_s":
            par[:, K.P_DELAY] = k
        elif name == "mass_scale":
            par[:, K.P_MASS] *= k
        elif name == "inertia_scale":
            par[:, K.P_IXX:K.P_IZZ + 1] *= k[:, None]
    seeds = np.repeat(np.asarray(seeds, dtype=np.uint64), n_ctrl)
    return replace(out, fleet=fleet._replace(par=par, G12inv=G12inv, G2=G2, seeds=seeds))

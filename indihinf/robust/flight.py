"""The second route for a robustness verdict: a nonlinear flight at a point of the box.

The vehicle's motors get the point's time constant (``tau_m_ratio`` times the modelled one) and its effectiveness
the point's scale, while INDI and the design keep the model: the vehicle file's ``tau_m_s`` is scaled and
``indi.model.tau_m_scale`` / ``G12_scale`` bring INDI's belief back to the modelled values. The loop counts as
having lost stability if the flight diverges or the roll still oscillates at the end, after the disturbances
(a decaying loop settles there to sensor-noise level).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from indihinf.config import load_scenario_config, load_yaml
from indihinf.config.models import resolve_relative
from indihinf.errors import InputError
from indihinf.sim.kernel import CHANNELS, P_DELAY, P_UMAX
from indihinf.sim.scenario import build_batch, divergence_message, flight_metrics, fly

TAIL_S = 1.0
OSCILLATING_RAD = 0.02   # rms roll over the last TAIL_S s above which the loop has not settled
# a loop that lost stability at a frequency the roll barely shows (a fast controller pole against a command
# delay, hundreds of rad/s) is held by the motor limits instead: commands at a limit for most of the last
# TAIL_S s, long after the disturbance, are an oscillation bounded by saturation, not a settled flight
SATURATED_TAIL_FRACTION = 0.5


@dataclass(frozen=True)
class FlightCheck:
    """One nonlinear flight at a parameter point."""

    controller: str
    point: dict[str, float]
    diverged: str | None
    peak_roll_rad: float
    tail_rms_roll_rad: float
    saturation_s: float
    tail_saturated_fraction: float

    @property
    def lost_stability(self) -> bool:
        return (self.diverged is not None or self.tail_rms_roll_rad > OSCILLATING_RAD
                or self.tail_saturated_fraction > SATURATED_TAIL_FRACTION)

    def to_dict(self) -> dict:
        return {"controller": self.controller, "point": self.point, "diverged": self.diverged,
                "peak_roll_rad": self.peak_roll_rad, "tail_rms_roll_rad": self.tail_rms_roll_rad,
                "saturation_s": self.saturation_s, "tail_saturated_fraction": self.tail_saturated_fraction,
                "lost_stability": self.lost_stability,
                "criterion": f"diverged, or over the last {TAIL_S} s an rms roll above {OSCILLATING_RAD} rad or "
                             f"motor commands at a limit more than {SATURATED_TAIL_FRACTION:.0%} of the time"}


def fly_at_point(scenario: Path, synth: Path, controller: str, point: dict[str, float]) -> FlightCheck:
    """Fly ``controller`` of ``synth`` in ``scenario`` (an attitude scenario) with the vehicle at ``point``.

    Parameters
    ----------
    scenario : Path
        Scenario config, e.g. configs/scenarios/attitude-input-disturbance.yaml.
    synth : Path
        The attitude synth.json holding ``controller``.
    controller : str
    point : dict
        ``effectiveness_scale``, ``tau_m_ratio`` and ``command_delay_s`` (others are refused: the simulator has no
        separate gyro filter).

    Returns
    -------
    FlightCheck
    """
    unsupported = set(point) - {"effectiveness_scale", "tau_m_ratio", "command_delay_s"}
    if unsupported:
        raise InputError(f"uncertainty.{sorted(unsupported)[0]}: the nonlinear check cannot fly this parameter")
    k, ratio = float(point.get("effectiveness_scale", 1.0)), float(point.get("tau_m_ratio", 1.0))
    cfg = load_scenario_config(scenario)
    vehicle_path = resolve_relative(scenario, cfg.vehicle)
    vehicle = load_yaml(vehicle_path)
    vehicle["motors"]["tau_m_s"] = float(vehicle["motors"]["tau_m_s"]) * ratio
    # the effectiveness is the vehicle's (rotor thrust coefficient); INDI's model is its G12 / k
    model = cfg.indi.model.model_copy(update={"tau_m_scale": 1.0 / ratio, "G12_scale": 1.0 / k})
    with tempfile.TemporaryDirectory() as tmp:
        slow = Path(tmp) / "vehicle.yaml"
        slow.write_text(yaml.safe_dump(vehicle))
        flown = cfg.model_copy(update={"vehicle": str(slow), "controllers": [controller],
                                       "synth": cfg.synth.model_copy(update={"attitude": str(Path(synth).resolve())}),
                                       "indi": cfg.indi.model_copy(update={"model": model})})
        batch = build_batch(flown, scenario).batch
        delay = float(point.get("command_delay_s", 0.0))
        if delay:
            # the kernel's transport delay of the motor commands, which INDI's actuator model does not know
            par = batch.fleet.par.copy()
            par[:, P_DELAY] = delay
            batch = replace(batch, fleet=batch.fleet._replace(par=par))
        met, rec = fly(batch)
    names = [c for c, _ in CHANNELS]
    t, phi = rec[0][:, names.index("t")], rec[0][:, names.index("phi")]
    in_tail = t >= t[np.isfinite(t)].max() - TAIL_S
    tail = phi[in_tail]
    tail = tail[np.isfinite(tail)]
    u_max = float(batch.fleet.par[0, P_UMAX])
    commands = rec[0][in_tail][:, [names.index(f"u{i}") for i in range(1, 5)]]
    at_limit = np.any((commands <= 0.0) | (commands >= u_max), axis=1)
    m = flight_metrics(batch, met[0])
    return FlightCheck(controller=controller, point={k: float(v) for k, v in point.items()},
                       diverged=divergence_message(batch, met, 0),
                       peak_roll_rad=float(np.nanmax(np.abs(phi))),
                       tail_rms_roll_rad=float(np.sqrt(np.mean(tail ** 2))) if tail.size else float("inf"),
                       saturation_s=m["saturation_s"],
                       tail_saturated_fraction=float(np.mean(at_limit)) if at_limit.size else 0.0)

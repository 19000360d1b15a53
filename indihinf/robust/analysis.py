"""``indihinf robust``: margins, worst-case goals and the robust stability margin of every controller of a design.

For each controller, on the loop of the design config and over its ``uncertainty:`` box:

* disk and classical margins at the plant input and at each plant output (``robust.margins``);
* the worst case of each goal of eq. (5) over the box (``robust.worstcase.worst_case_goals``);
* the robust stability margin, the largest scaling of the box about the nominal point with every point stable,
  bracketed by the scaling the mu upper bound certifies (``robust.stability``) and that of the destabilizing point
  found (``robust.worstcase.destabilizing_point``);
* mu bounds of the box itself, frequency by frequency, and |S_di| at the worst point of the box.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from indihinf.config import config_hash, load_design_config, load_scenario_config
from indihinf.config.models import DesignConfig
from indihinf.config.uncertainty import UncertaintyBox, design_loop_box
from indihinf.errors import InputError
from indihinf.lti.controller import Controller
from indihinf.lti.loops import InnerLoop, LoopModel
from indihinf.robust.closedloop import UncertainClosedLoop
from indihinf.robust.flight import FlightCheck, fly_at_point
from indihinf.robust.margins import LoopMargins, margins
from indihinf.robust.stability import (FrequencyCertificate, MuSweep, certified_scaling_with_certificate,
                                      frequency_grid, mu_sweep)
from indihinf.robust.worstcase import (SPECTRAL, DestabilizingPoint, WorstCase, destabilizing_point,
                                       worst_case_goals)


@dataclass(frozen=True)
class RobustOptions:
    """Search effort (the seed is the box's, ``uncertainty.seed``)."""

    random_starts: int = 8
    random_rays: int = 24
    points_per_decade: int = 10

    def to_dict(self) -> dict:
        return {"random_starts": self.random_starts, "random_rays": self.random_rays,
                "points_per_decade": self.points_per_decade}


@dataclass(frozen=True)
class PredictedFlight:
    """A nonlinear flight at a point of the box against the linear prediction there."""

    why: str
    predicted_stable: bool
    flight: FlightCheck

    @property
    def agrees(self) -> bool:
        return self.predicted_stable != self.flight.lost_stability

    def to_dict(self) -> dict:
        return {"why": self.why, "predicted_stable": self.predicted_stable, "agrees": self.agrees,
                **self.flight.to_dict()}


@dataclass(frozen=True)
class ControllerRobustness:
    """The robust analysis of one controller."""

    name: str
    margins: LoopMargins
    worst_case: dict[str, WorstCase]
    destabilizing: DestabilizingPoint
    certified_scaling: float
    certificate: FrequencyCertificate | None   # how the certified scaling's proof covers the frequency axis
    mu: MuSweep
    S_di_omega_rad_s: np.ndarray
    S_di_nominal: np.ndarray
    S_di_worst: np.ndarray | None       # the envelope over the box scaled by S_di_box_scaling (None: nothing certified)
    S_di_box_scaling: float
    flights: tuple[PredictedFlight, ...] = ()

    @property
    def robustly_stable(self) -> bool:
        """Whether the mu bound certifies the box itself (scaling 1)."""
        return self.certified_scaling >= 1.0

    def to_dict(self) -> dict:
        upper = self.destabilizing.scaling
        return {
            "margins": self.margins.to_dict(),
            "worst_case": {g: w.to_dict() for g, w in self.worst_case.items()},
            "stability_margin": {
                "lower": self.certified_scaling, "upper": upper,
                "gap": (upper - self.certified_scaling) if math.isfinite(upper) else math.inf,
                "lower_from": "mixed mu upper bound (D-G scalings, LMIs on a frequency grid, eigenvalue tests of the "
                              "scalings between its points, intervals bisected until covered)",
                "certificate": None if self.certificate is None else self.certificate.to_dict(),
                "upper_from": "destabilizing point found (rays from the nominal point)",
                "robustly_stable_over_box": self.robustly_stable,
                "destabilizing_point": self.destabilizing.to_dict(),
            },
            "mu": self.mu.to_dict(),
            "flights": [f.to_dict() for f in self.flights],
            "S_di": {"omega_rad_s": self.S_di_omega_rad_s.tolist(), "nominal": self.S_di_nominal.tolist(),
                     "worst": None if self.S_di_worst is None else self.S_di_worst.tolist(),
                     "box_scaling": self.S_di_box_scaling,
                     "worst_over": "frequency-wise maximum over the vertices, 24 seeded samples and (for the whole "
                                   "box) the worst point of ||Wd S_di||"},
        }


@dataclass(frozen=True)
class RobustResult:
    source: str
    config: DesignConfig
    config_path: Path | None
    box: UncertaintyBox
    controllers: dict[str, ControllerRobustness]
    options: RobustOptions
    wall_time_s: float

    def to_dict(self) -> dict:
        return {"format_version": 1, "kind": "indihinf.robust", "source": self.source, "loop": self.config.loop,
                "box": self.box.to_dict(), "options": self.options.to_dict(),
                "controllers": {n: c.to_dict() for n, c in self.controllers.items()},
                "config_hash": config_hash(self.config), "wall_time_s": self.wall_time_s}


def _s_di_envelope(config: DesignConfig, box: UncertaintyBox, K: Controller, inner: InnerLoop | None,
                   worst: WorstCase, scaling: float, omega: np.ndarray, samples: int = 24
                   ) -> tuple[np.ndarray, np.ndarray]:
    """|S_di| (d_i -> e) at the nominal point, and its largest value at each frequency over the vertices, seeded
    samples and the worst point of ||Wd S_di|| of the box scaled by ``scaling`` (the box itself, or the largest
    part of it the mu bound certifies). The weighted channel d -> e holds Md."""
    md = config.templates.Md
    part = box if scaling >= 1 else box.scaled(scaling)
    loop = UncertainClosedLoop(config, part, K, inner)
    points = [*part.vertices(), *part.sample(samples, np.random.default_rng(part.seed + 2))]
    if scaling >= 1:
        points.append(worst.point)
    envelope = np.zeros(omega.size)
    for p in points:
        at = loop.at(p)
        envelope = np.maximum(envelope, at.magnitude("e", "d", omega) / md if at.stable else np.inf)
    return loop.at(box.nominal()).magnitude("e", "d", omega) / md, envelope


def analyse_controller(config: DesignConfig, model: LoopModel, box: UncertaintyBox, name: str, K: Controller,
                       inner: InnerLoop | None = None, options: RobustOptions = RobustOptions()
                       ) -> ControllerRobustness:
    """The robust analysis of controller ``K`` (see the module docstring)."""
    loop = UncertainClosedLoop(config, box, K, inner)
    worst = worst_case_goals(loop, box, random_starts=options.random_starts)
    destab = destabilizing_point(loop, box, random_rays=options.random_rays)
    omega = frequency_grid(config, options.points_per_decade, (destab.crossing_frequency_rad_s,
                                                               worst[SPECTRAL].peak_frequency_rad_s))
    certified = certified_scaling_with_certificate(config, box, K, omega, destab.scaling, inner)
    cert = certified.scaling
    sweep = mu_sweep(loop, omega) if box.parameters else MuSweep(omega, np.zeros(omega.size), np.zeros(omega.size))
    omega_plot = np.geomspace(config.analysis.frequency_min_rad_s, config.analysis.frequency_max_rad_s, 300)
    plot_scaling = min(1.0, cert)
    if plot_scaling > 0:
        nominal, envelope = _s_di_envelope(config, box, K, inner, worst["Wd_S_di"], plot_scaling, omega_plot)
    else:
        nominal, envelope = loop.at(box.nominal()).magnitude("e", "d", omega_plot) / config.templates.Md, None
    return ControllerRobustness(name=name, margins=margins(model, K), worst_case=worst, destabilizing=destab,
                                certified_scaling=cert, certificate=certified.certificate, mu=sweep,
                                S_di_omega_rad_s=omega_plot,
                                S_di_nominal=nominal, S_di_worst=envelope, S_di_box_scaling=plot_scaling)


BEYOND = 1.1   # the destabilizing point is flown this much further along its ray (the linear loop is marginal there)


def check_in_flight(c: ControllerRobustness, box: UncertaintyBox, scenario: Path, synth: Path) -> ControllerRobustness:
    """Fly the points that carry the verdict: past the destabilizing point (predicted unstable), and, where the mu
    bound certifies the box, the box's vertices (predicted stable)."""
    from dataclasses import replace

    flights = []
    d = c.destabilizing
    if d.point is not None:
        nominal = box.nominal()
        beyond = {k: float(nominal[k] + BEYOND * (v - nominal[k])) for k, v in d.point.items()}
        flights.append(PredictedFlight(f"destabilizing point found, {BEYOND} x further from the nominal point",
                                       False, fly_at_point(scenario, synth, c.name, beyond)))
    if c.robustly_stable:
        for vertex in box.vertices():
            flights.append(PredictedFlight("vertex of a box the mu bound certifies", True,
                                           fly_at_point(scenario, synth, c.name, vertex)))
        flights.append(PredictedFlight("worst point of ||Wd S_di|| in a box the mu bound certifies", True,
                                       fly_at_point(scenario, synth, c.name, c.worst_case["Wd_S_di"].point)))
    return replace(c, flights=tuple(flights))


def _check_box(config: DesignConfig, source: Path, config_path: Path | None) -> UncertaintyBox:
    if config.uncertainty is None:
        raise InputError(f"{source}: no uncertainty: section, the box to analyse (e.g. uncertainty: "
                         f"{{tau_m_ratio: [1, 2]}} in the design config; a synth.json carries the config it was "
                         f"designed from)")
    box = design_loop_box(config.uncertainty, config_path, config.plant.tau_m_s)
    if not box.parameters:
        raise InputError(f"{source}: uncertainty: names no parameter of the loop")
    return box


def _load(source: Path, config_path: Path | None = None):
    """Design config, its path, and the controllers: from a synth.json, or designed from a config."""
    from indihinf.synth.synthfile import read_synth_file

    if source.suffix == ".json":
        synth = read_synth_file(source, "robust")
        try:
            config = DesignConfig.model_validate(synth.config)
        except ValidationError as exc:
            raise InputError(f"{source}: its config does not validate ({exc.errors()[0]['msg']})") from None
        if config_path is None:
            origin = Path(synth.document.get("source", ""))
            config_path = origin if origin.is_file() else None
        _check_box(config, source, config_path)
        controllers = {n: synth.controller(n) for n in synth.controller_names}
        return config, config_path, controllers, source, None
    from indihinf.synth.design import synthesize_config

    config = load_design_config(source)
    _check_box(config, source, source)
    result = synthesize_config(config, source)
    return config, source, {n: d.continuous for n, d in result.controllers.items()}, None, result


def robust_analysis(source: Path, controllers: list[str] | None = None,
                    options: RobustOptions = RobustOptions(), scenario: Path | None = None, *,
                    config_path: Path | None = None, inner_synth: Path | None = None) -> RobustResult:
    """Robust analysis of the controllers of a design config (designed here) or of a ``synth.json``.

    Parameters
    ----------
    source : Path
        A design config (.yaml) with an ``uncertainty:`` section, or a synth.json made from one.
    controllers : list of str, optional
        Controllers to analyse (default: all).
    options : RobustOptions
    scenario : Path, optional
        An attitude scenario (e.g. configs/scenarios/attitude-input-disturbance.yaml) in which the verdicts are
        flown with the nonlinear simulator (``check_in_flight``); attitude designs only.
    config_path : Path, optional
        The design config a synth.json was made from (default: its ``source`` when that file exists); the
        position design's inner loop and the box's files are relative to it.
    inner_synth : Path, optional
        A position design: the synth.json of the attitude design its inner loop flies (the main job passes its
        attitude stage's), in place of the config's ``plant.inner_loop.synth``.

    Returns
    -------
    RobustResult
    """
    from indihinf.lti.loops import build_loop_model
    from indihinf.synth.inner import resolve_inner_loop
    from indihinf.synth.output import write_synth_outputs

    start = time.perf_counter()
    source = Path(source)
    if scenario is not None and load_scenario_config(scenario).mode != "attitude":
        raise InputError(f"--scenario {scenario}: the flight check flies the roll loop: give an attitude scenario")
    config, config_path, designed, synth_path, design_result = _load(source, config_path)
    box = _check_box(config, source, config_path)
    names = controllers or list(designed)
    for n in names:
        if n not in designed:
            raise InputError(f"--controller {n}: not a controller of {source} (it has {sorted(designed)})")
    inner = None
    if config.loop == "position":
        if config_path is None:
            raise InputError(f"{source}: the position design's inner loop is relative to its config, which was "
                             f"not found; run 'indihinf robust' on the config")
        inner = resolve_inner_loop(config, config_path, inner_synth)
    model = build_loop_model(config, inner)
    results = {n: analyse_controller(config, model, box, n, designed[n], inner, options) for n in names}
    if scenario is not None:
        if config.loop != "attitude":
            raise InputError("--scenario: the flight check flies attitude designs (the roll loop)")
        with tempfile.TemporaryDirectory() as tmp:
            if synth_path is None:
                synth_path = Path(tmp) / "synth.json"
                write_synth_outputs(design_result, Path(tmp))
            results = {n: check_in_flight(c, box, Path(scenario), synth_path) for n, c in results.items()}
    return RobustResult(source=str(source), config=config, config_path=config_path, box=box, controllers=results,
                        options=options, wall_time_s=time.perf_counter() - start)

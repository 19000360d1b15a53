"""The ``uncertainty:`` section of design and scenario configs: how far the truth may be from the model.

Every parameter is a ratio of the truth to what the INDI law and the design believe (nominal 1), or a physical
quantity with its unit in the key (nominal 0):

* ``effectiveness_scale.<axis>``: k = G12_true / G12_model of one row of the control effectiveness (axes ``roll``,
  ``pitch``, ``yaw``, ``thrust``); a design loop has ``roll`` and ``pitch`` (the roll design is flown on both);
* ``tau_m_ratio``: the true actuator time constant over the modelled one;
* ``command_delay_s``: a transport delay between the INDI command and the motors, s;
* ``gyro_filter_omega_n_ratio``: the H(s) mismatch, the natural frequency of the filter on the measured angular
  acceleration over that of the filter INDI applies to its actuator model (sensor dynamics the law ignores);
* ``mass_scale``, ``inertia_scale``: true over modelled mass and inertia (flights only: the linear design loops
  are normalized by them).

Each takes a range, ``[min, max]`` or ``{min: , max: , distribution: uniform|normal}`` (``normal``: mean at the
middle, standard deviation a quarter of the width, truncated to the range). ``from_identified: PATH`` takes the
ranges of ``effectiveness_scale``, ``tau_m_ratio`` and ``command_delay_s`` from the confidence intervals of an
``identified.yaml``, widened about the estimate by ``interval_factor``; a range written out overrides it.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from indihinf.errors import InputError

AXES = ("roll", "pitch", "yaw", "thrust")
IDENTIFIED_ROWS = {"roll": 0, "pitch": 1, "yaw": 2, "thrust": 3}   # rows p_dot, q_dot, r_dot, a_z of G12
DESIGN_AXES = ("roll", "pitch")
FLIGHT_ONLY = ("mass_scale", "inertia_scale")
# nominal value of each parameter (truth = model)
class _Strict(BaseModel):
    # the design config module imports this one, so its strict base is not imported from there
    model_config = ConfigDict(extra="forbid", frozen=True)


NOMINAL = {"effectiveness_scale": 1.0, "tau_m_ratio": 1.0, "command_delay_s": 0.0,
           "gyro_filter_omega_n_ratio": 1.0, "mass_scale": 1.0, "inertia_scale": 1.0}


class Range(_Strict):
    """A closed interval [min, max] with min < max, and how samples are drawn from it."""

    min: Annotated[float, Field(allow_inf_nan=False)]
    max: Annotated[float, Field(allow_inf_nan=False)]
    distribution: Literal["uniform", "normal"] = "uniform"

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, v):
        if isinstance(v, (list, tuple)):
            if len(v) != 2:
                raise ValueError(f"a range is [min, max], got {len(v)} numbers")
            return {"min": v[0], "max": v[1]}
        return v

    @model_validator(mode="after")
    def _not_empty(self) -> Range:
        if self.min > self.max:
            raise ValueError(f"range [{self.min}, {self.max}] is inverted: min must be below max")
        if self.min == self.max:
            raise ValueError(f"range [{self.min}, {self.max}] is empty: min must be below max")
        return self


class _PositiveRange(Range):
    @model_validator(mode="after")
    def _positive(self) -> _PositiveRange:
        if self.min <= 0:
            raise ValueError(f"a ratio must stay positive, got min = {self.min}")
        return self


class _NonNegativeRange(Range):
    @model_validator(mode="after")
    def _non_negative(self) -> _NonNegativeRange:
        if self.min < 0:
            raise ValueError(f"a delay cannot be negative, got min = {self.min} s")
        return self


class EffectivenessRanges(_Strict):
    roll: _PositiveRange | None = None
    pitch: _PositiveRange | None = None
    yaw: _PositiveRange | None = None
    thrust: _PositiveRange | None = None


class UncertaintyConfig(_Strict):
    """The uncertainty box of a design or a flight (see the module docstring for each key)."""

    effectiveness_scale: EffectivenessRanges = EffectivenessRanges()
    tau_m_ratio: _PositiveRange | None = None
    command_delay_s: _NonNegativeRange | None = None
    gyro_filter_omega_n_ratio: _PositiveRange | None = None
    mass_scale: _PositiveRange | None = None
    inertia_scale: _PositiveRange | None = None
    from_identified: str | None = Field(None, description="identified.yaml, relative to this config")
    interval_factor: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        1.0, description="the identified intervals are widened about the estimate by this factor")
    pade_order: Annotated[int, Field(ge=1, le=8)] = Field(3, description="order of the Pade approximation of "
                                                                          "command_delay_s in the linear loop")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of the random samples and starts")

    @model_validator(mode="after")
    def _factor_needs_a_file(self) -> UncertaintyConfig:
        if self.interval_factor != 1.0 and self.from_identified is None:
            raise ValueError("interval_factor widens the intervals of from_identified: name the identified.yaml")
        return self

    def check_design_loop(self, loop: str) -> None:
        """Refuse parameters a linear design loop does not have (raises ``ValueError`` naming the key)."""
        for key in FLIGHT_ONLY:
            if getattr(self, key) is not None:
                raise ValueError(f"uncertainty.{key}: the {loop} design loop is normalized by it (flights only; "
                                 f"put it in a scenario config)")
        for axis in AXES:
            if axis not in DESIGN_AXES and getattr(self.effectiveness_scale, axis) is not None:
                raise ValueError(f"uncertainty.effectiveness_scale.{axis}: the {loop} design loop has no {axis} "
                                 f"axis (it has {', '.join(DESIGN_AXES)})")


@dataclass(frozen=True)
class ParameterRange:
    """One resolved uncertain parameter: its range, distribution and nominal (truth = model) value."""

    name: str
    low: float
    high: float
    nominal: float
    distribution: str = "uniform"

    def scaled(self, factor: float) -> ParameterRange:
        """The range stretched about the nominal value by ``factor`` (robust stability margin)."""
        return ParameterRange(self.name, self.nominal + factor * (self.low - self.nominal),
                              self.nominal + factor * (self.high - self.nominal), self.nominal, self.distribution)

    def to_dict(self) -> dict:
        return {"min": self.low, "max": self.high, "nominal": self.nominal, "distribution": self.distribution}


@dataclass(frozen=True)
class UncertaintyBox:
    """A resolved box: named parameters with ranges (an empty box is the nominal model alone)."""

    parameters: tuple[ParameterRange, ...]
    pade_order: int = 3
    seed: int = 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def __getitem__(self, name: str) -> ParameterRange:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(name)

    def nominal(self) -> dict[str, float]:
        return {p.name: p.nominal for p in self.parameters}

    def scaled(self, factor: float) -> UncertaintyBox:
        return UncertaintyBox(tuple(p.scaled(factor) for p in self.parameters), self.pade_order, self.seed)

    def vertices(self) -> list[dict[str, float]]:
        return [dict(zip(self.names, corner))
                for corner in itertools.product(*[(p.low, p.high) for p in self.parameters])]

    def sample(self, n: int, rng: np.random.Generator) -> list[dict[str, float]]:
        """``n`` points drawn from each parameter's distribution (independently)."""
        columns = []
        for p in self.parameters:
            if p.distribution == "uniform":
                columns.append(rng.uniform(p.low, p.high, n))
            else:
                mean, std = (p.low + p.high) / 2, (p.high - p.low) / 4
                columns.append(np.clip(rng.normal(mean, std, n), p.low, p.high))
        return [dict(zip(self.names, (float(c[i]) for c in columns))) for i in range(n)]

    def to_unit(self, point: dict[str, float]) -> np.ndarray:
        """Coordinates in [-1, 1] per parameter (for the optimizer)."""
        return np.array([(2 * point[p.name] - p.low - p.high) / (p.high - p.low) for p in self.parameters])

    def from_unit(self, x: np.ndarray) -> dict[str, float]:
        return {p.name: float((p.low + p.high) / 2 + x[i] * (p.high - p.low) / 2)
                for i, p in enumerate(self.parameters)}

    def to_dict(self) -> dict:
        return {"parameters": {p.name: p.to_dict() for p in self.parameters}, "pade_order": self.pade_order,
                "seed": self.seed}


def _identified_ranges(path: Path, factor: float, model_tau_m_s: float | None) -> dict[str, Range]:
    """Ranges from the intervals of an identified.yaml, widened by ``factor`` about the estimate."""
    if not path.is_file():
        raise InputError(f"uncertainty.from_identified: {path}: no such file")
    doc = yaml.safe_load(path.read_text())
    if not isinstance(doc, dict) or doc.get("kind") != "identified":
        raise InputError(f"uncertainty.from_identified: {path} is not an identified.yaml of 'indihinf identify'")
    ranges: dict[str, Range] = {}

    def widened(estimate: float, lo: float, hi: float) -> tuple[float, float]:
        return estimate - factor * (estimate - lo), estimate + factor * (hi - estimate)

    try:
        G12 = np.asarray(doc["G12"], dtype=float)
        lower = np.asarray(doc["G12_interval"]["lower"], dtype=float)
        upper = np.asarray(doc["G12_interval"]["upper"], dtype=float)
        for axis, row in IDENTIFIED_ROWS.items():
            nonzero = np.abs(G12[row]) > 0
            if not nonzero.any():
                continue
            # true / model of each entry at the interval ends (a negative entry swaps its ends)
            ratios = np.concatenate([lower[row][nonzero], upper[row][nonzero]]) / np.tile(G12[row][nonzero], 2)
            lo, hi = widened(1.0, float(ratios.min()), float(ratios.max()))
            ranges[f"effectiveness_scale.{axis}"] = (lo, hi)
        if doc.get("tau_m_interval_s"):
            tau = float(doc["tau_m_s"])
            lo, hi = widened(tau, *map(float, doc["tau_m_interval_s"]))
            model = model_tau_m_s if model_tau_m_s is not None else tau
            ranges["tau_m_ratio"] = (lo / model, hi / model)
        if doc.get("delay_interval_s"):
            delay = float(doc["delay_s"])
            lo, hi = widened(delay, *map(float, doc["delay_interval_s"]))
            ranges["command_delay_s"] = (max(lo, 0.0), hi)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"uncertainty.from_identified: {path}: unreadable intervals ({exc})") from None
    for key, (lo, hi) in ranges.items():
        if lo <= 0 and key != "command_delay_s":
            raise InputError(f"uncertainty.from_identified: interval_factor {factor} stretches {key} to "
                             f"[{lo:.3g}, {hi:.3g}], below zero; use a smaller factor")
    return {key: Range(min=lo, max=hi) for key, (lo, hi) in ranges.items() if hi > lo}


def resolve_uncertainty(config: UncertaintyConfig | None, base_file: Path | None,
                        model_tau_m_s: float | None = None) -> dict[str, ParameterRange]:
    """All parameters of the section, flat (``effectiveness_scale.roll``, ``tau_m_ratio``, ...), with the
    ``from_identified`` ranges filled in.

    Parameters
    ----------
    config : UncertaintyConfig or None
        The section (None: no uncertainty).
    base_file : Path or None
        The config file ``from_identified`` is relative to.
    model_tau_m_s : float, optional
        The modelled actuator time constant the identified one is compared with (default: the identified
        estimate itself).

    Returns
    -------
    dict
        Parameter name -> ParameterRange.
    """
    if config is None:
        return {}
    ranges: dict[str, Range] = {}
    if config.from_identified is not None:
        path = Path(config.from_identified)
        if not path.is_absolute() and base_file is not None:
            path = Path(base_file).parent / path
        ranges.update(_identified_ranges(path, config.interval_factor, model_tau_m_s))
    for axis in AXES:
        r = getattr(config.effectiveness_scale, axis)
        if r is not None:
            ranges[f"effectiveness_scale.{axis}"] = r
    for key in ("tau_m_ratio", "command_delay_s", "gyro_filter_omega_n_ratio", *FLIGHT_ONLY):
        r = getattr(config, key)
        if r is not None:
            ranges[key] = r
    return {name: ParameterRange(name, r.min, r.max, NOMINAL[name.split(".")[0]], r.distribution)
            for name, r in ranges.items()}


LOOP_PARAMETERS = ("effectiveness_scale", "tau_m_ratio", "command_delay_s", "gyro_filter_omega_n_ratio")


def design_loop_box(config: UncertaintyConfig | None, base_file: Path | None = None,
                    model_tau_m_s: float | None = None) -> UncertaintyBox:
    """The box of the single-axis linear design loop: the roll and pitch effectiveness ranges merge into one
    ``effectiveness_scale`` (their hull: the one design flies on both axes).

    Raises
    ------
    InputError
        For a parameter the design loop does not have (``mass_scale``, ``effectiveness_scale.yaw``, ...),
        naming the key.
    """
    if config is None:
        return UncertaintyBox(())
    try:
        config.check_design_loop("design")
    except ValueError as exc:
        raise InputError(str(exc)) from None
    # identified yaw and thrust rows are not this loop's
    flat = {k: v for k, v in resolve_uncertainty(config, base_file, model_tau_m_s).items()
            if not (k.startswith("effectiveness_scale.") and k.split(".")[1] not in DESIGN_AXES)}
    axes = [flat[f"effectiveness_scale.{a}"] for a in DESIGN_AXES if f"effectiveness_scale.{a}" in flat]
    params = []
    if axes:
        params.append(ParameterRange("effectiveness_scale", min(p.low for p in axes), max(p.high for p in axes),
                                     1.0, axes[0].distribution))
    params += [flat[k] for k in LOOP_PARAMETERS[1:] if k in flat]
    return UncertaintyBox(tuple(params), config.pade_order, config.seed)

"""Monte-Carlo flight sweeps (``indihinf sweep SWEEP.yaml``): which scenario, which controllers, how many samples
of which uncertainty, what counts as a failure and what a CI run requires."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from indihinf.config.models import Positive, _Strict, _Versioned
from indihinf.config.uncertainty import UncertaintyConfig

Probability = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]


class FailureCriteria(_Strict):
    """A flight fails when it diverges, or stays saturated too long, or tilts too far."""

    max_tilt_rad: Positive = Field(0.78, description="tilt above this (the paper's saturation, 45 deg) is a failure")
    max_saturated_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        0.5, description="time with a motor command at its limit above which a flight counts as failed, s")


class SweepCheck(_Strict):
    """``--check``: a controller fails the sweep when the upper bound of its failure rate exceeds its limit."""

    max_failure_rate: dict[str, Probability] = Field({}, description="controller -> the largest failure rate "
                                                     "allowed (compared with the upper confidence bound)")
    confidence: Annotated[float, Field(gt=0, lt=1)] = Field(0.95, description="of the Clopper-Pearson interval")


class SweepSynth(_Strict):
    attitude: str | None = None
    position: str | None = None


class SweepConfig(_Versioned):
    name: str
    description: str = ""
    scenario: str = Field(description="scenario config (.yaml), relative to this file")
    override: dict[str, Any] = Field({}, description="keys merged into the scenario before validation")
    synth: SweepSynth = Field(SweepSynth(), description="synth.json files replacing the scenario's, relative to "
                              "this file")
    controllers: list[str] | None = Field(None, description="the scenario's controllers to fly (default: all)")
    samples: Annotated[int, Field(ge=1, le=1_000_000)] = Field(description="number of uncertainty samples; each "
                                                                           "flies every controller")
    seed: Annotated[int, Field(ge=0)] = 0
    sampler: Literal["sobol", "latin_hypercube", "random"] = Field(
        "sobol", description="how the box is filled: scrambled Sobol, Latin hypercube or plain random")
    chunk_size: Annotated[int, Field(ge=1, le=100_000)] = Field(250, description="samples per task: each task "
                                                                "flies chunk_size x controllers vehicles at once")
    uncertainty: UncertaintyConfig | None = Field(None, description="the box (default: the scenario's own "
                                                  "uncertainty section)")
    failure: FailureCriteria = FailureCriteria()
    check: SweepCheck = SweepCheck()

    @model_validator(mode="after")
    def _controllers_unique(self) -> SweepConfig:
        if self.controllers is not None:
            if not self.controllers:
                raise ValueError("controllers: name at least one, or leave it out to fly all of the scenario's")
            if len(set(self.controllers)) != len(self.controllers):
                raise ValueError(f"controllers: {self.controllers} names one twice")
        return self

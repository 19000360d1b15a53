"""The pipeline configuration (``indihinf run configs/paper.yaml``): which designs, which flights, which claims.

Paths are relative to the pipeline file. ``override`` entries are merged into the referenced YAML document
before it is validated (e.g. fewer starts or a shorter flight for a quick run), so the referenced file stays the
single source of every other number.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from indihinf.config.models import _Strict, _Versioned

DesignKey = Annotated[str, Field(pattern=r"^[a-z0-9_-]+/[a-z0-9_-]+$")]


class DesignStage(_Strict):
    config: str = Field(description="design config (.yaml), relative to the pipeline file")
    inner_loop: DesignKey | None = Field(None, description="position designs: the attitude design stage whose "
                                         "synth.json the inner loop's controller is read from (not re-tuned)")
    identified: bool = Field(False, description="take plant.tau_m_s from the identified.yaml of this run's "
                             "identification stage (the design then runs after it)")
    override: dict[str, Any] = Field({}, description="keys merged into the design config before validation")


class ScenarioStage(_Strict):
    config: str = Field(description="scenario config (.yaml), relative to the pipeline file")
    attitude: DesignKey = Field(description="the design stage whose synth.json the attitude loop flies")
    position: DesignKey | None = Field(None, description="the design stage of the guidance loop, if any")
    identified: bool = Field(False, description="INDI flies with the G12, G2 and tau_m of this run's "
                             "identification stage (indi.model.identified), not the vehicle's truth")
    override: dict[str, Any] = Field({}, description="keys merged into the scenario config before validation")


class IdentificationStage(_Strict):
    """Fly an identification flight, identify G12 and tau_m from its log, and compare with the truth."""

    scenario: ScenarioStage
    options: str | None = Field(None, description="identify options (.yaml); default: the paper's filter")


class SweepStage(_Strict):
    """A Monte-Carlo sweep (``indihinf sweep``) flown on the run's designs, into ``sweeps/<name>/``."""

    config: str = Field(description="sweep config (.yaml), relative to the pipeline file")
    attitude: DesignKey = Field(description="the design stage whose synth.json the attitude loop flies")
    position: DesignKey | None = Field(None, description="the design stage of the guidance loop, if any")
    override: dict[str, Any] = Field({}, description="keys merged into the sweep config before validation "
                                     "(e.g. fewer samples than the sweep file's)")


class RobustStage(_Strict):
    """``indihinf robust`` on one of the run's designs (its synth.json), into ``robust/<design>/``: margins,
    worst-case goals and robust stability margin of each controller over the design config's box."""

    controllers: list[str] | None = Field(None, description="controllers analysed (default: every one)")
    random_starts: int = Field(8, ge=0, description="random points of the box besides its vertices, as starts of "
                               "the worst-case search")
    random_rays: int = Field(24, ge=0, description="random rays searched for the destabilizing point")
    points_per_decade: int = Field(10, ge=2, description="the mu sweep's frequency grid (the certificate covers "
                                   "the intervals between its points)")
    front: str | None = Field(None, description="a robust front (.json, with its .png beside it, written by "
                              "'python -m benchmarks.structured --front'), relative to the pipeline file: copied "
                              "into the stage and shown in the report")


# where each quantity is read: a design's synth.json (and its loop model), a flight's metrics.json and time
# series, or the identification stage's identified.yaml
DESIGN_QUANTITIES = ("controller_order", "bandwidth_rad_s", "bandwidth_ratio", "bandwidth_T_rad_s", "goal_value",
                     "sensitivity_gain", "sdo_to_sdi", "static_gain_error_percent", "pd_pole_error_percent")
FLIGHT_QUANTITIES = ("improvement_percent", "max_pitch_cmd_rad", "max_tilt_demand_rad", "tilt_limit_s",
                     "rise_time_s", "rise_time_ratio", "rise_time_0_100_s", "overshoot_percent", "peak_deviation",
                     "window_peak")
IDENTIFICATION_QUANTITIES = ("identified_tau_m_s", "identification_fit_percent")


class Claim(_Strict):
    """One row of the claims table: the paper's statement and the measured quantity it is checked against."""

    statement: str = Field(description="the paper's words")
    quantity: Literal[DESIGN_QUANTITIES + FLIGHT_QUANTITIES + IDENTIFICATION_QUANTITIES] = Field(
        description="what is measured")
    scenario: str | None = Field(None, description="the scenario stage it is measured on")
    scenarios: list[str] | None = Field(None, description="several scenario stages (every one must pass)")
    design: str | None = Field(None, description="the design stage it is read from")
    controller: str | None = None
    controllers: list[str] | None = Field(None, description="several controllers (every one must pass)")
    reference: str | None = Field(None, description="the controller a ratio is taken against (default: pd)")
    compare: Literal["ratio", "difference"] | None = Field(
        None, description="check the quantity against the reference controller's: value / reference or "
                          "value - reference")
    goal: Literal["We_S", "Wd_S_di", "KS", "S_n"] | None = Field(None, description="goal_value: which goal")
    channel: Literal["S", "KS", "S_di", "S_do", "S_n", "T"] | None = Field(
        None, description="sensitivity_gain: which closed-loop transfer")
    frequency_rad_s: float | None = Field(None, gt=0, description="sensitivity_gain, sdo_to_sdi: where")
    signal: str | None = Field(None, description="window_peak: the time-series column (minus its _ref column "
                                                 "when there is one), e.g. deviation, y")
    window_s: Annotated[list[float], Field(min_length=2, max_length=2)] | None = Field(
        None, description="window_peak: the time window [start, end], s")
    at_least: float | None = None
    at_most: float | None = None
    equals: float | None = None
    paper_value: str = Field("", description="the paper's number, as text (never used in a computation)")
    tolerance: str = Field("", description="what the distance between the paper's number and the threshold "
                                           "allows for (shown in the report)")
    required: bool = Field(False, description="a failed required check makes `run --check` exit non-zero")
    by_construction: bool = Field(False, description="the value follows from the configuration (block types, plant "
                                                     "order): shown as such, not counted as a reproduced result")
    note: str = Field("", description="why ours may differ, shown in the report")

    @model_validator(mode="after")
    def _one_test(self) -> Claim:
        name = f"claim '{self.statement}'"
        if sum(v is not None for v in (self.at_least, self.at_most, self.equals)) == 0:
            raise ValueError(f"{name}: give a threshold (at_least, at_most or equals)")
        if self.scenario is not None and self.scenarios is not None:
            raise ValueError(f"{name}: give scenario or scenarios, not both")
        on_ident = self.quantity in IDENTIFICATION_QUANTITIES
        if on_ident:
            if self.controller or self.controllers or self.design or self.scenario or self.scenarios:
                raise ValueError(f"{name}: {self.quantity} is read from the identification stage only")
            return self
        if (self.controller is None) == (self.controllers is None):
            raise ValueError(f"{name}: give exactly one of controller and controllers")
        on_design = self.quantity in DESIGN_QUANTITIES
        if on_design and self.design is None:
            raise ValueError(f"{name}: {self.quantity} is read from a design: give design")
        if not on_design and self.scenario is None and self.scenarios is None:
            raise ValueError(f"{name}: {self.quantity} is measured in a flight: give scenario or scenarios")
        if on_design and (self.scenario or self.scenarios) or not on_design and self.design:
            raise ValueError(f"{name}: {self.quantity} is measured on a "
                             f"{'design' if on_design else 'scenario'} only")
        needs = {"goal_value": ("goal",), "sensitivity_gain": ("channel", "frequency_rad_s"),
                 "sdo_to_sdi": ("frequency_rad_s",), "window_peak": ("signal", "window_s")}
        for key in needs.get(self.quantity, ()):
            if getattr(self, key) is None:
                raise ValueError(f"{name}: {self.quantity} needs {key}")
        return self


class AblationRow(_Strict):
    label: str = Field(description="what this row changes, in words")
    scenario: str = Field(description="the scenario stage flown")
    controller: str = "reduced"
    reference: str = Field("pd", description="the improvement is taken against this controller")


class Ablation(_Strict):
    """A table of the report: one claim of the paper measured on variants of its scenario, each row a flight."""

    title: str
    paper_value: str = Field(description="the paper's number, as text")
    rows: list[AblationRow] = Field(min_length=1)
    note: str = ""


class PipelineConfig(_Versioned):
    name: str
    description: str = ""
    designs: dict[DesignKey, DesignStage]
    scenarios: dict[str, ScenarioStage] = {}
    identification: IdentificationStage | None = None
    sweeps: dict[str, SweepStage] = {}
    robust: dict[DesignKey, RobustStage] = Field({}, description="design -> its robust analysis (indihinf robust)")
    claims: list[Claim] = []
    ablations: list[Ablation] = Field([], description="report tables: a claim on variants of its scenario")
    goal_threshold: float = Field(1.0, gt=0, description="a design goal passes when its value is at most this")
    required_goals: list[str] = Field([], description="'<design>/<controller>' whose goals are required checks")

    @model_validator(mode="after")
    def _references_exist(self) -> PipelineConfig:
        keys = list(self.designs)
        uses_ident = [f"designs.{k}" for k, d in self.designs.items() if d.identified] + \
            [f"scenarios.{k}" for k, sc in self.scenarios.items() if sc.identified]
        if uses_ident and self.identification is None:
            raise ValueError(f"{uses_ident[0]}: identified: true needs an identification stage")
        if self.identification is not None:
            if self.identification.scenario.identified:
                raise ValueError("identification.scenario: the identification flight cannot fly with its own result")
            if self.designs[self.identification.scenario.attitude].identified \
                    if self.identification.scenario.attitude in self.designs else False:
                raise ValueError("identification.scenario.attitude: the identification flight cannot fly a design "
                                 "made from its own result")
        for key, stage in self.designs.items():
            if stage.inner_loop is not None and stage.inner_loop not in keys[:keys.index(key)]:
                raise ValueError(f"designs.{key}.inner_loop: '{stage.inner_loop}' is not a design listed before "
                                 f"it ({', '.join(keys[:keys.index(key)]) or 'none'})")
        for name, stage in self.scenarios.items():
            for loop in (stage.attitude, stage.position):
                if loop is not None and loop not in self.designs:
                    raise ValueError(f"scenarios.{name}: design '{loop}' is not among designs "
                                     f"({', '.join(self.designs)})")
        for name, stage in self.sweeps.items():
            for loop in (stage.attitude, stage.position):
                if loop is not None and loop not in self.designs:
                    raise ValueError(f"sweeps.{name}: design '{loop}' is not among designs "
                                     f"({', '.join(self.designs)})")
        for key in self.robust:
            if key not in self.designs:
                raise ValueError(f"robust.{key}: not among designs ({', '.join(self.designs)})")
        for claim in self.claims:
            if claim.quantity in IDENTIFICATION_QUANTITIES and self.identification is None:
                raise ValueError(f"claim '{claim.statement}': {claim.quantity} needs an identification stage")
            for sc in (claim.scenarios or []) + ([claim.scenario] if claim.scenario else []):
                if sc not in self.scenarios:
                    raise ValueError(f"claim '{claim.statement}': scenario '{sc}' is not among scenarios")
            if claim.design is not None and claim.design not in self.designs:
                raise ValueError(f"claim '{claim.statement}': design '{claim.design}' is not among designs")
        for table in self.ablations:
            for row in table.rows:
                if row.scenario not in self.scenarios:
                    raise ValueError(f"ablation '{table.title}': scenario '{row.scenario}' is not among scenarios")
        for goal in self.required_goals:
            design = goal.rsplit("/", 1)[0]
            if design not in self.designs:
                raise ValueError(f"required_goals: '{goal}' names no design stage")
        return self

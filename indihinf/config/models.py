"""Design configurations (``indihinf synth CONFIG.yaml``): strict, versioned pydantic models.

Every number carries its unit in its name (``_s``, ``_hz``, ``_rad_s``) and every template says how its
number is read:

* ``weight``: the goal is ``|W T| <= gamma``  (the template multiplies the closed-loop transfer);
* ``bound``:  the goal is ``|T| <= B gamma``  (the number is a bound on the transfer's gain).

Unknown keys are rejected everywhere, so a mistyped key is an error naming the key, not a silent default.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from indihinf.config.uncertainty import UncertaintyConfig

FORMAT_VERSION = 1

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
# Plausible ranges that catch a wrong unit or a typo before it gives nonsense with exit 0. Multirotor motors
# with their propellers respond in milliseconds to a few hundred milliseconds; flight controllers run their
# loops at tens of Hz to tens of kHz; a weight or bound beyond 1e6 overflows the LMIs' scaling.
TAU_M_RANGE_S = (1e-4, 1.0)
RATE_RANGE_HZ = (10.0, 100_000.0)
Weight = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]
Rate = Annotated[float, Field(ge=RATE_RANGE_HZ[0], le=RATE_RANGE_HZ[1], allow_inf_nan=False)]


def check_tau_m(v: float | None) -> float | None:
    """A motor time constant in ``TAU_M_RANGE_S`` (shared by the design plant and the vehicle)."""
    lo, hi = TAU_M_RANGE_S
    if v is not None and not lo <= v <= hi:
        raise ValueError(f"tau_m_s = {v:g} s is not a motor time constant (expected {lo:g} s to {hi:g} s; is the "
                         f"unit seconds?)")
    return v


class _Strict(BaseModel):
    # strict: YAML's true is not the number 1.0 and "1" is not the integer 1 (pydantic would convert both)
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class _Versioned(_Strict):
    """A top-level config file: carries the format version this indihinf reads."""

    format_version: int

    @field_validator("format_version")
    @classmethod
    def _known_version(cls, v: int) -> int:
        if v != FORMAT_VERSION:
            raise ValueError(f"format_version {v} is not supported; this indihinf reads {FORMAT_VERSION}")
        return v


class FilterConfig(_Strict):
    """Second-order low-pass H(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2) of eq. (15)."""

    omega_n_rad_s: Positive = 50.0
    zeta: Annotated[float, Field(gt=0, le=2.0)] = 0.55


class InnerLoopConfig(_Strict):
    """The closed attitude loop inside the position design plant (Fig. 8).

    ``config`` is the attitude design configuration (relative to this file); ``controller`` names one of
    its controllers. The PD and the structured controllers (``controllers.structured``) are built from that
    configuration directly (the structured ones tuned with their seed); any controller can instead be read
    from ``synth`` (a ``synth.json`` written by ``indihinf synth`` for that attitude configuration), which
    ``full`` needs.
    """

    config: str
    controller: str = "pd"
    synth: str | None = None


class PlantConfig(_Strict):
    tau_m_s: Positive | None = Field(None, description="actuator time constant of A(s) = 1/(tau_m s + 1), s")
    identified: str | None = Field(None, description="identified.yaml of `indihinf identify`, relative to this "
                                                     "file: tau_m_s is taken from it")
    filter: FilterConfig = FilterConfig()
    gravity_m_s2: Positive = 9.81
    inner_loop: InnerLoopConfig | None = None

    _plausible_tau = field_validator("tau_m_s")(staticmethod(check_tau_m))

    @model_validator(mode="after")
    def _an_actuator_source(self) -> PlantConfig:
        # a config as written gives exactly one (the loader checks); a resolved one carries both: tau_m_s read
        # from the identified file it names
        if self.tau_m_s is None and self.identified is None:
            raise ValueError("give plant.tau_m_s (s) or plant.identified (an identified.yaml)")
        return self


class TrackingTemplate(_Strict):
    """W_e(s) = (s/Ms + wb) / (s + wb eps): a weight on the sensitivity S (Sec. II-B, item 1)."""

    Ms: Positive = Field(description="peak sensitivity allowed (1/Ms = modulus margin)")
    omega_b_hz: Positive = Field(description="wb / (2 pi): tracking bandwidth, Hz")
    eps: Annotated[float, Field(gt=0, lt=1)] = Field(description="steady-state error allowed, << 1")

    @field_validator("Ms")
    @classmethod
    def _attainable_peak(cls, v: float) -> float:
        # |S| -> 1 at high frequency for a strictly proper loop, so no controller has a peak |S| below 1
        if v < 1.0:
            raise ValueError(f"Ms = {v:g} is below 1: the peak sensitivity of any loop with a strictly proper "
                             f"plant is at least 1 (S -> 1 at high frequency); use Ms >= 1 (typically 1.5-2)")
        if v > 1e6:
            raise ValueError(f"Ms = {v:g} allows any sensitivity peak; use Ms of about 1.5-2 (modulus margin 1/Ms)")
        return v

    @property
    def omega_b_rad_s(self) -> float:
        return 2 * math.pi * self.omega_b_hz


class ScalarTemplate(_Strict):
    value: Weight
    reading: Literal["weight", "bound"]


class TemplatesConfig(_Strict):
    We: TrackingTemplate
    Md: Weight = Field(description="W_d = Md W_e: weight on the input-disturbance sensitivity S_di")
    Wu: ScalarTemplate = Field(description="on KS, the control sensitivity r -> nu")
    Wn: ScalarTemplate = Field(description="on S_n, the output-noise sensitivity n -> y")
    Wn_rate: Weight | None = Field(
        None, description="weight of a noise on the rate measurement (gyro, velocity), an extra exogenous input "
                          "n_rate; not in the paper. The problem becomes regular (D21 full rank) and the "
                          "controller's rate gain is bounded where it meets the KS channel: |K_rate| <= Wu gamma "
                          "/ Wn_rate for a Wu bound")
    KS_corner_rad_s: Positive | None = Field(
        None, description="full-order synthesis only, not in the paper: below this frequency the stacked problem's "
                          "KS bound is relaxed from Wu to Md, W_u(s) = (s + c Wu/Md) / (Wu (s + c)). The stacked "
                          "channel d -> z2 is Md T_i / Wu and T_i(0) = 1 behind the integrators, so with Md > Wu no "
                          "controller has a stacked gamma below Md / Wu; the goals of eq. (5) are unchanged")

    @model_validator(mode="after")
    def _corner_needs_a_wu_bound_below_md(self) -> TemplatesConfig:
        if self.KS_corner_rad_s is not None and (self.Wu.reading != "bound" or self.Md <= self.Wu.value):
            raise ValueError("KS_corner_rad_s relaxes a Wu bound to Md: it needs Wu.reading: bound and Md > Wu.value")
        return self


class PDConfig(_Strict):
    """Cascaded PD nu = K_rate (K_angle e - rate): the zero-order case of K(s) = K_rate(s) [K_angle(s), -1]."""

    K_angle: Positive = Field(description="outer (angle or position) gain, 1/s")
    K_rate: Positive = Field(description="inner (rate or speed) gain, 1/s")
    source: str = ""


class FullOrderConfig(_Strict):
    enabled: bool = True
    backoff: Annotated[float, Field(ge=0, le=0.5)] = Field(
        default=5e-3,
        description="relative gamma the LMI synthesis may give up for a controller whose sampled loop is "
        "stable (or, for plant files, whose fastest pole is slower); 0 returns the smallest verified gamma",
    )
    solver: Literal["lmi", "riccati"] = Field(
        default="lmi",
        description="'lmi': the LMI route (any plant); 'riccati': SLICOT's two-Riccati solution (python-control "
        "hinfsyn, SB10AD), for regular problems only (D12 full column rank, D21 full row rank)",
    )
    residualize_above_rad_s: Positive | None = Field(
        default=None,
        description="residualize controller poles faster than this before discretizing; "
        "default: 10 x the sampling rate in rad/s",
    )


GOAL_NAMES = ("We_S", "Wd_S_di", "KS", "S_n")   # the channels of eq. (5), see lti.analysis
BLOCK_START_KEYS = {"gain": ("k",), "first_order": ("b1", "b0", "a0"), "pid": ("Kp", "Ki", "Kd", "Tf"),
                    "state_space": ()}
_SIGNAL = r"^[A-Za-z_][A-Za-z0-9_]*$"


class BlockConfig(_Strict):
    """One tunable block of a structured controller; its name (the key) is its output signal.

    * ``gain``: k (static);  ``first_order``: (b1 s + b0) / (s + a0);  ``pid``: Kp + Ki/s + Kd s/(Tf s + 1);
      ``state_space``: an ``order``-th order block (real modal form, see synth/structured/blocks.py).
    * ``input``: a linear combination of measurements (``e``, ``rate``) and other blocks, e.g. ``K_mu - rate``.
    * ``start``: start values (the given start of the multi-start search); ``fixed``: parameters kept there;
      ``bounds``: ``{parameter: [lower, upper]}`` (``null`` for an open side), e.g. ``{a0: [0, 200]}``.
    * ``poles``: ``stable_or_integrating`` (default, for controllers meant to fly) or ``any``.
    """

    type: Literal["gain", "first_order", "state_space", "pid"]
    input: str
    start: dict[str, float] = Field(default_factory=dict)
    fixed: list[str] = Field(default_factory=list)
    bounds: dict[str, Annotated[list[float | None], Field(min_length=2, max_length=2)]] = Field(default_factory=dict)
    poles: Literal["stable_or_integrating", "any"] = "stable_or_integrating"
    order: Annotated[int, Field(ge=1, le=20)] | None = None

    @model_validator(mode="after")
    def _keys_match_type(self) -> BlockConfig:
        allowed = BLOCK_START_KEYS[self.type]
        for key in list(self.start) + list(self.fixed) + list(self.bounds):
            if key not in allowed:
                raise ValueError(f"'{key}' is not a parameter of a {self.type} block "
                                 f"(parameters: {', '.join(allowed) or 'none by name'})")
        for key, value in self.start.items():
            if not math.isfinite(value):
                raise ValueError(f"start value {key} must be finite")
        if "b0" in self.bounds:
            raise ValueError("b0 cannot be bounded (the first-order block is tuned in a0, b1 and b0 - a0 b1)")
        for key, (lo, hi) in self.bounds.items():
            if lo is not None and hi is not None and not lo < hi:
                raise ValueError(f"bounds of {key}: the lower bound {lo} must be below the upper {hi}")
        if (self.type == "state_space") != (self.order is not None):
            raise ValueError("'order' is required for a state_space block and only for it")
        if self.type == "pid" and self.start.get("Tf", 0.01) <= 0:
            raise ValueError("the PID's derivative filter time constant Tf must be > 0 s")
        return self


class DiskMarginGoalConfig(_Strict):
    """The balanced disk margin at the plant input nu: alpha >= min, an H-infinity goal min ||S - 1/2|| <= 1
    (synth/structured/margin.py). The PD of attitude.yaml has 0.76 (gain margin 5.6 dB, phase margin 41.7 deg
    of the disk)."""

    min: Annotated[float, Field(gt=0, lt=2)] = Field(description="the disk margin alpha wanted (0 < alpha < 2)")
    kind: Literal["hard", "soft"] = "hard"


class StructuredConfig(_Strict):
    """A low-order controller tuned by nonsmooth H-infinity optimization against the goals of eq. (5).

    ``models``: ``nominal`` tunes on the design plant alone; ``vertices`` also on the plant at each vertex of the
    config's ``uncertainty:`` box, an integer N on N points drawn from it (``seed``); every goal is then taken as
    its worst over the models. ``nominal_only`` names the goals (``disk_margin`` among them) that count on the
    nominal model alone, as systune's per-goal Models.
    """

    enabled: bool = True
    blocks: dict[Annotated[str, Field(pattern=_SIGNAL)], BlockConfig]
    output: str = Field(description="expression driving the plant input nu, e.g. K_Omega")
    goals: dict[Literal["We_S", "Wd_S_di", "KS", "S_n"], Literal["soft", "hard", "off"]] = Field(
        default_factory=lambda: {g: "soft" for g in GOAL_NAMES},
        description="soft: minimize the maximum; hard: keep <= 1; off: not a goal (goals not named are off)")
    starts: Annotated[int, Field(ge=1, le=1000)] = 10
    seed: Annotated[int, Field(ge=0)] = 0
    min_decay_rad_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    max_iterations: Annotated[int, Field(ge=1, le=100000)] = 300
    screen_iterations: Annotated[int, Field(ge=0, le=100000)] = Field(
        10, description="screening (0 turns it off): every start first runs this many iterations, then the random "
                        "starts far above the lowest stop (a heuristic: a random start far above after a few "
                        "iterations can still win; the given start always runs to its end)")
    screen_factor: Annotated[float, Field(gt=1, allow_inf_nan=False)] = Field(
        100.0, description="after screen_iterations, random starts more than this times the lowest start's "
                           "value stop")
    disk_margin: DiskMarginGoalConfig | None = None
    models: Literal["nominal", "vertices"] | Annotated[int, Field(ge=1, le=200)] = "nominal"
    nominal_only: list[Literal["We_S", "Wd_S_di", "KS", "S_n", "disk_margin"]] = Field(default_factory=list)
    box_scale: Annotated[float, Field(gt=0, le=1)] = Field(
        1.0, description="the models are drawn from the uncertainty box scaled about its nominal point by this")

    @field_validator("goals", mode="before")
    @classmethod
    def _yaml_off(cls, v):
        # YAML 1.1 reads an unquoted off as false: take it as the user meant it
        if isinstance(v, dict):
            return {k: ("off" if val is False else val) for k, val in v.items()}
        return v

    @model_validator(mode="after")
    def _usable(self) -> StructuredConfig:
        if not self.blocks:
            raise ValueError("a structured controller needs at least one block")
        if all(v == "off" for v in self.goals.values()) and self.disk_margin is None:
            raise ValueError("at least one goal must be soft or hard")
        if self.nominal_only and self.models == "nominal":
            raise ValueError("nominal_only needs a multi-model design (models: vertices or a number of samples)")
        for goal in self.nominal_only:
            if (goal == "disk_margin" and self.disk_margin is None) or self.goals.get(goal, "off") == "off" \
                    and goal != "disk_margin":
                raise ValueError(f"nominal_only: {goal} is not a goal of this controller")
        for name in self.blocks:
            if name in ("e", "rate"):
                raise ValueError(f"block name '{name}' is a measured signal; choose another")
        return self


class ControllersConfig(_Strict):
    pd: PDConfig
    full: FullOrderConfig = FullOrderConfig()
    structured: dict[Annotated[str, Field(pattern=_SIGNAL)], StructuredConfig] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _names_free(self) -> ControllersConfig:
        for name in self.structured:
            if name in ("pd", "full"):
                raise ValueError(f"structured controller name '{name}' is taken by a built-in controller")
        return self


class DiscretizationConfig(_Strict):
    rate_hz: Rate = 500.0
    method: Literal["tustin"] = "tustin"


class AnalysisConfig(_Strict):
    frequency_min_rad_s: Positive = 1e-3
    frequency_max_rad_s: Positive = 1e4

    @model_validator(mode="after")
    def _ordered(self) -> AnalysisConfig:
        if self.frequency_min_rad_s >= self.frequency_max_rad_s:
            raise ValueError("frequency_min_rad_s must be below frequency_max_rad_s")
        return self


class DesignConfig(_Versioned):
    name: str
    loop: Literal["attitude", "position"]
    description: str = ""
    plant: PlantConfig
    templates: TemplatesConfig
    controllers: ControllersConfig
    discretization: DiscretizationConfig = DiscretizationConfig()
    analysis: AnalysisConfig = AnalysisConfig()
    uncertainty: UncertaintyConfig | None = Field(
        None, description="how far the vehicle may be from the design model (indihinf robust; see "
                          "config/uncertainty.py)")

    @model_validator(mode="after")
    def _uncertainty_in_the_loop(self) -> DesignConfig:
        if self.uncertainty is not None:
            self.uncertainty.check_design_loop(self.loop)
        return self

    @model_validator(mode="after")
    def _inner_loop_matches(self) -> DesignConfig:
        if self.loop == "position" and self.plant.inner_loop is None:
            raise ValueError("plant.inner_loop is required for a position design (the attitude loop of Fig. 8)")
        if self.loop == "attitude" and self.plant.inner_loop is not None:
            raise ValueError("plant.inner_loop is only for loop: position")
        nyquist_hz = self.discretization.rate_hz / 2
        if self.templates.We.omega_b_hz >= nyquist_hz:
            raise ValueError(f"templates.We.omega_b_hz = {self.templates.We.omega_b_hz:g} Hz is above the Nyquist "
                             f"frequency {nyquist_hz:g} Hz of discretization.rate_hz: a controller sampled at "
                             f"{self.discretization.rate_hz:g} Hz cannot track that fast; lower the bandwidth")
        return self

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.discretization.rate_hz

    @property
    def residualize_above_rad_s(self) -> float:
        chosen = self.controllers.full.residualize_above_rad_s
        return chosen if chosen is not None else 10 * 2 * math.pi * self.discretization.rate_hz


def resolve_relative(base_file: Path, ref: str) -> Path:
    """A path written in a config is relative to that config's folder."""
    path = Path(ref)
    return path if path.is_absolute() else (base_file.parent / path)

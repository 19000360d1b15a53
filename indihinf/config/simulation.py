"""Vehicle and scenario configurations (``indihinf simulate SCENARIO.yaml``): strict, versioned pydantic models.

Units are in the key names (SI: kg, m, s, rad, N). Frames: world NED, body FRD, ZYX Euler angles.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from indihinf.config.models import FilterConfig, Positive, _Strict, _Versioned
from indihinf.config.uncertainty import UncertaintyConfig

NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Vector3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class BodyConfig(_Strict):
    mass_kg: Positive
    inertia_kg_m2: Annotated[list[Positive], Field(min_length=3, max_length=3)] = Field(
        description="diagonal of I_B: Ixx, Iyy, Izz")
    arm_x_m: Positive = Field(description="l_x of eq. (9): distance of the rotors to the centre along x_B")
    arm_y_m: Positive = Field(description="l_y of eq. (9)")
    drag_area_m2: NonNegative = Field(0.0, description="C_D A of the quadratic body drag")
    rotor_drag_n_s_m: NonNegative = Field(0.0, description="linear drag coefficient (rotor drag), N/(m/s)")


class RotorConfig(_Strict):
    thrust_coefficient_n_s2: Positive = Field(description="K_tau: thrust per rotor = K_tau w^2, N/(rad/s)^2")
    torque_coefficient_n_m_s2: Positive = Field(description="K_q: drag torque per rotor = K_q w^2")
    inertia_kg_m2: NonNegative = Field(description="I_r_zz of motor and propeller (the G2 yaw term)")


class MotorConfig(_Strict):
    tau_m_s: Positive = Field(description="first-order motor time constant, s")
    speed_min_rad_s: NonNegative
    speed_max_rad_s: Positive
    command_max: Positive = Field(9600.0, description="commands 0..command_max map linearly to min..max speed")

    @model_validator(mode="after")
    def _ordered(self) -> MotorConfig:
        if self.speed_max_rad_s <= self.speed_min_rad_s:
            raise ValueError(f"speed_max_rad_s ({self.speed_max_rad_s}) must exceed speed_min_rad_s "
                             f"({self.speed_min_rad_s})")
        return self


class SensorsConfig(_Strict):
    gyro_noise_rad_s: NonNegative = 0.0
    gyro_bias_rad_s: Vector3 = [0.0, 0.0, 0.0]
    accel_noise_m_s2: NonNegative = 0.0
    accel_bias_m_s2: Vector3 = [0.0, 0.0, 0.0]
    attitude_noise_rad: NonNegative = Field(0.0, description="attitude estimate = truth + this noise per axis")
    position_rate_hz: Positive = Field(100.0, description="position/velocity update rate (motion capture, GPS)")
    position_noise_m: NonNegative = 0.0
    velocity_noise_m_s: NonNegative = 0.0
    rotor_speed_noise_rad_s: NonNegative = Field(0.0, description="RPM sensor, used with actuator_feedback: rpm")


class VehicleConfig(_Versioned):
    name: str
    description: str = ""
    body: BodyConfig
    rotors: RotorConfig
    motors: MotorConfig
    sensors: SensorsConfig = SensorsConfig()
    gravity_m_s2: Positive = 9.81
    air_density_kg_m3: Positive = 1.225

    @model_validator(mode="after")
    def _can_hover(self) -> VehicleConfig:
        weight = self.body.mass_kg * self.gravity_m_s2
        max_thrust = 4 * self.rotors.thrust_coefficient_n_s2 * self.motors.speed_max_rad_s ** 2
        min_thrust = 4 * self.rotors.thrust_coefficient_n_s2 * self.motors.speed_min_rad_s ** 2
        if not min_thrust < weight < max_thrust:
            raise ValueError(f"the vehicle cannot hover: weight {weight:.3g} N is outside the thrust range "
                             f"{min_thrust:.3g}..{max_thrust:.3g} N of its rotors (check mass_kg, "
                             f"thrust_coefficient_n_s2 and the motor speed limits)")
        return self


class ModelErrorConfig(_Strict):
    """What the INDI laws believe, relative to the vehicle's truth (Sec. V-A: the estimates are uncertain)."""

    G12_scale: Positive = Field(1.0, description="controller G12 (= G1 + G2) = truth at hover times this")
    tau_m_scale: Positive = Field(1.0, description="controller actuator time constant = truth times this")
    mass_scale: Positive = Field(1.0, description="controller mass = truth times this: the mass of eq. (18) and of "
                                                  "the thrust effectiveness (the a_z row of G12 is thrust per "
                                                  "command over this mass)")
    identified: str | None = Field(None, description="identified.yaml of `indihinf identify` (relative to the "
                                                     "scenario): INDI uses its G12, G2 and tau_m")

    @model_validator(mode="after")
    def _one_source(self) -> ModelErrorConfig:
        if self.identified is not None and (self.G12_scale != 1.0 or self.tau_m_scale != 1.0
                                            or self.mass_scale != 1.0):
            raise ValueError("identified replaces G12_scale, tau_m_scale and mass_scale (its G12 is measured in "
                             "accelerations); leave them at 1")
        return self


class IndiConfig(_Strict):
    """The discrete INDI laws at the control rate (eqs. 10-20)."""

    rate_hz: Positive = 500.0
    filter: FilterConfig | None = Field(None, description="H(s); default: the filter of the attitude design")
    actuator_feedback: Literal["model", "rpm"] = "model"
    use_G2: bool = True
    max_tilt_rad: Annotated[float, Field(gt=0, lt=math.pi / 2)] = 0.78
    model: ModelErrorConfig = ModelErrorConfig()

    @model_validator(mode="after")
    def _model_used(self) -> IndiConfig:
        if self.actuator_feedback == "rpm" and self.model.tau_m_scale != 1.0:
            raise ValueError("model.tau_m_scale has no effect with actuator_feedback: rpm (the rotor speeds are "
                             "measured, not modelled); leave it at 1")
        return self


class SynthFiles(_Strict):
    attitude: str
    position: str | None = None


class ControllerPair(_Strict):
    attitude: str
    position: str | None = None


class PDGains(_Strict):
    K_angle: Positive
    K_rate: Positive


class DisturbanceConfig(_Strict):
    """A step added during [start_s, end_s): force (world, N), torque (body, N m), attitude_input (on the
    virtual input nu of the attitude loop, rad/s^2, body axes) or position_input (on nu_a, m/s^2, world)."""

    kind: Literal["force", "torque", "attitude_input", "position_input"]
    start_s: NonNegative
    end_s: Positive | None = None
    value: Vector3

    @model_validator(mode="after")
    def _ordered(self) -> DisturbanceConfig:
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        return self


class RegionConfig(_Strict):
    """Where a wind component blows (world NED box, m); missing bounds are unbounded."""

    x_m: Annotated[list[Finite], Field(min_length=2, max_length=2)] | None = None
    y_m: Annotated[list[Finite], Field(min_length=2, max_length=2)] | None = None
    z_m: Annotated[list[Finite], Field(min_length=2, max_length=2)] | None = None
    edge_m: NonNegative = Field(0.0, description="width of the linear ramp at the edges of the box")


class WindConfig(_Strict):
    """Wind velocity (world, m/s) during [start_s, end_s): a step, or a 1 - cos gust over the window."""

    start_s: NonNegative = 0.0
    end_s: Positive | None = None
    velocity_m_s: Vector3
    shape: Literal["step", "gust"] = "step"
    region: RegionConfig | None = None

    @model_validator(mode="after")
    def _gust_has_duration(self) -> WindConfig:
        if self.shape == "gust" and self.end_s is None:
            raise ValueError("a gust needs end_s (its duration is end_s - start_s)")
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        return self


Schedule = list[Annotated[list[Finite], Field(min_length=2, max_length=2)]]


class ReferenceConfig(_Strict):
    """Piecewise-constant references [[time_s, value], ...]; a channel left out holds its default."""

    roll_rad: Schedule = [[0.0, 0.0]]
    pitch_rad: Schedule = [[0.0, 0.0]]
    yaw_rad: Schedule = [[0.0, 0.0]]
    x_m: Schedule = [[0.0, 0.0]]
    y_m: Schedule = [[0.0, 0.0]]
    z_m: Schedule = [[0.0, -1.0]]

    @field_validator("*")
    @classmethod
    def _increasing(cls, v: list) -> list:
        times = [row[0] for row in v]
        if not v or times[0] != 0.0:
            raise ValueError("a schedule starts at time 0: [[0, value], [t1, value1], ...]")
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f"schedule times must increase, got {times}")
        return v


class MetricsConfig(_Strict):
    axis: Literal["roll", "pitch", "yaw", "x", "y", "z", "cross_track"]
    windows: list[Annotated[list[NonNegative], Field(min_length=2, max_length=2)]] | None = Field(
        None, description="[[t0, t1], ...]; default: each disturbance and wind window, plus settle_s")
    settle_s: NonNegative = 2.0

    @field_validator("windows")
    @classmethod
    def _ordered(cls, v):
        for a, b in v or []:
            if b <= a:
                raise ValueError(f"a window [t0, t1] needs t1 > t0, got [{a}, {b}]")
        return v


class ScenarioConfig(_Versioned):
    name: str
    description: str = ""
    figure: str = Field("", description="the paper's figure this scenario reproduces")
    vehicle: str = Field(description="vehicle configuration file, relative to this file")
    synth: SynthFiles
    controllers: list[str] | dict[str, ControllerPair]
    mode: Literal["attitude", "position"]
    duration_s: Annotated[float, Field(gt=0, le=3600)]
    seed: int = Field(0, ge=0)
    indi: IndiConfig = IndiConfig()
    vertical: Literal["pd", "same"] = Field("pd", description="z loop: 'pd' (vertical_pd) or the flown position "
                                                             "controller ('same')")
    vertical_pd: PDGains = PDGains(K_angle=0.7, K_rate=1.5)
    # Paparazzi's stabilization_indi_hinf replaces roll and pitch only; the H-infinity designs are for roll
    yaw: Literal["pd", "same"] = Field("pd", description="yaw loop: the attitude 'pd' or the flown controller")
    reference: ReferenceConfig = ReferenceConfig()
    disturbances: list[DisturbanceConfig] = []
    wind: list[WindConfig] = []
    metrics: MetricsConfig
    substeps: Annotated[int, Field(ge=1, le=64)] = Field(1, description="RK4 steps per control period")
    record_rate_hz: Positive = 500.0
    uncertainty: UncertaintyConfig | None = Field(
        None, description="how far the vehicle may be from what INDI and the designs believe (config/uncertainty.py)")
    noise: Literal["table", "exact"] = Field(
        "table", description="normal draws of the sensor noise: 'table' (16-bit quantile table, tails cut at 4.32 "
                             "sigma; the fastest, and the results published so far) or 'exact' (Box-Muller; for "
                             "Monte-Carlo statistics of rare events)")

    @model_validator(mode="after")
    def _consistent(self) -> ScenarioConfig:
        if not self.controllers:
            raise ValueError("controllers: name at least one controller of the synth.json files")
        if self.mode == "position" and self.synth.position is None:
            raise ValueError("synth.position is required in position mode (the guidance controllers)")
        for what, items in (("disturbance", self.disturbances), ("wind", self.wind)):
            for d in items:
                if d.start_s >= self.duration_s:
                    raise ValueError(f"{what}: start_s = {d.start_s} s is after the end ({self.duration_s} s)")
        for a, _ in self.metrics.windows or []:
            if a >= self.duration_s:
                raise ValueError(f"metrics.windows: the window starting at {a} s is after the end "
                                 f"({self.duration_s} s)")
        return self

    def pairs(self) -> dict[str, ControllerPair]:
        """Controller name -> (attitude, position) names in the synth files."""
        if isinstance(self.controllers, dict):
            return dict(self.controllers)
        return {n: ControllerPair(attitude=n, position=n if self.mode == "position" else None)
                for n in self.controllers}

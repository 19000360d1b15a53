"""Options of ``indihinf identify`` (an optional YAML file; command-line flags override its window)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import ConfigDict, Field, model_validator

from indihinf.config.models import FORMAT_VERSION, FilterConfig, Positive, _Versioned

Row = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=4, max_length=4)]
Matrix4 = Annotated[list[Row], Field(min_length=4, max_length=4)]


class IdentifyConfig(_Versioned):
    """How eqs. (22)-(24) are fitted. Defaults are the paper's filter and bounds wide enough for small drones."""

    filter: FilterConfig = Field(FilterConfig(), description="the H(s) of eq. (15) applied to every signal")
    tau_m_bounds_s: Annotated[list[Positive], Field(min_length=2, max_length=2)] = Field(
        [0.002, 0.1], description="search range of the actuator time constant, s")
    delay_max_s: Annotated[float, Field(ge=0, le=0.2)] = Field(
        0.02, description="largest command-to-motor delay searched, s (0: no delay)")
    g2: Literal["yaw", "off"] = Field(
        "yaw", description="'yaw': also fit the rotor-inertia term G2 L of eq. (22) on the yaw row (without it "
                           "the yaw row of G12 comes out as G1 alone); 'off': the paper's simplified eq. (22)")
    tau_m_initial_s: Positive = Field(
        0.02, description="datasheet time constant for the pseudo-inverse solution the paper starts from, s")
    startup_s: Positive | None = Field(
        None, description="filter start-up discarded at the start of each segment, s (default: 5 time constants "
                          "of the slowest of H(s) and the largest tau_m)")
    min_duration_s: Positive = Field(2.0, description="shortest usable log after the start-up discard, s")
    interval_level: Annotated[float, Field(gt=0.5, lt=1.0)] = 0.95
    block_s: Positive = Field(0.4, description="block length of the autocorrelation-robust covariance, s")
    min_fit_percent: Annotated[float, Field(ge=0, lt=100)] = Field(
        50.0, description="fit of p_dot, q_dot or r_dot below which the log counts as poorly excited, %")
    segments: Literal["auto", "whole"] = Field(
        "auto", description="'auto': fit the excitation segments found in the commands (a log excited throughout "
                            "is fitted whole); 'whole': every sample of the window")
    actuator: Literal["auto", "model", "rpm"] = Field(
        "auto", description="'rpm': regress on the measured rotor speeds (tau_m from rpm = k A(s) u + c, and the "
                            "command fit for comparison); 'model': commands through A(s); 'auto': rpm where logged")
    rotor_speed_regressor: Literal["speed", "speed_squared"] = Field(
        "speed", description="rpm mode: regress on the rotor speed (G12 per speed unit, linearized over the log) "
                             "or on its square (G12 per speed unit squared, the thrust model T = k w^2: no "
                             "linearization, for logs that swing from idle to full speed)")
    min_topic_rate_hz: Positive = Field(
        100.0, description="multi-rate logs (ULog): a topic logged slower than this is refused, Hz; tau_m of small "
                           "drones is 15-50 ms, and a first-order lag needs several samples per time constant")
    max_condition: Positive = Field(
        100.0, description="condition number of the regression above which the log counts as poorly excited")

    @model_validator(mode="after")
    def _ordered(self) -> IdentifyConfig:
        lo, hi = self.tau_m_bounds_s
        if hi <= lo:
            raise ValueError(f"tau_m_bounds_s: the upper bound ({hi}) must exceed the lower ({lo})")
        if not lo <= self.tau_m_initial_s <= hi:
            raise ValueError(f"tau_m_initial_s ({self.tau_m_initial_s}) must lie in tau_m_bounds_s {[lo, hi]}")
        return self


DEFAULT = IdentifyConfig(format_version=FORMAT_VERSION)


class IdentifiedFile(_Versioned):
    """``identified.yaml`` as design and scenario configs read it back. Only the keys they use are checked;
    the rest (intervals, fit, provenance) is ignored here, since the file is indihinf's own output."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    kind: Literal["identified"]
    tau_m_s: Positive
    G12: Matrix4
    G2: Matrix4 = [[0.0] * 4] * 4
    sample_rate_hz: Positive
    actuator: Literal["model", "rpm"]
    filter: FilterConfig

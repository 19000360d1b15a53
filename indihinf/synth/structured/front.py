"""Robust structured designs against their box: the requirements at every point, and the front of designs
that trade the box they are guaranteed on against disturbance rejection.

A robust design of ``controllers.structured.<name>`` (``models: vertices``) is asked for, at every point of the
config's uncertainty box: closed-loop stability, and a peak angle (or position) after a unit step on the input
disturbance (added to nu) at most half the PD's at the same point; and a nominal disk margin. Where the whole box
cannot be had, the design's ``box_scale`` shrinks the box it is tuned on about the nominal point; ``robust_front``
designs it at several scales and evaluates each design on the whole box, so that the price of a larger
guaranteed box in worst-case rejection is seen (and the shipped scale chosen from it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from indihinf.config.models import DesignConfig, StructuredConfig
from indihinf.config.uncertainty import design_loop_box
from indihinf.lti import blocks
from indihinf.lti.analysis import input_margins, step_samples
from indihinf.lti.controller import Controller, cascaded_pd
from indihinf.lti.loops import InnerLoop, LoopModel, build_loop_model, close_loop
from indihinf.lti.mismatch import Mismatch, mismatch_loop_model

# horizons of the step responses: several closed-loop time constants of each loop
HORIZON_S = {"attitude": 5.0, "position": 40.0}


@dataclass(frozen=True)
class BoxCheck:
    """A controller on a grid of the box: the worst peak ratio to the PD over the points where both are stable,
    the points where it is unstable (and those where the PD is), and its nominal disk margin."""

    worst_peak_ratio: float
    worst_point: dict
    unstable_points: tuple[dict, ...]
    pd_unstable_points: tuple[dict, ...]
    nominal_disk_margin: float

    @property
    def meets(self) -> bool:
        return not self.unstable_points and self.worst_peak_ratio <= 0.5


def peak_after_input_step(model: LoopModel, K: Controller) -> float:
    """Peak |angle| after a unit step on d_i (inf when the closed loop is unstable)."""
    cl = close_loop(model.analysis, K)
    A, B, C = np.asarray(cl.A), np.asarray(cl.B), np.asarray(cl.C)
    if A.size and np.linalg.eigvals(A).real.max() >= 0:
        return float("inf")
    b, c = B[:, list(cl.input_labels).index("d_i")], C[list(cl.output_labels).index("angle")]
    horizon = HORIZON_S[model.loop]
    # 20000 exact steps of horizon / 20000 (x_0 = 0 adds nothing to the peak)
    return float(np.abs(step_samples(A, b, c, horizon / 20000, 20001)).max())


def box_points(config: DesignConfig, per_axis: int = 5, config_path: Path | None = None) -> list[dict]:
    """A grid of the config's box (``per_axis`` values of each parameter, the vertices among them)."""
    box = design_loop_box(config.uncertainty, config_path, config.plant.tau_m_s)
    axes = [np.linspace(p.low, p.high, per_axis) for p in box.parameters]
    return [dict(zip(box.names, map(float, v))) for v in np.stack(np.meshgrid(*axes), -1).reshape(-1, len(axes))]


def check_on_box(config: DesignConfig, K: Controller, inner: InnerLoop | None = None, per_axis: int = 5,
                 config_path: Path | None = None) -> BoxCheck:
    """``K`` against the robust requirements on a grid of the box (module docstring).

    Parameters
    ----------
    config : DesignConfig
        The design config (its ``uncertainty:`` box and PD).
    K : Controller
        The controller to check.
    inner : InnerLoop, optional
        A position design's attitude loop.
    per_axis : int
        Grid values per parameter.
    config_path : Path, optional
        The config's file (for ``uncertainty.from_identified``).

    Returns
    -------
    BoxCheck
    """
    pd = cascaded_pd(config.controllers.pd.K_angle, config.controllers.pd.K_rate)
    worst, where, unstable, pd_unstable = 0.0, {}, [], []
    same_pd = (K.inputs, K.outputs, K.dt) == (pd.inputs, pd.outputs, pd.dt) and all(
        np.array_equal(a, b) for a, b in zip((K.A, K.B, K.C, K.D), (pd.A, pd.B, pd.C, pd.D)))
    for point in box_points(config, per_axis, config_path):
        with blocks.exact_interconnections():   # 125 loops: python-control's linearization was most of the time
            model = mismatch_loop_model(config, Mismatch.from_point(point), inner)
        reference = peak_after_input_step(model, pd)
        # the PD checked against itself: its own peak, not a second step response
        peak = reference if same_pd else peak_after_input_step(model, K)
        if not np.isfinite(reference):
            pd_unstable.append(point)
        if not np.isfinite(peak):
            unstable.append(point)
        # the ratio where both are stable; an unstable point is counted apart (and fails the requirement)
        ratio = peak / reference if np.isfinite(peak) and np.isfinite(reference) else 0.0
        if ratio > worst or not where:
            worst, where = ratio, point
    nominal = build_loop_model(config, inner)
    return BoxCheck(float(worst), where, tuple(unstable), tuple(pd_unstable), input_margins(nominal, K).disk_margin)


@dataclass(frozen=True)
class FrontPoint:
    """One design of the front: what its section was given (``setting``: ``box_scale``, ``disk_margin``...) and
    how it does on the whole box."""

    setting: dict
    gamma: float
    hard_satisfied: bool
    check: BoxCheck
    controller: Controller

    def to_dict(self) -> dict:
        return {"setting": self.setting, "gamma": self.gamma, "hard_satisfied": self.hard_satisfied,
                "worst_peak_ratio": self.check.worst_peak_ratio, "worst_point": self.check.worst_point,
                "unstable_points": len(self.check.unstable_points),
                "pd_unstable_points": len(self.check.pd_unstable_points),
                "nominal_disk_margin": self.check.nominal_disk_margin, "meets": self.check.meets}


def robust_front(config: DesignConfig, name: str, settings: list[dict], inner: InnerLoop | None = None,
                 per_axis: int = 5, config_path: Path | None = None) -> list[FrontPoint]:
    """``controllers.structured.<name>`` designed with each of ``settings`` and checked on the whole box.

    Parameters
    ----------
    config : DesignConfig
        The design config; the section must be a multi-model design (``models: vertices`` or N).
    name : str
        The structured controller's key.
    settings : list of dict
        Keys of the section to change for each design, e.g. ``{"box_scale": 0.9}`` or
        ``{"disk_margin": {"min": 0.5, "kind": "hard"}}``.
    inner : InnerLoop, optional
        A position design's attitude loop.
    per_axis : int
        Grid values per parameter of the check.
    config_path : Path, optional
        The config's file.

    Returns
    -------
    list of FrontPoint
        One per setting, in the order given.
    """
    from indihinf.synth.design import tune_structured

    plant = build_loop_model(config, inner).design
    out = []
    for setting in settings:
        # validated like the config file: a mistyped key is an error, not a silent default
        section = StructuredConfig.model_validate({**config.controllers.structured[name].model_dump(), **setting})
        scaled = config.model_copy(update={"controllers": config.controllers.model_copy(
            update={"structured": {**config.controllers.structured, name: section}})})
        result = tune_structured(scaled, name, plant, inner=inner)
        out.append(FrontPoint(dict(setting), result.gamma, result.hard_satisfied,
                              check_on_box(config, result.controller, inner, per_axis, config_path),
                              result.controller))
    return out


def front_figure(front: list[FrontPoint], path: Path, title: str = "") -> Path:
    """The front: worst peak ratio to the PD over the stable points of the whole box against the nominal disk
    margin of each design; designs unstable somewhere in the box are open markers. Writes ``path`` (png)."""
    import matplotlib.pyplot as plt

    import indihinf.plotting  # noqa: F401 (the file-only backend)

    fig, ax = plt.subplots(figsize=(6, 4))
    for p in front:
        stable = not p.check.unstable_points
        ax.plot(p.check.nominal_disk_margin, p.check.worst_peak_ratio, "o", color="tab:orange",
                mfc="tab:orange" if stable else "none", ms=8)
    ax.axhline(0.5, color="k", ls="--", lw=1, label="peak: half the PD's")
    ax.axvline(0.76, color="k", ls=":", lw=1, label="disk margin 0.76")
    ax.plot([], [], "o", color="tab:orange", label="stable on the whole box")
    ax.plot([], [], "o", color="tab:orange", mfc="none", label="unstable somewhere in the box")
    ax.set_xlabel("nominal disk margin")
    ax.set_ylabel("worst peak / PD's peak (stable points)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


__all__ = ["BoxCheck", "FrontPoint", "box_points", "check_on_box", "front_figure", "peak_after_input_step",
           "robust_front"]

"""Figures of ``indihinf simulate``, shaped like the paper's Figs. 7, 10, 12 and 13.

They consume a ScenarioResult; they never simulate.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from indihinf.plotting import COLORS, LABELS  # also selects the file-only backend
from indihinf.sim.scenario import AXIS_CHANNEL


# the full-order controller is drawn underneath: where it misbehaves it would hide the others
ZORDER = {"full": 1.5}


def _shade(ax, windows) -> None:
    for a, b in windows:
        ax.axvspan(a, b, color="0.92", zorder=0)


def plot_scenario(result, path: Path) -> Path:
    """Top: the disturbed axis and its reference; middle: the commanded tilt (pitch for position scenarios,
    with the 45 deg line of Fig. 10b); bottom: the disturbance or wind. Cross-track scenarios add the path."""
    cfg = result.config
    axis = cfg.metrics.axis
    channel, reference, label = AXIS_CHANNEL[axis]
    rows = 4 if axis == "cross_track" else 3
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows), constrained_layout=True)
    first = next(iter(result.flights.values()))
    t = first.channel("t")
    ax = axes[0]
    _shade(ax, result.windows)
    ax.plot(t, first.channel(reference), "k--", lw=1, label="reference")
    for name, f in result.flights.items():
        ax.plot(t, f.channel(channel), color=COLORS.get(name), lw=1.2, label=LABELS.get(name, name),
                zorder=ZORDER.get(name, 2))
    ax.set_ylabel(label)
    ax.set_title(f"{cfg.name}: {cfg.figure}" if cfg.figure else cfg.name)
    ax.legend(fontsize=8, loc="best")

    ax = axes[1]
    # position: the commanded pitch of Fig. 10b against the tilt limit; attitude: a motor command (saturation)
    cmd = "theta_c" if cfg.mode == "position" else "u1"
    for name, f in result.flights.items():
        ax.plot(t, f.channel(cmd), color=COLORS.get(name), lw=1, zorder=ZORDER.get(name, 2),
                alpha=0.5 if name == "full" else 1.0)
    if cfg.mode == "position":
        for s in (1, -1):
            ax.axhline(s * cfg.indi.max_tilt_rad, color="k", ls=":", lw=1)
        ax.set_ylabel("commanded pitch $\\theta_c$ (rad)")
    else:
        for limit in (0.0, result.vehicle.motors.command_max):
            ax.axhline(limit, color="k", ls=":", lw=1)
        ax.set_ylabel("motor 1 command")

    ax = axes[2]
    _shade(ax, result.windows)
    kinds = {d.kind for d in cfg.disturbances}
    signals = []
    if "force" in kinds:
        signals += [("fd_x", "force x (N)"), ("fd_y", "force y (N)")]
    if "torque" in kinds:
        signals += [("taud_x", "torque x (N m)")]
    if cfg.wind:
        signals += [("wind_x", "wind x (m/s)"), ("wind_y", "wind y (m/s)")]
    for ch, lab in signals:
        ax.plot(t, first.channel(ch), lw=1.2, label=lab)
    # steps on the virtual inputs are not a physical signal: drawn from the schedule
    for kind, lab in (("attitude_input", "step on $\\nu_{\\dot p}$ (rad/s$^2$)"),
                      ("position_input", "step on $\\nu_{a_x}$ (m/s$^2$)")):
        steps = [d for d in cfg.disturbances if d.kind == kind]
        if steps:
            value = sum(np.where((t >= d.start_s) & (t < (d.end_s or np.inf)), d.value[0], 0.0) for d in steps)
            ax.plot(t, value, lw=1.2, label=lab)
    if ax.lines:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no disturbance", transform=ax.transAxes, ha="center", va="center", color="0.5")
    ax.set_xlabel("time (s)")

    if axis == "cross_track":
        ax = axes[3]
        for name, f in result.flights.items():
            ax.plot(f.channel("y"), f.channel("x"), color=COLORS.get(name), lw=1, label=LABELS.get(name, name))
        wp = np.unique(np.column_stack([first.channel("y_ref"), first.channel("x_ref")]), axis=0)
        ax.plot(wp[:, 0], wp[:, 1], "k^", label="waypoints")
        for w in cfg.wind:
            if w.region is not None and w.region.x_m and w.region.y_m:
                (x0, x1), (y0, y1) = sorted(w.region.x_m), sorted(w.region.y_m)
                ax.fill([y0, y1, y1, y0], [x0, x0, x1, x1], color="tab:cyan", alpha=0.2, label="wind zone")
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

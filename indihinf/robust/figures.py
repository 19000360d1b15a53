"""The figure of ``indihinf robust``: |S_di| of each controller at the nominal point and at the worst point of
the box for ||Wd S_di||."""

from __future__ import annotations

from pathlib import Path

from indihinf.plotting import COLORS, LABELS
from indihinf.robust.analysis import RobustResult


def worst_case_s_di_figure(result: RobustResult, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, (ax, ax_mu) = plt.subplots(1, 2, figsize=(11, 4))
    for name, c in result.controllers.items():
        color = COLORS.get(name)
        label = LABELS.get(name, name)
        ax.loglog(c.S_di_omega_rad_s, c.S_di_nominal, color=color, ls="--", lw=1)
        if c.S_di_worst is None:
            ax.plot([], [], color=color, label=f"{label}: no part of the box certified")
        else:
            part = "box" if c.S_di_box_scaling >= 1 else f"box x {c.S_di_box_scaling:.2f} (certified part)"
            ax.loglog(c.S_di_omega_rad_s, c.S_di_worst, color=color, label=f"{label}, worst over the {part}")
        ax_mu.semilogx(c.mu.omega_rad_s, c.mu.upper, color=color, label=label)
    ax.set(xlabel="frequency (rad/s)", ylabel="|S_di| (d_i -> e)", title="input-disturbance sensitivity: "
           "nominal (dashed), worst case (solid)")
    ax_mu.axhline(1.0, color="k", lw=0.8)
    ax_mu.set(xlabel="frequency (rad/s)", ylabel="mu upper bound", title="robust stability over the box (< 1: stable)")
    for a in (ax, ax_mu):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

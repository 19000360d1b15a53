"""Figures of ``indihinf synth``: the sensitivity plots laid out like the paper's Figs. 6 and 9.

Figures consume a DesignResult; they never compute a design.
"""

from __future__ import annotations

from pathlib import Path

from indihinf.lti.analysis import SENSITIVITIES, sensitivities
from indihinf.lti.blocks import tracking_weight
import control as ct
import matplotlib.pyplot as plt
import numpy as np

from indihinf.plotting import COLORS, LABELS  # also selects the file-only backend
PANELS = [("S", "S: r $\\to$ e"), ("KS", "KS: r $\\to$ $\\nu$"), ("S_n", "S$_n$: n $\\to$ y"),
          ("S_di", "S$_{di}$: input disturbance $\\to$ e"), ("S_do", "S$_{do}$: output disturbance $\\to$ e"),
          ("T", "T: r $\\to$ angle")]


def _templates(config, omega: np.ndarray) -> dict[str, np.ndarray]:
    """Template curves at gamma = 1: 1/|W| for a weight, the bound itself for a bound."""
    t = config.templates
    We = np.abs(ct.frequency_response(tracking_weight(t.We.Ms, t.We.omega_b_rad_s, t.We.eps, "e", "z"),
                                      omega).magnitude).ravel()
    out = {"S": 1 / We, "S_di": 1 / (t.Md * We)}
    out["KS"] = np.full_like(omega, t.Wu.value if t.Wu.reading == "bound" else 1 / t.Wu.value)
    out["S_n"] = np.full_like(omega, t.Wn.value if t.Wn.reading == "bound" else 1 / t.Wn.value)
    return out


def sensitivity_figure(result, path: Path) -> Path:
    """One PNG per loop: |S|, |KS|, |S_n|, |S_di|, |S_do|, |T| of every controller with the templates."""
    config, model = result.config, result.model
    a = config.analysis
    omega = np.logspace(np.log10(a.frequency_min_rad_s), np.log10(a.frequency_max_rad_s), 600)
    templates = _templates(config, omega)
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5), sharex=True)
    curves = {name: sensitivities(model, dc.continuous, omega) for name, dc in result.controllers.items()}
    unit = "rad/s"
    for ax, (key, title) in zip(axes.flat, PANELS):
        for name, mags in curves.items():
            ax.semilogx(omega, 20 * np.log10(np.maximum(mags[key], 1e-300)), color=COLORS.get(name, "k"),
                        label=LABELS.get(name, name), lw=1.6)
        if key in templates:
            ax.semilogx(omega, 20 * np.log10(templates[key]), "k--", lw=1.2, label="template ($\\gamma$ = 1)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylabel("magnitude (dB)")
    for ax in axes[1]:
        ax.set_xlabel(f"frequency ({unit})")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    fig.suptitle(f"{config.name}: closed-loop sensitivities ({config.loop} loop)", fontsize=12)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def describe_panels() -> dict[str, str]:
    return {k: v[2] for k, v in SENSITIVITIES.items()}

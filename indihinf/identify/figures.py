"""Figures of ``indihinf identify``: measured against predicted increments, and the residual spectrum.

They consume an Identification; they never fit.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy import signal

import indihinf.plotting  # noqa: F401  (selects the file-only backend)
from indihinf.identify.method import OUTPUT_UNITS, OUTPUTS

LABELS = {"p_dot": "$\\Delta\\dot p_f$", "q_dot": "$\\Delta\\dot q_f$", "r_dot": "$\\Delta\\dot r_f$",
          "a_z": "$\\Delta a_{z,f}$"}
ZOOM_S = 3.0


def _busiest_window(result, length_s: float) -> slice:
    """The stretch of ``length_s`` with the most excitation, where a reader can see the fit."""
    n = min(len(result.t), max(2, int(round(length_s / result.sample_time_s))))
    energy = np.convolve(np.sum((result.measured / result.measured.std(axis=0)) ** 2, axis=1), np.ones(n), "valid")
    start = int(np.argmax(energy))
    return slice(start, start + n)


def plot_fit(result, path: Path) -> Path:
    """Left: the whole log; right: its busiest few seconds. Measured (grey) and predicted (colour) increments."""
    fig, axes = plt.subplots(4, 2, figsize=(11, 9), constrained_layout=True, sharex="col")
    zoom = _busiest_window(result, ZOOM_S)
    predicted = result.fit.predicted
    for i, name in enumerate(OUTPUTS):
        for col, sl in enumerate((slice(None), zoom)):
            ax = axes[i, col]
            ax.plot(result.t[sl], result.measured[sl, i], color="0.6", lw=0.8, label="measured")
            ax.plot(result.t[sl], predicted[sl, i], color="tab:red", lw=0.8, label="eq. (22) with the fit")
            if col == 0:
                ax.set_ylabel(f"{LABELS[name]} ({OUTPUT_UNITS[i]})")
                ax.set_title(f"{name}: fit {result.fit_percent[i]:.1f} %", fontsize=9, loc="left")
        axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("t (s)")
    axes[-1, 1].set_xlabel("t (s), busiest window")
    fit = result.fit
    fig.suptitle(f"increments per sample: tau_m = {fit.tau_m_s * 1e3:.2f} ms, delay = {fit.delay_s * 1e3:.2f} ms",
                 fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_residual_spectrum(result, path: Path) -> Path:
    """Welch spectra of the measured increments and of the residuals: structure left in the residual (peaks,
    a low-frequency hump) is dynamics the model of eq. (22) does not explain."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), constrained_layout=True)
    fs = 1 / result.sample_time_s
    nper = min(1024, len(result.t))
    residual = result.measured - result.fit.predicted
    for i, (ax, name) in enumerate(zip(axes.ravel(), OUTPUTS)):
        f, p_meas = signal.welch(result.measured[:, i], fs=fs, nperseg=nper)
        _, p_res = signal.welch(residual[:, i], fs=fs, nperseg=nper)
        ax.semilogy(f[1:], p_meas[1:], color="0.5", lw=1, label="measured")
        ax.semilogy(f[1:], p_res[1:], color="tab:red", lw=1, label="residual")
        ax.set_title(f"{LABELS[name]}", fontsize=9, loc="left")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD (({OUTPUT_UNITS[i]})$^2$/Hz)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("residual spectrum of the fitted increments", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

"""Writing the results of ``indihinf identify``: identified.yaml (read back by design and scenario configs)
and the figures. Everything goes to a scratch folder that replaces the output folder in one step."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
import yaml

from indihinf.config import canonical_dump
from indihinf.config.models import FORMAT_VERSION
from indihinf.errors import InputError
from indihinf.identify.log import FlightLog
from indihinf.identify.method import OUTPUTS, Identification
from indihinf.outdir import atomic_folder

HEADER = """\
# Written by `indihinf identify` (paper Sec. V-A, eqs. 22-24); reference it from a design config
# (plant.identified) or a scenario config (indi.model.identified) instead of typing the numbers.
# G12 and G2: rows p_dot, q_dot, r_dot (rad/s^2), a_z (m/s^2, body z, NED); columns motors 1-4; per unit of
# the log's motor commands (or of its rpm columns, see 'actuator'). G2 is per command increment per sample at
# sample_rate_hz (the rotor-inertia yaw term of eq. 22); G1 = G12 - G2.
# Intervals are statistical (sensor noise, autocorrelation-robust); they do not include model-structure
# errors such as the linearisation at hover or the bias of a closed-loop fit.
"""


def _matrix(a: np.ndarray, digits: int = 6) -> list[list[float]]:
    return [[float(f"{x:.{digits}g}") for x in row] for row in np.asarray(a)]


def _num(x: float, digits: int = 6) -> float:
    return float(f"{x:.{digits}g}")


def _package_version() -> str:
    try:
        return version("indihinf")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree without an install
        return "unknown"


def identified_document(result: Identification, log: FlightLog) -> dict:
    """The content of identified.yaml, every number computed from ``result``."""
    fit, cfg = result.fit, result.config
    lo, hi = result.interval(fit.G12, result.G12_se)
    doc = {
        "format_version": FORMAT_VERSION,
        "kind": "identified",
        "tau_m_s": _num(fit.tau_m_s),
        "tau_m_standard_error_s": None if np.isnan(result.tau_m_se_s) else _num(result.tau_m_se_s, 3),
        "tau_m_interval_s": None if np.isnan(result.tau_m_se_s) else
        [_num(v) for v in result.interval(fit.tau_m_s, result.tau_m_se_s)],
        "delay_s": _num(fit.delay_s, 4) if abs(fit.delay_s) > 1e-9 else 0.0,
        "delay_interval_s": None if result.delay_se_s is None else
        [_num(max(v, 0.0), 4) for v in result.interval(fit.delay_s, result.delay_se_s)],
        "G12": _matrix(fit.G12),
        "G12_standard_error": _matrix(result.G12_se, 3),
        "G12_interval": {"lower": _matrix(lo), "upper": _matrix(hi)},
        "G2": _matrix(fit.G2),
        "G2_standard_error": _matrix(result.G2_se, 3),
        "interval_level": cfg.interval_level,
        "rows": list(OUTPUTS),
        "columns": ["motor 1", "motor 2", "motor 3", "motor 4"],
        "actuator": result.actuator,
        "fit_percent": {name: round(float(v), 2) for name, v in zip(OUTPUTS, result.fit_percent)},
        "pseudo_inverse": {
            "note": "the paper's starting point: eq. (22) without G2 solved by the pseudo-inverse at tau_m_initial_s",
            "tau_m_s": _num(result.initial.tau_m_s),
            "G12": _matrix(result.initial.G12),
            "fit_percent": {name: round(float(v), 2) for name, v in zip(OUTPUTS, result.initial_fit_percent)},
        },
        "condition_number": _num(result.condition_number, 4),
        "condition_number_with_G2": None if result.condition_number_g2 is None else
        _num(result.condition_number_g2, 4),
        "filter": {"omega_n_rad_s": cfg.filter.omega_n_rad_s, "zeta": cfg.filter.zeta},
        "sample_rate_hz": _num(1 / result.sample_time_s, 8),
        "time_window_s": [_num(log.window_s[0], 8), _num(log.window_s[1], 8)],
        "fitted_duration_s": _num(len(result.t) * result.sample_time_s, 6),
        "source": {"log": log.source, "sha256": log.sha256, "rows": log.rows_read,
                   "rows_dropped": log.rows_dropped, "resampled": log.resampled,
                   "segments": len(log.segments)},
        "evaluations": result.evaluations,
        "warnings": list(result.warnings),
        "options": canonical_dump(cfg),
        "indihinf_version": _package_version(),
    }
    return doc


IDENTIFY_FILES = ("identified.yaml", "fit.png", "residual_spectrum.png")


def write_identification_outputs(result: Identification, log: FlightLog, out: Path) -> None:
    """Write identified.yaml and the two figures into ``out`` in one step (``indihinf.outdir.atomic_folder``):
    a failure or a kill leaves the previous result; other files in ``out`` are kept."""
    from indihinf.identify.figures import plot_fit, plot_residual_spectrum

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a folder")
    with atomic_folder(out, owned=IDENTIFY_FILES) as tmp:
        text = HEADER + yaml.safe_dump(identified_document(result, log), sort_keys=False, width=120,
                                       default_flow_style=None)
        (tmp / "identified.yaml").write_text(text)
        plot_fit(result, tmp / "fit.png")
        plot_residual_spectrum(result, tmp / "residual_spectrum.png")

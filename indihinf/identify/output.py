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
# Intervals: 'interval_kinds' says what each is. The statistical one (sensor noise, autocorrelation-robust)
# misses what changes from one part of the flight to another; the between-parts one (leave-one-part-out
# jackknife) sees that. The reported interval is the wider of the two. Neither includes model-structure errors
# such as the linearization at hover or the bias of a closed-loop fit.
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
    lo, hi = result.interval(fit.G12, result.G12_interval_se)
    tau_se = result.tau_m_interval_se_s
    spread = result.spread
    rpm = result.actuator == "rpm"
    tau_kind = ("between-parts (rotor model rpm = k A(s) u + c refitted leaving out each part: " + spread.kind + ")"
                if rpm else "the wider of statistical (sandwich, blocks of block_s) and between-parts ("
                + (spread.kind if spread is not None else "none") + ")")
    doc = {
        "format_version": FORMAT_VERSION,
        "kind": "identified",
        "tau_m_s": _num(fit.tau_m_s),
        "tau_m_standard_error_s": None if np.isnan(tau_se) else _num(tau_se, 3),
        "tau_m_interval_s": None if np.isnan(tau_se) else [_num(v) for v in result.interval(fit.tau_m_s, tau_se)],
        "delay_s": _num(result.command_delay_s, 4) if abs(result.command_delay_s) > 1e-9 else 0.0,
        "delay_interval_s": None if (result.delay_se_s is None or rpm) else
        [_num(max(v, 0.0), 4) for v in result.interval(fit.delay_s, result.delay_se_s)],
        "rpm_lag_s": None if result.rpm_lag_s is None else _num(result.rpm_lag_s, 4),
        "rpm_lag_interval_s": None if (result.rpm_lag_s is None or result.delay_se_s is None) else
        [_num(max(v, 0.0), 4) for v in result.interval(fit.delay_s, result.delay_se_s)],
        "G12": _matrix(fit.G12),
        "G12_standard_error": _matrix(result.G12_interval_se, 3),
        "G12_interval": {"lower": _matrix(lo), "upper": _matrix(hi)},
        "G12_statistical_standard_error": _matrix(result.G12_se, 3),
        "G12_between_parts_standard_error": None if spread is None or spread.G12 is None else
        _matrix(spread.G12, 3),
        "between_parts_parts": None if spread is None else spread.parts,
        "G2": _matrix(fit.G2),
        "G2_standard_error": _matrix(result.G2_se, 3),
        "interval_level": cfg.interval_level,
        "interval_kinds": {
            "tau_m": tau_kind,
            "G12": "the wider of statistical and between-parts, per entry",
            "delay": "statistical" if not rpm else "none (command delay = rotor-model delay - rpm lag)",
            "rpm_lag": "statistical" if rpm else "not fitted",
            "between_parts": None if spread is None else
            f"{spread.kind} (jackknife, {spread.parts} parts; its interval takes Student's t with "
            f"{spread.parts - 1} degrees of freedom, so its standard error is reported times "
            f"{result.jackknife_factor:.3g})",
        },
        "rows": list(OUTPUTS),
        "columns": [f"motor {j + 1} ({name})" for j, name in enumerate(result.motor_names)],
        "actuator": result.actuator,
        "command_unit": log.command_unit,
        "rotor_speed_unit": log.rotor_speed_unit if rpm else None,
        "rotor_speed_regressor": cfg.rotor_speed_regressor if rpm else None,
        "fit_percent": {name: round(float(v), 2) for name, v in zip(OUTPUTS, result.fit_percent)},
        "segments_s": [[_num(a, 8), _num(b, 8)] for a, b in result.segments_s],
        "pseudo_inverse": {
            "note": "the paper's starting point: eq. (22) without G2 solved by the pseudo-inverse at tau_m_initial_s",
            "tau_m_s": _num(result.initial.tau_m_s),
            "G12": _matrix(result.initial.G12),
            "fit_percent": {name: round(float(v), 2) for name, v in zip(OUTPUTS, result.initial_fit_percent)},
        },
        "command_fit": None if result.other_way is None else {
            "note": "the same log fitted from the motor commands through A(s) (no rotor speeds), for comparison",
            "tau_m_s": _num(result.other_way.tau_m_s),
            "tau_m_interval_s": [_num(v) for v in result.other_way.tau_m_interval_s],
            "delay_s": _num(result.other_way.delay_s, 4),
            "G12": _matrix(result.other_way.G12),
            "fit_percent": {n: round(float(v), 2) for n, v in zip(OUTPUTS, result.other_way.fit_percent)},
        },
        "condition_number": _num(result.condition_number, 4),
        "condition_number_with_G2": None if result.condition_number_g2 is None else
        _num(result.condition_number_g2, 4),
        "filter": {"omega_n_rad_s": cfg.filter.omega_n_rad_s, "zeta": cfg.filter.zeta},
        "sample_rate_hz": _num(1 / result.sample_time_s, 8),
        "time_window_s": [_num(log.window_s[0], 8), _num(log.window_s[1], 8)],
        "fitted_duration_s": _num(len(result.t) * result.sample_time_s, 6),
        "source": {"log": log.source, "format": log.fmt, "sha256": log.sha256, "rows": log.rows_read,
                   "rows_dropped": log.rows_dropped, "resampled": log.resampled,
                   "segments": len(log.segments), "body_frame": log.frame, "notes": list(log.notes)},
        "evaluations": result.evaluations,
        "warnings": list(result.warnings),
        "options": canonical_dump(cfg),
        "indihinf_version": _package_version(),
    }
    return doc


def summary_lines(result: Identification, log: FlightLog) -> list[str]:
    """What ``indihinf identify`` prints: the log, tau_m with its interval, delay and lag, the fit."""
    fit = result.fit
    se = result.tau_m_interval_se_s
    lo, hi = result.interval(fit.tau_m_s, se)
    interval = "no interval" if np.isnan(se) else f"{result.interval_level:.0%}: {lo * 1e3:.3f} to {hi * 1e3:.3f} ms"
    lines = [f"{log.source} ({log.fmt}, {log.frame}): {log.duration_s:.1f} s at {log.sample_rate_hz:.0f} Hz, "
             f"{log.n_motors} motors, fitted {len(result.t) * result.sample_time_s:.2f} s in "
             f"{len(result.segments_s)} segment(s), actuator {result.actuator}",
             f"  tau_m = {fit.tau_m_s * 1e3:.3f} ms ({interval}), command delay = {result.command_delay_s * 1e3:.2f} ms"
             + ("" if result.rpm_lag_s is None else f", rpm lag = {result.rpm_lag_s * 1e3:.2f} ms")]
    if result.other_way is not None:
        a, b = result.other_way.tau_m_interval_s
        lines.append(f"  command fit: tau_m = {result.other_way.tau_m_s * 1e3:.3f} ms ({a * 1e3:.3f} to "
                     f"{b * 1e3:.3f} ms), delay = {result.other_way.delay_s * 1e3:.2f} ms")
    lines.append("  fit: " + ", ".join(f"{n} {v:.1f} %" for n, v in zip(OUTPUTS, result.fit_percent))
                 + f"; condition number {result.condition_number:.3g}")
    return lines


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

"""``indihinf export``: a controller of a synth.json out to an autopilot, checked by replaying the written
numbers in the autopilot's arithmetic against the design's own discrete controller."""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from indihinf.config import load_identified
from indihinf.errors import InputError
import indihinf.export.cheader as cheader
import indihinf.export.paparazzi as paparazzi
from indihinf.export.cascade import FirmwareCascade, firmware_cascade, read_cascade
from indihinf.lti.controller import Controller
from indihinf.lti.discretize import residualize_fast_poles, tustin
from indihinf.synth.synthfile import SynthFile, read_synth_file

TARGETS = ("paparazzi", "c-header", "json")
# float32 replay against the float64 discrete controller: the acceptance tolerance (relative to the peak)
FLOAT32_TOL = 1e-5
# the same replay in float64: anything above rounding means the numbers are not the controller
FLOAT64_TOL = 1e-9
CHECK_SAMPLES = 1000      # 2 s at 500 Hz; float32 rounding of a pole near 1 drifts with the length (docs/export.md)
CHECK_SEED = 0

SIGNALS = {
    "attitude": {"e": "roll or pitch angle error (reference - measured), rad", "rate": "body rate p or q, rad/s",
                 "nu": "angular acceleration command (INDI virtual input), rad/s^2"},
    "position": {"e": "position error (reference - measured), m, NED", "rate": "velocity, m/s, NED",
                 "nu": "acceleration setpoint (INDI guidance input), m/s^2, NED"},
}


@dataclass(frozen=True)
class ExportCheck:
    """The written numbers replayed on steps and noise against the reference discrete controller.

    ``max_relative_error_*``: max |y_export - y_ref| / max |y_ref| over the sequences (float64: the blocks
    replayed in double, which only a cascade export has; its reference is a different realization).
    """

    what: str
    reference: str
    samples: int
    max_relative_error_float32: float
    max_relative_error_float64: float | None = None
    tolerance: float = FLOAT32_TOL

    @property
    def passed(self) -> bool:
        return self.max_relative_error_float32 <= self.tolerance

    def summary(self) -> dict:
        return {"what": self.what, "reference": self.reference, "samples": self.samples,
                "max_relative_error_float32": self.max_relative_error_float32,
                "max_relative_error_float64": self.max_relative_error_float64, "tolerance": self.tolerance,
                "passed": self.passed}


@dataclass(frozen=True)
class ExportResult:
    """What ``export_controller`` made: the file's text, its checks and (guidance) the x-axis analysis."""

    target: str
    controller: str
    source: Path
    loop: str | None
    rate_hz: float
    text: str
    checks: tuple[ExportCheck, ...]
    guidance_defect: paparazzi.GuidanceDefect | None = None

    def summary(self) -> dict:
        return {"target": self.target, "controller": self.controller, "source": str(self.source),
                "loop": self.loop, "rate_hz": self.rate_hz, "checks": [c.summary() for c in self.checks],
                "guidance_defect": self.guidance_defect.summary() if self.guidance_defect else None}


def check_inputs(samples: int = CHECK_SAMPLES, seed: int = CHECK_SEED) -> np.ndarray:
    """(e, rate) sequences: a step on e, a later opposite step on the rate, and seeded noise on both."""
    rng = np.random.default_rng(seed)
    k = np.arange(samples)
    e = np.where(k >= 10, 0.1, 0.0) + 0.01 * rng.standard_normal(samples)
    rate = np.where(k >= samples // 2, -0.5, 0.0) + 0.05 * rng.standard_normal(samples)
    return np.column_stack([e, rate])


def simulate(K: Controller, u: np.ndarray) -> np.ndarray:
    """y[k] of a discrete controller in float64 (output first)."""
    x = np.zeros(K.order)
    y = np.empty((len(u), K.D.shape[0]))
    for k in range(len(u)):
        y[k] = K.C @ x + K.D @ u[k]
        x = K.A @ x + K.B @ u[k]
    return y


def _relative(y: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(y, dtype=float) - ref)) / max(np.max(np.abs(ref)), 1e-300))


def reference_discrete(synth: SynthFile, name: str, rate_hz: float) -> tuple[Controller, str]:
    """The design's discrete controller at ``rate_hz``: synth.json's own at its rate; otherwise Tustin of the
    continuous controller, with poles above the design's residualization limit residualized first, as
    ``indihinf synth`` does (never a resampled discrete controller)."""
    dt = 1.0 / rate_hz
    if isinstance(synth.entry(name, "--controller").get("discrete"), dict):
        stored = synth.controller(name, "discrete", where="--controller")
        if stored.dt > 0 and abs(stored.dt - dt) <= 1e-12 * dt:
            return stored, "the discrete controller of synth.json"
    K = synth.controller(name, "continuous", where="--controller")
    limit = synth.config.get("controllers", {}).get("full", {}).get("residualize_above_rad_s") or \
        10.0 * 2.0 * math.pi * rate_hz
    note = f"Tustin at {rate_hz:g} Hz of the continuous controller of synth.json"
    if K.order:
        fast = residualize_fast_poles(K.A, K.B, K.C, K.D, max_frequency=limit)
        if fast.removed_poles:
            K = Controller(fast.A, fast.B, fast.C, fast.D, K.inputs, K.outputs)
            note += f" (poles faster than {limit:.4g} rad/s residualized)"
    d = tustin(K.A, K.B, K.C, K.D, dt)
    return Controller(d.A, d.B, d.C, d.D, K.inputs, K.outputs, dt=dt), note


def _check_cascade(fw: FirmwareCascade, ref: Controller, reference: str, what: str,
                   outer_state_gain: float | None = None) -> ExportCheck:
    u = check_inputs()
    y_ref = simulate(ref, u)[:, 0]
    y32 = fw.run(u[:, 0], u[:, 1], np.float32, outer_state_gain).nu
    y64 = fw.run(u[:, 0], u[:, 1], np.float64, outer_state_gain).nu
    check = ExportCheck(what, reference, len(u), _relative(y32, y_ref), _relative(y64, y_ref))
    if not check.max_relative_error_float64 <= FLOAT64_TOL:
        raise InputError(f"{what}: the exported blocks replayed in float64 differ from {reference} by "
                         f"{check.max_relative_error_float64:.2e} (relative); the synth.json is inconsistent: "
                         f"rerun 'indihinf synth'")
    return check


def _default_rate(synth: SynthFile, name: str) -> float:
    rate = synth.config.get("discretization", {}).get("rate_hz")
    if rate:
        return float(rate)
    if not isinstance(synth.entry(name, "--controller").get("discrete"), dict):
        raise InputError(f"--rate-hz: {synth.path} holds controller '{name}' in continuous time only; give the "
                         f"autopilot's rate with --rate-hz")
    return 1.0 / synth.controller(name, "discrete", where="--controller").dt


def _paparazzi(synth: SynthFile, name: str, rate_hz: float, identified: Path | None, command_max: float,
               vertical: str) -> tuple[str, tuple[ExportCheck, ...], paparazzi.GuidanceDefect | None]:
    loop = synth.loop
    cascade = read_cascade(synth, name, "paparazzi")
    header = (f"<!-- Written by indihinf export from {synth.path}, controller '{name}' "
              f"(config hash {synth.document.get('config_hash', '-')}); each block Tustin-discretized from its "
              f"continuous form at {rate_hz:g} Hz. Paste into the airframe file. -->")
    ref, reference = reference_discrete(synth, name, rate_hz)
    if loop == "attitude":
        if vertical != "pd":
            raise InputError("--vertical is for position designs (GUIDANCE_INDI_HINF)")
        fw = firmware_cascade(cascade, rate_hz, error_scale=2.0)
        pd = synth.config.get("controllers", {}).get("pd", {})
        yaw = (float(pd.get("K_angle", 0.0)), float(pd.get("K_rate", 0.0)))
        params = None
        if identified is not None:
            params = paparazzi.indi_parameters(load_identified(identified), rate_hz, command_max)
        text = "\n".join([header, paparazzi.stabilization_section(fw),
                          paparazzi.indi_section(params, yaw, rate_hz, str(identified) if identified else None)])
        parsed = paparazzi.read_fragment(text)[paparazzi.STAB_SECTION[1]]
        replay = paparazzi.cascade_from_defines(parsed, 2.0, fw.dt)
        return text + "\n", (_check_cascade(replay, ref, reference, "roll/pitch (q_x input)"),), None
    if loop != "position":
        raise InputError(f"--target paparazzi: {synth.path} is not an attitude or position design (loop: {loop})")
    if identified is not None:
        raise InputError("--identified belongs to the attitude export (STABILIZATION_INDI); give it there")
    fw = firmware_cascade(cascade, rate_hz, error_scale=1.0, match_outer_to_inner=True)
    balanced = firmware_cascade(cascade, rate_hz, error_scale=1.0)
    defect = paparazzi.guidance_defect(synth, balanced, fw)
    vcascade = read_cascade(synth, vertical, "paparazzi")
    vfw = firmware_cascade(vcascade, rate_hz, error_scale=1.0)
    text = "\n".join([header, paparazzi.guidance_section(fw, vfw, vertical, paparazzi.defect_note(defect))])
    parsed = paparazzi.read_fragment(text)[paparazzi.GUIDANCE_SECTION[1]]
    h = paparazzi.cascade_from_defines(parsed, 1.0, fw.dt)
    v = paparazzi.cascade_from_defines(parsed, 1.0, fw.dt, suffix="z")
    vref, vreference = reference_discrete(synth, vertical, rate_hz)
    checks = (_check_cascade(h, ref, reference, "x axis (firmware as written: Bd)", outer_state_gain=h.inner.B),
              _check_cascade(h, ref, reference, "y axis"),
              _check_cascade(v, vref, vreference, f"z axis ('{vertical}')"))
    return text + "\n", checks, defect


def export_controller(synth_path: Path, name: str, target: str, rate_hz: float | None = None,
                      identified: Path | None = None, command_max: float = paparazzi.MAX_PPRZ,
                      vertical: str = "pd") -> ExportResult:
    """Export controller ``name`` of a synth.json.

    Parameters
    ----------
    synth_path : Path
        The design's synth.json.
    name : str
        The controller (``controllers.<name>``).
    target : {"paparazzi", "c-header", "json"}
        An airframe fragment for Paparazzi's H-infinity modules (cascaded first-order controllers only), or
        any discrete controller as a C99 header or JSON.
    rate_hz : float, optional
        The autopilot's loop rate; default the design's. Discretized from the continuous controller.
    identified : Path, optional
        paparazzi, attitude: an identified.yaml for the STABILIZATION_INDI section.
    command_max : float
        The full-scale motor command of the identification log (G12 is per its unit).
    vertical : str
        paparazzi, position: the controller of the same synth.json for the vertical blocks.

    Returns
    -------
    ExportResult
    """
    if target not in TARGETS:
        raise InputError(f"--target {target!r}: choose one of {', '.join(TARGETS)}")
    synth = read_synth_file(Path(synth_path), "SYNTH.json")
    synth.entry(name, "--controller")
    rate = float(rate_hz) if rate_hz is not None else _default_rate(synth, name)
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"--rate-hz must be positive, got {rate}")
    if target == "paparazzi":
        text, checks, defect = _paparazzi(synth, name, rate, identified, command_max, vertical)
        return ExportResult(target, name, synth.path, synth.loop, rate, text, checks, defect)
    if identified is not None or vertical != "pd":
        raise InputError("--identified and --vertical are for --target paparazzi")
    K, reference = reference_discrete(synth, name, rate)
    K32 = cheader.Float32Controller.of(K)
    notes = SIGNALS.get(synth.loop or "", {})
    provenance = f"Written by indihinf export from {synth.path}, controller '{name}'; {reference}."
    if target == "c-header":
        text = cheader.c_header(K32, name, provenance, notes)
        replay = K32
    else:
        text = cheader.json_document(K32, name, {"source": str(synth.path), "controller": name,
                                                  "loop": synth.loop, "reference": reference}, notes)
        replay = cheader.read_json_controller(text)
    u = cheader.test_inputs(K.D.shape[1], CHECK_SAMPLES, CHECK_SEED).astype(float)
    y_ref = simulate(K, u)
    check = ExportCheck("all outputs", reference, len(u), _relative(replay.run(u), y_ref))
    return ExportResult(target, name, synth.path, synth.loop, rate, text, (check,))


def write_export(result: ExportResult, out: Path) -> list[Path]:
    """Write the export (and, for guidance, the x-axis figure beside it) completely or not at all."""
    out = Path(out)
    if out.is_dir():
        raise InputError(f"--out {out}: is a folder; give a file name")
    figure = out.with_name(out.stem + "-guidance-x.png") if result.guidance_defect else None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as tmp:
            tmp = Path(tmp)
            (tmp / "export").write_text(result.text)
            if figure is not None:
                paparazzi.defect_figure(result.guidance_defect, tmp / "figure.png")
                os.replace(tmp / "figure.png", figure)
            os.replace(tmp / "export", out)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    return [out] + ([figure] if figure else [])

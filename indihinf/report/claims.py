"""The checks of a run: the paper's claims and the design goals, each computed from the run's own files
(synth.json and the loop model its resolved config describes, metrics.json and the flights' time series,
identified.yaml), never copied. A claim marked ``by_construction`` is computed the same way but reported apart:
its value follows from the configuration. Rendering is in ``render.py``."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from indihinf.errors import InputError


@dataclass(frozen=True)
class Check:
    id: str
    kind: str                 # "claim" or "goal"
    statement: str
    paper_value: str
    measured: dict[str, float | None]   # per item (controller, scenario/controller, goal): the computed value
    threshold: str
    passed: bool
    required: bool
    note: str = ""
    unit: str = ""
    worst: str = ""           # the item nearest to failing (or failing), for long lists
    by_construction: bool = False   # fixed by the configuration: shown as such, not a reproduced result
    tolerance: str = ""       # what the distance between the paper's number and the threshold allows for

    def to_dict(self) -> dict:
        return asdict(self)


class RunFiles:
    """Lazy access to the files of a run folder, with errors that name the missing file."""

    def __init__(self, out: Path, pipeline: dict):
        self.out, self.pipeline = Path(out), pipeline
        self._cache: dict[Path, dict] = {}
        self._models: dict[str, object] = {}         # loop models rebuilt for closed-loop transfers
        self._series: dict[Path, dict] = {}          # flights' time series

    def _json(self, path: Path) -> dict:
        if path not in self._cache:
            if not path.is_file():
                raise InputError(f"{path}: missing; rerun 'indihinf run' for this folder")
            try:
                doc = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise InputError(f"{path}: unreadable ({exc}); rerun 'indihinf run' for this folder") from None
            if not isinstance(doc, dict) or "controllers" not in doc:
                raise InputError(f"{path}: not a synth.json or metrics.json of indihinf")
            self._cache[path] = doc
        return self._cache[path]

    def synth(self, design: str) -> dict:
        return self._json(self.out / "designs" / design / "synth.json")

    def metrics(self, scenario: str) -> dict:
        return self._json(self.out / "scenarios" / scenario / "metrics.json")

    def identified(self) -> dict:
        path = self.out / "identification" / "identified.yaml"
        if not path.is_file():
            raise InputError(f"{path}: missing; rerun 'indihinf run' for this folder")
        return yaml.safe_load(path.read_text())

    def flight_model(self) -> dict:
        return self._json(self.out / "identification" / "flight" / "metrics.json")["controller_model"]


def _entry(table: dict, controller: str, where: str, claim: dict) -> dict:
    if controller not in table:
        raise InputError(f"claim '{claim['statement']}': {where} has no controller '{controller}' (it has "
                         f"{', '.join(table)})")
    return table[controller]


def _loop_model(files: RunFiles, design: str):
    """The loop model a design stage was made on, rebuilt from its synth.json's resolved config (and, for a
    position design, the inner attitude loop it names) to evaluate closed-loop transfers."""
    if design not in files._models:
        from indihinf.config.models import DesignConfig, resolve_relative
        from indihinf.synth.inner import loop_model

        doc = files.synth(design)
        config = DesignConfig.model_validate(doc["config"])
        stage = files.pipeline["designs"][design]
        config_path = resolve_relative(Path(files.pipeline["source"]), stage["config"])
        inner = stage.get("inner_loop")
        inner_synth = files.out / "designs" / inner / "synth.json" if inner else None
        files._models[design] = loop_model(config, config_path, inner_synth)
    return files._models[design]


def _controller(files: RunFiles, design: str, name: str):
    from indihinf.synth.synthfile import SynthFile

    path = files.out / "designs" / design / "synth.json"
    return SynthFile(path, files.synth(design)).controller(name, "continuous")


def _gain(files: RunFiles, design: str, controller: str, channel: str, omega: float) -> float:
    from indihinf.lti.analysis import sensitivities

    return float(sensitivities(_loop_model(files, design), _controller(files, design, controller),
                               np.array([omega]))[channel][0])


def _static_cascade_gains(entry: dict) -> tuple[float, float] | None:
    """(K_angle, K_rate) of a static cascade K = K_rate [K_angle, -1] (D = [K_rate K_angle, -K_rate])."""
    if entry["order"] != 0:
        return None
    D = np.atleast_2d(np.array(entry["continuous"]["D"], dtype=float))
    k_rate = -D[0, 1]
    return float(D[0, 0] / k_rate), float(k_rate)


def _pd_poles(design_config: dict) -> tuple[np.ndarray, list[complex]]:
    """Closed-loop poles of the modal PD on the loop A(s)/s^2 with A(s) = 1/(tau_m s + 1):
    tau_m s^3 + s^2 + K_rate s + K_rate K_angle = 0 (no filter, as a modal placement is made)."""
    pd, tau = design_config["controllers"]["pd"], design_config["plant"]["tau_m_s"]
    return np.roots([tau, 1.0, pd["K_rate"], pd["K_rate"] * pd["K_angle"]]), [-8.85, -8.4 + 11.2j]


def _design_value(files: RunFiles, claim: dict, controller: str) -> float | None:
    q, design = claim["quantity"], claim["design"]
    doc = files.synth(design)
    entry = _entry(doc["controllers"], controller, f"design {design}", claim)
    if q == "controller_order":
        return float(entry["order"])
    if q in ("bandwidth_rad_s", "bandwidth_ratio"):
        return (entry.get("bandwidth") or {}).get("omega_B_S_rad_s")
    if q == "bandwidth_T_rad_s":
        return (entry.get("bandwidth") or {}).get("omega_BT_rad_s")
    if q == "goal_value":
        return entry["goals"][claim["goal"]]["value"]
    if q == "sensitivity_gain":
        return _gain(files, design, controller, claim["channel"], claim["frequency_rad_s"])
    if q == "sdo_to_sdi":
        w = claim["frequency_rad_s"]
        return _gain(files, design, controller, "S_do", w) / _gain(files, design, controller, "S_di", w)
    if q == "static_gain_error_percent":
        gains = _static_cascade_gains(entry)
        if gains is None:
            return None
        pd = doc["config"]["controllers"]["pd"]
        return max(100 * abs(gains[0] / pd["K_angle"] - 1), 100 * abs(gains[1] / pd["K_rate"] - 1))
    if q == "pd_pole_error_percent":
        poles, stated = _pd_poles(doc["config"])
        # each stated pole against the nearest computed one, relative to its modulus
        return max(100 * min(abs(poles - p)) / abs(p) for p in stated)
    raise AssertionError(q)


def _series(files: RunFiles, scenario: str, controller: str) -> dict[str, np.ndarray]:
    path = files.out / "scenarios" / scenario / f"{controller}.csv"
    if path not in files._series:
        if not path.is_file():
            raise InputError(f"{path}: missing; rerun 'indihinf run' for this folder")
        with path.open() as f:
            names = [h.split(" [")[0].strip() for h in f.readline().split(",")]   # "t [s]" -> "t"
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        files._series[path] = {n: data[:, j] for j, n in enumerate(names)}
    return files._series[path]


def _window_peak(files: RunFiles, claim: dict, scenario: str, controller: str) -> float:
    series = _series(files, scenario, controller)
    signal = claim["signal"]
    if signal not in series:
        raise InputError(f"claim '{claim['statement']}': the flights have no column '{signal}' (they have "
                         f"{', '.join(series)})")
    value = series[signal] - series[f"{signal}_ref"] if f"{signal}_ref" in series else series[signal]
    t0, t1 = claim["window_s"]
    inside = (series["t"] >= t0) & (series["t"] <= t1)
    return float(np.abs(value[inside]).max()) if inside.any() else None


def _rise_0_100(files: RunFiles, scenario: str, controller: str, axis: str) -> float | None:
    """Time from a reference step to the first crossing of the new reference (0-100 % rise time)."""
    from indihinf.sim.scenario import AXIS_CHANNEL

    value, reference, _ = AXIS_CHANNEL[axis]
    series = _series(files, scenario, controller)
    t, y, r = series["t"], series[value], series[reference]
    changes = np.flatnonzero(np.diff(r) != 0)
    if changes.size == 0:
        return None
    i0 = changes[0] + 1
    i1 = changes[1] + 1 if changes.size > 1 else t.size
    x = (y[i0:i1] - r[i0 - 1]) / (r[i0] - r[i0 - 1])
    reached = np.flatnonzero(x >= 1.0)
    return float(t[i0 + reached[0]] - t[i0 - 1]) if reached.size else None


def _flight_value(files: RunFiles, claim: dict, scenario: str, controller: str) -> float | None:
    q = claim["quantity"]
    metrics = files.metrics(scenario)
    entry = _entry(metrics["controllers"], controller, f"scenario {scenario}", claim)
    if q == "improvement_percent":
        return metrics.get("improvement_percent", {}).get(controller)
    if q in ("max_pitch_cmd_rad", "peak_deviation", "tilt_limit_s"):
        return entry[q]
    if q == "max_tilt_demand_rad":
        return entry.get(q)
    if q == "window_peak":
        return _window_peak(files, claim, scenario, controller)
    if q == "rise_time_0_100_s":
        return _rise_0_100(files, scenario, controller, metrics["axis"])
    step = entry.get("step_response") or {}
    return step.get("overshoot_percent") if q == "overshoot_percent" else step.get("rise_time_s")


def _identification_value(files: RunFiles, claim: dict) -> float | None:
    ident = files.identified()
    if claim["quantity"] == "identified_tau_m_s":
        return ident["tau_m_s"]
    # the paper validates A(s) on angular accelerations: the worst of the three axes (the a_z fit is the thrust's)
    return min(v for k, v in ident["fit_percent"].items() if k in ("p_dot", "q_dot", "r_dot"))


RATIO_QUANTITIES = {"rise_time_ratio": "ratio", "bandwidth_ratio": "ratio"}


def _value(files: RunFiles, claim: dict, scenario: str | None, controller: str | None) -> float | None:
    q = claim["quantity"]
    if q in ("identified_tau_m_s", "identification_fit_percent"):
        return _identification_value(files, claim)

    def one(c: str) -> float | None:
        return _design_value(files, claim, c) if claim.get("design") is not None else \
            _flight_value(files, claim, scenario, c)

    value = one(controller)
    compare = claim.get("compare") or RATIO_QUANTITIES.get(q)
    if compare is None or value is None:
        return value
    base = one(claim.get("reference") or "pd")
    if base is None:
        return None
    return value / base if compare == "ratio" else value - base


def _meets(value: float | None, claim: dict) -> bool:
    if value is None or not math.isfinite(value):
        return False
    if claim.get("at_least") is not None and value < claim["at_least"]:
        return False
    if claim.get("at_most") is not None and value > claim["at_most"]:
        return False
    return claim.get("equals") is None or abs(value - claim["equals"]) < 1e-9


def _threshold_text(claim: dict) -> str:
    parts = []
    if claim.get("at_least") is not None:
        parts.append(f">= {claim['at_least']:g}")
    if claim.get("at_most") is not None:
        parts.append(f"<= {claim['at_most']:g}")
    if claim.get("equals") is not None:
        parts.append(f"= {claim['equals']:g}")
    return " and ".join(parts)


UNITS = {"improvement_percent": "%", "max_pitch_cmd_rad": "rad", "max_tilt_demand_rad": "rad", "tilt_limit_s": "s",
         "peak_deviation": "", "window_peak": "", "rise_time_s": "s", "rise_time_0_100_s": "s",
         "overshoot_percent": "%", "bandwidth_rad_s": "rad/s", "bandwidth_T_rad_s": "rad/s", "rise_time_ratio": "",
         "bandwidth_ratio": "", "controller_order": "", "goal_value": "", "sensitivity_gain": "", "sdo_to_sdi": "",
         "static_gain_error_percent": "%", "pd_pole_error_percent": "%", "identified_tau_m_s": "s",
         "identification_fit_percent": "%"}


def _unit(files: RunFiles, claim: dict, scenario: str | None) -> str:
    if claim.get("compare") == "ratio":
        return ""
    if claim["quantity"] == "peak_deviation" or claim.get("signal") == "deviation":
        return files.metrics(scenario)["unit"]
    if claim["quantity"] == "window_peak":
        return "m" if claim["signal"] in ("x", "y", "z") else ""
    return UNITS[claim["quantity"]]


def _margin(value: float, claim: dict) -> float:
    """How far ``value`` is inside the claim's threshold (negative: outside)."""
    margins = []
    if claim.get("at_least") is not None:
        margins.append(value - claim["at_least"])
    if claim.get("at_most") is not None:
        margins.append(claim["at_most"] - value)
    if claim.get("equals") is not None:
        margins.append(-abs(value - claim["equals"]))
    return min(margins)


def _worst(measured: dict[str, float | None], claim: dict) -> str:
    """The item nearest to failing its threshold (or failing it the most); a missing value is the worst."""
    missing = [k for k, v in measured.items() if v is None or not math.isfinite(v)]
    if missing:
        return missing[0]
    return min(measured, key=lambda k: _margin(measured[k], claim))


def claim_checks(files: RunFiles) -> list[Check]:
    checks = []
    for i, claim in enumerate(files.pipeline.get("claims", [])):
        scenarios = claim.get("scenarios") or ([claim["scenario"]] if claim.get("scenario") else [None])
        controllers = claim.get("controllers") or [claim.get("controller")]
        measured = {}
        for sc in scenarios:
            for c in controllers:
                label = (c or "identified") if len(scenarios) == 1 else f"{sc}/{c}"
                measured[label] = _value(files, claim, sc, c)
        checks.append(Check(
            id=f"claim-{i + 1}", kind="claim", statement=claim["statement"], paper_value=claim.get("paper_value", ""),
            measured=measured, threshold=_threshold_text(claim),
            passed=all(_meets(v, claim) for v in measured.values()), required=claim.get("required", False),
            note=claim.get("note", ""), unit=_unit(files, claim, scenarios[0]), worst=_worst(measured, claim),
            by_construction=claim.get("by_construction", False), tolerance=claim.get("tolerance", "")))
    return checks


def goal_checks(files: RunFiles) -> list[Check]:
    """Every design goal of eq. (5) of every controller, recomputed by synth, against the goal threshold."""
    threshold = files.pipeline.get("goal_threshold", 1.0)
    required = set(files.pipeline.get("required_goals", []))
    for goal in required:
        design, controller = goal.rsplit("/", 1)
        _entry(files.synth(design)["controllers"], controller, f"design {design}",
               {"statement": f"required_goals: {goal}"})
    checks = []
    for design in files.pipeline["designs"]:
        for name, c in files.synth(design)["controllers"].items():
            goals = {g: v["value"] for g, v in c["goals"].items()}
            # a structured design lists the goals it was tuned for; a goal set 'off' is not held against it
            tuned = (c.get("synthesis") or {}).get("goals")
            active = {g: v for g, v in goals.items() if tuned is None or g in tuned}
            checks.append(Check(
                id=f"goal-{design}/{name}", kind="goal", statement=f"{design}: {name} meets the templates of eq. (5)",
                paper_value="", measured=active, threshold=f"each <= {threshold:g}",
                passed=all(v is not None and v <= threshold for v in active.values()),
                required=f"{design}/{name}" in required))
    return checks


def identification_check(files: RunFiles) -> dict | None:
    """Identified against the simulator's truth (only the simulator knows it); None if the run has no
    identification stage."""
    if not files.pipeline.get("identification"):
        return None
    ident, truth = files.identified(), files.flight_model()
    G, G_true = np.array(ident["G12"]), np.array(truth["G12_truth"])
    return {"tau_m_s": ident["tau_m_s"], "tau_m_truth_s": truth["tau_m_truth_s"],
            "tau_m_error_percent": 100 * (ident["tau_m_s"] / truth["tau_m_truth_s"] - 1),
            "G12_error_percent": 100 * float(np.linalg.norm(G - G_true) / np.linalg.norm(G_true)),
            "fit_percent": ident["fit_percent"], "warnings": ident["warnings"],
            "delay_s": ident["delay_s"]}

"""The checks of a run: the paper's claims and the design goals, each computed from the run's own files
(synth.json, metrics.json, identified.yaml), never copied. Rendering is in ``render.py``."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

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

    def to_dict(self) -> dict:
        return asdict(self)


class RunFiles:
    """Lazy access to the files of a run folder, with errors that name the missing file."""

    def __init__(self, out: Path, pipeline: dict):
        self.out, self.pipeline = Path(out), pipeline
        self._cache: dict[Path, dict] = {}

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


def _value(files: RunFiles, claim: dict, scenario: str | None, controller: str) -> float | None:
    q = claim["quantity"]
    ref = claim.get("reference") or "pd"
    if claim.get("design") is not None:
        controllers = files.synth(claim["design"])["controllers"]
        where = f"design {claim['design']}"
        if q == "controller_order":
            return float(_entry(controllers, controller, where, claim)["order"])
        bandwidth = {c: (v.get("bandwidth") or {}).get("omega_B_S_rad_s") for c, v in controllers.items()}
        value = _entry(bandwidth, controller, where, claim)
        if q == "bandwidth_rad_s" or value is None:
            return value
        base = _entry(bandwidth, ref, where, claim)
        return None if base is None else value / base
    metrics = files.metrics(scenario)
    flown, where = metrics["controllers"], f"scenario {scenario}"
    entry = _entry(flown, controller, where, claim)
    if q == "improvement_percent":
        return metrics.get("improvement_percent", {}).get(controller)
    if q in ("max_pitch_cmd_rad", "peak_deviation"):
        return entry[q]
    rise = (entry.get("step_response") or {}).get("rise_time_s")
    if q == "rise_time_s" or rise is None:
        return rise
    base = (_entry(flown, ref, where, claim).get("step_response") or {}).get("rise_time_s")
    return None if base is None else rise / base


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


UNITS = {"improvement_percent": "%", "max_pitch_cmd_rad": "rad", "peak_deviation": "", "rise_time_s": "s",
         "bandwidth_rad_s": "rad/s", "rise_time_ratio": "", "bandwidth_ratio": "", "controller_order": ""}


def _unit(files: RunFiles, claim: dict, scenario: str | None) -> str:
    if claim["quantity"] == "peak_deviation":
        return files.metrics(scenario)["unit"]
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
        controllers = claim.get("controllers") or [claim["controller"]]
        measured = {}
        for sc in scenarios:
            for c in controllers:
                label = c if len(scenarios) == 1 else f"{sc}/{c}"
                measured[label] = _value(files, claim, sc, c)
        checks.append(Check(
            id=f"claim-{i + 1}", kind="claim", statement=claim["statement"], paper_value=claim.get("paper_value", ""),
            measured=measured, threshold=_threshold_text(claim),
            passed=all(_meets(v, claim) for v in measured.values()), required=claim.get("required", False),
            note=claim.get("note", ""), unit=_unit(files, claim, scenarios[0]), worst=_worst(measured, claim)))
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
    import numpy as np

    G, G_true = np.array(ident["G12"]), np.array(truth["G12_truth"])
    return {"tau_m_s": ident["tau_m_s"], "tau_m_truth_s": truth["tau_m_truth_s"],
            "tau_m_error_percent": 100 * (ident["tau_m_s"] / truth["tau_m_truth_s"] - 1),
            "G12_error_percent": 100 * float(np.linalg.norm(G - G_true) / np.linalg.norm(G_true)),
            "fit_percent": ident["fit_percent"], "warnings": ident["warnings"],
            "delay_s": ident["delay_s"]}

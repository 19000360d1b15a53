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
            self._cache[path] = json.loads(path.read_text())
        return self._cache[path]

    def synth(self, design: str) -> dict:
        return self._json(self.out / "designs" / design / "synth.json")

    def metrics(self, scenario: str) -> dict:
        return self._json(self.out / "scenarios" / scenario / "metrics.json")

    def identified(self) -> dict | None:
        path = self.out / "identification" / "identified.yaml"
        return yaml.safe_load(path.read_text()) if path.is_file() else None

    def flight_model(self) -> dict | None:
        path = self.out / "identification" / "flight" / "metrics.json"
        return self._json(path)["controller_model"] if path.is_file() else None


def _value(files: RunFiles, claim: dict, scenario: str | None, controller: str) -> float | None:
    q = claim["quantity"]
    ref = claim.get("reference") or "pd"
    if q == "improvement_percent":
        return files.metrics(scenario).get("improvement_percent", {}).get(controller)
    if q == "max_pitch_cmd_rad":
        return files.metrics(scenario)["controllers"][controller]["max_pitch_cmd_rad"]
    if q == "peak_deviation":
        return files.metrics(scenario)["controllers"][controller]["peak_deviation"]
    if q in ("rise_time_s", "rise_time_ratio"):
        rise = {c: (m.get("step_response") or {}).get("rise_time_s")
                for c, m in files.metrics(scenario)["controllers"].items()}
        if rise.get(controller) is None:
            return None
        return rise[controller] if q == "rise_time_s" else rise[controller] / rise[ref]
    controllers = files.synth(claim["design"])["controllers"]
    if q == "controller_order":
        return float(controllers[controller]["order"])
    bandwidth = {c: (v.get("bandwidth") or {}).get("omega_B_S_rad_s") for c, v in controllers.items()}
    if bandwidth.get(controller) is None:
        return None
    return bandwidth[controller] if q == "bandwidth_rad_s" else bandwidth[controller] / bandwidth[ref]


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


def _worst(measured: dict[str, float | None], claim: dict) -> str:
    known = {k: v for k, v in measured.items() if v is not None}
    if len(known) < len(measured):
        return next(k for k, v in measured.items() if v is None)
    if claim.get("at_most") is not None:
        return max(known, key=known.get)
    if claim.get("at_least") is not None:
        return min(known, key=known.get)
    return next(iter(known))


def claim_checks(files: RunFiles) -> list[Check]:
    checks = []
    for i, claim in enumerate(files.pipeline.get("claims", [])):
        scenarios = claim.get("scenarios") or ([claim["scenario"]] if claim.get("scenario") else [None])
        controllers = claim.get("controllers") or [claim.get("controller") or "reduced"]
        measured = {}
        for sc in scenarios:
            for c in controllers:
                label = c if len(scenarios) == 1 else f"{sc}/{c}"
                measured[label] = _value(files, claim, sc, c)
        checks.append(Check(
            id=f"claim-{i + 1}", kind="claim", statement=claim["statement"], paper_value=claim.get("paper_value", ""),
            measured=measured, threshold=_threshold_text(claim),
            passed=all(_meets(v, claim) for v in measured.values()), required=claim.get("required", False),
            note=claim.get("note", ""), unit=UNITS[claim["quantity"]], worst=_worst(measured, claim)))
    return checks


def goal_checks(files: RunFiles) -> list[Check]:
    """Every design goal of eq. (5) of every controller, recomputed by synth, against the goal threshold."""
    threshold = files.pipeline.get("goal_threshold", 1.0)
    required = set(files.pipeline.get("required_goals", []))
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
    """Identified against the simulator's truth (only the simulator knows it)."""
    ident, truth = files.identified(), files.flight_model()
    if ident is None or truth is None:
        return None
    import numpy as np

    G, G_true = np.array(ident["G12"]), np.array(truth["G12_truth"])
    return {"tau_m_s": ident["tau_m_s"], "tau_m_truth_s": truth["tau_m_truth_s"],
            "tau_m_error_percent": 100 * (ident["tau_m_s"] / truth["tau_m_truth_s"] - 1),
            "G12_error_percent": 100 * float(np.linalg.norm(G - G_true) / np.linalg.norm(G_true)),
            "fit_percent": ident["fit_percent"], "warnings": ident["warnings"],
            "delay_s": ident["delay_s"]}

"""The claims of ``configs/paper.yaml``: every one is computed from the run and can fail.

The slow test flies the paper's required claims, exactly as ``configs/paper.yaml`` states them (quantity,
thresholds), on a run whose inputs are flipped: the structured controllers are the PD's gains (a PD in place
of ``reduced``, attitude gain lowered so that it is also slower), the full-order attitude design gets no
disturbance weight (Md = 1), and the guidance clamp is lowered to 0.3 rad under a 2 N force (0.53 g: the
vehicle is pushed off and the demanded tilt grows past 0.78 rad). Every required claim must then fail;
the claims that follow from the configuration fail too where the flip reaches them (the structured orders: the
flipped blocks are static); the full-order controller's order is that of P(s) whatever is flipped.
The fast tests check the quantities against hand computations.
"""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()


def _paper() -> dict:
    return yaml.safe_load((CONFIGS / "paper.yaml").read_text())


def _static(k_angle: float, k_rate: float, angle: str, rate: str) -> dict:
    """A structured controller whose two blocks are static gains held at the given values (a PD)."""
    return {"blocks": {angle: {"type": "gain", "input": "e", "start": {"k": k_angle}, "fixed": ["k"]},
                       rate: {"type": "gain", "input": f"{angle} - rate", "start": {"k": k_rate}, "fixed": ["k"]}},
            "output": rate, "goals": {"We_S": "soft", "Wd_S_di": "off", "KS": "soft", "S_n": "off"}, "starts": 1}


def test_the_paper_config_has_a_row_for_every_claim_and_marks_what_is_fixed_by_construction():
    from indihinf.config import load_pipeline_config

    cfg = load_pipeline_config(CONFIGS / "paper.yaml")
    assert len(cfg.claims) >= 28
    orders = [c for c in cfg.claims if c.quantity == "controller_order"]
    assert orders and all(c.by_construction for c in orders)
    assert not any(c.by_construction for c in cfg.claims if c.quantity != "controller_order")
    # thresholds taken from the paper's numbers say what their distance to them is for
    for c in cfg.claims:
        if c.scenario in ("wind-hover", "wind-waypoints") and c.quantity == "improvement_percent":
            assert c.tolerance and c.at_least >= 35, c.statement
    # the paper's pairing: the position designs hold the attitude loop the vehicle flies with
    for key in ("simulation/position", "experimental/position"):
        stage = cfg.designs[key]
        assert stage.inner_loop and stage.override["plant"]["inner_loop"]["controller"] == "reduced"
    assert cfg.designs["experimental/attitude"].identified
    assert all(cfg.scenarios[s].identified for s in ("wind-hover", "wind-waypoints"))


def test_the_modal_pd_poles_against_the_papers():
    """tau_m s^3 + s^2 + K_rate s + K_rate K_angle with tau_m = 1/25.65 s, 5.2 / 13.3: -8.11 +/- 11.06i and
    -9.42 (numpy.roots); the paper's -8.85 is -1/tau_m minus the pair -8.4 +/- 11.2i it placed (the s^2
    coefficient), which the rounded gains do not give exactly."""
    from indihinf.report.claims import _pd_poles

    poles, stated = _pd_poles({"controllers": {"pd": {"K_angle": 5.2, "K_rate": 13.3}},
                               "plant": {"tau_m_s": 1 / 25.65}})
    poles = sorted(poles, key=lambda p: p.imag)
    assert poles[0] == pytest.approx(-8.1127 - 11.0640j, abs=1e-3)
    assert poles[1] == pytest.approx(-9.4245, abs=1e-3)
    assert -25.65 - 2 * (-8.4) == pytest.approx(stated[0])
    errors = [min(abs(np.array(poles) - p)) / abs(p) for p in stated]
    assert errors == pytest.approx([0.0650, 0.0227], abs=1e-3)


def test_static_cascade_gains_are_read_from_the_controllers_d_matrix():
    from indihinf.report.claims import _static_cascade_gains

    entry = {"order": 0, "continuous": {"D": [[5.2 * 13.3, -13.3]]}}
    assert _static_cascade_gains(entry) == pytest.approx((5.2, 13.3))
    assert _static_cascade_gains({"order": 2, "continuous": {}}) is None


def test_a_claim_names_what_its_quantity_needs(tmp_path):
    from indihinf.config.pipeline import Claim
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="window_peak needs window_s"):
        Claim(statement="x", quantity="window_peak", scenario="s", controller="pd", signal="y", at_most=1)
    with pytest.raises(ValidationError, match="read from the identification stage only"):
        Claim(statement="x", quantity="identified_tau_m_s", controller="pd", at_most=1)


def _flipped_pipeline(tmp_path: Path) -> Path:
    paper = _paper()
    short_position = {"duration_s": 12.0, "reference": {"x_m": [[0.0, 0.0], [1.0, 2.0]]},
                      "disturbances": [{"kind": "position_input", "start_s": 7.0, "end_s": 10.0,
                                        "value": [1.5, 0.0, 0.0]}]}
    def flipped(name: str, structured: dict, **changes) -> str:
        # a copy of the shipped config with its structured controllers replaced (an override would merge into
        # the first-order blocks' start values)
        doc = yaml.safe_load((CONFIGS / name).read_text())
        doc["controllers"]["structured"] = structured
        for key, value in changes.items():
            doc[key] = {**doc[key], **value}
        if "inner_loop" in doc["plant"]:
            inner = doc["plant"]["inner_loop"]
            inner["config"] = str(CONFIGS / Path(name).parent / inner["config"])
        path = tmp_path / name.replace("/", "-")
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return str(path)

    att = flipped("attitude.yaml", {"reduced": _static(3.0, 28.0, "K_mu", "K_Omega")}, templates={"Md": 1.0})
    pos = flipped("position.yaml", {"reduced": _static(0.7, 1.5, "K_xi", "K_v")})
    exp_att = flipped("experimental/attitude.yaml", {"reduced": _static(5.2, 13.3, "K_mu", "K_Omega")})
    exp_pos = flipped("experimental/position.yaml", {"reduced": _static(0.8, 1.8, "K_xi", "K_v")})
    no_full = {"controllers": {"full": {"enabled": False}}}
    c = str(CONFIGS)
    doc = {
        "format_version": 1, "name": "flipped", "description": "the paper's required claims on flipped inputs",
        "designs": {
            "simulation/attitude": {"config": att},
            "simulation/position": {"config": pos, "inner_loop": "simulation/attitude", "override": no_full},
            "experimental/attitude": {"config": exp_att, "override": no_full},
            "experimental/position": {"config": exp_pos, "inner_loop": "experimental/attitude",
                                      "override": no_full}},
        "scenarios": {
            "attitude-step": {"config": f"{c}/scenarios/attitude-step.yaml", "attitude": "simulation/attitude",
                              "override": {"duration_s": 3.0, "metrics": {"windows": [[1.5, 3.0]]}}},
            "attitude-input-disturbance": {
                "config": f"{c}/scenarios/attitude-input-disturbance.yaml", "attitude": "simulation/attitude",
                "override": {"duration_s": 3.5, "disturbances": [
                    {"kind": "attitude_input", "start_s": 1.0, "end_s": 2.0, "value": [20.0, 0.0, 0.0]}]}},
            "position-input-disturbance": {
                "config": f"{c}/scenarios/position-input-disturbance.yaml", "attitude": "simulation/attitude",
                "position": "simulation/position", "override": {**short_position, "controllers": ["pd", "reduced"]}},
            "position-disturbance": {
                "config": f"{c}/scenarios/position-disturbance.yaml", "attitude": "simulation/attitude",
                "position": "simulation/position",
                "override": {**short_position, "controllers": ["pd", "reduced"], "indi": {"max_tilt_rad": 0.3},
                             "disturbances": [{"kind": "force", "start_s": 7.0, "end_s": 10.0,
                                               "value": [2.0, 0.0, 0.0]}]}},
            "wind-hover": {
                "config": f"{c}/scenarios/wind-hover.yaml", "attitude": "experimental/attitude",
                "position": "experimental/position",
                "override": {"duration_s": 20.0, "controllers": ["pd", "reduced"], "wind": [
                    {"start_s": 5.0, "end_s": 15.0, "velocity_m_s": [7.2, 0.0, 0.0]}]}},
            "wind-waypoints": {
                "config": f"{c}/scenarios/wind-waypoints.yaml", "attitude": "experimental/attitude",
                "position": "experimental/position",
                "override": {"duration_s": 16.0, "controllers": ["pd", "reduced"],
                             "metrics": {"windows": [[1.0, 16.0]]}}}},
        "claims": [],
    }
    for claim in paper["claims"]:
        if not claim.get("required"):
            continue
        claim = dict(claim)
        # the flipped run flies fewer controllers and flights: keep the ones it has
        if claim.get("scenarios"):
            claim["scenarios"] = [s for s in claim["scenarios"] if s in doc["scenarios"]]
        if claim.get("controllers") and claim.get("scenarios"):
            claim["controllers"] = [k for k in claim["controllers"] if k != "full"]
        doc["claims"].append(claim)
    path = tmp_path / "flipped.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.slow
def test_every_required_claim_fails_on_flipped_inputs(tmp_path):
    path = _flipped_pipeline(tmp_path)
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(path), "--out", str(out), "--check"])
    assert result.exit_code == 5, result.output
    summary = json.loads((out / "summary.json").read_text())
    claims = [c for c in summary["checks"] if c["kind"] == "claim"]
    required = [c for c in _paper()["claims"] if c.get("required")]
    assert len(claims) == len(required) >= 10
    held = [c["statement"] for c in claims if c["passed"]]
    # the one that holds anyway is marked so: the full-order controller has the order of P(s), whatever the
    # templates (a plant of another order is another paper)
    assert held == ["the full-order attitude controller has order 4"]
    assert all(c["by_construction"] for c in claims if c["passed"])
    by_id = {c["statement"]: c for c in claims}
    # the clamp: time at 0.3 rad is measured, not inferred
    clamp = next(v for k, v in by_id.items() if "spends at the clamp" in k)
    assert max(v for v in clamp["measured"].values()) > 0.1
    demand = next(v for k, v in by_id.items() if "before the clamp" in k)
    assert max(v for v in demand["measured"].values()) > 0.78
    # a PD in place of reduced: the same flight as pd, so no improvement at all
    pd_for_reduced = next(v for k, v in by_id.items() if "wind-generator gusts" in k)
    assert abs(pd_for_reduced["measured"]["reduced"]) < 1.0

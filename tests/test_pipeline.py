"""``indihinf run`` / ``indihinf report``: the pipeline on a reduced configuration (two structured starts, the
attitude design only, short flights), its caching, its checks, and the report in a real headless browser.

The claims here are computed from the run; their thresholds are set so that they hold (or, for the
check-mode test, cannot hold) whatever the numbers, since the paper's thresholds are tested on the full run
(tests/test_simulate.py, tests/test_synth_acceptance.py).
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from conftest import CONFIGS
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()
QUICK = {"controllers": {"structured": {"reduced": {"starts": 2}, "pd_tuned": {"starts": 2}}}}


def quick_pipeline(tmp_path: Path, claims=None, **extra) -> Path:
    doc = {
        "format_version": 1, "name": "quick", "description": "Reduced run for the tests.",
        "designs": {"simulation/attitude": {"config": str(CONFIGS / "attitude.yaml"), "override": QUICK}},
        "identification": {"scenario": {"config": str(CONFIGS / "scenarios" / "identification-flight.yaml"),
                                        "attitude": "simulation/attitude",
                                        "override": {"duration_s": 12.0, "metrics": {"windows": [[1.0, 11.0]]}}}},
        "scenarios": {
            "attitude-step": {"config": str(CONFIGS / "scenarios" / "attitude-step.yaml"),
                              "attitude": "simulation/attitude"},
            "attitude-input-disturbance": {
                "config": str(CONFIGS / "scenarios" / "attitude-input-disturbance.yaml"),
                "attitude": "simulation/attitude",
                "override": {"duration_s": 3.5, "disturbances": [
                    {"kind": "attitude_input", "start_s": 1.0, "end_s": 2.0, "value": [20.0, 0.0, 0.0]}]}}},
        "claims": claims if claims is not None else [
            {"statement": "reduced beats pd on an input disturbance", "quantity": "improvement_percent",
             "scenario": "attitude-input-disturbance", "controller": "reduced", "at_least": 0, "required": True},
            {"statement": "the structured controller has order 2", "quantity": "controller_order",
             "design": "simulation/attitude", "controller": "reduced", "equals": 2, "required": True},
            {"statement": "similar rise times", "quantity": "rise_time_ratio", "scenario": "attitude-step",
             "controllers": ["reduced", "full"], "at_least": 0.5, "at_most": 2.0}],
        **extra,
    }
    path = tmp_path / "quick.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pipeline")
    config = quick_pipeline(tmp)
    out = tmp / "run"
    result = runner.invoke(app, ["run", str(config), "--out", str(out), "--check"])
    assert result.exit_code == 0, result.output
    return config, out, result.output


def test_the_pipeline_writes_every_stage_report_manifest_and_summary(quick_run):
    config, out, output = quick_run
    for f in ("designs/simulation/attitude/synth.json", "identification/identified.yaml",
              "identification/flight/metrics.json", "scenarios/attitude-step/metrics.json",
              "scenarios/attitude-input-disturbance/figure.png", "report.html", "report.md", "summary.json",
              "manifest.json", "pipeline.json"):
        assert (out / f).is_file(), f
    manifest = json.loads((out / "manifest.json").read_text())
    names = [s["name"] for s in manifest["stages"]]
    assert names == ["design:simulation/attitude", "identification", "scenario:attitude-step",
                     "scenario:attitude-input-disturbance", "report"]
    assert manifest["packages"]["numpy"] and manifest["code_version"].startswith("0.1.0+")
    assert manifest["stages"][0]["seeds"] == {"reduced": 0, "pd_tuned": 0}
    assert all(not s["reused"] for s in manifest["stages"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pass"] and summary["required_failed"] == []
    claims = [c for c in summary["checks"] if c["kind"] == "claim"]
    # computed from the run: the improvement is the one in the scenario's metrics.json
    metrics = json.loads((out / "scenarios/attitude-input-disturbance/metrics.json").read_text())
    assert claims[0]["measured"]["reduced"] == metrics["improvement_percent"]["reduced"]
    assert claims[1]["measured"] == {"reduced": 2.0} and claims[1]["passed"]
    goals = {c["id"]: c for c in summary["checks"] if c["kind"] == "goal"}
    synth = json.loads((out / "designs/simulation/attitude/synth.json").read_text())
    assert goals["goal-simulation/attitude/reduced"]["measured"]["We_S"] == \
        synth["controllers"]["reduced"]["goals"]["We_S"]["value"]
    assert "Wd_S_di" not in goals["goal-simulation/attitude/pd_tuned"]["measured"]  # off in its design
    assert "claims: 3 of 3 hold" in output


def test_a_second_run_reuses_every_stage(quick_run):
    config, out, _ = quick_run
    result = runner.invoke(app, ["run", str(config), "--out", str(out)])
    assert result.exit_code == 0, result.output
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["reused"] == ["design:simulation/attitude", "identification", "scenario:attitude-step",
                                  "scenario:attitude-input-disturbance"]
    assert "reused 4" in result.output
    assert manifest["wall_time_s"] < 30  # seconds: nothing designed or flown


def test_a_changed_input_reruns_only_what_depends_on_it(quick_run, tmp_path):
    config, out, _ = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    doc = yaml.safe_load(config.read_text())
    doc["scenarios"]["attitude-step"]["override"] = {"duration_s": 4.5}
    edited = tmp_path / "edited.yaml"
    edited.write_text(yaml.safe_dump(doc))
    assert runner.invoke(app, ["run", str(edited), "--out", str(run)]).exit_code == 0
    manifest = json.loads((run / "manifest.json").read_text())
    reused = {s["name"]: s["reused"] for s in manifest["stages"]}
    assert reused == {"design:simulation/attitude": True, "identification": True, "scenario:attitude-step": False,
                      "scenario:attitude-input-disturbance": True, "report": False}


def test_force_recomputes(quick_run, tmp_path):
    config, out, _ = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    doc = yaml.safe_load(config.read_text())
    del doc["identification"], doc["scenarios"]["attitude-input-disturbance"]
    doc["claims"] = doc["claims"][1:]
    small = tmp_path / "small.yaml"
    small.write_text(yaml.safe_dump(doc))
    assert runner.invoke(app, ["run", str(small), "--out", str(run), "--force"]).exit_code == 0
    assert json.loads((run / "manifest.json").read_text())["reused"] == []


def test_check_mode_fails_on_a_required_claim(quick_run, tmp_path):
    """A required claim that cannot hold: the run completes, summary.json says which, exit code 5."""
    config, out, _ = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    doc = yaml.safe_load(config.read_text())
    doc["claims"].append({"statement": "an impossible order", "quantity": "controller_order",
                          "design": "simulation/attitude", "controller": "reduced", "equals": 7, "required": True})
    failing = tmp_path / "failing.yaml"
    failing.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(failing), "--out", str(run), "--check"])
    assert result.exit_code == 5, result.output
    assert "1 required check(s) failed: claim-4 (an impossible order)" in result.output
    summary = json.loads((run / "summary.json").read_text())
    assert summary["required_failed"] == ["claim-4"] and not summary["pass"]
    assert "does not hold (required)" in (run / "report.md").read_text()


def test_bad_pipeline_configs_name_the_key(tmp_path):
    path = quick_pipeline(tmp_path)
    doc = yaml.safe_load(path.read_text())
    doc["scenarios"]["attitude-step"]["attitude"] = "simulation/nowhere"
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "design 'simulation/nowhere' is not among designs" in result.output
    doc["scenarios"]["attitude-step"]["attitude"] = "simulation/attitude"
    doc["designs"]["simulation/attitude"]["overide"] = {}
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "unknown key" in result.output and "override" in result.output


def test_report_of_a_folder_that_is_no_run(tmp_path):
    result = runner.invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 2 and "no manifest.json" in result.output


def test_report_markdown_links_every_figure(quick_run):
    _, out, _ = quick_run
    text = (out / "report.md").read_text()
    figures = [line.split("](")[1].rstrip(")") for line in text.splitlines() if line.startswith("![")]
    assert len(figures) == 5 and all((out / f).is_file() for f in figures)
    assert "| the paper says |" in text


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--virtual-time-budget=10000"]


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("INDIHINF_REQUIRE_CHROMIUM"),
                    reason="Chromium is not installed (Debian: apt-get install chromium); .ci/run installs it")
def test_the_report_renders_with_its_images_in_headless_chromium(quick_run, tmp_path):
    assert CHROMIUM is not None, "INDIHINF_REQUIRE_CHROMIUM is set but chromium is not on PATH"
    _, out, _ = quick_run
    page = (out / "report.html").resolve().as_uri()
    profile = ["--user-data-dir=" + str(tmp_path / "profile")]
    dom = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, *profile, "--dump-dom", page], capture_output=True, text=True,
                         timeout=120)
    assert 'data-images-loaded="5/5"' in dom.stdout, dom.stderr[-2000:]
    shot = tmp_path / "report.png"
    subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, *profile, f"--screenshot={shot}", "--window-size=1280,2400", page],
                   capture_output=True, timeout=120)
    from matplotlib.image import imread

    image = imread(shot)
    assert image.shape[0] == 2400 and image.std() > 0.05  # a rendered page with figures, not a blank one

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
                     "scenario:attitude-input-disturbance"]
    from importlib.metadata import version

    assert manifest["packages"]["numpy"] == version("numpy") and manifest["code_version"].startswith("0.1.0+")
    assert manifest["stages"][0]["seeds"] == {"reduced": 0, "pd_tuned": 0, "reduced_robust": 0}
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
                      "scenario:attitude-input-disturbance": True}


def _keys(config: Path, out: Path) -> dict[str, str]:
    from indihinf.config import load_pipeline_config
    from indihinf.pipeline import stage_keys

    return stage_keys(load_pipeline_config(config), config, out)


def test_keys_follow_the_files_each_stage_reads(quick_run, tmp_path):
    """An edited vehicle changes the flights' keys (not the design's); an edited inner-loop attitude config
    changes the position design's key; an identified.yaml a scenario flies with is part of its key; a comment
    changes nothing."""
    config, out, _ = quick_run
    base = _keys(config, out)
    doc = yaml.safe_load(config.read_text())
    # the vehicle: a copy with another mass
    vehicle = yaml.safe_load((CONFIGS / "vehicles" / "bebop.yaml").read_text())
    vehicle["body"]["mass_kg"] = 0.4
    (tmp_path / "heavy.yaml").write_text(yaml.safe_dump(vehicle))
    for stage in doc["scenarios"].values():
        stage["override"] = {**stage.get("override", {}), "vehicle": str(tmp_path / "heavy.yaml")}
    edited = tmp_path / "vehicle.yaml"
    edited.write_text(yaml.safe_dump(doc))
    keys = _keys(edited, out)
    assert keys["design:simulation/attitude"] == base["design:simulation/attitude"]
    assert keys["scenario:attitude-step"] != base["scenario:attitude-step"]
    assert keys["identification"] == base["identification"]

    # the inner loop of a position design: its attitude config, read by content (a comment is no change)
    attitude = (CONFIGS / "attitude.yaml").read_text()
    (tmp_path / "attitude.yaml").write_text(attitude)
    position = (CONFIGS / "position.yaml").read_text()
    (tmp_path / "position.yaml").write_text(position)
    doc = yaml.safe_load(config.read_text())
    doc["designs"]["simulation/position"] = {"config": str(tmp_path / "position.yaml")}
    with_position = tmp_path / "with-position.yaml"
    with_position.write_text(yaml.safe_dump(doc))
    before = _keys(with_position, out)["design:simulation/position"]
    (tmp_path / "attitude.yaml").write_text(attitude + "# a comment\n")
    assert _keys(with_position, out)["design:simulation/position"] == before
    (tmp_path / "attitude.yaml").write_text(attitude.replace("K_angle: 10.7", "K_angle: 11.0"))
    assert _keys(with_position, out)["design:simulation/position"] != before

    # an identified.yaml that a scenario's INDI flies with
    ident = yaml.safe_load((out / "identification" / "identified.yaml").read_text())
    (tmp_path / "identified.yaml").write_text(yaml.safe_dump(ident))
    doc = yaml.safe_load(config.read_text())
    doc["scenarios"]["attitude-step"]["override"] = {"indi": {"model": {"identified": str(tmp_path /
                                                                                     "identified.yaml")}}}
    with_ident = tmp_path / "with-ident.yaml"
    with_ident.write_text(yaml.safe_dump(doc))
    before = _keys(with_ident, out)["scenario:attitude-step"]
    ident["tau_m_s"] = 0.03
    (tmp_path / "identified.yaml").write_text(yaml.safe_dump(ident))
    assert _keys(with_ident, out)["scenario:attitude-step"] != before


def test_a_deleted_output_is_recomputed_and_a_broken_run_is_not_reported(quick_run, tmp_path):
    config, out, _ = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    (run / "scenarios" / "attitude-step" / "metrics.json").unlink()
    assert runner.invoke(app, ["run", str(config), "--out", str(run)]).exit_code == 0
    reused = {s["name"]: s["reused"] for s in json.loads((run / "manifest.json").read_text())["stages"]}
    assert reused["scenario:attitude-step"] is False and reused["design:simulation/attitude"] is True
    # a run that fails midway leaves no manifest: the folder is not reported as a run
    doc = yaml.safe_load(config.read_text())
    doc["scenarios"]["attitude-step"]["override"] = {"controllers": ["pd", "nope"]}
    broken = tmp_path / "broken.yaml"
    broken.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(broken), "--out", str(run)])
    assert result.exit_code == 2 and "nope" in result.output
    result = runner.invoke(app, ["report", str(run)])
    assert result.exit_code == 2 and "no manifest.json" in result.output


def test_claims_and_goals_that_name_nothing_are_refused(quick_run, tmp_path):
    config, out, _ = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    doc = yaml.safe_load(config.read_text())
    doc["claims"].append({"statement": "a typo", "quantity": "max_pitch_cmd_rad", "scenario": "attitude-step",
                          "controller": "reducd", "at_most": 1.0})
    typo = tmp_path / "typo.yaml"
    typo.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(typo), "--out", str(run)])
    assert result.exit_code == 2
    assert "claim 'a typo': scenario attitude-step has no controller 'reducd'" in result.output
    doc["claims"].pop()
    doc["required_goals"] = ["simulation/attitude/reducd"]
    typo.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(typo), "--out", str(run), "--check"])
    assert result.exit_code == 2 and "has no controller 'reducd'" in result.output
    doc["required_goals"] = []
    doc["claims"].append({"statement": "order of a flight", "quantity": "controller_order",
                          "scenario": "attitude-step", "controller": "reduced", "equals": 2})
    typo.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(typo), "--out", str(run)])
    assert result.exit_code == 2 and "controller_order is read from a design: give design" in result.output


def test_the_worst_item_is_the_one_nearest_its_threshold():
    from indihinf.report.claims import _worst

    rise = {"pd": 0.108, "reduced": 0.088, "full": 0.12}
    assert _worst(rise, {"at_least": 0.15, "at_most": 0.25}) == "reduced"
    assert _worst({"reduced": 0.81, "full": 1.11}, {"at_least": 0.7, "at_most": 1.3}) == "reduced"
    assert _worst({"a": 0.3, "b": 0.63}, {"at_most": 0.78}) == "b"
    assert _worst({"a": 2.0, "b": 3.0}, {"equals": 2}) == "b"
    assert _worst({"a": 2.0, "b": None}, {"equals": 2}) == "b"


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


def test_a_position_flight_needs_its_position_design(tmp_path):
    path = quick_pipeline(tmp_path)
    doc = yaml.safe_load(path.read_text())
    doc["scenarios"]["position-disturbance"] = {"config": str(CONFIGS / "scenarios" / "position-disturbance.yaml"),
                                                "attitude": "simulation/attitude"}
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "flies the position loop; name its design in 'position:'" in result.output
    assert not (tmp_path / "out" / "designs").exists()  # refused before anything was computed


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


def test_designs_made_from_the_identification_run_after_it(tmp_path):
    """Sec. V: a design with `identified: true` (and a position design around it) is planned after the
    identification stage; a flight with `identified: true` flies INDI with that stage's identified.yaml."""
    from indihinf.config import load_pipeline_config
    from indihinf.pipeline import plan

    path = quick_pipeline(tmp_path)
    doc = yaml.safe_load(path.read_text())
    doc["designs"]["experimental/attitude"] = {"config": str(CONFIGS / "experimental" / "attitude.yaml"),
                                               "identified": True,
                                               "override": {"controllers": {"structured": {"reduced": {"starts": 2}}}}}
    doc["designs"]["experimental/position"] = {"config": str(CONFIGS / "experimental" / "position.yaml"),
                                               "inner_loop": "experimental/attitude"}
    doc["scenarios"]["attitude-step"]["identified"] = True
    path.write_text(yaml.safe_dump(doc))
    stages = plan(load_pipeline_config(path), path, tmp_path / "out")
    assert [s.name for s in stages[:4]] == ["design:simulation/attitude", "identification",
                                            "design:experimental/attitude", "design:experimental/position"]
    from indihinf.pipeline import _scenario_config

    cfg, _ = _scenario_config("attitude-step", load_pipeline_config(path).scenarios["attitude-step"], path,
                              (tmp_path / "out").resolve(), {"simulation/attitude": tmp_path})
    assert cfg.indi.model.identified == str((tmp_path / "out").resolve() / "identification" / "identified.yaml")
    del doc["identification"]
    path.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "identified: true needs an identification stage" in result.output


def test_a_robust_stage_is_cached_and_reported(quick_run, tmp_path):
    """A robust: entry adds one stage (the designs and flights are reused) whose robust.json the report shows:
    margins, worst cases, the stability margin with its certificate over frequency, and the figure."""
    config, out, _ = quick_run
    run = tmp_path / "run"
    shutil.copytree(out, run)
    doc = yaml.safe_load(config.read_text())
    doc["robust"] = {"simulation/attitude": {"controllers": ["reduced"], "random_starts": 2, "random_rays": 4,
                                             "points_per_decade": 3}}
    edited = tmp_path / "robust.yaml"
    edited.write_text(yaml.safe_dump(doc))
    assert runner.invoke(app, ["run", str(edited), "--out", str(run)]).exit_code == 0
    manifest = json.loads((run / "manifest.json").read_text())
    reused = {s["name"]: s["reused"] for s in manifest["stages"]}
    assert reused.pop("robust:simulation/attitude") is False and all(reused.values())
    robust = json.loads((run / "robust/simulation/attitude/robust.json").read_text())
    sm = robust["controllers"]["reduced"]["stability_margin"]
    # reduced loses stability inside the box (README: certified 0.510 .. found 0.514 on the full effort)
    assert 0 < sm["lower"] <= sm["upper"] < 1 and sm["certificate"]["covered"]
    text = (run / "report.md").read_text()
    assert "## Robustness simulation/attitude" in text and "(robust/simulation/attitude/s_di_worst_case.png)" in text
    assert runner.invoke(app, ["run", str(edited), "--out", str(run)]).exit_code == 0
    manifest = json.loads((run / "manifest.json").read_text())
    assert all(s["reused"] for s in manifest["stages"])
    bad = tmp_path / "bad.yaml"
    doc["robust"] = {"simulation/nothing": {}}
    bad.write_text(yaml.safe_dump(doc))
    result = runner.invoke(app, ["run", str(bad), "--out", str(tmp_path / "bad")])
    assert result.exit_code == 2 and "robust.simulation/nothing" in result.output

"""``indihinf simulate`` and the files around it: it never removes or overwrites a file it did not write, and it
checks every output path before it flies (nothing is written when one is bad).

Each test is a folder as a user has it (a scenario, their own files), run through the CLI, checked afterwards.
"""

import json

import pytest
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()


def _short(doc):
    doc.update(controllers=["pd"], duration_s=2.0)
    doc["metrics"]["windows"] = [[1.5, 2.0]]


def _other_controllers(doc):
    _short(doc)
    doc["controllers"] = ["reduced"]


def _simulate(path, out, *extra):
    return runner.invoke(app, ["simulate", str(path), "--out", str(out), *extra])


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _refused(result, *words):
    assert result.exit_code == 2, result.output
    line = result.output.strip()
    assert len(line.splitlines()) == 1 and line.startswith("error: ")
    for w in words:
        assert w in line, line


def test_out_holding_other_files_is_refused_and_nothing_is_touched(scenario, tmp_path):
    """A user's CSV files next to the scenario, ``--out`` that folder."""
    path = scenario("attitude-step", _short)
    (tmp_path / "my-flight.csv").write_text("t,p\n0,1\n")
    (tmp_path / "pd.csv").write_text("a user's file that happens to share a flight's name\n")
    before = _snapshot(tmp_path)
    _refused(_simulate(path, tmp_path), "holds files simulate did not write", "my-flight.csv", "--force")
    assert _snapshot(tmp_path) == before


@pytest.mark.slow
def test_force_writes_beside_other_files_and_removes_only_its_own(scenario, tmp_path):
    path = scenario("attitude-step", _short)
    (tmp_path / "my-flight.csv").write_text("t,p\n0,1\n")
    scenario_text = path.read_text()
    result = _simulate(path, tmp_path, "--force")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "pd.csv").stat().st_size > 10_000 and (tmp_path / "metrics.json").is_file()
    # another controller set: the earlier flight (ours) goes, the user's file and the scenario stay
    other = tmp_path / "other.yaml"
    other.write_text(scenario_text.replace("controllers:\n- pd\n", "controllers:\n- reduced\n"))
    result = _simulate(other, tmp_path, "--force")
    assert result.exit_code == 0, result.output
    assert not (tmp_path / "pd.csv").exists() and (tmp_path / "reduced.csv").is_file()
    assert (tmp_path / "my-flight.csv").read_text() == "t,p\n0,1\n"
    assert path.read_text() == scenario_text and other.is_file()


@pytest.mark.slow
def test_rerun_into_its_own_folder_and_a_folder_a_user_added_to(scenario, tmp_path):
    path, out = scenario("attitude-step", _short), tmp_path / "out"
    assert _simulate(path, out).exit_code == 0
    manifest = json.loads((out / "outputs.json").read_text())
    assert set(manifest["files"]) == {"pd.csv", "metrics.json", "figure.png"}
    # its own folder is rewritten without --force; the flight no longer flown is removed
    result = _simulate(scenario("attitude-step", _other_controllers), out)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json", "outputs.json", "reduced.csv"]
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())   # no temporary folder left behind
    # a file the user added, or one of ours the user edited, makes it theirs
    (out / "notes.txt").write_text("mine")
    _refused(_simulate(path, out), "notes.txt")
    (out / "notes.txt").unlink()
    with (out / "reduced.csv").open("a") as f:
        f.write("0,0\n")
    before = _snapshot(out)
    _refused(_simulate(path, out), "reduced.csv (changed since simulate wrote it)")
    assert _snapshot(out) == before


@pytest.mark.parametrize("force", [[], ["--force"]])
def test_log_never_overwrites_an_input_of_the_run(scenario, tmp_path, force):
    """``--log S.yaml`` (and the vehicle file); refused even with --force."""
    path = scenario("attitude-step", _short, quiet=True)
    for target in (path, tmp_path / "quiet-vehicle.yaml"):
        text = target.read_text()
        _refused(_simulate(path, tmp_path / "out", "--log", str(target), *force), "is an input of this run")
        assert target.read_text() == text
    assert not (tmp_path / "out").exists()


def test_log_refuses_an_existing_file_it_did_not_write(scenario, tmp_path):
    path = scenario("attitude-step", _short)
    real = tmp_path / "real-flight.csv"
    real.write_text("t,p,q,r,az,u1,u2,u3,u4\n0,0,0,0,-9.8,1,1,1,1\n")
    _refused(_simulate(path, tmp_path / "out", "--log", str(real)), "exists and was not written by simulate")
    assert real.read_text().startswith("t,p,q,r,az,u1,u2,u3,u4\n0,0,")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_log_it_wrote_is_replaced_and_force_replaces_a_foreign_one(scenario, tmp_path):
    path, out, log = scenario("attitude-step", _short), tmp_path / "out", tmp_path / "log.csv"
    assert _simulate(path, out, "--log", str(log)).exit_code == 0
    first = log.read_text()
    assert first.startswith("t,p,q,r,az,u1,u2,u3,u4\n") and len(first.splitlines()) == 1001
    # the same command again: its own log, recorded in out/outputs.json, is replaced
    result = _simulate(scenario("attitude-step", lambda d: (_short(d), d.update(seed=3))), out, "--log", str(log))
    assert result.exit_code == 0, result.output
    assert log.read_text() != first
    # a log inside --out is one of its files
    result = _simulate(path, out, "--log", str(out / "flight-log.csv"))
    assert result.exit_code == 0, result.output
    assert "flight-log.csv" in json.loads((out / "outputs.json").read_text())["files"]
    other = tmp_path / "other.csv"
    other.write_text("x\n")
    assert _simulate(path, out, "--log", str(other), "--force").exit_code == 0
    assert other.read_text().startswith("t,p,q,r")


@pytest.mark.parametrize("what", ["log under a file", "log is a folder", "out is a file", "log in out/sub",
                                  "log is an output"])
def test_bad_output_paths_are_refused_before_flying(scenario, tmp_path, what):
    """Each is found before the flight, so nothing at all is written (the old behaviour: every file of --out
    written, then a traceback on the log)."""
    path, out = scenario("attitude-step", _short), tmp_path / "out"
    (tmp_path / "a-file.txt").write_text("x")
    (tmp_path / "folder").mkdir()
    args, message = {
        "log under a file": ((out, "--log", tmp_path / "a-file.txt" / "log.csv"), "a-file.txt is a file"),
        "log is a folder": ((out, "--log", tmp_path / "folder"), "is a folder; give a file name"),
        "out is a file": ((tmp_path / "a-file.txt",), "is a file, not a folder"),
        "log in out/sub": ((out, "--log", out / "sub" / "log.csv"), "subfolder of --out"),
        "log is an output": ((out, "--log", out / "metrics.json"), "one of the files simulate writes"),
    }[what]
    before = sorted(p.name for p in tmp_path.iterdir())
    _refused(_simulate(path, *map(str, args)), message)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "a-file.txt").read_text() == "x"

"""Bad, absurd or hostile input: one line naming the file and field, exit 2 (3 for a design), no traceback, no
partial files, bounded time and memory; results replaced in one step; a run folder held by one run at a time.

Each test reproduces one way a careless or hostile user broke an earlier version.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, DATA
from indihinf.config import (MAX_EXPANDED_NODES, load_design_config, load_identify_config, load_scenario_config,
                             load_vehicle_config)
from indihinf.errors import InputError
from indihinf.identify.log import read_log
from indihinf.identify.synthetic import generate
from indihinf.lti.plant import load_plant_file
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()
AC4 = DATA / "compleib" / "AC4.npz"
INDIHINF = Path(sys.executable).parent / "indihinf"


def _one_line(result, code: int, *needles: str) -> str:
    assert result.exit_code == code, result.output
    message = result.output.strip()
    assert "\n" not in message and "Traceback" not in message, message
    for needle in needles:
        assert needle in message, message
    return message


def _refused(loader, path: Path, *needles: str) -> str:
    with pytest.raises(InputError) as info:
        loader(path)
    message = str(info.value)
    assert "\n" not in message and len(message) < 400, message
    for needle in needles:
        assert needle in message, message
    return message


def _edited(tmp_path: Path, base: Path, edit, name: str = "edited.yaml") -> Path:
    doc = yaml.safe_load(base.read_text())
    edit(doc)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


# --- denial of service: a YAML alias bomb ----------------------------------------------------------------------

def _alias_bomb(levels: int, width: int = 9, item: str = "  a{i}: ") -> str:
    """``levels`` nested lists of ``width`` aliases to the level below, each a key (or, ``item="  - "``, a list
    item)."""
    lines = [f"{item.format(i=0)}&a0 [{', '.join(['x'] * width)}]"]
    lines += [f"{item.format(i=i)}&a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines)


def test_an_alias_bomb_is_refused_in_bounded_time_and_memory(tmp_path):
    # 9 levels of 9 stand for 9^10 nodes (4 KB of text): an earlier version spent 93 s and 12.5 GB quoting it
    text = (CONFIGS / "attitude.yaml").read_text().replace(
        "description: Bebop roll loop, Table I templates, PD of Smeur et al. [13]", "description:\n" + _alias_bomb(9))
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    assert len(_alias_bomb(9)) < 5000  # the bomb itself is a few KB of text
    tracemalloc.start()
    t0 = time.perf_counter()
    _refused(load_design_config, path, "aliases expand to more than", str(MAX_EXPANDED_NODES), "line ")
    elapsed = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert elapsed < 2.0 and peak < 20e6, (elapsed, peak)


def test_an_error_quotes_a_bounded_part_of_a_large_value(tmp_path):
    # 9^4 = 6561 leaves, within the alias budget: the value is refused (a name is text), and the message quotes
    # only its first elements
    text = (CONFIGS / "attitude.yaml").read_text().replace("name: attitude", "name:\n" + _alias_bomb(3, item="  - "))
    path = tmp_path / "long.yaml"
    path.write_text(text)
    message = _refused(load_design_config, path, "name: Input should be a valid string", "...")
    assert len(message) < 250


def test_anchors_within_the_budget_still_work(tmp_path):
    doc = yaml.safe_load((CONFIGS / "attitude.yaml").read_text())
    structured = doc["controllers"]["structured"]
    structured["pd_tuned"]["goals"] = structured["reduced"]["goals"]  # one object: dumped as an anchor + alias
    path = tmp_path / "anchors.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert "*id001" in path.read_text()
    config = load_design_config(path)
    assert config.controllers.structured["pd_tuned"].goals == config.controllers.structured["reduced"].goals


# --- one line, not a traceback ---------------------------------------------------------------------------------

def test_a_config_that_is_not_utf8_names_the_byte_and_line(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes((CONFIGS / "attitude.yaml").read_bytes() + "# r\xe9glage\n".encode("latin-1"))
    out = tmp_path / "out"
    line = len((CONFIGS / "attitude.yaml").read_text().splitlines()) + 1
    _one_line(runner.invoke(app, ["synth", str(path), "--out", str(out)]), 2, "not UTF-8", "0xe9", f"line {line}")
    assert not out.exists()
    _refused(load_identify_config, path, "not UTF-8")


@pytest.mark.parametrize("content, needle", [
    ('{"format_version": 1, "controllers": {"pd": {"contin', "not valid JSON"),
    ("[1, 2, 3]", "not a synth.json"),
    ('{"format_version": 1, "controllers": {"pd": {"discrete": {}}}}', "no 'continuous' realization"),
])
def test_a_broken_inner_loop_synth_file_is_one_line(tmp_path, content, needle):
    synth = tmp_path / "inner.json"
    synth.write_text(content)
    config = _edited(tmp_path, CONFIGS / "position.yaml", lambda d: d["plant"]["inner_loop"].update(
        config=str(CONFIGS / "attitude.yaml"), synth=str(synth)))
    out = tmp_path / "out"
    _one_line(runner.invoke(app, ["synth", str(config), "--out", str(out)]), 2, str(synth), needle)
    assert not out.exists()


def test_a_scenario_whose_synth_file_is_a_list_is_one_line(tmp_path):
    scenario = _edited(tmp_path, CONFIGS / "scenarios" / "attitude-step.yaml",
                       lambda d: d["synth"].update(attitude=["../../results/attitude/synth.json"]))
    _refused(load_scenario_config, scenario, "synth.attitude", "valid string")
    listed = tmp_path / "list.json"
    listed.write_text("[]")
    scenario = _edited(tmp_path, CONFIGS / "scenarios" / "attitude-step.yaml",
                       lambda d: d.update(synth={"attitude": str(listed)},
                                          vehicle=str(CONFIGS / "vehicles" / "bebop.yaml")))
    out = tmp_path / "out"
    _one_line(runner.invoke(app, ["simulate", str(scenario), "--out", str(out)]), 2, "not a synth.json")
    assert not out.exists()


def _plant(tmp_path: Path, **changes) -> Path:
    with np.load(AC4) as data:
        mats = {k: data[k] for k in data.files}
    mats.update(changes)
    path = tmp_path / "plant.npz"
    np.savez(path, **mats)
    return path


@pytest.mark.parametrize("changes, needles", [
    ({"B1": np.array([["a", "b"], ["c", "d"]])}, ("matrix B1 holds text values",)),
    ({"A": np.eye(4) + 0.5j}, ("matrix A is complex", "imaginary part 0.5")),
    ({"C1": np.zeros((2, 2, 2))}, ("matrix C1 has 3 dimensions",)),
    ({"A": np.full((4, 4), np.nan)}, ("matrix A contains NaN or Inf",)),
])
def test_a_plant_file_with_a_matrix_that_is_not_real_numbers_is_refused(tmp_path, changes, needles):
    out = tmp_path / "out"
    _one_line(runner.invoke(app, ["synth", str(_plant(tmp_path, **changes)), "--out", str(out)]), 2, *needles)
    assert not out.exists()


def test_a_complex_matrix_with_zero_imaginary_part_is_read_as_real(tmp_path):
    with np.load(AC4) as data:
        a = data["A"]
    plant = load_plant_file(_plant(tmp_path, A=a.astype(complex)))
    np.testing.assert_array_equal(plant.A, a)


def test_a_compressed_plant_file_that_unpacks_too_large_is_refused_before_reading(tmp_path):
    path = tmp_path / "bomb.npz"
    np.savez_compressed(path, A=np.zeros((2900, 2900)))  # 67 MB unpacked, 0.1 MB on disk
    tracemalloc.start()
    _refused(load_plant_file, path, "unpacks to", "bytes")
    assert tracemalloc.get_traced_memory()[1] < 10e6
    tracemalloc.stop()


def test_a_plant_file_whose_header_claims_a_huge_matrix_is_refused_before_reading(tmp_path):
    import zipfile

    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000, 100000), }"
    header = header.ljust(117) + "\n"
    path = tmp_path / "forged.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("A.npy", b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode()
                         + bytes(64))
    tracemalloc.start()
    _refused(load_plant_file, path, "A.npy declares a 100000x100000 array (80000000000 bytes)")
    assert tracemalloc.get_traced_memory()[1] < 10e6
    tracemalloc.stop()


@pytest.mark.parametrize("args, needles", [
    (["--order", "999"], ("--order '999'", "0 to 20")),
    (["--order", "1" * 5000], ("--order '11111",)),
])
def test_plant_file_options_are_capped_like_the_configs(tmp_path, args, needles):
    message = _one_line(runner.invoke(app, ["synth", str(AC4), *args, "--out", str(tmp_path / "o")]), 2, *needles)
    assert len(message) < 200
    result = runner.invoke(app, ["synth", str(AC4), "--order", "0", "--starts", "5000", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "1000" in result.output


@pytest.mark.parametrize("command", ["synth", "simulate", "identify", "run"])
def test_an_out_that_is_a_file_or_the_root_is_refused_before_any_work(tmp_path, command):
    source = {"synth": AC4, "simulate": CONFIGS / "scenarios" / "attitude-step.yaml",
              "identify": tmp_path / "nolog.csv", "run": CONFIGS / "paper.yaml"}[command]
    existing = tmp_path / "results.txt"
    existing.write_text("a user's file\n")
    t0 = time.perf_counter()
    _one_line(runner.invoke(app, [command, str(source), "--out", str(existing)]), 2, "is a file, not a folder")
    _one_line(runner.invoke(app, [command, str(source), "--out", "/"]), 2, "filesystem root")
    _one_line(runner.invoke(app, [command, str(source), "--out", str(existing / "sub")]), 2, "is a file")
    assert time.perf_counter() - t0 < 5.0
    assert existing.read_text() == "a user's file\n"


def test_a_full_disk_while_writing_is_one_line_and_keeps_the_previous_result(tmp_path, monkeypatch):
    out = tmp_path / "out"
    quick = ["--order", "0", "--starts", "1", "--max-iterations", "20"]
    assert runner.invoke(app, ["synth", str(AC4), *quick, "--out", str(out)]).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = Path.write_text

    def full(self, *args, **kwargs):
        if self.name == "summary.md":
            raise OSError(28, "No space left on device", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    _one_line(runner.invoke(app, ["synth", str(AC4), *quick, "--out", str(out)]), 2, "No space left on device",
              str(out / "summary.md"))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no scratch folder left behind"


def test_a_folder_given_as_a_file_says_so(tmp_path):
    _refused(load_design_config, tmp_path, "is a folder, not a config file")
    _refused(load_plant_file, tmp_path, "is a folder, not a plant file")
    _refused(read_log, tmp_path, "is a folder, not a flight log")


# --- silent acceptance -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("old, new, needles", [
    ("name: attitude\n", "name: attitude\nname: other\n", ("line 7: duplicate key 'name' (first at line 6)",)),
    ("    K_angle: 10.7 ", "    K_angle: true ", ("controllers.pd.K_angle", "valid number", "boolean")),
    ("format_version: 1", 'format_version: "1"', ("format_version", "valid integer", "'1'")),
    ("  Md: 400.0 ", "  Md: 1e300 ", ("templates.Md", "less than or equal to 1000000")),
    ("  rate_hz: 500.0 ", "  rate_hz: 1e300 ", ("discretization.rate_hz", "less than or equal to 100000")),
])
def test_configs_refuse_what_yaml_or_pydantic_would_accept_silently(write_config, old, new, needles):
    _refused(load_design_config, write_config("c.yaml", old, new), *needles)


def test_yaml_1_2_floats_without_an_exponent_sign_are_numbers(write_config):
    config = load_design_config(write_config("c.yaml", "  Md: 400.0 ", "  Md: 4e2 "))
    assert config.templates.Md == 400.0


@pytest.mark.parametrize("edit, needles", [
    (lambda d: d.update(controllers=["pd", "pd"]), ("controllers: pd listed more than once",)),
    (lambda d: d.update(record_rate_hz=1e9), ("record_rate_hz (1e+09) cannot exceed", "indi.rate_hz (500)")),
    (lambda d: d.update(indi={"rate_hz": 1e300}), ("indi.rate_hz", "less than or equal to 100000")),
    (lambda d: d.update(duration_s=3600, indi={"rate_hz": 50000}), ("integration steps", "shorten the flight")),
])
def test_absurd_scenarios_are_refused(tmp_path, edit, needles):
    _refused(load_scenario_config, _edited(tmp_path, CONFIGS / "scenarios" / "attitude-step.yaml", edit), *needles)


def test_a_vehicle_motor_of_a_million_seconds_is_refused(tmp_path):
    vehicle = _edited(tmp_path, CONFIGS / "vehicles" / "bebop.yaml", lambda d: d["motors"].update(tau_m_s=1e6))
    _refused(load_vehicle_config, vehicle, "motors.tau_m_s", "not a motor time constant")


def _log(tmp_path: Path, edit=None, **options) -> Path:
    path = generate(duration_s=4.0, seed=0, **options).write_csv(tmp_path / "log.csv")
    if edit is not None:
        lines = path.read_text().splitlines()
        path.write_text("\n".join(edit(lines)) + "\n")
    return path


def test_identify_refuses_commands_scaled_beyond_any_actuator(tmp_path):
    out = tmp_path / "out"
    result = runner.invoke(app, ["identify", str(_log(tmp_path, command_scale=1e30)), "--out", str(out)])
    _one_line(result, 2, "column 'u1' has", "beyond any motor command", "scaled wrongly")
    assert not out.exists()


# --- misleading messages ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("old, new, needles", [
    ("omega_b_hz: 1.8,", "omega_b_hz: 1e12,", ("omega_b_hz", "above the Nyquist frequency 250 Hz")),
    ("  tau_m_s: 0.018539117538005190", "  tau_m_s: 1e-12", ("plant.tau_m_s", "not a motor time constant")),
    ("Ms: 2.0,", "Ms: 1e-300,", ("templates.We.Ms", "below 1", "peak sensitivity")),
])
def test_out_of_range_templates_name_the_control_engineering_cause(write_config, tmp_path, old, new, needles):
    out = tmp_path / "out"
    _one_line(runner.invoke(app, ["synth", str(write_config("c.yaml", old, new)), "--out", str(out)]), 2, *needles)
    assert not out.exists()


def test_a_time_reversed_log_says_it_is_reversed(tmp_path):
    path = _log(tmp_path, lambda lines: [lines[0]] + lines[:0:-1])
    _refused(read_log, path, "reverse time order", "sort its rows by t")


# --- integrity: an edited run is refused; one run per folder ---------------------------------------------------

def _tiny_pipeline(tmp_path: Path) -> Path:
    """The pipeline reduced to the PD attitude design and one 1.5 s flight (seconds, not minutes)."""
    off = {"enabled": False}
    doc = {"format_version": 1, "name": "tiny", "description": "one design, one flight",
           "designs": {"simulation/attitude": {
               "config": str(CONFIGS / "attitude.yaml"),
               "override": {"controllers": {"full": off, "structured": {"reduced": off, "pd_tuned": off}}}}},
           "scenarios": {"attitude-step": {
               "config": str(CONFIGS / "scenarios" / "attitude-step.yaml"), "attitude": "simulation/attitude",
               "override": {"controllers": ["pd"], "duration_s": 1.5, "metrics": {"windows": [[1.0, 1.5]]}}}},
           "claims": []}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.slow
def test_report_refuses_a_run_whose_metrics_were_edited(tmp_path):
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(_tiny_pipeline(tmp_path)), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert runner.invoke(app, ["report", str(out)]).exit_code == 0
    metrics = out / "scenarios" / "attitude-step" / "metrics.json"
    doc = json.loads(metrics.read_text())
    doc["controllers"]["pd"]["peak_deviation"] = 0.0
    metrics.write_text(json.dumps(doc))
    _one_line(runner.invoke(app, ["report", str(out)]), 2, str(metrics), "changed or removed since the run")


def test_a_second_run_into_a_held_folder_is_refused_at_once_naming_the_holder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        from indihinf.pipeline import lock_run_folder
        with lock_run_folder(Path({str(out)!r})):
            print("held", flush=True)
            time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        t0 = time.perf_counter()
        result = runner.invoke(app, ["run", str(_tiny_pipeline(tmp_path)), "--out", str(out)])
        _one_line(result, 2, f"pid {holder.pid}", "another 'indihinf run'")
        assert time.perf_counter() - t0 < 10.0
        assert not (out / "designs").exists()
    finally:
        holder.kill()
        holder.wait()
    # the lock ends with its process, a killed one included
    from indihinf.pipeline import lock_run_folder
    with lock_run_folder(out):
        pass


# --- atomic writes: a kill leaves the previous result or the new one -------------------------------------------

def _consistent_result(out: Path) -> str:
    """The source both files of ``out`` name (they must name the same one)."""
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.md", "synth.json"]
    source = json.loads((out / "synth.json").read_text())["source"]
    assert (out / "summary.md").read_text().splitlines()[0] == f"# indihinf synth: {source}"
    assert (out / "notes.txt").read_text() == "a user's notes\n"
    return source


def _write_forever(result, out: Path) -> None:
    """In a forked child: replace ``out`` with a new result again and again until killed."""
    import dataclasses

    from indihinf.synth.output import write_synth_outputs

    try:
        for i in range(10**9):
            write_synth_outputs(dataclasses.replace(result, source=f"write-{i}"), out)
    finally:
        os._exit(1)


@pytest.mark.slow
def test_a_kill_while_writing_leaves_the_previous_or_the_new_result(tmp_path):
    from indihinf.synth.design import synthesize_plant
    from indihinf.synth.output import write_synth_outputs

    result = synthesize_plant(load_plant_file(AC4), "first", order=0, starts=1, seed=0, max_iterations=30)
    out = tmp_path / "out"
    write_synth_outputs(result, out)
    (out / "notes.txt").write_text("a user's notes\n")  # a file synth did not write: it is never removed
    rng = np.random.default_rng(0)
    sources = set()
    for _ in range(20):
        pid = os.fork()  # the child has the modules loaded: it starts writing at once
        if pid == 0:
            _write_forever(result, out)
        time.sleep(rng.uniform(0.01, 0.2))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        sources.add(_consistent_result(out))
    assert len(sources) > 5, "the kills should land on different writes"
    # the next write clears the scratch folders the killed writers left
    write_synth_outputs(result, out)
    assert _consistent_result(out) == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_replacing_a_folder_keeps_foreign_files_and_drops_stale_own_ones(tmp_path):
    from indihinf.outdir import atomic_folder

    out = tmp_path / "out"
    out.mkdir()
    for name in ("synth.json", "sensitivities.png", "mine.csv"):
        (out / name).write_text("old")
    (out / "data").mkdir()
    (out / "data" / "flight.csv").write_text("user data")
    with atomic_folder(out, owned=("synth.json", "sensitivities.png")) as tmp:
        (tmp / "synth.json").write_text("new")
    assert {p.name: p.read_text() for p in out.iterdir() if p.is_file()} == {"synth.json": "new", "mine.csv": "old"}
    assert (out / "data" / "flight.csv").read_text() == "user data"
    with pytest.raises(RuntimeError), atomic_folder(out, owned=("synth.json",)) as tmp:
        (tmp / "synth.json").write_text("half")
        raise RuntimeError("the computation failed")
    assert (out / "synth.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_the_identification_stage_and_stage_folders_are_replaced_whole(tmp_path):
    from indihinf.pipeline import Stage, _execute

    out = tmp_path / "run"
    folder = out / "scenarios" / "x"
    calls = []

    def work(into: Path) -> None:
        calls.append(into)
        (into / "metrics.json").write_text(json.dumps({"n": len(calls)}))
        if len(calls) == 2:
            raise InputError("the second flight diverged")

    stage = Stage("scenario:x", folder, "pd", lambda: {"config": str(len(calls))}, work, {"seed": 0})
    _execute(stage, out, "code", force=True)
    first = {p.name: p.read_text() for p in folder.iterdir()}
    assert set(first) == {"metrics.json", "stage.json"} and calls[0] != folder
    with pytest.raises(InputError, match="stage scenario:x: the second flight diverged"):
        _execute(stage, out, "code", force=True)
    assert {p.name: p.read_text() for p in folder.iterdir()} == first
    assert sorted(p.name for p in folder.parent.iterdir()) == ["x"]


def test_a_full_disk_in_a_stage_names_the_stage_and_keeps_the_previous_one(tmp_path):
    from indihinf.pipeline import Stage, _execute

    out = tmp_path / "run"
    folder = out / "designs" / "a" / "b"
    folder.mkdir(parents=True)
    (folder / "synth.json").write_text("previous")

    def work(into: Path) -> None:
        raise OSError(28, "No space left on device", str(into / "synth.json"))

    stage = Stage("design:a/b", folder, "pd", lambda: {}, work, {})
    with pytest.raises(InputError, match=r"stage design:a/b .*synth.json \(No space left on device\)"):
        _execute(stage, out, "code", force=True)
    assert (folder / "synth.json").read_text() == "previous"


def test_a_multi_line_solver_message_is_printed_on_one_line(tmp_path, monkeypatch):
    import indihinf.synth.design
    from indihinf.errors import DesignError

    def failing(*args, **kwargs):
        raise DesignError("the solver failed:\n  SLICOT SB10AD: info = 2\n  the X-Riccati equation has no solution")

    monkeypatch.setattr(indihinf.synth.design, "synthesize_plant", failing)
    out = tmp_path / "out"
    _one_line(runner.invoke(app, ["synth", str(AC4), "--out", str(out)]), 3,
              "the solver failed: SLICOT SB10AD: info = 2 the X-Riccati")
    assert not out.exists()

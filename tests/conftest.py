import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def attitude_path() -> Path:
    return CONFIGS / "attitude.yaml"


@pytest.fixture
def write_config(tmp_path):
    """Write a variant of a shipped config with one edit applied to its text."""

    def _write(name: str, old: str | None = None, new: str = "", base: str = "attitude.yaml") -> Path:
        text = (CONFIGS / base).read_text()
        if old is not None:
            assert old in text, f"test set-up: {old!r} not in {base}"
            text = text.replace(old, new, 1)
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write


def _synth(tmp_path_factory, config: str, name: str) -> Path:
    """The designs of a shipped config, made and written through the library (the CLI has tests of its own).
    Made once per test run: under pytest-xdist the workers share the run's base folder, the first to ask takes a
    lock and designs, the others wait and read its folder (each design is a minute or more of CPU)."""
    import fcntl

    from indihinf.config import load_design_config
    from indihinf.synth.design import synthesize_config
    from indihinf.synth.output import write_synth_outputs

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if "PYTEST_XDIST_WORKER" in os.environ else base   # a worker's folder is in the run's
    out = shared / f"session-design-{name}"
    with open(shared / f"session-design-{name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "synth.json").exists():   # written in one rename: present means complete
            path = CONFIGS / config
            write_synth_outputs(synthesize_config(load_design_config(path), path), out)
    return out


@pytest.fixture(scope="session")
def attitude_synth_dir(tmp_path_factory) -> Path:
    """``indihinf synth configs/attitude.yaml`` once per test session (synth.json, summary, figure)."""
    return _synth(tmp_path_factory, "attitude.yaml", "attitude")


@pytest.fixture(scope="session")
def position_synth_dir(tmp_path_factory) -> Path:
    return _synth(tmp_path_factory, "position.yaml", "position")


@pytest.fixture(scope="session")
def experimental_synth_dirs(tmp_path_factory) -> tuple[Path, Path]:
    return (_synth(tmp_path_factory, "experimental/attitude.yaml", "exp_attitude"),
            _synth(tmp_path_factory, "experimental/position.yaml", "exp_position"))


SCENARIOS = CONFIGS / "scenarios"
SYNTH_FIXTURES = {"attitude": "attitude_synth_dir", "position": "position_synth_dir",
                  "experimental/attitude": "experimental_synth_dirs",
                  "experimental/position": "experimental_synth_dirs"}


@pytest.fixture(scope="session")
def synth_dirs(request):
    """results/<key> of the shipped scenarios -> the session's synth folder, designed only when first asked."""

    class _Lazy(dict):
        def __missing__(self, key):
            value = request.getfixturevalue(SYNTH_FIXTURES[key])
            if key.startswith("experimental/"):
                value = value[0 if key.endswith("attitude") else 1]
            self[key] = value
            return value

    return _Lazy()


def resolved_scenario(name: str, synth_dirs) -> dict:
    """A shipped scenario's document with its synth and vehicle files made absolute (for a copy elsewhere)."""
    import yaml

    doc = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    for loop, ref in doc["synth"].items():
        key = ref.removeprefix("../../results/").removesuffix("/synth.json")
        doc["synth"][loop] = str(synth_dirs[key] / "synth.json")
    doc["vehicle"] = str((SCENARIOS / doc["vehicle"]).resolve())
    return doc


@pytest.fixture
def scenario(tmp_path, synth_dirs):
    """A shipped scenario written to tmp_path with its files resolved, after ``edit(doc)``; quiet=True also
    writes a copy of its vehicle without sensor noise."""
    import yaml

    def _make(name: str, edit=None, quiet: bool = False) -> Path:
        doc = resolved_scenario(name, synth_dirs)
        if quiet:
            v = yaml.safe_load(Path(doc["vehicle"]).read_text())
            v["sensors"] = {"position_rate_hz": 500.0}
            vehicle = tmp_path / "quiet-vehicle.yaml"
            vehicle.write_text(yaml.safe_dump(v))
            doc["vehicle"] = str(vehicle)
        if edit is not None:
            edit(doc)
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(doc))
        return path

    return _make


# a test that needs a whole design or a pipeline run is slow by definition (``make test-fast`` leaves it out)
EXPENSIVE_FIXTURES = {"attitude_synth_dir", "position_synth_dir", "experimental_synth_dirs", "quick_run", "flown",
                      "synth_dirs"}


# module fixtures that fly or run a pipeline: under ``pytest -n 2 --dist loadgroup`` the tests that use one go to
# the same worker, so that it is made once, not once per worker
SHARED_MODULE_FIXTURES = {"quick_run", "flown", "flight_log", "small_sweep"}


# On a fresh install the simulator's kernel is not in numba's cache yet, and the first flight compiles it (about
# two minutes of CPU here). The whole compilation runs under a lock (``indihinf.sim.scenario.fly``): one process
# compiles and every other process that wants to fly waits. So that the test workers do not wait, a process
# started with the session compiles it while they run the tests of these modules, which never fly, first.
NON_FLYING_MODULES = ("test_architecture", "test_bench_summary", "test_cli", "test_config", "test_discretize",
                      "test_lmi", "test_lmi_reference", "test_loops", "test_margins", "test_norms", "test_readers",
                      "test_reduced_robust", "test_structured", "test_structured_robust", "test_synth_acceptance",
                      "test_uncertainty")
COLD_KERNEL = "INDIHINF_TESTS_COLD_KERNEL"   # set by the controlling process, read by every pytest-xdist worker
_compiler_key = pytest.StashKey()
_COMPILE_KERNEL = """
import sys
sys.path.insert(0, sys.argv[1])
import sim_kernel_reference
from indihinf.sim.scenario import fly
fly(sim_kernel_reference.load()[sim_kernel_reference.CASES[0]]["batch"])
"""


def pytest_configure(config):
    if hasattr(config, "workerinput"):   # a pytest-xdist worker: the controlling process decided
        return
    import subprocess
    import sys

    from indihinf.sim.scenario import kernel_needs_compiling

    if kernel_needs_compiling():
        os.environ[COLD_KERNEL] = "1"
        config.stash[_compiler_key] = subprocess.Popen(
            [sys.executable, "-c", _COMPILE_KERNEL, str(Path(__file__).parent)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def pytest_unconfigure(config):
    compiler = config.stash.get(_compiler_key, None)
    if compiler is not None and compiler.poll() is None:   # a short session: no need to finish (numba writes its
        compiler.terminate()                               # cache only once a compilation is complete)
        compiler.wait()



def pytest_collection_modifyitems(items):
    for item in items:
        used = set(getattr(item, "fixturenames", ()))
        if EXPENSIVE_FIXTURES & used:
            item.add_marker(pytest.mark.slow)
        for name in sorted(SHARED_MODULE_FIXTURES & used)[:1]:
            item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}.{name}"))
    if os.environ.get(COLD_KERNEL):   # the same order on every worker: the decision was taken once, before them
        items.sort(key=lambda item: item.module.__name__ not in NON_FLYING_MODULES)

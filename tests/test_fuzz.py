"""Fuzzing the three readers of user files: the config loader, the flight-log reader and the plant-file reader.

Whatever the bytes, a reader returns its result or raises ``InputError`` with one line of bounded length: no
other exception (no traceback), and the memory it allocates stays below ``MEMORY_BOUND_BYTES`` (the peak that
tracemalloc measures during each call). Examples are derandomised (the same on every run) and bounded in number
and time, so the whole file takes seconds.
"""

import io
import tracemalloc
import zipfile
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, DATA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from indihinf.config import load_design_config, load_scenario_config, load_yaml
from indihinf.errors import InputError
from indihinf.identify.log import read_log
from indihinf.lti.plant import load_plant_file
from scipy.io import loadmat  # noqa: F401 - imported here, not in the first timed example

MEMORY_BOUND_BYTES = 50_000_000
MAX_MESSAGE_CHARS = 600
FUZZ = settings(max_examples=40, deadline=timedelta(seconds=2), derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
FEWER = settings(FUZZ, max_examples=20)  # a full config per example: 30 ms of pure-Python YAML each


def _read(reader, path: Path) -> None:
    """``reader(path)`` returns, or raises a one-line InputError; it never allocates MEMORY_BOUND_BYTES."""
    tracemalloc.start()
    try:
        reader(path)
    except InputError as exc:
        message = str(exc)
        assert "\n" not in message and 0 < len(message) < MAX_MESSAGE_CHARS + len(str(path)), message
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < MEMORY_BOUND_BYTES, f"{path.name}: peak {peak / 1e6:.1f} MB"


# --- the config loader -----------------------------------------------------------------------------------------

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=20))
trees = st.recursive(scalars, lambda kids: st.one_of(st.lists(kids, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), kids, max_size=4)),
                     max_leaves=30)


@FUZZ
@given(data=st.binary(max_size=2000))
def test_random_bytes_as_a_config(tmp_path, data):
    path = tmp_path / "c.yaml"
    path.write_bytes(data)
    _read(load_design_config, path)


@FEWER
@given(tree=trees)
def test_random_yaml_trees_as_a_config(tmp_path, tree):
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(tree))
    _read(load_design_config, path)
    _read(load_scenario_config, path)


def _paths(doc, prefix=()):
    """Every key path of a nested mapping (lists by index)."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        yield prefix + (key,)
        yield from _paths(value, prefix + (key,))


ATTITUDE = yaml.safe_load((CONFIGS / "attitude.yaml").read_text())
ATTITUDE_PATHS = list(_paths(ATTITUDE))


@FEWER
@given(where=st.sampled_from(ATTITUDE_PATHS), value=trees, delete=st.booleans())
def test_one_key_of_the_shipped_config_replaced_by_anything(tmp_path, where, value, delete):
    doc = yaml.safe_load((CONFIGS / "attitude.yaml").read_text())
    parent = doc
    for key in where[:-1]:
        parent = parent[key]
    if delete and isinstance(parent, dict):
        del parent[where[-1]]
    else:
        parent[where[-1]] = value
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    _read(load_design_config, path)


@FUZZ
@given(text=st.lists(st.sampled_from(list("ab: -[]{}&*!|>'\"#\n,?%@`0.e\t") + ["<<", "&a", "*a", "\n  "]),
                     max_size=150).map("".join))
def test_yaml_punctuation_soup(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    _read(load_yaml, path)


# --- the flight-log reader -------------------------------------------------------------------------------------

def _small_log() -> list[str]:
    t = np.arange(200) * 0.002
    rng = np.random.default_rng(0)
    rows = np.column_stack([t, rng.normal(0, 0.1, (200, 3)), -9.81 + rng.normal(0, 0.1, 200),
                            4800 + rng.normal(0, 50, (200, 4))])
    return ["t,p,q,r,az,u1,u2,u3,u4"] + [",".join(f"{x:.6g}" for x in row) for row in rows]


LOG = _small_log()
FIELD = st.one_of(st.text(max_size=8), st.floats().map(repr), st.sampled_from(["", "nan", "inf", "-0", "1e999",
                                                                                "0x10", " 1", "1,2", '"3"']))


@st.composite
def log_mutations(draw):
    lines = list(LOG)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["field", "delete", "duplicate", "swap", "header", "truncate", "column"]))
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "field":
            fields = lines[i].split(",")
            fields[draw(st.integers(0, len(fields) - 1))] = draw(FIELD)
            lines[i] = ",".join(fields)
        elif kind == "delete" and len(lines) > 1:
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "header":
            lines[0] = draw(st.sampled_from(["t,p,q,r,az,u1,u2,u3", "t,t,p,q,r,az,u1,u2,u3,u4",
                                             "t,p,q,r,az,u1,u2,u3,u4,rpm1", "T,P,Q,R,AZ,U1,U2,U3,U4", ""]))
        elif kind == "truncate":
            text = "\n".join(lines)
            lines = text[:draw(st.integers(0, len(text)))].split("\n")
        else:
            lines = [line + "," + draw(FIELD) for line in lines]
    return "\n".join(lines)


@pytest.fixture(scope="module")
def compiled_csv_reader(tmp_path_factory):
    """The CSV reader's compiled parser, compiled (or loaded from numba's cache) before the first example: in a
    fresh clone the compile alone exceeds the examples' 2 s deadline."""
    path = tmp_path_factory.mktemp("warm") / "log.csv"
    path.write_text("\n".join(LOG))
    read_log(path)


@FUZZ
@given(text=log_mutations(), t_from=st.one_of(st.none(), st.floats(-1, 1)), drop_nan=st.booleans(),
       resample=st.booleans())
def test_mutated_flight_logs(compiled_csv_reader, tmp_path, text, t_from, drop_nan, resample):
    path = tmp_path / "log.csv"
    path.write_text(text)
    _read(lambda p: read_log(p, t_from, None, drop_nan=drop_nan, resample=resample), path)


@FUZZ
@given(data=st.binary(max_size=3000))
def test_random_bytes_as_a_flight_log(compiled_csv_reader, tmp_path, data):
    path = tmp_path / "log.csv"
    path.write_bytes(data)
    _read(read_log, path)


# --- the plant-file reader -------------------------------------------------------------------------------------

AC4 = dict(np.load(DATA / "compleib" / "AC4.npz"))
ARRAYS = st.one_of(
    st.builds(lambda shape, kind: np.zeros(shape, dtype=kind),
              st.lists(st.integers(0, 5), min_size=0, max_size=3).map(tuple),
              st.sampled_from(["f8", "f4", "i4", "u1", "c16", "?", "U3", "S2", "m8", "M8[s]"])),
    st.lists(st.floats(), min_size=1, max_size=9).map(np.array),
)


@FUZZ
@given(changes=st.dictionaries(st.sampled_from(["A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22", "x"]),
                               st.one_of(ARRAYS, st.none()), max_size=3))
def test_plant_files_with_random_matrices(tmp_path, changes):
    mats = {k: v for k, v in {**AC4, **changes}.items() if v is not None}
    path = tmp_path / "p.npz"
    np.savez(path, **mats)
    _read(load_plant_file, path)


@FUZZ
@given(data=st.binary(max_size=3000), prefix=st.sampled_from([b"", b"PK\x03\x04", b"\x93NUMPY"]))
def test_random_bytes_as_a_plant_file(tmp_path, data, prefix):
    for suffix in (".npz", ".mat"):
        path = tmp_path / f"p{suffix}"
        path.write_bytes(prefix + data)
        _read(load_plant_file, path)


@FUZZ
@given(header=st.binary(max_size=200), body=st.binary(max_size=200))
def test_a_zip_holding_a_forged_npy_member(tmp_path, header, body):
    # a member whose header claims any shape or dtype (a huge one included) over a short body
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21"):
            archive.writestr(f"{name}.npy", b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + body)
    path = tmp_path / "p.npz"
    path.write_bytes(buffer.getvalue())
    _read(load_plant_file, path)

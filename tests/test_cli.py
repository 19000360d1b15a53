"""The command line: help texts, exit codes, one-line errors and no partial output."""

import numpy as np
from conftest import DATA
from indihinf_cli.main import app
from typer.testing import CliRunner

runner = CliRunner()


def test_help_explains_every_option():
    top = runner.invoke(app, ["--help"])
    assert top.exit_code == 0 and "synth" in top.output
    sub = runner.invoke(app, ["synth", "--help"])
    assert sub.exit_code == 0
    for option in ("--out", "--order", "source", "Exit codes"):
        assert option in sub.output


def _assert_clean_failure(result, code, *needles, out=None):
    assert result.exit_code == code, result.output
    message = result.output.strip()
    assert message.count("\n") == 0, f"expected one line, got {message!r}"
    assert "Traceback" not in message
    for needle in needles:
        assert needle in message
    if out is not None:
        assert not out.exists(), "nothing may be written on failure"


def test_bad_config_exit_2_no_output(write_config, tmp_path):
    cfg = write_config("bad.yaml", "  tau_m_s: 0.018539117538005190", "  tau_m_s: -1")
    out = tmp_path / "out"
    _assert_clean_failure(runner.invoke(app, ["synth", str(cfg), "--out", str(out)]), 2, "plant.tau_m_s", out=out)


def test_mistyped_key_is_named(write_config, tmp_path):
    cfg = write_config("typo.yaml", "  filter:", "  filtre:")
    out = tmp_path / "out"
    _assert_clean_failure(runner.invoke(app, ["synth", str(cfg), "--out", str(out)]), 2, "plant.filtre",
                          "did you mean 'filter'", out=out)


def test_plant_file_with_inconsistent_shapes_names_the_matrix(tmp_path):
    with np.load(DATA / "compleib" / "AC4.npz") as d:
        mats = {k: d[k] for k in d.files}
    mats["D12"] = np.zeros((mats["C1"].shape[0] + 1, mats["B2"].shape[1]))
    path = tmp_path / "bad.npz"
    np.savez(path, **mats)
    out = tmp_path / "out"
    _assert_clean_failure(runner.invoke(app, ["synth", str(path), "--out", str(out)]), 2, "D12", out=out)


def test_plant_file_missing_matrix(tmp_path):
    path = tmp_path / "bad.npz"
    np.savez(path, A=np.eye(2))
    _assert_clean_failure(runner.invoke(app, ["synth", str(path), "--out", str(tmp_path / "o")]), 2, "B1")


def test_corrupt_plant_file(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip archive")
    _assert_clean_failure(runner.invoke(app, ["synth", str(path), "--out", str(tmp_path / "o")]), 2,
                          "cannot read plant file")


def test_unstabilizable_plant_exit_3_names_the_mode(tmp_path):
    # an unstable mode at s = +1 that u cannot reach: no controller exists
    A = np.diag([1.0, -2.0])
    mats = dict(A=A, B1=np.ones((2, 1)), B2=np.array([[0.0], [1.0]]), C1=np.array([[1.0, 1.0], [0, 0]]),
                C2=np.array([[1.0, 1.0]]), D11=np.zeros((2, 1)), D12=np.array([[0.0], [1.0]]),
                D21=np.array([[1.0]]))
    path = tmp_path / "unstab.npz"
    np.savez(path, **mats)
    out = tmp_path / "out"
    result = runner.invoke(app, ["synth", str(path), "--out", str(out)])
    _assert_clean_failure(result, 3, out=out)
    assert "controllable" in result.output or "stabilis" in result.output


def test_version():
    from indihinf import __version__

    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output.strip() == f"indihinf {__version__}"

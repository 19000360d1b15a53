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
    from indihinf_cli.main import app
    from typer.testing import CliRunner

    out = tmp_path_factory.mktemp(name)
    result = CliRunner().invoke(app, ["synth", str(CONFIGS / config), "--out", str(out)])
    assert result.exit_code == 0, result.output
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

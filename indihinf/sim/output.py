"""Files a simulation writes: time series per controller, metrics.json, figures, and the onboard-style log."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from indihinf.errors import InputError
from indihinf.sim import kernel as K
from indihinf.config.simulation import ScenarioConfig
from indihinf.sim.scenario import AXIS_UNIT, ScenarioResult

# the columns `indihinf identify` reads (the identification issue's log format)
LOG_COLUMNS = (("t", "t"), ("p", "gyro_p"), ("q", "gyro_q"), ("r", "gyro_r"), ("az", "acc_z"),
               ("u1", "u1"), ("u2", "u2"), ("u3", "u3"), ("u4", "u4"))


def _write_csv(path: Path, header: list[str], data: np.ndarray) -> None:
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.9g")


def write_timeseries(result: ScenarioResult, name: str, path: Path) -> None:
    """All recorded channels of one flight; the header names each column with its unit, ``x [m]``."""
    header = [f"{c} [{u}]" for c, u in K.CHANNELS]
    header[-1] = f"deviation [{AXIS_UNIT[result.config.metrics.axis]}]"
    _write_csv(path, header, result.flights[name].record)


def write_log(result: ScenarioResult, name: str, path: Path) -> None:
    """Onboard-style log of one flight: t (s), gyro p q r (rad/s), accelerometer az (m/s^2, body z, NED: about
    -9.81 in hover), motor commands u1..u4 (command units); the format ``indihinf identify`` reads."""
    flight = result.flights[name]
    data = np.column_stack([flight.channel(ch) for _, ch in LOG_COLUMNS])
    _write_csv(path, [c for c, _ in LOG_COLUMNS], data)


def check_log_request(cfg: ScenarioConfig, log_controller: str | None) -> None:
    """Refuse a --log that could not be written, before anything is flown."""
    if log_controller is not None and log_controller not in cfg.pairs():
        raise InputError(f"--log-controller '{log_controller}' is not flown by {cfg.name} (controllers: "
                         f"{list(cfg.pairs())})")
    if cfg.record_rate_hz != cfg.indi.rate_hz:
        raise InputError(f"--log needs every control step: record_rate_hz ({cfg.record_rate_hz:g}) must equal "
                         f"indi.rate_hz ({cfg.indi.rate_hz:g})")


def write_simulation_outputs(result: ScenarioResult, out: Path, log: Path | None = None,
                             log_controller: str | None = None) -> None:
    """Write everything into ``out`` (built in a temporary folder first, so a failure leaves no partial files)."""
    from indihinf.sim.figures import plot_scenario

    if log is not None:
        check_log_request(result.config, log_controller)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as tmp:
        tmp = Path(tmp)
        for name in result.flights:
            write_timeseries(result, name, tmp / f"{name}.csv")
        (tmp / "metrics.json").write_text(json.dumps(result.metrics(), indent=2) + "\n")
        plot_scenario(result, tmp / "figure.png")
        if log is not None:
            write_log(result, log_controller or next(iter(result.flights)), tmp / "log.csv")
        out.mkdir(exist_ok=True)
        for stale in out.glob("*.csv"):  # flights of an earlier run with other controllers
            stale.unlink()
        for f in tmp.iterdir():
            if f.name == "log.csv":
                continue
            shutil.move(str(f), out / f.name)
        if log is not None:
            Path(log).parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(tmp / "log.csv"), log)

"""PX4 ULog (.ulg), decoded with ``pyulog``; topics of different rates put onto one grid.

* body rates and specific force: ``sensor_combined`` (``gyro_rad``, ``accelerometer_m_s2``) or else
  ``vehicle_angular_velocity`` (``xyz``) with ``vehicle_acceleration`` (``xyz``); PX4's body frame is FRD;
* motor commands: ``actuator_motors`` (``control[i]``, normalized 0..1; unused outputs are NaN) or else
  ``actuator_outputs`` (``output[i]``, PWM or DShot units; the outputs that move are the motors);
* rotor speeds: ``esc_status`` (``esc[i].esc_rpm``, rpm), where logged.

The grid: uniform at the mean period of the gyro topic, from its first to its last sample. The IMU signals and
the rotor speeds are interpolated linearly onto it; the motor commands are held (each value from its time stamp
until the next, as the ESCs apply them). A topic logged slower than ``min_rate_hz`` is refused: its samples are
too far apart to show a time constant of tens of milliseconds.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from indihinf.errors import InputError
from indihinf.identify.channels import Channels

TOPICS = ["sensor_combined", "vehicle_angular_velocity", "vehicle_acceleration", "actuator_motors",
          "actuator_outputs", "esc_status"]


def _vector(d, prefix: str, n: int, path: Path, topic: str) -> np.ndarray:
    names = [f"{prefix}[{i}]" for i in range(n)]
    missing = [k for k in names if k not in d.data]
    if missing:
        raise InputError(f"{path}: ULog topic {topic} has no field {missing[0]} (format ulog)")
    return np.column_stack([d.data[k] for k in names]).astype(float)


def _rate(d) -> float:
    t = d.data["timestamp"].astype(float) * 1e-6
    return 1.0 / float(np.median(np.diff(t))) if t.size > 1 else 0.0


def _check_rate(d, path: Path, min_rate_hz: float) -> None:
    rate = _rate(d)
    if rate < min_rate_hz:
        raise InputError(f"{path}: ULog topic {d.name} is logged at {rate:.3g} Hz, below min_topic_rate_hz "
                         f"{min_rate_hz:g} Hz: its samples are {1e3 / max(rate, 1e-9):.3g} ms apart, too far to see "
                         f"a motor time constant of 15-50 ms; log it faster (e.g. PX4's SDLOG_PROFILE high rate) "
                         f"(format ulog)")


def _held(t_src: np.ndarray, x: np.ndarray, grid: np.ndarray, period: float) -> np.ndarray:
    """Zero-order hold: each grid point takes the last sample at or before it (NaN before the first); a sample
    stamped within 1e-3 periods after a grid point counts as at it (the grid's rounding)."""
    i = np.searchsorted(t_src, grid + 1e-3 * period, side="right") - 1
    out = x[np.clip(i, 0, len(x) - 1)].copy()
    out[i < 0] = np.nan
    return out


def _interp(t_src: np.ndarray, x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    out = np.column_stack([np.interp(grid, t_src, x[:, j], left=np.nan, right=np.nan) for j in range(x.shape[1])])
    return out


def read_ulog(path: Path, *, min_rate_hz: float = 0.0) -> Channels:
    """Decode a PX4 ULog (see the module docstring)."""
    from pyulog import ULog

    try:
        ulog = ULog(str(path), message_name_filter_list=TOPICS)
    except Exception as exc:  # pyulog raises its own and struct errors on a broken file
        raise InputError(f"{path}: cannot decode the ULog ({type(exc).__name__}: {exc}; format ulog)") from None
    topics = {d.name: d for d in ulog.data_list if d.multi_id == 0}
    present = ", ".join(sorted(topics)) or "none of them"
    names, notes = {}, []
    if "sensor_combined" in topics:
        imu = topics["sensor_combined"]
        _check_rate(imu, path, min_rate_hz)
        t_imu = imu.data["timestamp"] * 1e-6
        gyro = _vector(imu, "gyro_rad", 3, path, imu.name)
        # sensor_combined stamps the accelerometer relative to the gyro
        rel = imu.data.get("accelerometer_timestamp_relative")
        acc = _vector(imu, "accelerometer_m_s2", 3, path, imu.name)
        t_acc = t_imu + (rel * 1e-6 if rel is not None else 0.0)
        names.update({k: f"sensor_combined.gyro_rad[{i}]" for i, k in enumerate("pqr")})
        names.update({k: f"sensor_combined.accelerometer_m_s2[{i}]" for i, k in enumerate(("ax", "ay", "az"))})
    elif "vehicle_angular_velocity" in topics and "vehicle_acceleration" in topics:
        gy, ac = topics["vehicle_angular_velocity"], topics["vehicle_acceleration"]
        for d in (gy, ac):
            _check_rate(d, path, min_rate_hz)
        t_imu, gyro = gy.data["timestamp"] * 1e-6, _vector(gy, "xyz", 3, path, gy.name)
        t_acc, acc = ac.data["timestamp"] * 1e-6, _vector(ac, "xyz", 3, path, ac.name)
        names.update({k: f"vehicle_angular_velocity.xyz[{i}]" for i, k in enumerate("pqr")})
        names.update({k: f"vehicle_acceleration.xyz[{i}]" for i, k in enumerate(("ax", "ay", "az"))})
    else:
        raise InputError(f"{path}: ULog topic sensor_combined (or vehicle_angular_velocity with "
                         f"vehicle_acceleration) missing: no body rates (topics read: {present}; format ulog)")
    if "actuator_motors" in topics:
        act = topics["actuator_motors"]
        u = _vector(act, "control", sum(1 for k in act.data if k.startswith("control[")), path, act.name)
        motors = [j for j in range(u.shape[1]) if np.isfinite(u[:, j]).any()]
        unit, field = "actuator_motors control, normalized thrust 0..1", "control"
    elif "actuator_outputs" in topics:
        act = topics["actuator_outputs"]
        u = _vector(act, "output", sum(1 for k in act.data if k.startswith("output[")), path, act.name)
        motors = [j for j in range(u.shape[1]) if np.ptp(u[:, j]) > 0]
        unit, field = "actuator_outputs output (PWM or DShot units)", "output"
    else:
        raise InputError(f"{path}: ULog topic actuator_motors (or actuator_outputs) missing: no motor commands "
                         f"(topics read: {present}; format ulog)")
    if len(motors) < 4:
        raise InputError(f"{path}: ULog topic {act.name} has {len(motors)} motor outputs that are used, need at "
                         f"least 4 (format ulog)")
    _check_rate(act, path, min_rate_hz)
    t_act = act.data["timestamp"] * 1e-6
    u = u[:, motors]
    names.update({f"u{k + 1}": f"{act.name}.{field}[{j}]" for k, j in enumerate(motors)})

    period = float(np.mean(np.diff(t_imu)))
    grid = t_imu[0] + period * np.arange(int(np.floor((t_imu[-1] - t_imu[0]) / period + 1e-9)) + 1)
    rates = _interp(t_imu, gyro, grid)
    force = _interp(t_acc, acc, grid)
    commands = _held(t_act, u, grid, period)
    rotor, rotor_unit = None, None
    if "esc_status" in topics:
        esc = topics["esc_status"]
        keys = [f"esc[{j}].esc_rpm" for j in motors]
        if all(k in esc.data for k in keys):
            _check_rate(esc, path, min_rate_hz)
            rpm = np.column_stack([esc.data[k] for k in keys]).astype(float)
            rotor = _interp(esc.data["timestamp"] * 1e-6, rpm, grid) * (2 * np.pi / 60)
            rotor_unit = "rad/s (from esc_status esc_rpm)"
            names.update({f"rpm{k + 1}": f"esc_status.esc[{j}].esc_rpm" for k, j in enumerate(motors)})
        else:
            notes.append("esc_status has no rpm for every motor; rotor speeds not used")
    # the grid starts where every topic has begun: before that the held commands are unknown
    start = max(t_act[0], t_acc[0])
    inside = grid >= start
    names["t"] = "timestamp"
    notes.append(f"topics put onto the gyro's grid at {1 / period:.4g} Hz: IMU and rotor speeds interpolated "
                 f"linearly, commands held")
    return Channels(
        t=grid[inside], rates=rates[inside], az=force[inside, 2], acc_xy=force[inside, :2],
        commands=commands[inside], rotor_speeds=None if rotor is None else rotor[inside],
        rows=np.flatnonzero(inside) + 1, names=names, fmt="ulog", source=path.name,
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(), frame="frd", command_unit=unit,
        rotor_speed_unit=rotor_unit, row_label="grid point", field_label="ULog field", notes=tuple(notes),
        uniform=True)

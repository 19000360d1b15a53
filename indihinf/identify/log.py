"""A flight log for ``indihinf identify``: the checks every format shares (units, sampling, gaps, body frame,
IMU mounting, time windows), turning a reader's raw channels into a uniformly sampled ``FlightLog``.

The readers (``indihinf.identify.readers``: CSV, Betaflight/INDIflight blackbox, PX4 ULog) only decode their
format into ``Channels``: time in s, body rates in rad/s, specific force in m/s^2 (in the log's own body frame),
motor commands and optionally rotor speeds, with the name each signal has in the file. Every check here names
that field (the CSV column, the blackbox field, the ULog topic field), its row or time, and the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from indihinf.errors import InputError
from indihinf.identify.channels import Channels

# Plausibility bounds that expose a wrong unit, not a bad flight: 35 rad/s is 2000 deg/s, the largest range
# of common MEMS gyros, so larger rates are almost surely deg/s; a hovering NED body-z specific force is -g.
MAX_RATE_RAD_S = 35.0
HOVER_AZ_RANGE_M_S2 = (-20.0, -3.0)
# Sampling jitter tolerated before a log counts as irregular (relative to the median period); with --resample a
# step longer than GAP_FACTOR periods is a gap (the log is split there, never interpolated across).
JITTER_TOLERANCE = 0.05
GAP_FACTOR = 1.5
# Sample periods of flight logs (10 Hz to 100 kHz): outside, the time column is not in seconds.
MIN_PERIOD_S, MAX_PERIOD_S = 1e-5, 0.1
# A hovering multirotor's specific force points along its thrust axis (body -z in FRD) up to the hover tilt
# (a few degrees in wind). An accelerometer whose hover direction is farther off is mounted rotated: its az is
# then only a part of the thrust, and its rates are mixed between the axes.
MAX_THRUST_AXIS_ANGLE_DEG = 15.0
# hover samples, where the specific force shows the thrust axis: slow rotation and a specific force near g (a
# throw, free fall or a flip says nothing about the mounting)
HOVER_MAX_RATE_RAD_S = 1.0
HOVER_FORCE_RANGE_M_S2 = (7.0, 12.5)
FRAMES = ("auto", "frd", "flu")
# Motor commands (PWM us, DShot, Paparazzi's 0..9600, normalized) and rotor speeds (rad/s, rpm) stay far below
# this: a larger column is scaled wrongly, and the fit's numbers would lose their digits.
MAX_ACTUATOR_VALUE = 1e9


@dataclass(frozen=True)
class FlightLog:
    """A uniformly sampled log in the FRD body frame, cut into contiguous segments (a dropped row or a gap
    splits the log there). ``commands`` and ``rotor_speeds`` have one column per motor."""

    t: np.ndarray              # (N,) s
    rates: np.ndarray          # (N, 3) rad/s, p q r (FRD)
    az: np.ndarray             # (N,) m/s^2 (FRD: about -g in hover)
    commands: np.ndarray       # (N, M) command units
    rotor_speeds: np.ndarray | None  # (N, M) or None
    segments: tuple[tuple[int, int], ...]  # [start, stop) row ranges of contiguous samples
    sample_time_s: float
    source: str
    sha256: str
    rows_read: int
    rows_dropped: int
    resampled: bool
    fmt: str = "csv"
    frame: str = "FRD"
    command_unit: str = "the log's motor command unit"
    rotor_speed_unit: str | None = None
    motor_names: tuple[str, ...] = ("u1", "u2", "u3", "u4")
    rotor_names: tuple[str, ...] = ("rpm1", "rpm2", "rpm3", "rpm4")
    field_names: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def sample_rate_hz(self) -> float:
        return 1.0 / self.sample_time_s

    @property
    def duration_s(self) -> float:
        return sum(stop - start for start, stop in self.segments) * self.sample_time_s

    @property
    def window_s(self) -> tuple[float, float]:
        return float(self.t[0]), float(self.t[-1])

    @property
    def n_motors(self) -> int:
        return self.commands.shape[1]

    def field(self, name: str) -> str:
        """The file's name of a signal (``p``, ``az``, ``u1``..), for messages."""
        return self.field_names.get(name, name)


def _label(ch: Channels, name: str) -> str:
    return f"{ch.field_label} '{ch.names.get(name, name)}'"


def _check_actuators(ch: Channels, t: np.ndarray, actuators: dict[str, np.ndarray]) -> None:
    for name, column in actuators.items():
        i = int(np.argmax(np.abs(column))) if column.size else 0
        if column.size and abs(column[i]) > MAX_ACTUATOR_VALUE:
            raise InputError(f"{ch.source}: {_label(ch, name)} has {column[i]:.4g} at t = {t[i]:.6g} s, beyond any "
                             f"motor command or rotor speed (at most {MAX_ACTUATOR_VALUE:g}); is it scaled wrongly?")


def _check_units(ch: Channels, rates: np.ndarray, az: np.ndarray) -> None:
    for k, name in enumerate("pqr"):
        peak = float(np.max(np.abs(rates[:, k])))
        if peak > MAX_RATE_RAD_S:
            raise InputError(f"{ch.source}: {_label(ch, name)} reaches {peak:.4g}, beyond any body rate in rad/s "
                             f"({MAX_RATE_RAD_S:g} rad/s = 2000 deg/s); is it in deg/s? Multiply by pi/180")
    median = float(np.median(az))
    lo, hi = HOVER_AZ_RANGE_M_S2
    if lo <= median <= hi:
        return
    if -hi <= median <= -lo:
        hint = ("positive up: negate it (NED body z points down, so az is about -9.81 in hover), or pass "
                "--frame flu if the whole log is FLU")
    elif 0.3 < abs(median) < 2.0:
        hint = "in g? multiply by -9.81 (or 9.81) for m/s^2, NED"
    else:
        hint = "expected m/s^2, NED (about -9.81 in hover)"
    raise InputError(f"{ch.source}: {_label(ch, 'az')} has median {median:.4g}; {hint}")


def _segments_without(bad: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) ranges of the rows that are not ``bad``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[1], bad.astype(np.int8), [1]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _check_increasing(ch: Channels, t: np.ndarray, rows: np.ndarray) -> None:
    """Time stamps that increase, checked before any window is cut (a reversed log has no window)."""
    dt = np.diff(t)
    backwards = np.flatnonzero(dt <= 0)
    if not backwards.size:
        return
    tname, rl = _label(ch, "t"), ch.row_label
    if t.size > 2 and np.all(dt < 0):
        raise InputError(f"{ch.source}: {tname} decreases from {t[0]:.6g} s to {t[-1]:.6g} s: the log is in reverse "
                         f"time order (newest first); sort its rows by t")
    i = backwards[0]
    raise InputError(f"{ch.source}: {tname} must increase; {rl} {rows[i + 1]} has t = {t[i + 1]:.6g} s after "
                     f"t = {t[i]:.6g} s ({rl} {rows[i]})")


def _check_sampling(ch: Channels, t: np.ndarray, rows: np.ndarray, resample: bool):
    """The uniform time grid of the log: the log's own, or (``resample``) a grid at the mean period of its regular
    steps, with the grid points inside a gap (a step over GAP_FACTOR periods) marked as missing."""
    path, tname = ch.source, _label(ch, "t")
    if t.size < 3:
        raise InputError(f"{path}: {t.size} samples, far too short to identify anything")
    dt = np.diff(t)
    period = float(np.median(dt))
    if not MIN_PERIOD_S <= period <= MAX_PERIOD_S:
        hint = "is t in ms or us? it must be in s" if period > MAX_PERIOD_S else "is t in s?"
        raise InputError(f"{path}: {tname} steps by {period:.6g} (median), not a flight log's sample period in s "
                         f"({MIN_PERIOD_S:g} to {MAX_PERIOD_S:g} s); {hint}")
    irregular = np.flatnonzero(np.abs(dt - period) > JITTER_TOLERANCE * period)
    if irregular.size == 0:
        return t, period, None
    if not resample:
        shown = ", ".join(f"{t[i]:.6g} s -> {t[i + 1]:.6g} s" for i in irregular[:3])
        raise InputError(f"{path}: irregular sampling: {irregular.size} steps differ from the median period "
                         f"{period:.6g} s by more than {JITTER_TOLERANCE:.0%} (first: {shown}); pass --resample "
                         f"to interpolate onto a uniform grid")
    gaps = dt > GAP_FACTOR * period
    # the mean of the regular steps is the rate of a jittered clock (a median can land on either side of it)
    period = float(np.mean(dt[~gaps]))
    grid = t[0] + period * np.arange(int(math.floor((t[-1] - t[0]) / period + 1e-9)) + 1)
    in_gap = np.zeros(grid.size, dtype=bool)
    for i in np.flatnonzero(gaps):
        in_gap |= (grid > t[i]) & (grid < t[i + 1])
    return grid, period, in_gap


def rotation_matrix(roll_pitch_yaw_deg: tuple[float, float, float]) -> np.ndarray:
    """Body-from-IMU rotation of Z-Y-X Euler angles (yaw, then pitch, then roll), degrees."""
    r, p, y = np.radians(roll_pitch_yaw_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _to_frd(ch: Channels, table: np.ndarray, good: np.ndarray, frame: str,
            imu_rotation: tuple[float, float, float] | None) -> tuple[np.ndarray, str, list[str]]:
    """Rotate the IMU columns of ``table`` (t, p, q, r, ax, ay, az, ...) into FRD; returns the frame's
    description and notes. FLU (INDIflight's older logs) differs from FRD by negating y and z."""
    notes = []
    has_xy = ch.acc_xy is not None
    with np.errstate(invalid="ignore"):
        norm = np.linalg.norm(table[:, 4:7], axis=1) if has_xy else np.abs(table[:, 6])
        hover = good & (np.max(np.abs(table[:, 1:4]), axis=1) < HOVER_MAX_RATE_RAD_S) & \
            (norm > HOVER_FORCE_RANGE_M_S2[0]) & (norm < HOVER_FORCE_RANGE_M_S2[1])
    if hover.sum() < 50:  # no hover in the log: judge on every sample
        hover = good
    chosen = frame if frame != "auto" else ch.frame
    if chosen == "auto":  # the hover specific force points up the thrust axis: -z in FRD, +z in FLU
        chosen = "flu" if np.median(table[hover, 6]) > 0 else "frd"
        notes.append(f"body frame {chosen.upper()} detected from the hover specific force (median "
                     f"{np.median(table[hover, 6]):.3g} m/s^2 along the log's z)")
    if chosen == "flu":
        table[:, [2, 3, 5, 6]] *= -1
    described = "FRD" if chosen == "frd" else "FRD (converted from the log's FLU: y and z negated)"
    if imu_rotation is not None:
        if not has_xy:
            raise InputError(f"{ch.source}: --imu-rotation needs the whole specific force; the log has only "
                             f"{_label(ch, 'az')} (add ax and ay)")
        R = rotation_matrix(imu_rotation)
        table[:, 1:4] = table[:, 1:4] @ R.T
        table[:, 4:7] = table[:, 4:7] @ R.T
        described += f", IMU rotated by roll/pitch/yaw {', '.join(f'{a:g}' for a in imu_rotation)} deg"
    if has_xy:
        f = np.median(table[hover, 4:7], axis=0)
        angle = math.degrees(math.acos(min(1.0, max(-1.0, -f[2] / (np.linalg.norm(f) + 1e-300)))))
        if angle > 180 - MAX_THRUST_AXIS_ANGLE_DEG:
            raise InputError(f"{ch.source}: {_label(ch, 'az')} is positive up in hover ({f[2]:.3g} m/s^2, "
                             f"{angle:.1f} deg from FRD's thrust axis): the log is FLU, not {chosen.upper()}; "
                             f"pass --frame flu (or --frame auto)")
        if angle > MAX_THRUST_AXIS_ANGLE_DEG:
            shown = ", ".join(f"{v:.3g}" for v in f)
            raise InputError(f"{ch.source}: the accelerometer's hover specific force ({shown} m/s^2, "
                             f"FRD) is {angle:.1f} deg from the thrust axis (body z; at most "
                             f"{MAX_THRUST_AXIS_ANGLE_DEG:g} deg allowed): the IMU is mounted rotated; pass "
                             f"--imu-rotation ROLL,PITCH,YAW (deg, body from IMU) or fix the log")
        notes.append(f"hover specific force {angle:.1f} deg from the thrust axis")
    return table, described, notes


def build_log(ch: Channels, t_from: float | None = None, t_to: float | None = None, *, drop_nan: bool = False,
              resample: bool = False, frame: str = "auto",
              imu_rotation: tuple[float, float, float] | None = None, rows_read: int | None = None) -> FlightLog:
    """Check and window decoded channels into a FlightLog (FRD, uniform time grid, segments).

    Parameters
    ----------
    ch : the reader's channels.
    t_from, t_to : time window, s (None: the log's ends).
    drop_nan : drop non-finite rows and split the log there (else they are an error).
    resample : interpolate a jittered log onto a uniform grid at its mean period (gaps are split, not bridged).
    frame : ``auto`` (the reader's frame, or detected from the hover specific force), ``frd`` or ``flu``.
    imu_rotation : body-from-IMU roll, pitch, yaw in degrees, applied after the frame conversion.

    Returns
    -------
    FlightLog
    """
    if frame not in FRAMES:
        raise InputError(f"--frame {frame!r}: give one of {', '.join(FRAMES)}")
    M = ch.commands.shape[1]
    has_rpm = ch.rotor_speeds is not None
    acc_xy = ch.acc_xy if ch.acc_xy is not None else np.zeros((ch.t.size, 2))
    table = np.column_stack([ch.t, ch.rates, acc_xy, ch.az, ch.commands] + ([ch.rotor_speeds] if has_rpm else []))
    used = (["t", "p", "q", "r", "ax", "ay", "az"] + [f"u{j + 1}" for j in range(M)]
            + ([f"rpm{j + 1}" for j in range(M)] if has_rpm else []))
    rows = ch.rows
    rows_read = table.shape[0] if rows_read is None else rows_read
    t = table[:, 0]
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise InputError(f"{ch.source}: {_label(ch, 't')} is not finite at {ch.row_label} {rows[i]}; time stamps "
                         f"cannot be dropped")

    _check_increasing(ch, t, rows)
    if t_from is not None and t_to is not None and t_to <= t_from:
        raise InputError(f"--from {t_from:g} s must be before --to {t_to:g} s")
    lo = t[0] if t_from is None else t_from
    hi = t[-1] if t_to is None else t_to
    inside = (t >= lo) & (t <= hi)
    if not inside.any():
        raise InputError(f"{ch.source}: no samples between {lo:g} s and {hi:g} s (the log covers {t[0]:.6g} s to "
                         f"{t[-1]:.6g} s)")
    # the body frame and the IMU's mounting are the whole log's (a window may hold no hover at all)
    table, frame_text, notes = _to_frd(ch, table, np.isfinite(table).all(axis=1), frame, imu_rotation)
    whole_az = table[np.isfinite(table).all(axis=1), 6]
    table, rows = table[inside], rows[inside]

    finite = np.isfinite(table)
    bad = ~finite.all(axis=1)
    if bad.any() and not drop_nan:
        i = int(np.flatnonzero(bad)[0])
        cols = [ch.names.get(used[j], used[j]) for j in np.flatnonzero(~finite[i])]
        raise InputError(f"{ch.source}: NaN or inf in {bad.sum()} {ch.row_label}(s), first at {ch.row_label} "
                         f"{rows[i]} (t = {table[i, 0]:.6g} s, {ch.field_label} {', '.join(cols)}); pass --drop-nan "
                         f"to drop those {ch.row_label}s and split the log there")
    if bad.all():
        empty = [ch.names.get(used[j], used[j]) for j in range(len(used)) if not finite[:, j].any()]
        raise InputError(f"{ch.source}: no finite {ch.row_label}s left to fit" + (
            f" ({ch.field_label} {', '.join(empty)} is NaN or inf in every {ch.row_label})" if empty else ""))

    t = table[:, 0]
    if ch.uniform:
        grid, period, in_gap = t, float(np.mean(np.diff(t))), None
    else:
        grid, period, in_gap = _check_sampling(ch, t, rows, resample)
    resampled = in_gap is not None
    if resampled:
        keep = ~bad
        table = np.column_stack([grid] + [np.interp(grid, t[keep], table[keep, j]) for j in range(1, len(used))])
        # neither a dropped row nor a gap is bridged by interpolation: the grid points there stay missing
        bad = (np.interp(grid, t, bad.astype(float)) > 0) | in_gap
    good = ~bad
    _check_units(ch, table[good, 1:4], whole_az if whole_az.size else table[good, 6])
    _check_actuators(ch, table[good, 0], {name: table[good, j] for j, name in enumerate(used) if j >= 7})
    segments = tuple(_segments_without(bad))
    return FlightLog(
        t=table[:, 0], rates=table[:, 1:4], az=table[:, 6], commands=table[:, 7:7 + M],
        rotor_speeds=table[:, 7 + M:7 + 2 * M] if has_rpm else None, segments=segments, sample_time_s=period,
        source=ch.source, sha256=ch.sha256, rows_read=rows_read, rows_dropped=int(bad.sum()), resampled=resampled,
        fmt=ch.fmt, frame=frame_text, command_unit=ch.command_unit, rotor_speed_unit=ch.rotor_speed_unit,
        motor_names=tuple(ch.names.get(f"u{j + 1}", f"u{j + 1}") for j in range(M)),
        rotor_names=tuple(ch.names.get(f"rpm{j + 1}", f"rpm{j + 1}") for j in range(M)),
        field_names=dict(ch.names), notes=ch.notes + tuple(notes))


def read_log(path: Path, t_from: float | None = None, t_to: float | None = None, *, drop_nan: bool = False,
             resample: bool = False, fmt: str | None = None, frame: str = "auto",
             imu_rotation: tuple[float, float, float] | None = None, min_rate_hz: float = 0.0) -> FlightLog:
    """Read, check and window a flight log of any supported format (chosen from the file, or ``fmt``).

    Parameters
    ----------
    path : the log file (.csv, blackbox .BFL/.BBL, PX4 .ulg).
    t_from, t_to, drop_nan, resample, frame, imu_rotation : see ``build_log``.
    fmt : ``csv``, ``blackbox`` or ``ulog`` (None: from the suffix and the first bytes).
    min_rate_hz : topics of multi-rate formats (ULog) logged slower than this are refused.

    Returns
    -------
    FlightLog
    """
    from indihinf.identify.readers import read_channels

    ch = read_channels(Path(path), fmt, min_rate_hz=min_rate_hz)
    return build_log(ch, t_from, t_to, drop_nan=drop_nan, resample=resample, frame=frame,
                     imu_rotation=imu_rotation)

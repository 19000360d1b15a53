"""Reading a flight log for ``indihinf identify``: columns, units, sampling, gaps and time windows.

The log is a CSV file with a header: ``t`` (s), ``p q r`` (rad/s, body rates), ``az`` (m/s^2, body-z specific
force, NED: about -9.81 in hover), ``u1..u4`` (motor commands in any consistent unit; the identified G12 is
per that unit), optionally ``rpm1..rpm4`` (measured rotor speeds, any unit). Extra columns are ignored.

Every check names the column, the row (1-based, the header is row 1) or the time stamp, and the fix.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from indihinf.errors import InputError

REQUIRED = ("t", "p", "q", "r", "az", "u1", "u2", "u3", "u4")
ROTOR_SPEEDS = ("rpm1", "rpm2", "rpm3", "rpm4")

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
# Motor commands (PWM us, DShot, Paparazzi's 0..9600, normalised) and rotor speeds (rad/s, rpm) stay far below
# this: a larger column is scaled wrongly, and the fit's numbers would lose their digits.
MAX_ACTUATOR_VALUE = 1e9


@dataclass(frozen=True)
class FlightLog:
    """A uniformly sampled log, cut into contiguous segments (a dropped NaN row splits the log there)."""

    t: np.ndarray              # (N,) s
    rates: np.ndarray          # (N, 3) rad/s, p q r
    az: np.ndarray             # (N,) m/s^2
    commands: np.ndarray       # (N, 4) command units
    rotor_speeds: np.ndarray | None  # (N, 4) or None
    segments: tuple[tuple[int, int], ...]  # [start, stop) row ranges of contiguous samples
    sample_time_s: float
    source: str
    sha256: str
    rows_read: int
    rows_dropped: int
    resampled: bool

    @property
    def sample_rate_hz(self) -> float:
        return 1.0 / self.sample_time_s

    @property
    def duration_s(self) -> float:
        return sum(stop - start for start, stop in self.segments) * self.sample_time_s

    @property
    def window_s(self) -> tuple[float, float]:
        return float(self.t[0]), float(self.t[-1])


def _read_table(path: Path) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, str]:
    """The used columns (required, and rpm1..rpm4 if all four are there), their data, and the file line of each
    data row (1-based, for messages)."""
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a flight log")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    lines = raw.decode("utf-8-sig", errors="replace").splitlines()  # utf-8-sig: a spreadsheet's BOM
    if not lines or not lines[0].strip():
        raise InputError(f"{path}: empty file (expected a header line with {', '.join(REQUIRED)})")
    header = [h.strip().strip('"').strip("'").strip() for h in lines[0].split(",")]
    duplicated = sorted({h for h in header if header.count(h) > 1 and h in REQUIRED + ROTOR_SPEEDS})
    if duplicated:
        raise InputError(f"{path}: column(s) {', '.join(duplicated)} appear more than once in the header")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)} (the header has {', '.join(header)}; "
                         f"required: {', '.join(REQUIRED)})")
    rpm = [c for c in ROTOR_SPEEDS if c in header]
    if rpm and len(rpm) < 4:
        raise InputError(f"{path}: {', '.join(rpm)} present but {', '.join(c for c in ROTOR_SPEEDS if c not in rpm)} "
                         f"missing; give all four rotor speeds or none")
    used = REQUIRED + (ROTOR_SPEEDS if rpm else ())
    columns = [header.index(c) for c in used]
    numbered = [(i + 1, line) for i, line in enumerate(lines) if i > 0 and line.strip()]
    if not numbered:
        raise InputError(f"{path}: no data rows after the header")
    body = [line for _, line in numbered]
    try:  # the fast path; the slow one below only finds the field to name
        data = np.loadtxt(body, delimiter=",", ndmin=2, usecols=columns)
    except ValueError as exc:
        _name_bad_field(path, header, numbered, columns)
        raise InputError(f"{path}: cannot read the numbers ({exc})") from None
    return used, data, np.array([n for n, _ in numbered]), hashlib.sha256(raw).hexdigest()


def _name_bad_field(path: Path, header: list[str], numbered: list[tuple[int, str]], columns: list[int]) -> None:
    for lineno, line in numbered:
        fields = line.split(",")
        if len(fields) <= max(columns):
            raise InputError(f"{path}: row {lineno} has {len(fields)} fields, the header has {len(header)}")
        for j in columns:
            try:
                float(fields[j])
            except ValueError:
                raise InputError(f"{path}: row {lineno}, column '{header[j]}': {fields[j].strip()!r} is not a "
                                 f"number") from None


def _check_units(path: Path, t: np.ndarray, rates: np.ndarray, az: np.ndarray,
                 actuators: dict[str, np.ndarray]) -> None:
    for name, column in actuators.items():
        i = int(np.argmax(np.abs(column))) if column.size else 0
        if column.size and abs(column[i]) > MAX_ACTUATOR_VALUE:
            raise InputError(f"{path}: column '{name}' has {column[i]:.4g} at t = {t[i]:.6g} s, beyond any motor "
                             f"command or rotor speed (at most {MAX_ACTUATOR_VALUE:g}); is the column scaled "
                             f"wrongly?")
    for k, name in enumerate("pqr"):
        peak = float(np.max(np.abs(rates[:, k])))
        if peak > MAX_RATE_RAD_S:
            raise InputError(f"{path}: column '{name}' reaches {peak:.4g}, beyond any body rate in rad/s "
                             f"({MAX_RATE_RAD_S:g} rad/s = 2000 deg/s); is it in deg/s? Multiply by pi/180")
    median = float(np.median(az))
    lo, hi = HOVER_AZ_RANGE_M_S2
    if lo <= median <= hi:
        return
    if -hi <= median <= -lo:
        hint = "positive up: negate it (NED body z points down, so az is about -9.81 in hover)"
    elif 0.3 < abs(median) < 2.0:
        hint = "in g? multiply by -9.81 (or 9.81) for m/s^2, NED"
    else:
        hint = "expected m/s^2, NED (about -9.81 in hover)"
    raise InputError(f"{path}: column 'az' has median {median:.4g}; {hint}")


def _segments_without(bad: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) ranges of the rows that are not ``bad``."""
    segments, start = [], None
    for i, is_bad in enumerate(np.append(bad, True)):
        if not is_bad and start is None:
            start = i
        elif is_bad and start is not None:
            segments.append((start, i))
            start = None
    return segments


def _check_increasing(path: Path, t: np.ndarray, rows: np.ndarray) -> None:
    """Time stamps that increase, checked before any window is cut (a reversed log has no window)."""
    dt = np.diff(t)
    backwards = np.flatnonzero(dt <= 0)
    if not backwards.size:
        return
    if t.size > 2 and np.all(dt < 0):
        raise InputError(f"{path}: column 't' decreases from {t[0]:.6g} s to {t[-1]:.6g} s: the log is in reverse "
                         f"time order (newest first); sort its rows by t")
    i = backwards[0]
    raise InputError(f"{path}: column 't' must increase; row {rows[i + 1]} has t = {t[i + 1]:.6g} s after "
                     f"t = {t[i]:.6g} s (row {rows[i]})")


def _check_sampling(path: Path, t: np.ndarray, rows: np.ndarray, resample: bool):
    """The uniform time grid of the log: the log's own, or (``resample``) a grid at the mean period of its regular
    steps, with the grid points inside a gap (a step over GAP_FACTOR periods) marked as missing."""
    if t.size < 3:
        raise InputError(f"{path}: {t.size} samples, far too short to identify anything")
    dt = np.diff(t)
    period = float(np.median(dt))
    if not MIN_PERIOD_S <= period <= MAX_PERIOD_S:
        hint = "is t in ms or us? it must be in s" if period > MAX_PERIOD_S else "is t in s?"
        raise InputError(f"{path}: column 't' steps by {period:.6g} (median), not a flight log's sample period in s "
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


def read_log(path: Path, t_from: float | None = None, t_to: float | None = None, *, drop_nan: bool = False,
             resample: bool = False) -> FlightLog:
    """Read, check and window a flight log. ``drop_nan`` drops non-finite rows and splits the log there;
    ``resample`` interpolates a jittered log onto a uniform grid at its mean period (gaps are split, not
    bridged)."""
    path = Path(path)
    used, table, rows, digest = _read_table(path)
    rows_read = table.shape[0]
    t = table[:, 0]
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise InputError(f"{path}: column 't' is not finite at row {rows[i]}; time stamps cannot be dropped")

    _check_increasing(path, t, rows)
    if t_from is not None and t_to is not None and t_to <= t_from:
        raise InputError(f"--from {t_from:g} s must be before --to {t_to:g} s")
    lo = t[0] if t_from is None else t_from
    hi = t[-1] if t_to is None else t_to
    inside = (t >= lo) & (t <= hi)
    if not inside.any():
        raise InputError(f"{path}: no samples between {lo:g} s and {hi:g} s (the log covers {t[0]:.6g} s to "
                         f"{t[-1]:.6g} s)")
    table, rows = table[inside], rows[inside]

    finite = np.isfinite(table)
    bad = ~finite.all(axis=1)
    if bad.any() and not drop_nan:
        i = int(np.flatnonzero(bad)[0])
        cols = [used[j] for j in np.flatnonzero(~finite[i])]
        raise InputError(f"{path}: NaN or inf in {bad.sum()} row(s), first at row {rows[i]} (t = {table[i, 0]:.6g} "
                         f"s, column {', '.join(cols)}); pass --drop-nan to drop those rows and split the log there")
    if bad.all():
        empty = [used[j] for j in range(len(used)) if not finite[:, j].any()]
        raise InputError(f"{path}: no finite rows left to fit" + (f" (column {', '.join(empty)} is NaN or inf in "
                                                                   f"every row)" if empty else ""))

    t = table[:, 0]
    grid, period, in_gap = _check_sampling(path, t, rows, resample)
    resampled = in_gap is not None
    if resampled:
        keep = ~bad
        table = np.column_stack([grid] + [np.interp(grid, t[keep], table[keep, j]) for j in range(1, len(used))])
        # neither a dropped row nor a gap is bridged by interpolation: the grid points there stay missing
        bad = (np.interp(grid, t, bad.astype(float)) > 0) | in_gap
    segments = tuple(_segments_without(bad))
    good = ~bad
    has_rpm = len(used) > len(REQUIRED)
    _check_units(path, table[good, 0], table[good, 1:4], table[good, 4],
                 {name: table[good, j] for j, name in enumerate(used) if j >= 5})
    return FlightLog(
        t=table[:, 0], rates=table[:, 1:4], az=table[:, 4], commands=table[:, 5:9],
        rotor_speeds=table[:, 9:13] if has_rpm else None, segments=segments, sample_time_s=period,
        source=path.name, sha256=digest, rows_read=rows_read, rows_dropped=int(bad.sum()), resampled=resampled)

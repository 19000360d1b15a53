"""Betaflight / INDIflight blackbox logs (.BFL, .BBL), decoded with ``orangebox``; the scales from the headers.

* time: ``time`` (us);
* body rates: ``gyroADCafterRpm[0..2]`` (INDIflight: after the RPM notch filters) or ``gyroADC[0..2]``, in
  deg/s, times 10 where ``blackbox_high_resolution`` is 1;
* specific force: ``accUnfiltered[0..2]`` (INDIflight) or ``accSmooth[0..2]``, in counts of ``acc_1G`` per g;
* motor commands: ``motor[0..N-1]`` in DShot units, mapped to the fraction of the range ``motorOutput``
  (low = the ESC idle set by ``dshot_idle_value``, high = full throttle): 0 at idle, 1 at full;
* rotor speeds: INDIflight's ``omega[0..N-1]`` (rad/s, from bidirectional-DShot telemetry) or Betaflight's
  ``eRPM[0..N-1]`` (electrical rpm / 100, converted with ``motor_poles``), where logged.

The body frame is left to detection from the hover specific force (INDIflight's older logs are FLU, Betaflight's
own axes FRD-like); messages name the blackbox field and the frame number.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import math
from pathlib import Path

import numpy as np

from indihinf.errors import InputError
from indihinf.identify.channels import Channels

G0_M_S2 = 9.80665
GYROS = ("gyroADCafterRpm", "gyroADC")
ACCS = ("accUnfiltered", "accSmooth")


def _header(headers: dict, key: str, path: Path, why: str):
    if key not in headers:
        raise InputError(f"{path}: blackbox header '{key}' missing (needed for {why}; format blackbox)")
    return headers[key]


def _group(names: list[str], prefix: str, count: int | None = None) -> list[str]:
    found = []
    while f"{prefix}[{len(found)}]" in names and (count is None or len(found) < count):
        found.append(f"{prefix}[{len(found)}]")
    return found


def _first_group(names: list[str], prefixes: tuple[str, ...], count: int, path: Path, what: str) -> list[str]:
    for prefix in prefixes:
        group = _group(names, prefix, count)
        if len(group) == count:
            return group
    raise InputError(f"{path}: blackbox field {prefixes[0]}[0..{count - 1}] missing ({what}; also tried "
                     f"{', '.join(p + '[...]' for p in prefixes[1:])}; format blackbox)")


def _decode(path: Path):
    """All main frames as a float array (NaN where a field is empty), the field names, headers and notes."""
    from orangebox import Parser

    logging.getLogger("orangebox").setLevel(logging.ERROR)  # it warns about INDIflight's own event types
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            parser = Parser.load(str(path))
    except Exception as exc:  # orangebox raises bare errors on a broken header
        raise InputError(f"{path}: cannot read the blackbox headers ({type(exc).__name__}: {exc}; format "
                         f"blackbox)") from None
    reader = parser.reader
    names = parser.field_names
    rows, notes = [], []
    try:
        for frame in parser.frames():
            rows.append(frame.data)
    except Exception:
        # orangebox reads past the end of a cut file (a TypeError on a missing byte): name where it stopped
        offset = reader.log_pointers[reader.log_index - 1] + reader._header_size + reader.tell()
        raise InputError(f"{path}: blackbox decoding stopped at byte {offset} of {path.stat().st_size} after "
                         f"frame {len(rows)}: the file is truncated or corrupt there; cut the log before that "
                         f"frame (format blackbox)") from None
    if not rows:
        raise InputError(f"{path}: no data frames in the blackbox log (format blackbox)")
    if reader.log_count > 1:
        notes.append(f"the file holds {reader.log_count} logs; the first is read")
    stats = parser._ctx.stats if hasattr(parser._ctx, "stats") else {}
    if stats.get("invalid", 0):
        notes.append(f"{stats['invalid']} corrupt blackbox frames skipped by the decoder")
    if not parser._end_of_log:
        notes.append("no end-of-log marker: the log may have been cut (power lost in flight)")
    width = len(names)
    data = np.array([[np.nan if v == "" else v for v in r[:width]] for r in rows], dtype=float)
    return data, names, parser.headers, notes


def read_blackbox(path: Path) -> Channels:
    """Decode a blackbox log (see the module docstring)."""
    data, names, headers, notes = _decode(path)
    col = {n: i for i, n in enumerate(names)}
    if "time" not in col:
        raise InputError(f"{path}: blackbox field 'time' missing (format blackbox)")
    gyro = _first_group(names, GYROS, 3, path, "the body rates")
    acc = _first_group(names, ACCS, 3, path, "the specific force")
    motors = _group(names, "motor")
    if len(motors) < 4:
        raise InputError(f"{path}: blackbox field motor[{len(motors)}] missing: {len(motors)} motor fields, "
                         f"need at least 4 (format blackbox)")
    M = len(motors)
    scale = 10.0 if int(headers.get("blackbox_high_resolution", 0)) else 1.0
    gyro_rad_s = np.radians(data[:, [col[n] for n in gyro]] / scale)
    acc_1g = float(_header(headers, "acc_1G", path, "the accelerometer scale"))
    specific_force = data[:, [col[n] for n in acc]] * (G0_M_S2 / acc_1g)
    lo, hi = (float(v) for v in _header(headers, "motorOutput", path, "the motor command range"))
    commands = (data[:, [col[n] for n in motors]] - lo) / (hi - lo)
    rotor, rotor_names, rotor_unit = None, [], None
    if len(_group(names, "omega", M)) == M:
        rotor_names = _group(names, "omega", M)
        rotor = data[:, [col[n] for n in rotor_names]]
        rotor_unit = "rad/s (INDIflight omega, bidirectional-DShot telemetry)"
    elif len(_group(names, "eRPM", M)) == M:
        rotor_names = _group(names, "eRPM", M)
        poles = float(_header(headers, "motor_poles", path, "converting eRPM to rotor speed"))
        rotor = data[:, [col[n] for n in rotor_names]] * 100 / (poles / 2) * (2 * math.pi / 60)
        rotor_unit = "rad/s (from eRPM telemetry and motor_poles)"
    t = data[:, col["time"]] * 1e-6
    frames = np.arange(1, len(t) + 1)
    signal_names = {"t": "time", "p": gyro[0], "q": gyro[1], "r": gyro[2], "ax": acc[0], "ay": acc[1],
                    "az": acc[2]}
    signal_names.update({f"u{j + 1}": n for j, n in enumerate(motors)})
    signal_names.update({f"rpm{j + 1}": n for j, n in enumerate(rotor_names)})
    idle = headers.get("dshot_idle_value")
    unit = (f"fraction of the DShot range motorOutput {lo:g}..{hi:g} (0: ESC idle"
            + (f", dshot_idle_value {idle}" if idle is not None else "") + "; 1: full throttle)")
    return Channels(
        t=t, rates=gyro_rad_s, az=specific_force[:, 2], acc_xy=specific_force[:, :2], commands=commands,
        rotor_speeds=rotor, rows=frames, names=signal_names, fmt="blackbox", source=path.name,
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(), frame="auto", command_unit=unit,
        rotor_speed_unit=rotor_unit, row_label="frame", field_label="blackbox field", notes=tuple(notes))

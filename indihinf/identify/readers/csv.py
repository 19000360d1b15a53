"""indihinf's CSV log: a header line, then one row per sample.

Columns: ``t`` (s), ``p q r`` (rad/s, FRD body rates), ``az`` (m/s^2, body-z specific force, FRD: about -9.81
in hover), ``u1..uN`` (motor commands in any consistent unit, N >= 4; the identified G12 is per that unit),
optionally ``rpm1..rpmN`` (measured rotor speeds, any unit) and ``ax ay`` (m/s^2: with them the IMU's mounting
is checked and ``--imu-rotation`` applies). Extra columns are ignored. Messages name the column and the file
line (1-based, the header is line 1).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from indihinf.errors import InputError
from indihinf.identify.channels import Channels

BASE = ("t", "p", "q", "r", "az")


def _motor_count(header: list[str]) -> int:
    n = 0
    while f"u{n + 1}" in header:
        n += 1
    return max(n, 4)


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


def read_csv(path: Path) -> Channels:
    """Decode an indihinf CSV log (see the module docstring)."""
    raw = path.read_bytes()
    lines = raw.decode("utf-8-sig", errors="replace").splitlines()  # utf-8-sig: a spreadsheet's BOM
    header = [h.strip().strip('"').strip("'").strip() for h in lines[0].split(",")] if lines else []
    M = _motor_count(header)
    motors = tuple(f"u{j + 1}" for j in range(M))
    rotors = tuple(f"rpm{j + 1}" for j in range(M))
    required = BASE + motors
    if not lines or not lines[0].strip():
        raise InputError(f"{path}: empty file (expected a header line with {', '.join(required)})")
    known = required + rotors + ("ax", "ay")
    duplicated = sorted({h for h in header if header.count(h) > 1 and h in known})
    if duplicated:
        raise InputError(f"{path}: column(s) {', '.join(duplicated)} appear more than once in the header")
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)} (the header has {', '.join(header)}; "
                         f"required: {', '.join(required)}; format csv)")
    rpm = [c for c in rotors if c in header]
    if rpm and len(rpm) < M:
        raise InputError(f"{path}: {', '.join(rpm)} present but {', '.join(c for c in rotors if c not in rpm)} "
                         f"missing; give all {M} rotor speeds or none")
    xy = [c for c in ("ax", "ay") if c in header]
    if len(xy) == 1:
        raise InputError(f"{path}: column {xy[0]} without {'ay' if xy[0] == 'ax' else 'ax'}; give both or neither")
    used = required + (rotors if rpm else ()) + (("ax", "ay") if xy else ())
    columns = [header.index(c) for c in used]
    rows, data = None, None
    if len(lines) > 1 and all(line.strip() for line in lines[1:]):
        try:  # the fast path: no blank lines, so row i is file line i + 2
            data = np.loadtxt(lines[1:], delimiter=",", ndmin=2, usecols=columns)
            rows = np.arange(2, len(lines) + 1)
        except ValueError:
            data = None
    if data is None:
        numbered = [(i + 1, line) for i, line in enumerate(lines) if i > 0 and line.strip()]
        if not numbered:
            raise InputError(f"{path}: no data rows after the header")
        try:
            data = np.loadtxt([line for _, line in numbered], delimiter=",", ndmin=2, usecols=columns)
        except ValueError as exc:  # only to find the field to name
            _name_bad_field(path, header, numbered, columns)
            raise InputError(f"{path}: cannot read the numbers ({exc})") from None
        rows = np.array([n for n, _ in numbered])
    col = {c: data[:, k] for k, c in enumerate(used)}
    return Channels(
        t=col["t"], rates=np.column_stack([col["p"], col["q"], col["r"]]), az=col["az"],
        commands=np.column_stack([col[c] for c in motors]),
        rotor_speeds=np.column_stack([col[c] for c in rotors]) if rpm else None,
        rows=rows, names={c: c for c in used}, fmt="csv", source=path.name,
        sha256=hashlib.sha256(raw).hexdigest(), frame="frd", command_unit="the log's motor command unit",
        rotor_speed_unit="the log's rotor speed unit" if rpm else None,
        acc_xy=np.column_stack([col["ax"], col["ay"]]) if xy else None)

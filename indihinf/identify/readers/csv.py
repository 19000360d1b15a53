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
from numba import njit

from indihinf.errors import InputError
from indihinf.identify.channels import Channels

BASE = ("t", "p", "q", "r", "az")
# exact powers of ten: a decimal with at most 2^53 as its digits and a power of ten up to 22 is one correctly
# rounded multiplication or division of two exact doubles, so it equals the correctly rounded parse (Clinger)
_POW10 = np.array([10.0 ** k for k in range(23)])
_ALLOWED = np.zeros(256, dtype=np.bool_)
_ALLOWED[np.frombuffer(b"0123456789+-.eE,\r\n", dtype=np.uint8)] = True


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


@njit(cache=True)
def _parse_plain(buf: np.ndarray, columns: np.ndarray, n_used: int, pow10: np.ndarray,
                 allowed: np.ndarray) -> tuple[np.ndarray, bool]:  # pragma: no cover - compiled
    """The data rows of a CSV of plain decimals (``[+-]digits[.digits][(e|E)[+-]digits]``, ',' between
    fields, '\n' or '\r\n' at line ends). ``columns[j]`` is the output column of field j (-1: not read).
    Anything else (a blank line, a missing field, spaces, nan, text, more than 2^53 in the digits, a power of
    ten beyond 22) returns ok False, and the caller parses the file the general way."""
    n = buf.size
    for i in range(n):
        if not allowed[buf[i]]:
            return np.empty((0, n_used)), False
    rows = 0
    for i in range(n):
        if buf[i] == 10:
            rows += 1
    if n > 0 and buf[n - 1] != 10:
        rows += 1
    data = np.empty((rows, n_used))
    pos, row = 0, 0
    while pos < n:
        field = 0
        while True:  # the fields of one line
            k = columns[field] if field < columns.size else -1
            if k >= 0:
                negative = False
                if pos < n and (buf[pos] == 43 or buf[pos] == 45):
                    negative = buf[pos] == 45
                    pos += 1
                mantissa, digits, scale = 0, 0, 0
                while pos < n and 48 <= buf[pos] <= 57:
                    mantissa = mantissa * 10 + (buf[pos] - 48)
                    digits += 1
                    pos += 1
                    if mantissa > 9007199254740992:
                        return data, False
                if pos < n and buf[pos] == 46:
                    pos += 1
                    while pos < n and 48 <= buf[pos] <= 57:
                        mantissa = mantissa * 10 + (buf[pos] - 48)
                        digits += 1
                        scale -= 1
                        pos += 1
                        if mantissa > 9007199254740992:
                            return data, False
                if digits == 0:
                    return data, False
                if pos < n and (buf[pos] == 101 or buf[pos] == 69):
                    pos += 1
                    sign = 1
                    if pos < n and (buf[pos] == 43 or buf[pos] == 45):
                        sign = -1 if buf[pos] == 45 else 1
                        pos += 1
                    e, e_digits = 0, 0
                    while pos < n and 48 <= buf[pos] <= 57:
                        e = min(e * 10 + (buf[pos] - 48), 10000)
                        e_digits += 1
                        pos += 1
                    if e_digits == 0:
                        return data, False
                    scale += sign * e
                if scale > 22 or scale < -22:
                    return data, False
                value = float(mantissa) * pow10[scale] if scale >= 0 else float(mantissa) / pow10[-scale]
                data[row, k] = -value if negative else value
            else:  # a field not read: skip it
                while pos < n and buf[pos] != 44 and buf[pos] != 10 and buf[pos] != 13:
                    pos += 1
            if pos < n and buf[pos] == 44:
                pos += 1
                field += 1
                continue
            break
        if field + 1 < columns.size:  # too few fields on this line for a column read
            for j in range(field + 1, columns.size):
                if columns[j] >= 0:
                    return data, False
        if pos < n and buf[pos] == 13:
            pos += 1
            if pos >= n or buf[pos] != 10:
                return data, False  # a lone carriage return
        if pos < n:
            if buf[pos] != 10:
                return data, False  # something after a number
            pos += 1
        row += 1
    return data, row == rows


def read_csv(path: Path) -> Channels:
    """Decode an indihinf CSV log (see the module docstring)."""
    raw = path.read_bytes()
    end = raw.find(b"\n")
    # the header line, and whether the rows start after its '\n' (no other line break in it); the whole file
    # is decoded only for the general path (utf-8-sig: a spreadsheet's BOM)
    first = raw[:end].decode("utf-8-sig", errors="replace") if end >= 0 else ""
    first_lines = first.splitlines()
    plain_header = end >= 0 and len(first_lines) == 1 and first.rstrip("\r") == first_lines[0]
    lines = [first_lines[0]] if plain_header else raw.decode("utf-8-sig", errors="replace").splitlines()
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
    if plain_header:  # the fast path: plain decimals in every row, row i is file line i + 2
        body = np.frombuffer(raw, dtype=np.uint8)[end + 1:]
        fields = np.full(len(header), -1, dtype=np.int64)
        fields[columns] = np.arange(len(columns))
        parsed, ok = _parse_plain(body, fields, len(columns), _POW10, _ALLOWED)
        if ok and parsed.shape[0] > 0:
            data, rows = parsed, np.arange(2, parsed.shape[0] + 2)
        else:
            lines = raw.decode("utf-8-sig", errors="replace").splitlines()
    if data is None and len(lines) > 1 and all(line.strip() for line in lines[1:]):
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

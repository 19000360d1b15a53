"""A minimal writer of PX4's ULog format for tests (pyulog reads ULog but writes only what it has parsed).

The format (PX4's documentation of ULog, version 1): a 16-byte header (magic ``ULog`` 01 12 35, version,
start time in us), then messages of ``uint16 size, uint8 type, payload``: a flag-bits message ``B`` first, one
format message ``F`` per topic (``name:type field;type field;...``), one subscription ``A`` per topic
(``uint8 multi_id, uint16 msg_id, name``), and data messages ``D`` (``uint16 msg_id`` and the fields packed
little-endian in the order of the format, without padding).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

MAGIC = b"ULog\x01\x12\x35"
_TYPES = {"uint64_t": "Q", "float": "f", "int32_t": "i", "uint8_t": "B", "uint16_t": "H"}


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def write_ulog(path: Path, topics: dict[str, dict[str, tuple[str, np.ndarray]]]) -> Path:
    """Write ``topics``: name -> {field: (ULog type, values (n,) or (n, k) for an array field)}; every topic
    has a ``timestamp`` field (uint64_t, us). Data messages are written in time order."""
    out = bytearray(MAGIC + bytes([1]) + struct.pack("<Q", 0))
    out += _message(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    items = []
    for msg_id, (name, fields) in enumerate(topics.items()):
        spec, packing, columns = [], "<H", []
        for field, (ftype, values) in fields.items():
            values = np.asarray(values)
            k = values.shape[1] if values.ndim == 2 else 0
            spec.append(f"{ftype}[{k}] {field};" if k else f"{ftype} {field};")
            packing += _TYPES[ftype] * max(k, 1)
            columns.append(values.reshape(len(values), -1))
        out += _message(b"F", f"{name}:{''.join(spec)}".encode())
        table = np.hstack(columns)
        for row, stamp in zip(table, fields["timestamp"][1]):
            values = [int(v) if c in "QiBH" else float(v) for v, c in zip(row, packing[2:])]
            items.append((int(stamp), msg_id, struct.pack(packing, msg_id, *values)))
    for msg_id, name in enumerate(topics):
        out += _message(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
    for _, _, payload in sorted(items, key=lambda x: (x[0], x[1])):
        out += _message(b"D", payload)
    Path(path).write_bytes(bytes(out))
    return Path(path)

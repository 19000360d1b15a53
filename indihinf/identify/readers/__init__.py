"""Readers of flight logs for ``indihinf identify``, chosen by the file (suffix, then its first bytes) or by
``--format``. Each decodes its format into ``indihinf.identify.channels.Channels``; the checks are shared.

* ``csv``: indihinf's own table (``t, p, q, r, az, u1..uN[, rpm1..rpmN][, ax, ay]``);
* ``blackbox``: Betaflight / INDIflight blackbox logs (.BFL, .BBL), decoded with ``orangebox``;
* ``ulog``: PX4 ULog (.ulg), decoded with ``pyulog``.
"""

from __future__ import annotations

from pathlib import Path

from indihinf.errors import InputError
from indihinf.identify.channels import Channels

FORMATS = ("csv", "blackbox", "ulog")
_SUFFIXES = {".csv": "csv", ".bfl": "blackbox", ".bbl": "blackbox", ".ulg": "ulog"}  # a blackbox .TXT: by its header
ULOG_MAGIC = b"ULog\x01\x12\x35"
BLACKBOX_MAGIC = b"H Product:Blackbox flight data recorder"


def detect_format(path: Path) -> str:
    """The format of ``path`` from its first bytes (a renamed file is still read right), else its suffix."""
    with open(path, "rb") as f:
        head = f.read(64)
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(BLACKBOX_MAGIC):
        return "blackbox"
    suffix = _SUFFIXES.get(path.suffix.lower())
    if suffix is not None and suffix != "blackbox":
        return suffix
    if suffix == "blackbox":
        raise InputError(f"{path}: a {path.suffix} file without the blackbox header "
                         f"('{BLACKBOX_MAGIC.decode()}...'); not a blackbox log, or cut before its header")
    if path.suffix == "" or head.decode("utf-8-sig", errors="replace").split("\n")[0].count(",") >= 3:
        return "csv"
    raise InputError(f"{path}: unknown log format (suffix {path.suffix!r}); give --format with one of "
                     f"{', '.join(FORMATS)}")


def read_channels(path: Path, fmt: str | None = None, *, min_rate_hz: float = 0.0) -> Channels:
    """Decode ``path`` in format ``fmt`` (None: detected).

    Parameters
    ----------
    path : the log file.
    fmt : one of ``FORMATS`` or None.
    min_rate_hz : multi-rate formats refuse a topic logged slower than this (it cannot show tau_m).

    Returns
    -------
    Channels
    """
    if fmt is not None and fmt not in FORMATS:
        raise InputError(f"--format {fmt!r}: unknown log format; give one of {', '.join(FORMATS)}")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a flight log")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    fmt = fmt or detect_format(path)
    if fmt == "csv":
        from indihinf.identify.readers.csv import read_csv
        return read_csv(path)
    if fmt == "blackbox":
        from indihinf.identify.readers.blackbox import read_blackbox
        return read_blackbox(path)
    from indihinf.identify.readers.ulog import read_ulog
    return read_ulog(path, min_rate_hz=min_rate_hz)

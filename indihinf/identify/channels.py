"""What a log reader hands to the shared checks of ``indihinf.identify.log``: the decoded signals of one log."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Channels:
    """What a reader decodes, before any check: SI units, the log's own body frame, one row per sample.

    ``names`` maps the signals (``t``, ``p``, ``q``, ``r``, ``ax``, ``ay``, ``az``, ``u1``.., ``rpm1``..) to
    their names in the file; ``rows`` are the file's row (CSV line) or frame numbers of the samples.
    """

    t: np.ndarray                      # (N,) s
    rates: np.ndarray                  # (N, 3) rad/s
    az: np.ndarray                     # (N,) m/s^2, the log's body z
    commands: np.ndarray               # (N, M)
    rotor_speeds: np.ndarray | None    # (N, M) or None
    rows: np.ndarray                   # (N,) for messages
    names: dict[str, str]
    fmt: str
    source: str
    sha256: str
    frame: str                         # "frd", "flu", or "auto" (the reader cannot tell)
    command_unit: str
    rotor_speed_unit: str | None = None
    acc_xy: np.ndarray | None = None   # (N, 2) m/s^2 where the log has the whole specific force
    row_label: str = "row"
    field_label: str = "column"
    notes: tuple[str, ...] = ()
    uniform: bool = False              # the reader already put every signal on one uniform grid

"""Which part of a log to fit: the excitation segments (steps, chirps, on-board excitation manoeuvres), found in
the motor commands, and the parts of the fit that the between-parts (leave-one-part-out) intervals leave out.

A command is excited where it moves away from its own slow trend. Per motor, the deviation from a centred
moving mean over ``TREND_S`` is scaled by the spread of the command over the log, summed over the motors and
smoothed over ``SMOOTH_S``; the quiet level is a low percentile of it (hover, where only sensor noise moves the
commands), the excited level a high one. Samples above the geometric mean of the two (halfway on a log scale,
so neither a hover blip nor a small step decides) are excited; each run is widened by ``BEFORE_S``
and ``AFTER_S`` (a few actuator time constants, so the response to the last step is in), runs closer than
``MERGE_S`` are merged and runs shorter than ``MIN_S`` dropped. A log without a quiet part (its 90th percentile
of the measure below ``QUIET_RATIO`` times the quiet level: a random-step identification flight) or excited over
more than ``WHOLE_FRACTION`` of its length is fitted whole: there is no hover to leave out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from indihinf.config.identification import IdentifyConfig
from indihinf.identify.log import FlightLog

TREND_S = 1.0
SMOOTH_S = 0.1
QUIET_PERCENTILE = 10
EXCITED_PERCENTILE = 95
BEFORE_S, AFTER_S = 0.05, 0.2
MERGE_S = 0.2
MIN_S = 0.1
WHOLE_FRACTION = 0.6
QUIET_RATIO = 10.0
# leave-one-part-out needs a few parts; a log fitted whole (or with one or two segments) is cut into this many
# contiguous parts of equal length instead
DEFAULT_PARTS = 5
MAX_PARTS = 10


@dataclass(frozen=True)
class Excitation:
    mask: np.ndarray | None                  # (N,) rows to fit; None: the whole log
    ranges: tuple[tuple[int, int], ...]      # [start, stop) rows of the segments
    ranges_s: tuple[tuple[float, float], ...]
    whole: bool
    notes: tuple[str, ...]


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean along axis 0 over n samples (shorter at the ends)."""
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    i = np.arange(len(x))
    lo, hi = np.maximum(i - n // 2, 0), np.minimum(i + n // 2 + 1, len(x))
    return (c[hi] - c[lo]) / (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))


def activity(log: FlightLog) -> np.ndarray:
    """The excitation measure of every sample (dimensionless; see the module docstring)."""
    T = log.sample_time_s
    u = np.nan_to_num(log.commands)
    spread = np.percentile(u, 99, axis=0) - np.percentile(u, 1, axis=0)
    spread[spread <= 0] = 1.0
    deviation = np.abs(u - _moving_mean(u, max(1, int(TREND_S / T)))) / spread
    return _moving_mean(deviation.sum(axis=1), max(1, int(SMOOTH_S / T)))


def excitation_segments(log: FlightLog, cfg: IdentifyConfig) -> Excitation:
    """The excitation segments of ``log`` (see the module docstring)."""
    T = log.sample_time_s
    a = activity(log)
    quiet = float(np.percentile(a, QUIET_PERCENTILE))
    loud = float(np.percentile(a, EXCITED_PERCENTILE))
    excited = a > np.sqrt(max(quiet, 1e-12) * max(loud, 1e-12))
    n = len(a)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], excited.astype(np.int8), [0]])))
    runs = [[max(int(s) - int(BEFORE_S / T), 0), min(int(e) + int(AFTER_S / T), n)] for s, e in zip(edges[::2],
                                                                                                     edges[1::2])]
    merged: list[list[int]] = []
    for r in runs:
        if merged and r[0] - merged[-1][1] < MERGE_S / T:
            merged[-1][1] = max(merged[-1][1], r[1])
        else:
            merged.append(r)
    ranges = tuple((s, e) for s, e in merged if (e - s) * T >= MIN_S)
    covered = sum(e - s for s, e in ranges) / n
    if not ranges or covered > WHOLE_FRACTION or np.percentile(a, 90) < QUIET_RATIO * quiet:
        note = () if np.any(excited) else ("no excitation segment found in the commands (nothing moves above the hover "
                                  "level); the whole log is fitted",)
        return Excitation(None, (), (), True, note)
    mask = np.zeros(n, dtype=bool)
    for s, e in ranges:
        mask[s:e] = True
    ranges_s = tuple((float(log.t[s]), float(log.t[e - 1])) for s, e in ranges)
    return Excitation(mask, ranges, ranges_s, False, ())


def fit_parts(t_fit: np.ndarray, found: Excitation | None, T: float) -> tuple[np.ndarray, int, str]:
    """Part labels (0..K-1) of the fitted rows for the leave-one-part-out intervals, K and what the parts are:
    the excitation segments where there are at least three (at most ``MAX_PARTS``: neighbours are grouped),
    else ``DEFAULT_PARTS`` contiguous parts of equal length."""
    n = len(t_fit)
    if found is not None and not found.whole and len(found.ranges_s) >= 3:
        starts = np.array([s for s, _ in found.ranges_s])
        seg = np.searchsorted(starts, t_fit + 0.5 * T, side="right") - 1
        K = len(starts)
        if K > MAX_PARTS:
            seg = seg * MAX_PARTS // K
        # a segment whose rows all fell in a filter start-up has no rows: number the parts that have some
        used, seg = np.unique(seg, return_inverse=True)
        K = len(used)
        return seg, K, f"leave-one-segment-out over {K} excitation segment(s)"
    labels = np.minimum(np.arange(n) * DEFAULT_PARTS // max(n, 1), DEFAULT_PARTS - 1)
    return labels, DEFAULT_PARTS, f"leave-one-part-out over {DEFAULT_PARTS} contiguous parts of the fitted rows"

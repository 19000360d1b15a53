"""Where the samples of a sweep come from: the whole design is fixed by the seed and the sample count, and each
sample's noise seed by its index alone, so a chunk flies the same flights on any worker, in any order."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.stats import qmc

from indihinf.config.uncertainty import ParameterRange


@dataclass(frozen=True)
class SampleSet:
    """The uncertain parameters of every sample.

    Parameters
    ----------
    names : tuple of str
        Parameter names (``tau_m_ratio``, ``effectiveness_scale.roll``, ...), the columns of ``values``.
    values : ndarray, shape (n, len(names))
        Sample ``i`` is row ``i``.
    seeds : ndarray of uint64, shape (n,)
        The noise seed of each sample.
    """

    names: tuple[str, ...]
    values: np.ndarray
    seeds: np.ndarray

    def __len__(self) -> int:
        return len(self.seeds)


def unit_points(n: int, d: int, sampler: str, seed: int) -> np.ndarray:
    """``n`` points in [0, 1)^d."""
    if d == 0:
        return np.zeros((n, 0))
    if sampler == "sobol":
        with warnings.catch_warnings():  # balance properties hold for powers of 2; any n is still a fine fill
            warnings.simplefilter("ignore", UserWarning)
            return qmc.Sobol(d, scramble=True, seed=seed).random(n)
    if sampler == "latin_hypercube":
        return qmc.LatinHypercube(d, seed=seed).random(n)
    return np.random.default_rng(seed).random((n, d))


def _to_range(u: np.ndarray, p: ParameterRange) -> np.ndarray:
    if p.distribution == "uniform":
        return p.low + u * (p.high - p.low)
    # normal: mean at the middle, standard deviation a quarter of the width, truncated to the range
    mean, std = (p.low + p.high) / 2, (p.high - p.low) / 4
    return stats.truncnorm.ppf(u, -2.0, 2.0, loc=mean, scale=std)


def noise_seed(seed: int, index: int) -> int:
    """The noise seed of sample ``index``: a function of the sweep's seed and the index only."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1, dtype=np.uint64)[0])


def draw_samples(parameters: list[ParameterRange], n: int, sampler: str, seed: int) -> SampleSet:
    """Fill the box with ``n`` samples.

    Parameters
    ----------
    parameters : list of ParameterRange
        The box (``indihinf.config.uncertainty.resolve_uncertainty``).
    n : int
        Number of samples.
    sampler : {"sobol", "latin_hypercube", "random"}
        How the unit cube is filled (scrambled Sobol by default: even coverage at any n).
    seed : int
        Seeds the fill and every sample's noise.

    Returns
    -------
    SampleSet
    """
    u = unit_points(n, len(parameters), sampler, seed)
    values = np.column_stack([_to_range(u[:, j], p) for j, p in enumerate(parameters)]) if parameters else u
    seeds = np.array([noise_seed(seed, i) for i in range(n)], dtype=np.uint64)
    return SampleSet(names=tuple(p.name for p in parameters), values=values, seeds=seeds)

"""Structured (fixed-order, fixed-structure) H-infinity synthesis by nonsmooth optimization.

blocks.py     tunable blocks and their parameterizations
structure.py  blocks wired by signal name; the augmented plant the optimizer sees
peaks.py      H-infinity norm with its peak frequencies, certified by the Hamiltonian test
shifted.py    G(j omega) by direct solves, compiled (where the modal formula is ill-conditioned)
problem.py    goals, closed loop and Clarke subgradients
optimizer.py  the nonsmooth method (papers in its header)
tune.py       multi-start on the available cores, independent re-verification
build.py      from a config section to a structure and goals
"""

from indihinf.synth.structured.build import StructuredSpec, from_config

__all__ = ["StructuredSpec", "from_config"]

"""Errors a user can cause, each with the exit code the CLI maps it to.

Messages name the offending field, matrix or signal and, where possible, the fix.
"""


class IndihinfError(Exception):
    """Base of all errors the CLI reports as one line without a traceback."""

    exit_code = 1


class InputError(IndihinfError, ValueError):
    """Bad configuration, plant file or log (exit code 2); a ``ValueError``, as bad arguments are in Python."""

    exit_code = 2


class DesignError(IndihinfError):
    """A well-formed design that cannot be carried out: infeasible, unstabilizable, solver failure (exit 3)."""

    exit_code = 3


class SimulationError(IndihinfError):
    """A simulation that violates its own invariants, e.g. diverges (exit code 4)."""

    exit_code = 4


class CheckFailed(IndihinfError):
    """``run --check``: the run completed, but a required claim or design goal does not hold (exit code 5)."""

    exit_code = 5

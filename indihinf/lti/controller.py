"""A linear controller with named signals, continuous or discrete, as written to ``synth.json``."""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from indihinf.errors import InputError


@dataclass(frozen=True)
class Controller:
    """u = K y in state space: x_k' = A x_k + B y, u = C x_k + D y (``dt`` = 0 for continuous time).

    Parameters
    ----------
    A, B, C, D : array_like
        The realization (n x n, n x ny, nu x n, nu x ny); n = 0 for a static gain.
    inputs : tuple of str
        Signal names in the order of the columns of B and D (for the INDI loops: ``e`` then ``rate``).
    outputs : tuple of str
        Signal names of the rows of C and D (``nu``).
    dt : float
        Sample time in seconds; 0 for continuous time.

    Examples
    --------
    >>> K = Controller(A=[[-10.0]], B=[[1.0, 0.0]], C=[[5.0]], D=[[2.0, -1.0]], inputs=("e", "rate"),
    ...                outputs=("nu",))
    >>> K.order, K.poles().real.tolist()
    (1, [-10.0])
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    dt: float = 0.0

    def __post_init__(self) -> None:
        D = np.atleast_2d(np.asarray(self.D, dtype=float))
        n = np.asarray(self.A).size and np.asarray(self.A).shape[0]
        A = np.asarray(self.A, dtype=float).reshape(n, n)
        B = np.asarray(self.B, dtype=float).reshape(n, D.shape[1])
        C = np.asarray(self.C, dtype=float).reshape(D.shape[0], n)
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(value)):
                raise InputError(f"controller matrix {name} contains NaN or inf")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if len(self.inputs) != D.shape[1] or len(self.outputs) != D.shape[0]:
            raise InputError(f"controller has {D.shape[1]} inputs and {D.shape[0]} outputs but names "
                             f"{list(self.inputs)} -> {list(self.outputs)}")
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "outputs", tuple(self.outputs))

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.order else np.zeros(0, dtype=complex)

    def to_ss(self, name: str = "K") -> ct.StateSpace:
        return ct.ss(self.A, self.B, self.C, self.D, self.dt if self.dt else 0,
                     inputs=list(self.inputs), outputs=list(self.outputs), name=name)

    def to_dict(self) -> dict:
        return {"A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist(),
                "dt": self.dt, "inputs": list(self.inputs), "outputs": list(self.outputs)}

    @classmethod
    def from_dict(cls, data: dict) -> Controller:
        return cls(A=np.array(data["A"], dtype=float), B=np.array(data["B"], dtype=float),
                   C=np.array(data["C"], dtype=float), D=np.array(data["D"], dtype=float),
                   inputs=tuple(data["inputs"]), outputs=tuple(data["outputs"]), dt=float(data.get("dt", 0.0)))


def cascaded_pd(K_angle: float, K_rate: float) -> Controller:
    """nu = K_rate (K_angle e - rate): the static case of K(s) = K_rate(s) [K_angle(s), -1] (Sec. IV-A2)."""
    return Controller(A=np.zeros((0, 0)), B=np.zeros((0, 2)), C=np.zeros((1, 0)),
                      D=np.array([[K_rate * K_angle, -K_rate]]), inputs=("e", "rate"), outputs=("nu",))

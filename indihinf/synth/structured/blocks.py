"""Tunable controller blocks: each maps its parameter vector theta to its state-space data

    Omega_b(theta) = [[A_b, B_b], [C_b, D_b]]      (x_b' = A_b x_b + B_b in_b,  out_b = C_b x_b + D_b in_b)

and gives d Omega_b / d theta, which the optimizer chains with the closed-loop subgradients.

The parameterizations are chosen so that Omega_b is affine in theta wherever possible (static gain, first
order, state space), so the Jacobian is a constant; only the PID's derivative filter is not.

Pole constraints (``poles``):
* ``stable_or_integrating`` (default for controllers meant to fly): block poles in the closed left
  half-plane (an integrator is allowed, an unstable controller pole is not);
* ``any``: no constraint.
For the first-order block the constraint is the bound a0 >= 0; for state-space blocks it is a hard
constraint on the spectral abscissa of A_b, handled by the optimizer like a hard goal. A gain has no
poles, and the PID's (0 and -1/Tf, Tf > 0) always satisfy the constraint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from indihinf.errors import InputError

POLE_CONSTRAINTS = ("stable_or_integrating", "any")


@dataclass(frozen=True)
class TunableBlock:
    """Base: ``name``, sizes, parameter names, start values and bounds (in theta, the user's units)."""

    name: str
    n_in: int
    n_out: int
    order: int
    parameter_names: tuple[str, ...]
    initial: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    poles: str = "stable_or_integrating"
    fixed: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.poles not in POLE_CONSTRAINTS:
            raise InputError(f"block {self.name}: poles must be one of {', '.join(POLE_CONSTRAINTS)}, "
                             f"got {self.poles!r}")
        for key in self.fixed:
            if key not in self.parameter_names:
                raise InputError(f"block {self.name}: fixed parameter {key!r} is not one of "
                                 f"{', '.join(self.parameter_names)}")
        init = np.array(self.initial, dtype=float)
        for key, value in self.fixed.items():
            init[self.parameter_names.index(key)] = float(value)
        bad = (init < self.lower) | (init > self.upper)
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise InputError(f"block {self.name}: start value {self.parameter_names[k]} = {init[k]:g} is outside "
                             f"its bounds [{self.lower[k]:g}, {self.upper[k]:g}]")
        object.__setattr__(self, "initial", init)

    def set_bounds(self, bounds: dict[str, tuple[float | None, float | None]]) -> TunableBlock:
        """Tighten parameter bounds, by parameter name (None: keep that side); the start must lie inside."""
        lower, upper = self.lower.copy(), self.upper.copy()
        for key, (lo, hi) in bounds.items():
            if key not in self.parameter_names:
                raise InputError(f"block {self.name}: cannot bound {key!r}; "
                                 f"parameters: {', '.join(self.parameter_names)}")
            k = self.parameter_names.index(key)
            lower[k] = lower[k] if lo is None else max(lower[k], float(lo))
            upper[k] = upper[k] if hi is None else min(upper[k], float(hi))
            if not lower[k] <= self.initial[k] <= upper[k]:
                raise InputError(f"block {self.name}: start value {key} = {self.initial[k]:g} is outside its bounds "
                                 f"[{lower[k]:g}, {upper[k]:g}]")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        return self

    # Omega_b affine in theta: the Jacobian is a constant and is computed once
    affine = True

    @property
    def n_params(self) -> int:
        return len(self.parameter_names)

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of Omega_b."""
        return self.order + self.n_out, self.order + self.n_in

    @property
    def free(self) -> np.ndarray:
        """Mask of the parameters the optimizer may move."""
        return np.array([p not in self.fixed for p in self.parameter_names])

    @property
    def needs_abscissa_constraint(self) -> bool:
        return self.order > 0 and self.poles != "any"

    def omega(self, theta: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """d Omega_b / d theta, shape (n_params, *shape)."""
        raise NotImplementedError

    def random_start(self, rng: np.random.Generator) -> np.ndarray:
        """A start for multi-start: the initial values perturbed by factors of about e^(+-1)."""
        theta = self.initial * np.exp(rng.normal(0.0, 1.0, self.n_params)) + 0.1 * rng.normal(size=self.n_params) \
            * (self.initial == 0)
        return self._admissible(theta)

    def _admissible(self, theta: np.ndarray) -> np.ndarray:
        """``theta`` moved strictly inside the bounds (on a bound the optimizer's mapping has a zero
        derivative), fixed parameters restored."""
        width = np.where(np.isfinite(self.upper - self.lower), self.upper - self.lower, np.inf)
        margin = 1e-2 * np.minimum(width, 1.0 + np.abs(theta))
        inside = np.clip(theta, self.lower + margin, self.upper - margin)
        theta = np.where(np.isfinite(inside), inside, theta)
        for key, value in self.fixed.items():
            theta[self.parameter_names.index(key)] = float(value)
        return theta

    def describe(self, theta: np.ndarray) -> dict:
        """Parameter values in the user's terms (written to synth.json)."""
        return {p: float(v) for p, v in zip(self.parameter_names, theta)}

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        om, n = self.omega(theta), self.order
        return om[:n, :n], om[:n, n:], om[n:, :n], om[n:, n:]


def _affine_jacobian(shape: tuple[int, int], positions: list[tuple[int, int]]) -> np.ndarray:
    J = np.zeros((len(positions), *shape))
    for k, (i, j) in enumerate(positions):
        J[k, i, j] = 1.0
    return J


class StaticGain(TunableBlock):
    """out = D in: a static gain matrix (the PD's gains, static output feedback)."""

    def __init__(self, name: str, n_in: int, n_out: int, initial=None, *, lower=-np.inf, upper=np.inf,
                 fixed: dict | None = None):
        names = tuple(f"D[{i},{j}]" if n_in * n_out > 1 else "k" for i in range(n_out) for j in range(n_in))
        init = np.zeros(n_in * n_out) if initial is None else np.ravel(np.asarray(initial, dtype=float))
        if init.size != n_in * n_out:
            raise InputError(f"block {name}: {init.size} start values for a {n_out}x{n_in} gain")
        n = len(names)
        super().__init__(name, n_in, n_out, 0, names, init, np.broadcast_to(lower, n).astype(float),
                         np.broadcast_to(upper, n).astype(float), "any", fixed or {})

    def omega(self, theta):
        return np.asarray(theta, dtype=float).reshape(self.n_out, self.n_in)

    def jacobian(self, theta):
        return _affine_jacobian(self.shape, [(i, j) for i in range(self.n_out) for j in range(self.n_in)])

    def random_start(self, rng):
        if np.any(self.initial):
            return super().random_start(rng)
        return self._admissible(rng.normal(size=self.n_params))


class FirstOrder(TunableBlock):
    """(b1 s + b0) / (s + a0), SISO, realized as A = -a0, B = 1, C = b0 - a0 b1, D = b1.

    The optimizer works on theta = (a0, c, b1) with c = b0 - a0 b1, in which Omega is affine; synth.json
    reports (b1, b0, a0). ``stable_or_integrating`` is the bound a0 >= 0; ``max_pole_rad_s`` bounds a0
    from above (a pole far beyond the sampling rate cannot be implemented, and without a bound a start
    can drift towards the static limit a0 -> infinity for hundreds of iterations).
    """

    def __init__(self, name: str, b1: float = 1.0, b0: float = 0.0, a0: float = 1.0, *,
                 poles: str = "stable_or_integrating", max_pole_rad_s: float = np.inf, fixed: dict | None = None):
        lower_a0 = -np.inf if poles == "any" else 0.0
        if not a0 <= max_pole_rad_s:
            raise InputError(f"block {name}: start a0 = {a0:g} rad/s is above the pole bound {max_pole_rad_s:g} rad/s")
        # fixed entries are given in the user's (b1, b0, a0); only a0 and b1 map one-to-one to theta
        user_fixed = dict(fixed or {})
        if "b0" in user_fixed:
            raise InputError(f"block {name}: fixing b0 is not supported (fix b1 or a0)")
        super().__init__(name, 1, 1, 1, ("a0", "c", "b1"), np.array([a0, b0 - a0 * b1, b1]),
                         np.array([lower_a0, -np.inf, -np.inf]), np.array([max_pole_rad_s, np.inf, np.inf]), poles,
                         user_fixed)

    @property
    def needs_abscissa_constraint(self) -> bool:
        return False  # the bound a0 >= 0 is the constraint

    def omega(self, theta):
        a0, c, b1 = theta
        return np.array([[-a0, 1.0], [c, b1]])

    def jacobian(self, theta):
        J = np.zeros((3, 2, 2))
        J[0, 0, 0] = -1.0
        J[1, 1, 0] = 1.0
        J[2, 1, 1] = 1.0
        return J

    def random_start(self, rng):
        """Pole, zero and high-frequency gain of the given start scaled by random factors (the signs
        kept: a start with a right-half-plane zero lands in poor local minima)."""
        theta = self.initial.copy()
        a0_init, b1_init = self.initial[0], self.initial[2]
        b0_init = self.initial[1] + a0_init * b1_init
        a0 = min(max(a0_init, 1.0) * np.exp(rng.normal(0.0, 1.5)), 0.5 * self.upper[0])
        b1 = b1_init * np.exp(rng.normal(0.0, 0.7))
        b0 = b0_init * np.exp(rng.normal(0.0, 1.0)) if b0_init else rng.normal(0.0, 1.0) * abs(b1) * a0
        theta[:] = a0, b0 - a0 * b1, b1
        return self._admissible(theta)

    def describe(self, theta):
        a0, c, b1 = (float(v) for v in theta)
        return {"b1": b1, "b0": c + a0 * b1, "a0": a0, "pole_rad_s": -a0,
                "transfer": f"({b1:.6g} s + {c + a0 * b1:.6g}) / (s + {a0:.6g})"}


class StateSpaceBlock(TunableBlock):
    """An n-th order MIMO block.  A is block diagonal in 2x2 blocks [[a, b], [-b, c]] (plus one 1x1 block
    when n is odd); B, C, D are full.

    Why this form: every real 2x2 spectrum (two real poles when |a - c| > 2|b|, a complex pair otherwise) is
    reached continuously; entries are of the size of the poles (well conditioned, unlike companion forms);
    no continuous similarity transformation maps the family into itself (rotations break the diagonal
    part, scalings the skew part), so the remaining redundancy is in B and C only; Omega is affine.

    ``form="full"`` makes A a full matrix instead (HIFOO's parameterization): redundant, but at full order
    the extra freedom lets the search move between pole configurations the modal form separates.
    """

    def __init__(self, name: str, order: int, n_in: int, n_out: int, initial=None, *,
                 poles: str = "stable_or_integrating", fixed: dict | None = None, form: str = "modal"):
        if order < 1:
            raise InputError(f"block {name}: a state-space block needs order >= 1 (use a static gain for 0)")
        if form not in ("modal", "full"):
            raise InputError(f"block {name}: form must be 'modal' or 'full', got {form!r}")
        object.__setattr__(self, "form", form)
        positions: list[tuple[int, int]] = []
        object.__setattr__(self, "_positions", positions)  # frozen dataclass base
        names = []
        if form == "full":
            for i in range(order):
                for j in range(order):
                    names.append(f"A[{i},{j}]")
                    positions.append((i, j))
        else:
            for k in range(0, order - 1, 2):
                for label, pos in (("a", (k, k)), ("b", (k, k + 1)), ("c", (k + 1, k + 1))):
                    names.append(f"A{k // 2}.{label}")
                    positions.append(pos)
            if order % 2:
                names.append(f"A{order // 2}.a")
                positions.append((order - 1, order - 1))
        object.__setattr__(self, "_n_a", len(names))
        for i in range(order):
            for j in range(n_in):
                names.append(f"B[{i},{j}]")
                positions.append((i, order + j))
        for i in range(n_out):
            for j in range(order):
                names.append(f"C[{i},{j}]")
                positions.append((order + i, j))
        for i in range(n_out):
            for j in range(n_in):
                names.append(f"D[{i},{j}]")
                positions.append((order + i, order + j))
        n = len(names)
        init = self._default_start() if initial is None else np.asarray(initial, dtype=float)
        super().__init__(name, n_in, n_out, order, tuple(names), init, np.full(n, -np.inf), np.full(n, np.inf),
                         poles, fixed or {})

    def _default_start(self) -> np.ndarray:
        theta = np.zeros(len(self._positions))
        theta[: self._n_a] = [-1.0 if p[0] == p[1] else 0.0 for p in self._positions[: self._n_a]]
        return theta

    def omega(self, theta):
        om = np.zeros(self.shape)
        for (i, j), v in zip(self._positions, theta):
            om[i, j] = v
        if self.form == "modal":
            for k in range(0, self.order - 1, 2):  # the skew entry of each 2x2 block
                om[k + 1, k] = -om[k, k + 1]
        return om

    def jacobian(self, theta):
        J = _affine_jacobian(self.shape, self._positions)
        if self.form == "modal":
            for p, (i, j) in enumerate(self._positions[: self._n_a]):
                if i != j:
                    J[p, j, i] = -1.0
        return J

    def random_start(self, rng):
        theta = self.initial.copy()
        scale = np.exp(rng.normal(0.0, 1.0, self.order))
        theta[: self._n_a] = [-scale[p[0]] if p[0] == p[1] else rng.normal(0.0, 0.5) * scale[p[0]]
                              for p in self._positions[: self._n_a]]
        theta[self._n_a:] = rng.normal(size=self.n_params - self._n_a)
        return self._admissible(theta)

    @classmethod
    def from_matrices(cls, name: str, A, B, C, D, *, poles: str = "stable_or_integrating") -> StateSpaceBlock:
        """A start from any realization with diagonalizable A, brought to the block's real modal form:
        complex pairs first (each [[s, w], [-w, s]]), then the real poles two by two on the diagonal."""
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
        n = A.shape[0]
        lam, V = np.linalg.eig(A)
        cols = [c for k in np.flatnonzero(lam.imag > 0) for c in (V[:, k].real, V[:, k].imag)]
        cols += [V[:, k].real for k in np.flatnonzero(lam.imag == 0)]
        if len(cols) != n:
            raise InputError(f"block {name}: start realization has an unpaired complex pole")
        T = np.column_stack(cols)
        Am = np.linalg.solve(T, A @ T)
        full = np.block([[Am, np.linalg.solve(T, B)], [C @ T, D]])
        block = cls(name, n, B.shape[1], C.shape[0], poles=poles)
        theta = np.array([full[i, j] for i, j in block._positions])
        return cls(name, n, B.shape[1], C.shape[0], theta, poles=poles)


class PID(TunableBlock):
    """Kp + Ki / s + Kd s / (Tf s + 1) (SISO), realized with an integrator and the derivative filter:

        A = diag(0, -1/Tf), B = [1, 1]^T, C = [Ki, -Kd/Tf^2], D = Kp + Kd/Tf.
    """

    affine = False  # Kd / Tf and 1 / Tf

    def __init__(self, name: str, Kp: float = 1.0, Ki: float = 0.0, Kd: float = 0.0, Tf: float = 0.01, *,
                 Tf_min: float = 1e-4, fixed: dict | None = None):
        super().__init__(name, 1, 1, 2, ("Kp", "Ki", "Kd", "Tf"), np.array([Kp, Ki, Kd, Tf]),
                         np.array([-np.inf, -np.inf, -np.inf, Tf_min]), np.full(4, np.inf), "stable_or_integrating",
                         fixed or {})

    @property
    def needs_abscissa_constraint(self) -> bool:
        return False  # poles 0 and -1/Tf, Tf > 0 by its bound

    def omega(self, theta):
        Kp, Ki, Kd, Tf = theta
        return np.array([[0.0, 0.0, 1.0], [0.0, -1.0 / Tf, 1.0], [Ki, -Kd / Tf**2, Kp + Kd / Tf]])

    def jacobian(self, theta):
        Kp, Ki, Kd, Tf = theta
        J = np.zeros((4, 3, 3))
        J[0, 2, 2] = 1.0
        J[1, 2, 0] = 1.0
        J[2, 2, 1], J[2, 2, 2] = -1.0 / Tf**2, 1.0 / Tf
        J[3, 1, 1] = 1.0 / Tf**2
        J[3, 2, 1], J[3, 2, 2] = 2.0 * Kd / Tf**3, -Kd / Tf**2
        return J

"""The tuning problem: goals on channels of the closed loop, evaluated with their Clarke subgradients.

Closed loop in "Omega form" (Apkarian & Noll 2006, Sec. II): with the structure's static wiring absorbed
(``ControllerStructure.augment``), the tunable part is Omega = [[AK, BK], [CK, DK]] = blockdiag of the blocks'
data, and with x~ = [x; xK], v~ = [xK'; v], y~ = [xK; b]

    x~' = A0 x~ + B1~ w + B0 v~,   z = C1~ x~ + D11 w + D12~ v~,   y~ = C0 x~ + D21~ w + D0 v~,   v~ = Omega y~.

For a peak of goal T_wz at omega with singular vectors (u, v), the derivative of sigma_max is

    d sigma = Re( u^H T_zv~(j omega) dOmega T_y~w(j omega) v )

where T_zv~ is the closed loop from a signal added to v~ to z and T_y~w the one from w to y~. The
Jacobian of each block chains this to its parameters. Where the peak is simple this is the gradient;
where several peaks (or goals) are active the subdifferential is the convex hull of these gradients,
which is what the optimizer's model uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dgebal as _gebal

from indihinf.errors import InputError
from indihinf.lti.norms import STABILITY_RTOL, stability_threshold
from indihinf.synth.structured.shifted import adjoint_and_direct
from indihinf.synth.structured.peaks import ChannelPeaks, PoleGrid, modal_basis
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.structured.structure import ControllerStructure

# a goal below (1 - NEAR_GOAL) times the maximum of the soft goals (a hard goal: below 1 - NEAR_GOAL) gets no
# search for all of its peaks near its norm: its pieces sit far below the max function
NEAR_GOAL = 0.2


@dataclass(frozen=True)
class GoalChannel:
    """Where a goal's channel sits in a plant: row indices of its outputs in z, column indices of its
    inputs in w."""

    z: tuple[int, ...]
    w: tuple[int, ...]


@dataclass(frozen=True)
class Goal:
    """||T_{inputs -> outputs}||_inf * scale as a goal: soft goals are minimized (their maximum), hard ones
    kept <= 1.

    Parameters
    ----------
    name : str
        The goal's name (reported in synth.json).
    outputs : tuple of str
        Performance outputs of the channel, by name (the plant's ``z``).
    inputs : tuple of str
        Exogenous inputs of the channel, by name (the plant's ``w``).
    hard : bool
        Keep <= 1 (True) or minimize with the other soft goals (False).
    scale : float
        Factor on the channel's norm (a margin goal's 1/alpha bound is a scale).
    channel : str
        One-line label of the channel; ``inputs->outputs`` when not given.
    nominal_only : bool
        In a multi-model design, the goal counts on the nominal model alone (systune's per-goal Models).

    Examples
    --------
    >>> Goal("We_S", outputs=("z1",), inputs=("r",)).channel
    'r->z1'
    """

    name: str
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    hard: bool = False
    scale: float = 1.0
    channel: str = ""
    nominal_only: bool = False

    def __post_init__(self) -> None:
        for part in ("outputs", "inputs"):
            value = getattr(self, part)
            names = (value,) if isinstance(value, str) else tuple(value)
            if not names:
                raise InputError(f"goal {self.name}: no {part} named")
            object.__setattr__(self, part, names)
        if not self.channel:
            object.__setattr__(self, "channel", f"{','.join(self.inputs)}->{','.join(self.outputs)}")

    def resolve(self, plant: GeneralizedPlant) -> GoalChannel:
        """The channel's indices in ``plant`` (an error naming the signal the plant does not have)."""
        for part, names, have in (("output", self.outputs, plant.z), ("input", self.inputs, plant.w)):
            missing = [s for s in names if s not in have]
            if missing:
                raise InputError(f"goal {self.name}: the plant has no {part} {', '.join(missing)} "
                                 f"({part}s: {', '.join(have)})")
        return GoalChannel(z=tuple(plant.z.index(s) for s in self.outputs),
                           w=tuple(plant.w.index(s) for s in self.inputs))


@dataclass(frozen=True)
class PieceModel:
    """The pieces of the max function at one point: each active peak of each goal and each block
    constraint, with its value (a hard goal's minus 1) and gradient in the optimizer's coordinates."""

    values: np.ndarray        # (pieces,)
    goal: np.ndarray          # (pieces,) index of the piece's goal, -1 for a block constraint
    hard: np.ndarray          # (pieces,) bool
    grads: np.ndarray         # (pieces, n_free)
    goal_grads: np.ndarray    # (goals, n_free): each goal's gradient at its global peak

    @classmethod
    def empty(cls, n_goals: int, n_free: int) -> PieceModel:
        return cls(np.zeros(0), np.zeros(0, int), np.zeros(0, bool), np.zeros((0, n_free)),
                   np.zeros((n_goals, n_free)))


@dataclass(frozen=True)
class GradientFactors:
    """The factors of the gradient formula (module docstring) at one Omega: ``Bv``, ``Dzv`` from a signal added
    to v~; ``Cy``, ``Dyw`` to y~."""

    Bv: np.ndarray
    Dzv: np.ndarray
    Cy: np.ndarray
    Dyw: np.ndarray


class LoopMatrices:
    """The closed loop at one Omega (``A``, ``B``, ``C``, ``D``), and its ``factors`` (``GradientFactors``),
    computed on first use: a line-search trial only needs the loop, and about half of the evaluations build no
    model."""

    def __init__(self, problem: TuningProblem, Om: np.ndarray, E: np.ndarray, A: np.ndarray, B: np.ndarray,
                 C: np.ndarray, D: np.ndarray):
        self._problem, self._Om, self._E = problem, Om, E
        self.A, self.B, self.C, self.D = A, B, C, D
        self._factors: GradientFactors | None = None

    @property
    def factors(self) -> GradientFactors:
        if self._factors is None:
            p, Om, E = self._problem, self._Om, self._E
            F = np.linalg.inv(np.eye(Om.shape[0]) - Om @ p.D0) if p.has_D0 else np.eye(Om.shape[0])
            self._factors = GradientFactors(Bv=p.B0 @ F, Dzv=p.D12t @ F, Cy=E @ p.C0, Dyw=E @ p.D21t)
        return self._factors


@dataclass
class Evaluation:
    """Everything the optimizer needs at one parameter point x (see ``TuningProblem.evaluate``).

    Goal values are certified on construction; the model (every active peak of every goal and the block
    constraints, each a "piece" with its subgradient) is built on first use: a line search only needs the
    values of its trial points."""

    x: np.ndarray
    theta: np.ndarray
    stable: bool
    abscissa: float                       # closed-loop spectral abscissa, rad/s
    goal_values: np.ndarray               # inf when unstable
    goal_hard: np.ndarray                 # which goals are hard (<= 1)
    block_values: np.ndarray              # block constraints (<= 0 wanted): block abscissae, upper bounds
    goal_peaks: list = field(default_factory=list)   # peak frequencies per goal (warm start)
    model_source: object = None           # callable returning the PieceModel (see ``model``)
    rejected: bool = False                # evaluation stopped early: a soft goal exceeds ``reject_above``
    _model_data: PieceModel | None = None

    @property
    def soft_max(self) -> float:
        vals = self.goal_values[~self.goal_hard]
        return float(vals.max()) if vals.size else 0.0

    @property
    def hard_max(self) -> float:
        """max over hard goals of (value - 1) and over block constraints; <= 0 is feasible."""
        vals = np.concatenate([self.goal_values[self.goal_hard] - 1.0, self.block_values])
        return float(vals.max()) if vals.size else -np.inf

    @property
    def block_abscissa(self) -> float:
        return float(self.block_values.max()) if self.block_values.size else -np.inf

    @property
    def model(self) -> PieceModel:
        if self._model_data is None:
            self._model_data = self.model_source()
        return self._model_data

    def materialize(self) -> Evaluation:
        """Build the model now and drop the closure (results cross process boundaries)."""
        _ = self.model
        self.model_source = None
        return self

    @property
    def piece_values(self) -> np.ndarray:
        """Value of each piece: a goal's peak (minus 1 for a hard goal) or a block constraint."""
        return self.model.values

    @property
    def piece_goal(self) -> np.ndarray:
        """Index of the goal of each piece, -1 for a block constraint."""
        return self.model.goal

    @property
    def piece_hard(self) -> np.ndarray:
        return self.model.hard

    @property
    def piece_grads(self) -> np.ndarray:
        """Gradient of each piece (rows), in the optimizer's coordinates x."""
        return self.model.grads

    @property
    def goal_grads(self) -> np.ndarray:
        """Gradient of each goal at its global peak (rows)."""
        return self.model.goal_grads


class _Reparam:
    """theta = lo + x^2 on a lower bound, hi - x^2 on an upper-only one; only free parameters are in x.
    A parameter bounded on both sides keeps the lower mapping, and its upper bound is a hard constraint
    piece of the optimizer (a sin mapping of a wide range such as [0, 3e4] rad/s has a vanishing
    derivative near the ends and stalls the method)."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, free: np.ndarray, theta0: np.ndarray):
        self.lower, self.upper, self.free = lower, upper, free
        self.fixed_values = theta0.copy()
        lo, hi = lower[free], upper[free]
        self._upper_constraints = np.flatnonzero(np.isfinite(lo) & np.isfinite(hi))

    def to_theta(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta = self.fixed_values.copy()
        dtheta = np.ones(x.size)
        lo, hi = self.lower[self.free], self.upper[self.free]
        t = x.copy()
        only_lo = np.isfinite(lo)
        only_hi = ~np.isfinite(lo) & np.isfinite(hi)
        t[only_lo] = lo[only_lo] + x[only_lo] ** 2
        dtheta[only_lo] = 2 * x[only_lo]
        t[only_hi] = hi[only_hi] - x[only_hi] ** 2
        dtheta[only_hi] = -2 * x[only_hi]
        theta[self.free] = t
        return theta, dtheta

    def to_x(self, theta: np.ndarray) -> np.ndarray:
        th = theta[self.free]
        lo, hi = self.lower[self.free], self.upper[self.free]
        x = th.copy()
        only_lo = np.isfinite(lo)
        only_hi = ~np.isfinite(lo) & np.isfinite(hi)
        # a start on a bound would sit where d theta / d x = 0 and never move: start just inside instead
        x[only_lo] = np.sqrt(np.maximum(th[only_lo] - lo[only_lo], 1e-8 * (1 + np.abs(lo[only_lo]))))
        x[only_hi] = np.sqrt(np.maximum(hi[only_hi] - th[only_hi], 1e-8 * (1 + np.abs(hi[only_hi]))))
        return x

    def upper_constraints(self) -> np.ndarray:
        """Indices (in x) of the upper bounds handled as constraint pieces."""
        return self._upper_constraints


def _spectrum(A: np.ndarray) -> tuple[bool, np.ndarray, tuple | None]:
    """(finite, poles, modal form or None) of a closed loop's A: an overflowed loop has the pole inf and no modal
    form, an empty one no poles."""
    if not np.isfinite(A).all():
        return False, np.array([np.inf + 0j]), None
    if not A.size:
        return True, np.zeros(0, complex), None
    poles, modal = modal_basis(A)
    return True, poles, modal


class TuningProblem:
    """Goals of a structure on an augmented plant; ``evaluate(x)`` gives values and subgradients."""

    def __init__(self, plant: GeneralizedPlant, structure: ControllerStructure, goals: list[Goal], *,
                 min_decay: float = 0.0):
        if not goals:
            raise InputError("structured synthesis needs at least one goal")
        nz, nw = plant.C1.shape[0], plant.B1.shape[1]
        self.plant, self.structure, self.goals = plant, structure, list(goals)
        self.channels = [g.resolve(plant) for g in self.goals]
        self._goal_hard = np.array([g.hard for g in self.goals], dtype=bool)
        self.min_decay = float(min_decay)
        # plant modes no block sees or moves stay closed-loop poles: exempt from the decay requirement
        self.fixed_modes = fixed_modes(plant)
        nx, nk = plant.A.shape[0], structure.order
        nv, nb = plant.B2.shape[1], plant.C2.shape[0]
        self.nx, self.nk = nx, nk
        self.A0 = np.block([[plant.A, np.zeros((nx, nk))], [np.zeros((nk, nx + nk))]])
        self.B0 = np.block([[np.zeros((nx, nk)), plant.B2], [np.eye(nk), np.zeros((nk, nv))]])
        self.C0 = np.block([[np.zeros((nk, nx)), np.eye(nk)], [plant.C2, np.zeros((nb, nk))]])
        self.D0 = np.block([[np.zeros((nk, nk + nv))], [np.zeros((nb, nk)), plant.D22]])
        self.B1t = np.vstack([plant.B1, np.zeros((nk, nw))])
        self.C1t = np.hstack([plant.C1, np.zeros((nz, nk))])
        self.D12t = np.hstack([np.zeros((nz, nk)), plant.D12])
        self.D21t = np.vstack([np.zeros((nk, nw)), plant.D21])
        self.has_D0 = bool(np.any(plant.D22))
        # where each block's Omega_b sits in Omega (rows: xK' then v; cols: xK then b)
        self._slots = []
        ks = vs = bs = 0
        for blk in structure.blocks:
            n, ni, no = blk.order, blk.n_in, blk.n_out
            rows = np.concatenate([ks + np.arange(n), nk + vs + np.arange(no)]).astype(int)
            cols = np.concatenate([ks + np.arange(n), nk + bs + np.arange(ni)]).astype(int)
            self._slots.append((rows, cols))
            ks, vs, bs = ks + n, vs + no, bs + ni
        self.omega_shape = (nk + nv, nk + nb)
        lower = np.concatenate([b.lower for b in structure.blocks])
        upper = np.concatenate([b.upper for b in structure.blocks])
        free = np.concatenate([b.free for b in structure.blocks])
        self.reparam = _Reparam(lower, upper, free, structure.initial())
        # affine blocks have a constant Jacobian; keep it flattened against their slot in Omega
        self._affine_jac = [b.jacobian(b.initial).reshape(b.n_params, -1) if b.affine else None
                            for b in structure.blocks]
        self._flat_slots = [(rows[:, None] * self.omega_shape[1] + cols[None, :]).ravel() for rows, cols in self._slots]
        # each goal's channel as index arrays (z rows, w columns, and the flat D entries), built once
        self._goal_index = [(np.array(c.z, dtype=int), np.array(c.w, dtype=int),
                             (np.array(c.z, dtype=int)[:, None] * nw + np.array(c.w, dtype=int)[None, :]))
                            for c in self.channels]

    @property
    def n_free(self) -> int:
        return int(self.reparam.free.sum())

    def x_from_theta(self, theta: np.ndarray) -> np.ndarray:
        return self.reparam.to_x(np.asarray(theta, dtype=float))

    def solves_directly(self, x: np.ndarray) -> bool:
        """Whether the closed loop at ``x`` has no usable modal form, so that its peak search solves
        (j omega I - A) X = B at every frequency (with the compiled solves of ``shifted``)."""
        theta, _ = self.reparam.to_theta(np.asarray(x, dtype=float))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            A = self.closed_loop(self.omega(theta)).A
            finite, _, modal = _spectrum(A)
        return bool(finite and A.size and modal is None)

    def omega(self, theta: np.ndarray) -> np.ndarray:
        Om = np.zeros(self.omega_shape)
        flat = Om.reshape(-1)
        for blk, th, idx in zip(self.structure.blocks, self.structure.split(theta), self._flat_slots):
            flat[idx] = blk.omega(th).reshape(-1)
        return Om

    def closed_loop(self, Om: np.ndarray) -> LoopMatrices:
        """The closed loop at ``Om``; the factors of the gradient formula follow on first use (``LoopMatrices``)."""
        E = np.linalg.inv(np.eye(self.D0.shape[0]) - self.D0 @ Om) if self.has_D0 else np.eye(self.D0.shape[0])
        OmE = Om @ E
        A = self.A0 + self.B0 @ OmE @ self.C0
        B = self.B1t + self.B0 @ OmE @ self.D21t
        C = self.C1t + self.D12t @ OmE @ self.C0
        D = self.plant.D11 + self.D12t @ OmE @ self.D21t
        return LoopMatrices(self, Om, E, A=A, B=B, C=C, D=D)

    def _chain(self, G_omega: np.ndarray, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """d/dx of a function whose gradient with respect to Omega is ``G_omega``."""
        flat = G_omega.ravel()
        grads = []
        for blk, th, idx, J in zip(self.structure.blocks, self.structure.split(theta), self._flat_slots,
                                   self._affine_jac):
            Jb = J if J is not None else blk.jacobian(th).reshape(blk.n_params, -1)
            grads.append(Jb @ flat[idx])
        g = np.concatenate(grads) if grads else np.zeros(0)
        return g[self.reparam.free] * dtheta

    def _chain_many(self, G_flat: np.ndarray, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """``_chain`` of many gradients at once: the rows of ``G_flat`` are flattened d/dOmega; rows of d/dx."""
        if G_flat.shape[0] == 0:
            return np.zeros((0, dtheta.size))
        grads = []
        for blk, th, idx, J in zip(self.structure.blocks, self.structure.split(theta), self._flat_slots,
                                   self._affine_jac):
            Jb = J if J is not None else blk.jacobian(th).reshape(blk.n_params, -1)
            grads.append(G_flat[:, idx] @ Jb.T)
        g = np.hstack(grads) if grads else np.zeros((G_flat.shape[0], 0))
        return g[:, self.reparam.free] * dtheta

    def _fixed_mask(self, lam: np.ndarray) -> np.ndarray:
        """Which of the closed-loop eigenvalues ``lam`` are the plant's fixed modes (one match per mode)."""
        fixed = np.zeros(lam.size, dtype=bool)
        for mode in self.fixed_modes:
            dist = np.where(fixed, np.inf, np.abs(lam - mode))
            k = int(np.argmin(dist)) if lam.size else -1
            if k >= 0 and dist[k] <= 1e-6 * (1 + abs(mode)):
                fixed[k] = True
        return fixed

    def _decay_violated(self, poles: np.ndarray, margin: float) -> bool:
        movable = poles[~self._fixed_mask(poles)]
        return bool(movable.size and movable.real.max() >= -self.min_decay - margin)

    def _movable(self, lam, L, R):
        keep = ~self._fixed_mask(lam)
        return lam[keep], L[:, keep], R[:, keep]

    def _block_pieces(self, theta, dtheta):
        """Hard constraint pieces of the blocks: spectral abscissa of each constrained block (<= 0) and the
        upper bounds the parameter mapping leaves out ((theta - hi) / |hi| <= 0), with their gradients."""
        values, grads = [], []
        free_theta = theta[self.reparam.free]
        lower, upper = self.reparam.lower[self.reparam.free], self.reparam.upper[self.reparam.free]
        for i in self.reparam.upper_constraints():
            scale = max(upper[i] - lower[i], abs(upper[i]), 1.0)
            g = np.zeros(dtheta.size)
            g[i] = dtheta[i] / scale
            values.append(float((free_theta[i] - upper[i]) / scale))
            grads.append(g)
        for k, (blk, th) in enumerate(zip(self.structure.blocks, self.structure.split(theta))):
            if not blk.needs_abscissa_constraint:
                continue
            A_b = blk.split(th)[0]
            lam, L, R = _eig_left_right(A_b)
            rows, cols = self._slots[k]
            top = lam.real.max()
            # every pole near the block's abscissa is a piece: when two tie, the max switches between them
            for i in np.flatnonzero((lam.real >= top - 0.1 * max(1.0, abs(top))) & (lam.imag >= 0)):
                G_omega = np.zeros(self.omega_shape)
                G_omega[np.ix_(rows[: blk.order], cols[: blk.order])] = _abscissa_gradient(L[:, i], R[:, i])
                values.append(float(lam[i].real))
                grads.append(self._chain(G_omega, theta, dtheta))
        return values, grads

    def evaluate(self, x: np.ndarray, warm: list | None = None, reject_above: float = np.inf,
                 goal_order=None) -> Evaluation:
        """Goal values at x (certified), the model on demand. With ``reject_above``, stop as soon as a soft
        goal is known to exceed it (``rejected``; a line search needs no more); ``goal_order`` says which
        goals to try first (the largest at the current point)."""
        # trial points of a line search can be wild: overflow there just makes the point unacceptable
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._evaluate(x, warm, reject_above, goal_order)

    def _evaluate(self, x: np.ndarray, warm: list | None, reject_above: float = np.inf,
                  goal_order=None) -> Evaluation:
        theta, dtheta = self.reparam.to_theta(np.asarray(x, dtype=float))
        cl = self.closed_loop(self.omega(theta))
        A = cl.A
        finite, poles, modal = _spectrum(A)
        alpha = float(poles.real.max()) if poles.size else -np.inf
        n_goals, nxf = len(self.goals), x.size
        b_vals, b_grads = self._block_pieces(theta, dtheta)
        goal_hard = self._goal_hard.copy()
        # a pole on the axis up to rounding counts as unstable (the norm would be infinite or meaningless)
        margin = _stability_margin(A) if poles.size and finite else 0.0
        if alpha >= -margin or (self.min_decay > 0 and self._decay_violated(poles, margin)):
            return Evaluation(x=x, theta=theta, stable=False, abscissa=alpha, goal_values=np.full(n_goals, np.inf),
                              goal_hard=goal_hard, block_values=np.array(b_vals),
                              _model_data=PieceModel.empty(n_goals, nxf))
        channels = [None] * n_goals
        pole_grid = PoleGrid.of(poles)
        for k in (goal_order if goal_order is not None else range(n_goals)):
            goal = self.goals[k]
            zi, wi, zw = self._goal_index[k]
            Bg, Cg, Dg = cl.B[:, wi], goal.scale * cl.C[zi], goal.scale * cl.D.take(zw)
            peaks = ChannelPeaks(A, Bg, Cg, Dg, poles, warm[k] if warm else (), modal=modal,
                                 stop_above=np.inf if goal.hard else reject_above, certify=False, pole_grid=pole_grid)
            if peaks.exceeded:
                return self._rejected(x, theta, alpha, goal_hard, b_vals, k, peaks.value)
            channels[k] = (zi, wi, Bg, Cg, peaks)
        # every goal is bounded below by its located peaks; now certify them (a trial that one lower bound
        # already rejects needs no level set)
        for k in (goal_order if goal_order is not None else range(n_goals)):
            value = channels[k][4].certify()
            if value > reject_above and not self.goals[k].hard:
                return self._rejected(x, theta, alpha, goal_hard, b_vals, k, value)
        goal_values = np.array([c[4].value for c in channels])

        def model():
            return self._model(theta, dtheta, cl, poles, modal, channels, b_vals, b_grads, nxf)

        return Evaluation(x=x, theta=theta, stable=True, abscissa=alpha, goal_values=goal_values, goal_hard=goal_hard,
                          block_values=np.array(b_vals), goal_peaks=[c[4].warm for c in channels],
                          model_source=model)

    def _rejected(self, x, theta, alpha, goal_hard, b_vals, k, value) -> Evaluation:
        """A trial point whose goal ``k`` is known to exceed the line search's threshold (``value``)."""
        values = np.full(len(self.goals), np.inf)
        values[k] = value
        return Evaluation(x=x, theta=theta, stable=True, abscissa=alpha, goal_values=values,
                          goal_hard=goal_hard, block_values=np.array(b_vals), rejected=True)

    def _model(self, theta, dtheta, cl: LoopMatrices, poles, modal, channels, b_vals, b_grads, nxf) -> PieceModel:
        """Every piece of the max function with its subgradient (formula of the module docstring)."""
        factors = cl.factors
        A, Bv, Dzv, Cy, Dyw = cl.A, factors.Bv, factors.Dzv, factors.Cy, factors.Dyw
        values, owner, hard, outers, principal = [], [], [], [], []
        goal_grads = np.zeros((len(self.goals), nxf))
        A_real = np.ascontiguousarray(A, dtype=np.float64)
        if modal is not None:  # gradient factors in modal coordinates: no linear solve per piece
            _, V, Vinv, _ = modal
            VinvBv, CyV = Vinv @ Bv, Cy @ V
        soft = [c[4].value for goal, c in zip(self.goals, channels) if not goal.hard]
        soft_max = max(soft) if soft else 0.0
        for k, (goal, (zi, wi, Bg, Cg, channel)) in enumerate(zip(self.goals, channels)):
            Dz, Dw = goal.scale * Dzv[zi], Dyw[:, wi]
            if modal is not None:
                CgV, VinvBg = Cg @ V, Vinv @ Bg
            # all peaks near the norm only where the goal is near the maximum (hard: near its limit)
            near = channel.value >= (1 - NEAR_GOAL) * (1.0 if goal.hard else soft_max)
            for j, pk in enumerate(channel.model_peaks(near)):
                finite = np.isfinite(pk.omega)
                solves = finite and modal is None
                r = 1.0 / (1j * pk.omega - poles) if finite and modal is not None else None
                for d, (value, u, v) in enumerate(pk.directions):
                    if r is not None:
                        a = ((u.conj() @ CgV) * r) @ VinvBv + u.conj() @ Dz
                        b = CyV @ (r * (VinvBg @ v)) + Dw @ v
                    elif solves:   # (j omega I - A)^-T C_g^T conj(u) and (j omega I - A)^-1 B_g v
                        left, right, regular = adjoint_and_direct(A_real, float(pk.omega),
                                                                          (u.conj() @ Cg).astype(complex),
                                                                          (Bg @ v).astype(complex))
                        if not regular:
                            raise np.linalg.LinAlgError("Singular matrix")
                        a = left @ Bv + u.conj() @ Dz
                        b = Cy @ right + Dw @ v
                    else:
                        a, b = u.conj() @ Dz, Dw @ v
                    if j == 0 and d == 0:
                        principal.append(len(outers))
                    outers.append(np.real(np.outer(a, b)))
                    values.append(value - (1.0 if goal.hard else 0.0))
                    owner.append(k)
                    hard.append(goal.hard)
        grads = self._chain_many(np.array(outers).reshape(len(outers), Bv.shape[1] * Cy.shape[0]), theta, dtheta)
        goal_grads[[owner[i] for i in principal]] = grads[principal]
        values += b_vals
        owner += [-1] * len(b_vals)
        hard += [True] * len(b_vals)
        grads = np.vstack([grads, np.array(b_grads).reshape(len(b_grads), nxf)])
        return PieceModel(values=np.array(values), goal=np.array(owner, dtype=int), hard=np.array(hard, dtype=bool),
                          grads=grads, goal_grads=goal_grads)

    def abscissa_pieces(self, x: np.ndarray, active: float = 0.1) -> tuple[np.ndarray, np.ndarray, float]:
        """Real parts of the rightmost closed-loop poles (within ``active`` x scale) and their gradients:
        the pieces of the stabilization phase; and the abscissa ``evaluate`` needs for stability."""
        theta, dtheta = self.reparam.to_theta(np.asarray(x, dtype=float))
        cl = self.closed_loop(self.omega(theta))
        A, Bv, Cy = cl.A, cl.factors.Bv, cl.factors.Cy
        if not np.all(np.isfinite(A)):
            return np.array([np.inf]), np.zeros((1, x.size)), -self.min_decay
        lam, L, R = _eig_left_right(A)
        lam, L, R = self._movable(lam, L, R)
        if lam.size == 0:
            return np.array([-np.inf]), np.zeros((1, x.size)), -self.min_decay
        alpha = lam.real.max()
        tol = active * max(1.0, abs(alpha))
        vals, grads = [], []
        for i in np.flatnonzero(lam.real >= alpha - tol):
            if lam[i].imag < 0:
                continue
            # d lambda = l^H dA r / (l^H r) and dA = Bv dOmega Cy
            l, r = L[:, i], R[:, i]
            scale = np.vdot(l, r)
            G_omega = np.real(np.outer((l.conj() @ Bv), (Cy @ r)) / scale)
            vals.append(float(lam[i].real))
            grads.append(self._chain(G_omega, theta, dtheta))
        # the stabilization phase aims a little beyond the threshold that evaluate() applies
        needed = -self.min_decay - 10 * stability_threshold(A)
        return np.array(vals), np.array(grads).reshape(len(vals), x.size), needed


def _stability_margin(A: np.ndarray) -> float:
    """``lti.norms.stability_threshold(A)`` (STABILITY_RTOL times the 1-norm of the balanced A) by the same
    LAPACK balancing (xGEBAL, scaling only), without scipy's wrapper around it: once per evaluation."""
    balanced = _gebal(A, scale=1, permute=0)[0]
    return STABILITY_RTOL * float(np.abs(balanced).sum(axis=0).max())


def fixed_modes(plant: GeneralizedPlant) -> np.ndarray:
    """Eigenvalues of the plant that no tuned block can reach (uncontrollable from the block outputs) or
    see (unobservable from the block inputs): PBH test on the balanced plant, so that badly scaled plants
    (COMPleib PAS: entries 1 to 3e5) are not misjudged."""
    from scipy.linalg import matrix_balance

    n = plant.A.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    _, (t, _) = matrix_balance(plant.A, permute=False, separate=True)
    A = plant.A * (1 / t)[:, None] * t[None, :]
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    B, C = plant.B2 / t[:, None], plant.C2 * t[None, :]
    B = B * (scale / max(np.linalg.norm(B, 2), 1e-300)) if B.size else B
    C = C * (scale / max(np.linalg.norm(C, 2), 1e-300)) if C.size else C
    out = []
    for lam in np.linalg.eigvals(A):
        M = lam * np.eye(n) - A
        ctrb = np.linalg.svd(np.hstack([M, B]), compute_uv=False)[-1]
        obsv = np.linalg.svd(np.vstack([M, C]), compute_uv=False)[-1]
        if min(ctrb, obsv) < 1e-9 * scale:
            out.append(lam)
    return np.array(out, dtype=complex)


def _eig_left_right(A: np.ndarray):
    from scipy.linalg import eig

    lam, L, R = eig(A, left=True, right=True)
    return lam, L, R


def _abscissa_gradient(l: np.ndarray, r: np.ndarray) -> np.ndarray:
    return np.real(np.outer(l.conj(), r) / np.vdot(l, r))


class MultiModelProblem:
    """The same structure on several plants (systune over a plant array): each model carries its goals (all of
    them, or those that apply to it), so the soft maximum is the worst soft goal over every model and a hard
    goal must hold on each model it applies to.

    The evaluations list the goals model after model (``offsets[m]`` is where model m's start); the block
    constraints depend on the parameters alone and are taken once. The interface is ``TuningProblem``'s (the
    optimizer cannot tell).

    Parameters
    ----------
    problems : list of TuningProblem
        One per model, built with the same structure (the first is the nominal model).
    """

    def __init__(self, problems: list[TuningProblem]):
        if not problems:
            raise InputError("multi-model tuning needs at least one model")
        first = problems[0]
        if any(p.structure is not first.structure for p in problems[1:]):
            raise InputError("multi-model tuning: every model must carry the same structure")
        self.problems = list(problems)
        self.structure, self.reparam, self.min_decay = first.structure, first.reparam, first.min_decay
        self.goals = [g for p in problems for g in p.goals]
        self.offsets = np.cumsum([0] + [len(p.goals) for p in problems])
        self.owner = np.repeat(np.arange(len(problems)), [len(p.goals) for p in problems])
        self.fixed_modes = np.concatenate([p.fixed_modes for p in problems])

    @property
    def n_free(self) -> int:
        return self.problems[0].n_free

    def x_from_theta(self, theta: np.ndarray) -> np.ndarray:
        return self.problems[0].x_from_theta(theta)

    def solves_directly(self, x: np.ndarray) -> bool:
        return any(p.solves_directly(x) for p in self.problems)

    def evaluate(self, x: np.ndarray, warm: list | None = None, reject_above: float = np.inf,
                 goal_order=None) -> Evaluation:
        """As ``TuningProblem.evaluate``; the models whose goals come first in ``goal_order`` are evaluated
        first, so that a trial point of a line search is rejected on its worst model."""
        n_all, off = len(self.goals), self.offsets
        order = list(range(len(self.problems)))
        if goal_order is not None:
            order = list(dict.fromkeys(int(self.owner[k]) for k in goal_order))
            order += [m for m in range(len(self.problems)) if m not in order]
        goal_hard = np.array([g.hard for g in self.goals], dtype=bool)
        evaluations: dict[int, Evaluation] = {}
        for m in order:
            lo, hi = off[m], off[m + 1]
            sub_order = None if goal_order is None else [int(k) - lo for k in goal_order if lo <= k < hi]
            ev = self.problems[m].evaluate(x, warm[lo:hi] if warm else None, reject_above, sub_order)
            if not ev.stable or ev.rejected:
                values = np.full(n_all, np.inf)
                values[lo:hi] = ev.goal_values
                return Evaluation(x=ev.x, theta=ev.theta, stable=ev.stable, abscissa=ev.abscissa, goal_values=values,
                                  goal_hard=goal_hard, block_values=ev.block_values, rejected=ev.rejected,
                                  _model_data=PieceModel.empty(n_all, ev.x.size))
            evaluations[m] = ev
        evs = [evaluations[m] for m in range(len(self.problems))]

        def model() -> PieceModel:
            parts = [ev.model for ev in evs]
            keep = [np.ones(p.values.size, bool) if m == 0 else p.goal >= 0 for m, p in enumerate(parts)]
            return PieceModel(
                values=np.concatenate([p.values[k] for p, k in zip(parts, keep)]),
                goal=np.concatenate([np.where(p.goal[k] >= 0, p.goal[k] + off[m], -1)
                                     for m, (p, k) in enumerate(zip(parts, keep))]),
                hard=np.concatenate([p.hard[k] for p, k in zip(parts, keep)]),
                grads=np.vstack([p.grads[k] for p, k in zip(parts, keep)]),
                goal_grads=np.vstack([p.goal_grads for p in parts]))

        return Evaluation(x=evs[0].x, theta=evs[0].theta, stable=True, abscissa=max(ev.abscissa for ev in evs),
                          goal_values=np.concatenate([ev.goal_values for ev in evs]), goal_hard=goal_hard,
                          block_values=evs[0].block_values, goal_peaks=[pk for ev in evs for pk in ev.goal_peaks],
                          model_source=model)

    def abscissa_pieces(self, x: np.ndarray, active: float = 0.1) -> tuple[np.ndarray, np.ndarray, float]:
        """The rightmost poles of every model (the stabilization phase stabilizes them all)."""
        parts = [p.abscissa_pieces(x, active) for p in self.problems]
        return (np.concatenate([v for v, _, _ in parts]), np.vstack([g for _, g, _ in parts]),
                min(t for _, _, t in parts))

"""A controller structure: tunable blocks wired to the plant's measurements and to each other by name.

Each block input and each plant input u is a linear combination of signals, written as text:
``"e"``, ``"K_mu - rate"``, ``"2*e + 0.5*rate"``. Signal names are the plant's measurements y and the
block names (a block's name is its output). The paper's cascade K(s) = K_Omega(s) [K_mu(s), -1] is

    blocks:  K_mu <- "e",  K_Omega <- "K_mu - rate";   u:  nu <- "K_Omega"

and the PD is the same wiring with static blocks. For optimization the static wiring is absorbed into an
augmented plant whose "controller" is blockdiag(blocks) (the form systune uses), so every structure is
tuned by the same code.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from indihinf.errors import DesignError, InputError
from indihinf.lti.plant import GeneralizedPlant
from indihinf.lti.controller import Controller
from indihinf.synth.structured.blocks import TunableBlock

_TERM = re.compile(r"\s*([+-])?\s*(?:(\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)\s*\*\s*)?"
                   r"([A-Za-z_][A-Za-z0-9_]*)\s*")


def parse_combination(text: str, known: tuple[str, ...], where: str) -> dict[str, float]:
    """``"K_mu - rate"`` -> {"K_mu": 1.0, "rate": -1.0}; names must be in ``known``."""
    terms: dict[str, float] = {}
    pos = 0
    text = text.strip()
    if not text:
        raise InputError(f"{where}: empty signal expression")
    while pos < len(text):
        m = _TERM.match(text, pos)
        if not m or m.end() == pos or (pos > 0 and m.group(1) is None):
            raise InputError(f"{where}: cannot read {text!r} at {text[pos:]!r} (expected e.g. 'K_mu - rate' or "
                             "'2*e + 0.5*rate')")
        sign = -1.0 if m.group(1) == "-" else 1.0
        coef = float(m.group(2)) if m.group(2) else 1.0
        name = m.group(3)
        if name not in known:
            raise InputError(f"{where}: unknown signal {name!r} (known: {', '.join(known)})")
        terms[name] = terms.get(name, 0.0) + sign * coef
        pos = m.end()
    return terms


@dataclass(frozen=True)
class ControllerStructure:
    blocks: tuple[TunableBlock, ...]
    block_inputs: dict[str, str]   # block name -> expression
    outputs: dict[str, str]        # plant input u name -> expression
    measurements: tuple[str, ...]  # the plant's y, the controller's inputs in order

    def __post_init__(self) -> None:
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise InputError(f"controller structure: block names must be unique, got {names}")
        clash = set(names) & set(self.measurements)
        if clash:
            raise InputError(f"controller structure: block name {sorted(clash)[0]!r} is also a measured signal")
        for b in self.blocks:
            if b.name not in self.block_inputs:
                raise InputError(f"controller structure: block {b.name!r} has no input (say what feeds it)")
        extra = set(self.block_inputs) - set(names)
        if extra:
            raise InputError(f"controller structure: input given for unknown block {sorted(extra)[0]!r}")

    @property
    def n_params(self) -> int:
        return sum(b.n_params for b in self.blocks)

    @property
    def order(self) -> int:
        return sum(b.order for b in self.blocks)

    def _wiring(self, u_names: tuple[str, ...]):
        """Wy, Wv (block inputs from y and v) and Uy, Uv (plant inputs from y and v)."""
        known = tuple(self.measurements) + tuple(b.name for b in self.blocks)
        ny = len(self.measurements)
        v_index, b_index = {}, {}
        nv = nb = 0
        for blk in self.blocks:
            v_index[blk.name] = (nv, blk.n_out)
            b_index[blk.name] = (nb, blk.n_in)
            nv += blk.n_out
            nb += blk.n_in
        Wy, Wv = np.zeros((nb, ny)), np.zeros((nb, nv))
        Uy, Uv = np.zeros((len(u_names), ny)), np.zeros((len(u_names), nv))

        def fill(row_y, row_v, terms, width, where):
            for name, coef in terms.items():
                if name in self.measurements:
                    if width != 1:
                        raise InputError(f"{where}: a {width}-input block must be fed all measurements ('y')")
                    row_y[0, self.measurements.index(name)] += coef
                else:
                    start, size = v_index[name]
                    if size != width:
                        raise InputError(f"{where}: block {name!r} has {size} outputs, the input needs {width}")
                    row_v[:, start:start + size] += coef * np.eye(size)

        for blk in self.blocks:
            start, size = b_index[blk.name]
            where = f"controller structure, input of block {blk.name!r}"
            expr = self.block_inputs[blk.name]
            if expr.strip() == "y":
                if size != ny:
                    raise InputError(f"{where}: 'y' is {ny} measurements but the block has {size} inputs")
                Wy[start:start + size] = np.eye(ny)
                continue
            fill(Wy[start:start + size], Wv[start:start + size], parse_combination(expr, known, where), size, where)
        for name in self.outputs:
            if name not in u_names:
                raise InputError(f"controller structure: output {name!r} is not a plant input "
                                 f"(plant inputs: {', '.join(u_names)})")
        for k, name in enumerate(u_names):
            if name not in self.outputs:
                raise InputError(f"controller structure: plant input {name!r} is not driven (add it to the outputs)")
            where = f"controller structure, output {name!r}"
            expr = self.outputs[name]
            terms = parse_combination(expr, known, where)
            for sig, coef in terms.items():
                if sig in self.measurements:
                    Uy[k, self.measurements.index(sig)] += coef
                else:
                    start, size = v_index[sig]
                    if size == 1:
                        Uv[k, start] += coef
                    elif size == len(u_names):  # a block driving every plant input: u_k is its k-th output
                        Uv[k, start + k] += coef
                    else:
                        raise InputError(f"{where}: block {sig!r} has {size} outputs for {len(u_names)} plant inputs")
        return Wy, Wv, Uy, Uv

    def augment(self, plant: GeneralizedPlant) -> GeneralizedPlant:
        """Absorb the static wiring into the plant (see the module docstring): the result has inputs
        [w; v] (v: the block outputs) and outputs [z; b] (b: the block inputs); its D22 is the wiring from
        block outputs to block inputs."""
        if tuple(plant.y) != tuple(self.measurements):
            raise InputError(f"controller structure reads measurements {list(self.measurements)} but the plant "
                             f"measures {list(plant.y)}")
        Wy, Wv, Uy, Uv = self._wiring(tuple(plant.u))
        A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
        M = np.eye(plant.ny) - D22 @ Uy
        if np.linalg.cond(M) > 1e12:
            raise DesignError("controller structure: the direct feedthrough from y to u closes an algebraic loop "
                              "with the plant's D22 (I - D22 Uy is singular)")
        Minv = np.linalg.inv(M)
        u_x, u_w, u_v = Uy @ Minv @ C2, Uy @ Minv @ D21, Uy @ Minv @ D22 @ Uv + Uv
        outputs = tuple(b.name if b.n_out == 1 else f"{b.name}[{i}]" for b in self.blocks for i in range(b.n_out))
        inputs = tuple(f"in:{b.name}" if b.n_in == 1 else f"in:{b.name}[{i}]" for b in self.blocks
                       for i in range(b.n_in))
        return GeneralizedPlant(
            A=A + B2 @ u_x, B1=B1 + B2 @ u_w, B2=B2 @ u_v,
            C1=C1 + D12 @ u_x, C2=Wy @ Minv @ C2,
            D11=D11 + D12 @ u_w, D12=D12 @ u_v, D21=Wy @ Minv @ D21, D22=Wy @ Minv @ D22 @ Uv + Wv,
            w=plant.w, u=outputs, z=plant.z, y=inputs)

    def split(self, theta: np.ndarray) -> list[np.ndarray]:
        out, k = [], 0
        for b in self.blocks:
            out.append(theta[k:k + b.n_params])
            k += b.n_params
        return out

    def initial(self) -> np.ndarray:
        return np.concatenate([b.initial for b in self.blocks]) if self.blocks else np.zeros(0)

    def controller(self, theta: np.ndarray, u_names: tuple[str, ...]) -> Controller:
        """The tuned controller as one state-space u = K(s) y (inputs in measurement order)."""
        Wy, Wv, Uy, Uv = self._wiring(u_names)
        parts = [b.split(t) for b, t in zip(self.blocks, self.split(theta))]
        AK = _blockdiag([p[0] for p in parts])
        BK = _blockdiag([p[1] for p in parts], rows=[b.order for b in self.blocks], cols=[b.n_in for b in self.blocks])
        CK = _blockdiag([p[2] for p in parts], rows=[b.n_out for b in self.blocks], cols=[b.order for b in self.blocks])
        DK = _blockdiag([p[3] for p in parts], rows=[b.n_out for b in self.blocks], cols=[b.n_in for b in self.blocks])
        N = np.eye(Wv.shape[0]) - Wv @ DK
        if np.linalg.cond(N) > 1e12:
            raise DesignError("controller structure: the blocks' feedthroughs form an algebraic loop")
        Ninv = np.linalg.inv(N)
        A = AK + BK @ Ninv @ Wv @ CK
        B = BK @ Ninv @ Wy
        Cv = CK + DK @ Ninv @ Wv @ CK
        Dv = DK @ Ninv @ Wy
        return Controller(A=A, B=B, C=Uv @ Cv, D=Uy + Uv @ Dv, inputs=self.measurements, outputs=tuple(u_names))


def _blockdiag(mats, rows=None, cols=None) -> np.ndarray:
    rows = rows if rows is not None else [m.shape[0] for m in mats]
    cols = cols if cols is not None else [m.shape[1] for m in mats]
    out = np.zeros((sum(rows), sum(cols)))
    r = c = 0
    for m, nr, nc in zip(mats, rows, cols):
        out[r:r + nr, c:c + nc] = np.asarray(m).reshape(nr, nc)
        r += nr
        c += nc
    return out


def output_feedback_structure(plant: GeneralizedPlant, order: int, form: str = "modal") -> ControllerStructure:
    """u = K(s) y with one block K of the given order (0: static output feedback), for plant files;
    ``form`` is the state-space block's parameterization of A (blocks.StateSpaceBlock)."""
    from indihinf.synth.structured.blocks import StateSpaceBlock, StaticGain

    if order < 0:
        raise InputError(f"--order {order}: the order must be >= 0")
    block = StaticGain("K", plant.ny, plant.nu) if order == 0 else \
        StateSpaceBlock("K", order, plant.ny, plant.nu, poles="any", form=form)
    return ControllerStructure((block,), {"K": "y"}, {u: "K" for u in plant.u}, tuple(plant.y))

"""The cascade K(s) = K_Omega(s) [K_mu(s) e - rate] of two first-order blocks, as autopilot firmware runs it.

Paparazzi's H-infinity modules run one scalar first-order block per loop level and axis, each as
``y = C x + D u; x = A x + B u`` (output first), at the loop rate and in float32:

* outer block (``p``): error -> rate setpoint (attitude: q_x of the error quaternion; guidance: position
  error in m);
* inner block (``d``): rate error (setpoint - measured) -> the INDI virtual input nu (angular acceleration in
  rad/s^2, or acceleration in m/s^2).

The design's controller has the inputs ``e`` (the angle or position error) and ``rate``. The attitude
firmware feeds q_x, which is sin(phi_err / 2) ~ phi_err / 2, so the outer block's input gains (B, D) carry
the factor 2 (``error_scale``). Each block is discretized on its own by Tustin: the bilinear map is a
substitution of s, so the cascade of the discretized blocks has exactly the transfer function of the
discretized cascade (the design's discrete controller), whatever the realization.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from indihinf.errors import InputError
from indihinf.lti.controller import Controller
from indihinf.lti.discretize import tustin
from indihinf.synth.synthfile import SynthFile

CASCADE_TEXT = ("nu = K_Omega(s) [K_mu(s) e - rate] with K_mu, K_Omega first-order (b1 s + b0)/(s + a0) or "
                "static blocks")
# relative frequency-response mismatch above which the blocks are not the controller they were read with
BLOCKS_MATCH_TOL = 1e-8


@dataclass(frozen=True)
class ScalarBlock:
    """One first-order (or static, ``order`` 0) block x' = A x + B u, y = C x + D u; ``dt`` 0 is continuous."""

    name: str
    A: float
    B: float
    C: float
    D: float
    order: int
    dt: float = 0.0

    def with_input_gain(self, gain: float) -> ScalarBlock:
        return ScalarBlock(self.name, self.A, self.B * gain, self.C, self.D * gain, self.order, self.dt)


@dataclass(frozen=True)
class Cascade:
    """The two continuous blocks of a cascaded controller: ``outer`` of e, ``inner`` of (outer - rate)."""

    controller: str
    outer: ScalarBlock
    inner: ScalarBlock

    def to_controller(self) -> Controller:
        """The 2-state (or static) continuous controller with inputs (e, rate), for the cross-check."""
        return _series(self.outer, self.inner, 1.0, self.outer.B, dt=0.0)


@dataclass(frozen=True)
class FirmwareCascade:
    """The exported blocks, in the firmware's convention.

    Parameters
    ----------
    outer, inner : ScalarBlock
        Discrete blocks (A, B, C, D as the firmware's Ap..Dp and Ad..Dd).
    error_scale : float
        e = error_scale x the outer block's firmware input (2 for the attitude loop's q_x, 1 for guidance).
    dt : float
        Sample time, s.
    """

    outer: ScalarBlock
    inner: ScalarBlock
    error_scale: float
    dt: float

    def to_controller(self, outer_state_gain: float | None = None) -> Controller:
        """The equivalent 2-state discrete controller of (e, rate), as synth.json holds it.

        ``outer_state_gain`` replaces the B of the outer block's state update only (the output keeps using
        the block's D): the guidance firmware's x axis updates that state with the inner block's B.
        """
        b_state = self.outer.B if outer_state_gain is None else outer_state_gain
        return _series(self.outer, self.inner, 1.0 / self.error_scale, b_state, dt=self.dt)

    def run(self, e: np.ndarray, rate: np.ndarray, dtype=np.float32, outer_state_gain: float | None = None):
        """The firmware's arithmetic, sample by sample, in ``dtype``: returns nu (and the rate setpoint).

        Parameters
        ----------
        e, rate : numpy.ndarray
            The design's inputs (angle or position error, measured rate), one value per sample.
        dtype : numpy dtype
            float32 is the autopilot's float.
        outer_state_gain : float, optional
            See ``to_controller``.

        Returns
        -------
        FirmwareRun
        """
        f = np.dtype(dtype).type
        Ap, Bp, Cp, Dp = (f(v) for v in (self.outer.A, self.outer.B, self.outer.C, self.outer.D))
        Bx = Bp if outer_state_gain is None else f(outer_state_gain)
        Ad, Bd, Cd, Dd = (f(v) for v in (self.inner.A, self.inner.B, self.inner.C, self.inner.D))
        err = (np.asarray(e, dtype=float) / self.error_scale).astype(dtype)
        rate = np.asarray(rate, dtype=dtype)
        nu = np.zeros(len(err), dtype=dtype)
        sp = np.zeros(len(err), dtype=dtype)
        xp, xd = f(0), f(0)
        for k in range(len(err)):
            sp[k] = Cp * xp + Dp * err[k]   # output first, then the state, as the firmware
            xp = Ap * xp + Bx * err[k]
            rate_err = sp[k] - rate[k]
            nu[k] = Cd * xd + Dd * rate_err
            xd = Ad * xd + Bd * rate_err
        return FirmwareRun(nu=nu, rate_setpoint=sp)


@dataclass(frozen=True)
class FirmwareRun:
    nu: np.ndarray
    rate_setpoint: np.ndarray


def _series(outer: ScalarBlock, inner: ScalarBlock, e_gain: float, b_state: float, dt: float) -> Controller:
    """nu = inner(outer(e_gain e) - rate) as one state space; states [outer, inner] (the static ones dropped)."""
    Ap, Bp, Cp, Dp = outer.A, b_state * e_gain, outer.C, outer.D * e_gain
    Ad, Bd, Cd, Dd = inner.A, inner.B, inner.C, inner.D
    A = np.array([[Ap, 0.0], [Bd * Cp, Ad]])
    B = np.array([[Bp, 0.0], [Bd * Dp, -Bd]])
    C = np.array([[Dd * Cp, Cd]])
    D = np.array([[Dd * Dp, -Dd]])
    keep = [i for i, blk in enumerate((outer, inner)) if blk.order]
    return Controller(A=A[np.ix_(keep, keep)], B=B[keep], C=C[:, keep], D=D, inputs=("e", "rate"),
                      outputs=("nu",), dt=dt)


def _block_from_parameters(name: str, kind: str, params: dict, where: str) -> ScalarBlock:
    try:
        if kind == "gain":
            return ScalarBlock(name, 0.0, 0.0, 0.0, float(params["k"]), order=0)
        b1, b0, a0 = float(params["b1"]), float(params["b0"]), float(params["a0"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}.synthesis.blocks.{name}: missing or non-numeric parameters "
                         f"({'k' if kind == 'gain' else 'b1, b0, a0'}); rerun 'indihinf synth'") from None
    # (b1 s + b0)/(s + a0) = b1 + (b0 - a0 b1)/(s + a0)
    return ScalarBlock(name, -a0, 1.0, b0 - a0 * b1, b1, order=1)


def _expression(text: str) -> str:
    return re.sub(r"\s+", "", str(text))


def _structure_text(entry: dict, cfg: dict | None) -> str:
    """What the controller is, for a refusal: its structure and order, or its blocks."""
    if entry.get("structure") == "full":
        return f"a full-order controller (order {entry.get('order')})"
    described = (entry.get("synthesis") or {}).get("structure")
    if described:
        return f"'{described}'"
    if cfg:
        return "'" + "; ".join(f"{n} = {b.get('type')} of ({b.get('input')})"
                               for n, b in cfg.get("blocks", {}).items()) + f"; nu = {cfg.get('output')}'"
    return f"of structure '{entry.get('structure')}' (order {entry.get('order')})"


def read_cascade(synth: SynthFile, name: str, target: str) -> Cascade:
    """The two blocks of controller ``name``, checked against its continuous realization.

    Parameters
    ----------
    synth : SynthFile
        The design's synth.json.
    name : str
        The controller: ``pd`` or a structured controller whose config section has exactly an outer block
        of ``e`` and an inner block of ``<outer> - rate`` driving nu, each ``gain`` or ``first_order``.
    target : str
        The export target, named in the refusal.

    Returns
    -------
    Cascade

    Raises
    ------
    InputError
        One line naming the structure the target accepts, for any other controller (full-order, PID, a
        block of higher order, another wiring); or blocks that do not reproduce the stored controller.
    """
    entry = synth.entry(name, "--controller")
    where = f"{synth.path}: controllers.{name}"
    structure = entry.get("structure")
    config = synth.config.get("controllers", {})
    cfg = config.get("structured", {}).get(name) if structure == "structured" else None

    def refuse() -> InputError:
        return InputError(f"--target {target}: controller '{name}' is {_structure_text(entry, cfg)}; "
                          f"{target} accepts only the cascade {CASCADE_TEXT} (use --target c-header or json)")

    if structure == "pd":
        pd = config.get("pd")
        if not isinstance(pd, dict) or "K_angle" not in pd or "K_rate" not in pd:
            raise InputError(f"{where}: the design config has no controllers.pd gains K_angle, K_rate")
        cascade = Cascade(name, ScalarBlock("K_angle", 0.0, 0.0, 0.0, float(pd["K_angle"]), 0),
                          ScalarBlock("K_rate", 0.0, 0.0, 0.0, float(pd["K_rate"]), 0))
    elif structure == "structured" and isinstance(cfg, dict):
        blocks = cfg.get("blocks", {})
        outer = [n for n, b in blocks.items() if _expression(b.get("input")) == "e"]
        if len(blocks) != 2 or len(outer) != 1:
            raise refuse()
        inner = next(n for n in blocks if n != outer[0])
        if (_expression(blocks[inner].get("input")) != f"{outer[0]}-rate" or _expression(cfg.get("output")) != inner
                or any(b.get("type") not in ("gain", "first_order") for b in blocks.values())):
            raise refuse()
        params = (entry.get("synthesis") or {}).get("blocks", {})
        cascade = Cascade(name, *(_block_from_parameters(n, blocks[n]["type"], params.get(n, {}), where)
                                  for n in (outer[0], inner)))
    else:
        raise refuse()
    _check_against(cascade.to_controller(), synth.controller(name, "continuous", where="--controller"), where, name)
    return cascade


def _frequency_response(K: Controller, s: np.ndarray) -> np.ndarray:
    n = K.order
    out = np.empty((len(s), K.D.shape[1]), dtype=complex)
    for i, si in enumerate(s):
        out[i] = (K.D + (K.C @ np.linalg.solve(si * np.eye(n) - K.A, K.B) if n else 0.0))[0]
    return out


def _check_against(from_blocks: Controller, stored: Controller, where: str, name: str) -> None:
    """The blocks must be the stored controller (an independent route: the synthesis wrote both)."""
    s = 1j * np.logspace(-3, 4, 60)
    a, b = _frequency_response(from_blocks, s), _frequency_response(stored, s)
    err = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))
    if not err <= BLOCKS_MATCH_TOL:
        raise InputError(f"{where}: the blocks in synthesis.blocks do not reproduce controllers.{name}.continuous "
                         f"(relative mismatch {err:.2e}); rerun 'indihinf synth'")


def discretize_block(block: ScalarBlock, dt: float) -> ScalarBlock:
    """Tustin of one block (a static block passes through)."""
    if not block.order:
        return ScalarBlock(block.name, 0.0, 0.0, 0.0, block.D, 0, dt)
    d = tustin(np.array([[block.A]]), np.array([[block.B]]), np.array([[block.C]]), np.array([[block.D]]), dt)
    return ScalarBlock(block.name, float(d.A[0, 0]), float(d.B[0, 0]), float(d.C[0, 0]), float(d.D[0, 0]), 1, dt)


def realize(block: ScalarBlock, B: float | None = None) -> ScalarBlock:
    """The same transfer function with the state scaled: B as given, or |B| = |C| (balanced) by default.

    A block whose residue B C is zero is static in effect: B = C = 0.
    """
    residue = block.B * block.C
    if not block.order or residue == 0.0:
        return ScalarBlock(block.name, block.A if block.order else 0.0, 0.0, 0.0, block.D, block.order, block.dt)
    if B is None or B == 0.0:
        B = math.sqrt(abs(residue))
    return ScalarBlock(block.name, block.A, B, residue / B, block.D, block.order, block.dt)


def firmware_cascade(cascade: Cascade, rate_hz: float, error_scale: float,
                     match_outer_to_inner: bool = False) -> FirmwareCascade:
    """The exported blocks at ``rate_hz``: each block Tustin-discretized from its continuous form.

    Parameters
    ----------
    cascade : Cascade
        The continuous blocks.
    rate_hz : float
        The firmware loop's rate, Hz.
    error_scale : float
        e = error_scale x firmware input (2: attitude, the quaternion component; 1: guidance).
    match_outer_to_inner : bool
        Scale the outer block's state so that its B equals the inner block's (guidance: the firmware's x axis
        updates the outer state with the inner block's B; with equal B it flies as meant). Balanced otherwise.

    Returns
    -------
    FirmwareCascade
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"--rate-hz must be positive, got {rate_hz}")
    dt = 1.0 / rate_hz
    inner = realize(discretize_block(cascade.inner, dt))
    outer_d = discretize_block(cascade.outer, dt).with_input_gain(error_scale)
    outer = realize(outer_d, inner.B if match_outer_to_inner and inner.B else None)
    return FirmwareCascade(outer=outer, inner=inner, error_scale=error_scale, dt=dt)

"""``indihinf synth``: from a design configuration (or a plant file) to verified, discretized controllers.

For each controller of the configuration the pipeline is the same: obtain the continuous controller
(PD from its gains, full order by LMIs, structured ones by nonsmooth optimization), re-verify it on the
design plant with an independent norm routine (eq. 5 goals and the stacked gamma), residualize poles that
no 500 Hz loop can run, discretize by Tustin and check the sampled loop.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from indihinf.config import DesignConfig, canonical_dump, config_hash
from indihinf.errors import DesignError
from indihinf.lti.analysis import ClosedLoopAnalysis, DiscreteCheck, analyse, bandwidths, discrete_check
from indihinf.lti.discretize import residualize_fast_poles, tustin
from indihinf.lti.loops import InnerLoop, LoopModel, build_loop_model, full_order_plant
from indihinf.lti.norms import hinf_norm
from indihinf.lti.plant import closed_loop_of
from indihinf.lti.plant import GeneralizedPlant
from indihinf.lti.controller import Controller, cascaded_pd
from indihinf.synth.lmi import lmi_hinf_synthesis
from indihinf.synth.structured import StructuredSpec
from indihinf.synth.structured import from_config as structured_from_config
from indihinf.synth.structured.build import model_plants
from indihinf.synth.structured.optimizer import OptimizerOptions
from indihinf.synth.structured.problem import Goal
from indihinf.synth.structured.structure import output_feedback_structure
from indihinf.synth.structured.tune import StructuredResult, tune
from indihinf.synth.tuning import tune_structured

# the optimizer's and the recomputed gamma may differ by this much before we say so
GAMMA_AGREEMENT_RTOL = 1e-2


@dataclass(frozen=True)
class Residualization:
    max_frequency_rad_s: float
    removed_poles: tuple[complex, ...]
    gamma_before: float
    gamma_after: float


@dataclass(frozen=True)
class DesignedController:
    name: str
    structure: str
    continuous: Controller
    analysis: ClosedLoopAnalysis | None
    discrete: Controller | None = None
    discrete_check: DiscreteCheck | None = None
    residualization: Residualization | None = None
    synthesis: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class DesignResult:
    source: str
    plant: GeneralizedPlant
    controllers: dict[str, DesignedController]
    config: DesignConfig | None = None
    model: LoopModel | None = None
    wall_time_s: float = 0.0


def _lmi_synthesis(plant: GeneralizedPlant, backoff: float):
    lmi = lmi_hinf_synthesis(plant, accept_rtol=backoff)
    info = {"method": "LMI (Gahinet-Apkarian bounded-real lemma, linearizing change of variables), "
                      "cvxpy + Clarabel",
            "gamma_min_lmi": lmi.gamma_min_lmi, "solve_time_s": lmi.solve_time_s, "backoff": backoff,
            "candidates": [c.summary() for c in lmi.candidates], "notes": list(lmi.notes)}
    return lmi, info


def _riccati_synthesis(plant: GeneralizedPlant, backoff: float) -> tuple[Controller, dict]:
    """SLICOT's two-Riccati solution of a regular plant: the optimal level by SB10AD's bisection, then the
    central controller at ``(1 + backoff)`` times it by SB10FD (the optimal one has poles at 1e8-1e9 rad/s)."""
    import slycot

    A, B1, B2, C1, C2, D11, D12, D21, D22 = plant.matrices()
    if np.linalg.matrix_rank(D12) < D12.shape[1] or np.linalg.matrix_rank(D21) < D21.shape[0]:
        raise DesignError("controllers.full.solver: riccati needs a regular plant (D12 full column rank, D21 full "
                          "row rank); put a noise on every measurement (templates.Wn_rate) or use solver: lmi")
    start = time.perf_counter()
    B, C, D = np.hstack([B1, B2]), np.vstack([C1, C2]), np.block([[D11, D12], [D21, D22]])
    sizes = (plant.nx, B.shape[1], C.shape[0], plant.nu, plant.ny)
    try:
        gamma_opt = float(slycot.sb10ad(*sizes, 1e100, A, B, C, D, job=3)[0])
        level = (1 + backoff) * gamma_opt
        AK, BK, CK, DK = slycot.sb10fd(*sizes, level, A, B, C, D)[:4]
    except Exception as exc:  # slycot reports a failed Riccati solution as an exception
        raise DesignError(f"the Riccati H-infinity synthesis (SLICOT SB10AD) failed: {exc}") from None
    info = {"method": "Riccati (Glover-Doyle formulas): optimal level by SLICOT SB10AD, central controller at "
                      "(1 + backoff) times it by SB10FD",
            "gamma_optimal_riccati": gamma_opt, "gamma_riccati": level, "solve_time_s": time.perf_counter() - start,
            "backoff": backoff, "notes": []}
    return _as_controller(plant, (AK, BK, CK, DK)), info


def _as_controller(plant: GeneralizedPlant, matrices) -> Controller:
    AK, BK, CK, DK = matrices
    return Controller(A=AK, B=BK, C=CK, D=DK, inputs=plant.y, outputs=plant.u)


def _lmi_controller(plant: GeneralizedPlant, backoff: float) -> tuple[Controller, dict, tuple[str, ...]]:
    """The LMI module's own choice (no sampling known): plant files."""
    lmi, info = _lmi_synthesis(plant, backoff)
    info.update(gamma_lmi=lmi.gamma_lmi, gamma_recomputed_by_synthesis=lmi.gamma, solver_status=lmi.solver_status)
    return lmi.controller, info, tuple(lmi.notes)


def _full_order_for_sampling(model: LoopModel, config: DesignConfig) -> DesignedController:
    """Full-order controller that also flies at the configured rate.

    Near-optimal H-infinity controllers of the singular INDI problems differ mostly in their fast
    dynamics, and several of them do not survive residualization and Tustin at 500 Hz.  Among the
    verified LMI candidates within ``backoff`` of the best gamma, the one whose sampled loop is stable
    is preferred, then the smallest continuous gamma.
    """
    backoff = config.controllers.full.backoff
    plant = full_order_plant(config, model)
    if config.controllers.full.solver == "riccati":
        return _riccati_for_sampling(model, config, plant)
    lmi, info = _lmi_synthesis(plant, backoff)
    best = min(c.gamma for c in lmi.candidates)
    near = sorted((c for c in lmi.candidates if c.gamma <= (1 + backoff) * best), key=lambda c: c.gamma)
    tried = []
    for cand in near:
        K = cand.controller
        analysis = analyse(model, K)
        meta = dict(info, gamma_lmi=cand.gamma_lmi, gamma_recomputed_by_synthesis=cand.gamma,
                    solver_status=cand.status, chosen={"stage": cand.stage, "kind": cand.kind})
        designed = _discretize(model, "full", "full", K, analysis, config, meta,
                               _verify(cand.gamma_lmi, _synthesis_gamma(plant, model, K, analysis)))
        tried.append(designed)
        if designed.discrete_check.stable:
            break
    chosen = next((d for d in tried if d.discrete_check.stable), tried[0])
    skipped = len([d for d in tried if d is not chosen and not d.discrete_check.stable])
    if skipped and chosen.discrete_check.stable:
        note = (f"{skipped} LMI candidate(s) with smaller gamma were passed over: their sampled loop at "
                f"{config.discretization.rate_hz:g} Hz is unstable")
        chosen = replace(chosen, synthesis=dict(chosen.synthesis, notes=chosen.synthesis["notes"] + [note]))
    return chosen


def _synthesis_gamma(plant: GeneralizedPlant, model: LoopModel, K: Controller, analysis: ClosedLoopAnalysis) -> float:
    """Stacked gamma on the plant the controller was synthesized on, recomputed."""
    return analysis.gamma_stacked if plant is model.design else _stacked_gamma(plant, K)


def _riccati_for_sampling(model: LoopModel, config: DesignConfig, plant: GeneralizedPlant) -> DesignedController:
    """The Riccati controller, re-verified like the LMI ones: one candidate, no choice to make."""
    K, info = _riccati_synthesis(plant, config.controllers.full.backoff)
    analysis = analyse(model, K)
    gamma = _synthesis_gamma(plant, model, K, analysis)
    meta = dict(info, gamma_recomputed_by_synthesis=gamma, solver_status="solved")
    if plant is not model.design:
        meta["synthesis_plant"] = {"KS_corner_rad_s": config.templates.KS_corner_rad_s, "gamma": gamma}
    return _discretize(model, "full", "full", K, analysis, config, meta, _verify(info["gamma_riccati"], gamma))


def _verify(gamma_lmi: float, gamma_recomputed: float) -> tuple[str, ...]:
    """The reported gamma is always the recomputed one; say so when the optimizer's value differs."""
    if not np.isfinite(gamma_recomputed):
        raise DesignError("the synthesized controller does not stabilize the design plant when re-checked "
                          "(closed-loop pole in the right half-plane); the LMI solution is not trustworthy")
    if gamma_recomputed > (1 + GAMMA_AGREEMENT_RTOL) * gamma_lmi:
        return (f"recomputed gamma {gamma_recomputed:.6g} exceeds the optimizer's {gamma_lmi:.6g} by "
                f"{100 * (gamma_recomputed / gamma_lmi - 1):.2f} % (> {100 * GAMMA_AGREEMENT_RTOL:.0f} %): the "
                "solver's point violates its own LMIs; the recomputed value is the one reported",)
    if gamma_recomputed < (1 - GAMMA_AGREEMENT_RTOL) * gamma_lmi:
        return (f"recomputed gamma {gamma_recomputed:.6g} is {100 * (1 - gamma_recomputed / gamma_lmi):.2f} % below "
                f"the optimizer's {gamma_lmi:.6g} (an upper bound, loose at this solver point); the recomputed "
                "value is the one reported",)
    return ()


def _stacked_gamma(plant: GeneralizedPlant, K: Controller) -> float:
    return hinf_norm(*closed_loop_of(plant, K)).value


def _discretize(model: LoopModel, name: str, structure: str, K: Controller, analysis: ClosedLoopAnalysis,
                config: DesignConfig, synthesis: dict, warnings: tuple[str, ...]) -> DesignedController:
    dt = config.sample_time_s
    residual = None
    to_sample = K
    if K.order:
        fast = residualize_fast_poles(K.A, K.B, K.C, K.D, max_frequency=config.residualize_above_rad_s)
        if fast.removed_poles:
            to_sample = Controller(A=fast.A, B=fast.B, C=fast.C, D=fast.D, inputs=K.inputs, outputs=K.outputs)
            residual = Residualization(config.residualize_above_rad_s, tuple(fast.removed_poles),
                                       analysis.gamma_stacked, _stacked_gamma(model.design, to_sample))
    d = tustin(to_sample.A, to_sample.B, to_sample.C, to_sample.D, dt)
    Kd = Controller(A=d.A, B=d.B, C=d.C, D=d.D, inputs=K.inputs, outputs=K.outputs, dt=dt)
    check = discrete_check(model, Kd)
    if not check.stable:
        warnings = warnings + (f"the Tustin-discretized controller at {config.discretization.rate_hz:g} Hz does "
                               f"not stabilize the sampled loop (spectral radius {check.spectral_radius:.4f})",)
    return DesignedController(name=name, structure=structure, continuous=K, analysis=analysis, discrete=Kd,
                              discrete_check=check, residualization=residual, synthesis=synthesis,
                              warnings=warnings)


def _structured_info(result: StructuredResult, structure_text: str) -> dict:
    info = result.summary()
    info["structure"] = structure_text
    return info


def _structures(model: LoopModel, config: DesignConfig, inner: InnerLoop | None, config_path: Path | None) -> dict:
    """Every enabled structured controller's structure, goals and models, built before any synthesis runs, so a
    mistyped signal fails at once."""
    return {name: structured_from_config(cfg, model.design, config.residualize_above_rad_s,
                                         where=f"controllers.structured.{name}",
                                         models=model_plants(config, name, inner, config_path))
            for name, cfg in config.controllers.structured.items() if cfg.enabled}


def _structured_controller(model: LoopModel, config: DesignConfig, name: str,
                           spec: StructuredSpec) -> DesignedController:
    """A structured controller of the config: tuned, recomputed, discretized like the others."""
    result = tune_structured(config, name, model.design, spec)
    K = result.controller
    analysis = analyse(model, K)
    return _discretize(model, name, "structured", K, analysis, config, _structured_info(result, spec.description),
                       tuple(result.notes))


def synthesize_config(config: DesignConfig, config_path: Path | None = None,
                      inner_synth: Path | None = None) -> DesignResult:
    """All controllers of a design configuration, verified and discretized.

    Parameters
    ----------
    config : DesignConfig
        A validated design config (``indihinf.load_design_config``).
    config_path : Path, optional
        Its file; a position design's ``plant.inner_loop`` is relative to it.
    inner_synth : Path, optional
        Position designs: the attitude design's synth.json to take the inner controller from (the main job
        passes its attitude stage's output), instead of ``plant.inner_loop.synth`` or tuning it again.

    Returns
    -------
    DesignResult
        Every controller (``pd``, ``full`` when enabled, the structured ones) with its analysis, discrete form
        and the checks of its sampled loop.
    """
    from indihinf.synth.inner import resolve_inner_loop

    start = time.perf_counter()
    inner = resolve_inner_loop(config, config_path, inner_synth) if config.loop == "position" else None
    model = build_loop_model(config, inner)
    structures = _structures(model, config, inner, config_path)
    designed: dict[str, DesignedController] = {}

    pd_cfg = config.controllers.pd
    pd = cascaded_pd(pd_cfg.K_angle, pd_cfg.K_rate)
    pd_analysis = analyse(model, pd)
    pd_warn = () if pd_analysis.stable else ("the PD does not stabilize the design plant",)
    designed["pd"] = _discretize(model, "pd", "pd", pd, pd_analysis, config,
                                 {"method": "fixed gains", "source": pd_cfg.source}, pd_warn)

    if config.controllers.full.enabled:
        designed["full"] = _full_order_for_sampling(model, config)

    for name, built in structures.items():
        designed[name] = _structured_controller(model, config, name, built)

    return DesignResult(source=str(config_path) if config_path else config.name, plant=model.design,
                        controllers=designed, config=config, model=model,
                        wall_time_s=time.perf_counter() - start)


def synthesize_plant(plant: GeneralizedPlant, source: str, *, order: str | int = "full", backoff: float = 2e-3,
                     starts: int = 10, seed: int = 0, max_iterations: int = 300) -> DesignResult:
    """``indihinf synth PLANT.npz``: u = K y against ||T_wz||_inf (COMPleib convention).

    Parameters
    ----------
    plant : GeneralizedPlant
        The generalized plant (``GeneralizedPlant.from_file`` reads a .npz or .mat).
    source : str
        What to call it in the results (usually the file name).
    order : "full" or int
        ``"full"``: full-order synthesis by LMIs; an integer: a structured controller of that order
        (0 = static output feedback).
    backoff : float
        Full order: the controller is taken at ``(1 + backoff)`` times the optimal level, where it is well
        conditioned.
    starts, seed, max_iterations : int
        Structured synthesis: number of starts (the first K = 0, the others drawn from ``seed``) and
        iterations per start.

    Returns
    -------
    DesignResult
        One controller ``K`` with its gamma recomputed from the closed loop by an independent norm routine.
    """
    start = time.perf_counter()
    if order == "full":
        K, info, _ = _lmi_controller(plant, backoff)
        gamma = _stacked_gamma(plant, K)
        warn = _verify(info["gamma_lmi"], gamma)
        structure = "full"
    else:
        goal = Goal("T_wz", outputs=plant.z, inputs=plant.w, channel="w->z")
        result = tune(plant, output_feedback_structure(plant, int(order)), [goal], starts=starts, seed=seed,
                      options=OptimizerOptions(max_iter=max_iterations, continue_iter=0))
        K = result.controller
        gamma = _stacked_gamma(plant, K)
        info = _structured_info(result, f"u = K(s) y, K of order {int(order)}")
        warn = tuple(result.notes)
        structure = "structured"
    cl = closed_loop_of(plant, K)
    analysis = ClosedLoopAnalysis(stable=cl.stable, gamma_stacked=gamma, goals={}, poles=cl.poles, margins=None)
    designed = {"K": DesignedController(name="K", structure=structure, continuous=K, analysis=analysis,
                                        synthesis=info, warnings=warn)}
    return DesignResult(source=source, plant=plant, controllers=designed, wall_time_s=time.perf_counter() - start)


def _transfer_per_input(K: Controller) -> dict:
    """K(z) from each input to the (single) output, numerator and denominator in descending powers of z."""
    from scipy import signal

    out = {}
    for j, name in enumerate(K.inputs):
        if K.order == 0:
            out[name] = {"num": [float(K.D[0, j])], "den": [1.0]}
            continue
        num, den = signal.ss2tf(K.A, K.B[:, [j]], K.C[[0]], K.D[[0]][:, [j]])
        out[name] = {"num": num[0].tolist(), "den": den.tolist()}
    return out


def result_to_dict(result: DesignResult) -> dict:
    """The ``synth.json`` document (schema in the README)."""
    controllers = {}
    for name, dc in result.controllers.items():
        a = dc.analysis
        entry = {
            "structure": dc.structure,
            "order": dc.continuous.order,
            "inputs": list(dc.continuous.inputs),
            "output": dc.continuous.outputs[0] if len(dc.continuous.outputs) == 1 else list(dc.continuous.outputs),
            "continuous": dc.continuous.to_dict(),
            "discrete": dc.discrete.to_dict() if dc.discrete else None,
            "discrete_transfer": _transfer_per_input(dc.discrete) if dc.discrete else None,
            "gamma": a.gamma_stacked,
            "goals": {k: g.to_dict() for k, g in a.goals.items()},
            "goals_max": a.goals_max if a.goals else None,
            "stable": a.stable,
            "poles": [[p.real, p.imag] for p in a.poles],
            "controller_poles": [[p.real, p.imag] for p in dc.continuous.poles()],
            "margins": asdict(a.margins) if a.margins else None,
            "bandwidth": bandwidths(result.model, dc.continuous) if result.model is not None and a.stable
            else None,
            "discrete_check": dc.discrete_check.to_dict() if dc.discrete_check else None,
            "residualization": None if dc.residualization is None else {
                "max_frequency_rad_s": dc.residualization.max_frequency_rad_s,
                "removed_poles": [[p.real, p.imag] for p in dc.residualization.removed_poles],
                "gamma_before": dc.residualization.gamma_before,
                "gamma_after": dc.residualization.gamma_after,
            },
            "synthesis": dc.synthesis,
            "warnings": list(dc.warnings),
        }
        controllers[name] = entry
    doc = {
        "format_version": 1,
        "kind": "indihinf.synth",
        "source": result.source,
        "loop": result.model.loop if result.model else None,
        "controllers": controllers,
        "plant": result.plant.to_dict(),
        "wall_time_s": result.wall_time_s,
    }
    if result.model is not None:
        doc["design_plant_order"] = result.model.design_plant_order
        doc["inner_controller"] = result.model.inner_controller
    if result.config is not None:
        doc["config"] = canonical_dump(result.config)
        doc["config_hash"] = config_hash(result.config)
    return doc

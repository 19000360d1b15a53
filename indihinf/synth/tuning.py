"""Tuning the structured controller a design config describes: the one call the designs of a config and the
inner attitude loop of a position design both use."""

from __future__ import annotations

from indihinf.config.models import DesignConfig
from indihinf.errors import DesignError
from indihinf.lti.loops import InnerLoop
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.structured import StructuredSpec
from indihinf.synth.structured import from_config as structured_from_config
from indihinf.synth.structured.build import model_plants
from indihinf.synth.structured.optimizer import OptimizerOptions
from indihinf.synth.structured.tune import StructuredResult, tune


def tune_structured(config: DesignConfig, name: str, plant: GeneralizedPlant,
                    spec: StructuredSpec | None = None, inner: InnerLoop | None = None) -> StructuredResult:
    """Tune ``controllers.structured.<name>`` of ``config`` on ``plant`` (its loop's design plant).

    Parameters
    ----------
    config : DesignConfig
        The design config holding the structured controller.
    name : str
        Its key under ``controllers.structured``.
    plant : GeneralizedPlant
        The loop's design plant (``build_loop_model(config, ...).design``).
    spec : StructuredSpec, optional
        The structure, goals and models already built from the config (built here when not given).
    inner : InnerLoop, optional
        A position design's attitude loop, for the models of a multi-model design (when ``spec`` is not given).

    Returns
    -------
    StructuredResult
        The best start's controller, its goals recomputed independently, and every start's record.
    """
    cfg = config.controllers.structured[name]
    where = f"controllers.structured.{name}"
    if spec is None:
        spec = structured_from_config(cfg, plant, config.residualize_above_rad_s, where=where,
                                      models=model_plants(config, name, inner))
    try:
        return tune(spec.plant or plant, spec.structure, spec.goals, starts=cfg.starts, seed=cfg.seed,
                    min_decay=cfg.min_decay_rad_s,
                    options=OptimizerOptions(max_iter=cfg.max_iterations, continue_iter=0,  # the whole budget
                                             screen_iter=cfg.screen_iterations, screen_factor=cfg.screen_factor),
                    models=spec.models)
    except DesignError as exc:
        raise DesignError(f"{where}: {exc}") from None

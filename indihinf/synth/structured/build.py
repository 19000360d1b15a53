"""From a config's ``controllers.structured.<name>`` section to a structure and goals on a loop's plant."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from indihinf.config.models import DesignConfig, StructuredConfig
from indihinf.config.uncertainty import design_loop_box
from indihinf.errors import DesignError, InputError
from indihinf.lti.analysis import GOAL_CHANNELS
from indihinf.lti.loops import InnerLoop
from indihinf.lti.mismatch import Mismatch, mismatch_loop_model
from indihinf.lti.plant import GeneralizedPlant
from indihinf.synth.structured.blocks import PID, FirstOrder, StateSpaceBlock, StaticGain, TunableBlock
from indihinf.synth.structured.margin import disk_margin_goal, with_input_margin_channel
from indihinf.synth.structured.problem import Goal
from indihinf.synth.structured.structure import ControllerStructure


@dataclass(frozen=True)
class StructuredSpec:
    """What a ``controllers.structured.<name>`` section asks for, on one plant.

    Parameters
    ----------
    structure : ControllerStructure
        The tunable blocks, wired by signal name.
    goals : list of Goal
        The active goals (``off`` ones left out), soft or hard.
    description : str
        One line for summaries: each block's type and input, and what drives the plant input.
    plant : GeneralizedPlant, optional
        The nominal plant the goals are resolved on: the loop's design plant, with the disk-margin channel when
        the section asks for a margin (``None``: the design plant as given).
    models : tuple of GeneralizedPlant
        The other models of a multi-model design (with the same channels), empty for a nominal one.
    """

    structure: ControllerStructure
    goals: list[Goal]
    description: str
    plant: GeneralizedPlant | None = None
    models: tuple[GeneralizedPlant, ...] = field(default_factory=tuple)


def _block(name: str, spec, max_pole_rad_s: float) -> TunableBlock:
    return _unbounded_block(name, spec, max_pole_rad_s).set_bounds(dict(spec.bounds))


def _unbounded_block(name: str, spec, max_pole_rad_s: float) -> TunableBlock:
    start, fixed = spec.start, {k: spec.start.get(k) for k in spec.fixed}
    if any(v is None for v in fixed.values()):
        missing = next(k for k, v in fixed.items() if v is None)
        raise InputError(f"block {name}: fixed parameter '{missing}' needs a start value")
    if spec.type == "gain":
        return StaticGain(name, 1, 1, [start.get("k", 1.0)], fixed={"k": start["k"]} if "k" in fixed else None)
    if spec.type == "first_order":
        b1, a0 = start.get("b1", 1.0), start.get("a0", 1.0)
        return FirstOrder(name, b1=b1, b0=start.get("b0", a0 * b1), a0=a0, poles=spec.poles,
                          max_pole_rad_s=max_pole_rad_s, fixed=fixed)
    if spec.type == "pid":
        return PID(name, **{k: start[k] for k in ("Kp", "Ki", "Kd", "Tf") if k in start}, fixed=fixed)
    return StateSpaceBlock(name, spec.order, 1, 1, poles=spec.poles)


def from_config(cfg: StructuredConfig, plant: GeneralizedPlant, max_pole_rad_s: float = np.inf,
                where: str = "controllers.structured", models: Sequence[GeneralizedPlant] = ()) -> StructuredSpec:
    """Blocks, wiring and goals of ``cfg`` on ``plant`` (a loop's design plant), and a one-line description.

    ``max_pole_rad_s`` bounds the first-order blocks' poles (the pipeline passes its residualization limit);
    ``where`` (e.g. ``controllers.structured.reduced``) prefixes every error message; ``models`` are the other
    plants of a multi-model design (``model_plants``), with the signals of ``plant``.
    """
    try:
        blocks = tuple(_block(name, spec, max_pole_rad_s) for name, spec in cfg.blocks.items())
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    if len(plant.u) != 1:
        raise DesignError(f"{where}: structured controllers of a config drive one plant input; the plant has "
                          f"{list(plant.u)}")
    try:
        structure = ControllerStructure(blocks, {n: s.input for n, s in cfg.blocks.items()},
                                        {plant.u[0]: cfg.output}, tuple(plant.y))
        structure.augment(plant)  # resolves every signal name now, so a mismatch fails before tuning
    except (InputError, DesignError) as exc:
        # a structure that does not fit the plant's signals cannot be designed: exit code 3, as specified
        raise DesignError(f"{where}: {exc}") from None
    goals = []
    for name, kind in cfg.goals.items():
        if kind == "off":
            continue
        w, z, _ = GOAL_CHANNELS[name]
        goals.append(Goal(name, outputs=(z,), inputs=(w,), hard=kind == "hard", nominal_only=name in cfg.nominal_only))
    plants = [plant, *models]
    if cfg.disk_margin is not None:
        goals.append(disk_margin_goal(plant.u[0], cfg.disk_margin.min, cfg.disk_margin.kind == "hard",
                                      nominal_only="disk_margin" in cfg.nominal_only))
        plants = [with_input_margin_channel(p, plant.u[0]) for p in plants]
    text = "; ".join(f"{n} = {s.type}{'' if s.order is None else f'({s.order})'} of ({s.input})"
                     for n, s in cfg.blocks.items()) + f"; {plant.u[0]} = {cfg.output}"
    if cfg.disk_margin is not None:
        text += f"; disk margin >= {cfg.disk_margin.min:g} ({cfg.disk_margin.kind})"
    if models:
        text += f"; {len(models) + 1} models (nominal and {cfg.models if cfg.models == 'vertices' else 'samples'})"
    return StructuredSpec(structure=structure, goals=goals, description=text, plant=plants[0],
                          models=tuple(plants[1:]))


def model_plants(config: DesignConfig, name: str, inner: InnerLoop | None = None,
                 config_path: Path | None = None) -> tuple[GeneralizedPlant, ...]:
    """The other models of ``controllers.structured.<name>`` (its ``models`` key): the loop's design plant at each
    vertex of the config's ``uncertainty:`` box (scaled about its nominal point by ``box_scale``), or at
    ``models`` points drawn from it with the section's seed.

    Parameters
    ----------
    config : DesignConfig
        The design config (its ``uncertainty:`` section gives the box).
    name : str
        The structured controller's key.
    inner : InnerLoop, optional
        A position design's attitude loop: the box applies inside it.
    config_path : Path, optional
        The config's file (an ``uncertainty.from_identified`` path is relative to it).

    Returns
    -------
    tuple of GeneralizedPlant
        Empty for ``models: nominal``; the nominal design plant is not among them.
    """
    cfg = config.controllers.structured[name]
    if cfg.models == "nominal":
        return ()
    where = f"controllers.structured.{name}.models"
    box = design_loop_box(config.uncertainty, config_path, config.plant.tau_m_s).scaled(cfg.box_scale)
    if not box.parameters:
        raise InputError(f"{where}: {cfg.models!r} needs the uncertainty: section of the config (a box to draw "
                         "the models from)")
    if config.loop == "position" and inner is None:
        raise InputError(f"{where}: a position design's models need its inner attitude loop")
    points = box.vertices() if cfg.models == "vertices" else box.sample(int(cfg.models),
                                                                         np.random.default_rng(cfg.seed))
    return tuple(mismatch_loop_model(config, Mismatch.from_point(p, box.pade_order), inner).design for p in points)


__all__ = ["StructuredSpec", "from_config", "model_plants"]

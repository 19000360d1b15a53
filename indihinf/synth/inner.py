"""The attitude loop inside a position design (Fig. 8): which controller, from where.

``plant.inner_loop`` of a position config names an attitude config and one of its controllers. The controller
is taken, in this order of preference, from

1. a ``synth.json`` of that attitude design (the attitude stage's output in ``indihinf run``, or
   ``plant.inner_loop.synth``): the controller the vehicle flies with, never re-tuned;
2. the attitude config itself for ``pd`` (static gains);
3. a structured design of the attitude config, tuned here (seeded, so the same every time), for a stand-alone
   ``indihinf synth position.yaml`` that names a structured controller without a synth.json.

The linear model layer (``indihinf.lti``) only receives the closed loop (``InnerLoop``); reading files and
tuning stay here.
"""

from __future__ import annotations

from pathlib import Path

from indihinf.config import load_design_config
from indihinf.config.models import DesignConfig, resolve_relative
from indihinf.errors import DesignError, InputError
from indihinf.lti.controller import Controller, cascaded_pd
from indihinf.lti.loops import InnerLoop, LoopModel, attitude_closed_loop, build_loop_model
from indihinf.synth.synthfile import read_synth_file


def resolve_inner_loop(config: DesignConfig, config_path: Path | None,
                       attitude_synth: Path | None = None) -> InnerLoop:
    """The closed attitude loop named by ``config.plant.inner_loop``.

    Parameters
    ----------
    config : DesignConfig
        A position design config.
    config_path : Path or None
        Its file: ``plant.inner_loop.config`` and ``.synth`` are relative to it.
    attitude_synth : Path, optional
        A synth.json of the attitude design to take the controller from (overrides ``plant.inner_loop.synth``);
        the main job passes the attitude stage's output here.

    Returns
    -------
    InnerLoop
    """
    ref = config.plant.inner_loop
    if ref is None:
        raise InputError("plant.inner_loop: a position design needs the attitude loop it closes around")
    if config_path is None:
        raise InputError("plant.inner_loop.config is relative to the position config: its path is needed")
    att_path = resolve_relative(config_path, ref.config)
    att = load_design_config(att_path)
    if att.loop != "attitude":
        raise InputError(f"plant.inner_loop.config: {att_path} is a '{att.loop}' design, expected 'attitude'")
    synth_path = attitude_synth if attitude_synth is not None else (
        resolve_relative(config_path, ref.synth) if ref.synth is not None else None)
    if synth_path is not None:
        synth = read_synth_file(synth_path, "plant.inner_loop.synth")
        controller = synth.controller(ref.controller, "continuous", where="plant.inner_loop.controller")
    elif ref.controller == "pd":
        controller = cascaded_pd(att.controllers.pd.K_angle, att.controllers.pd.K_rate)
    elif ref.controller in att.controllers.structured:
        controller = _tuned_attitude_controller(att, ref.controller, att_path)
    else:
        raise InputError(f"plant.inner_loop.controller: '{ref.controller}' is neither 'pd' nor a structured "
                         f"controller of {att_path} (controllers.structured: {sorted(att.controllers.structured)}); "
                         f"for 'full', name the synth.json that 'indihinf synth {att_path}' wrote in "
                         f"plant.inner_loop.synth")
    return InnerLoop(controller=ref.controller, closed_loop=attitude_closed_loop(att, controller), K=controller,
                     attitude_config=att)


def _tuned_attitude_controller(att: DesignConfig, name: str, att_path: Path) -> Controller:
    from indihinf.synth.design import tune_structured

    where = f"plant.inner_loop: attitude controller '{name}' of {att_path}"
    try:
        result = tune_structured(att, name, build_loop_model(att).design)
    except DesignError as exc:
        raise DesignError(f"{where}: {exc}") from None
    if not result.hard_satisfied:
        raise DesignError(f"{where}: its hard goals are not met ({'; '.join(result.notes)})")
    return result.controller


def loop_model(config: DesignConfig, config_path: Path | None = None,
               attitude_synth: Path | None = None) -> LoopModel:
    """``build_loop_model`` with a position design's inner loop resolved first (see ``resolve_inner_loop``).

    Examples
    --------
    >>> from indihinf.config import load_design_config
    >>> model = loop_model(load_design_config("configs/position.yaml"), Path("configs/position.yaml"))
    >>> model.inner_controller, model.design_plant_order
    ('pd', 9)
    """
    inner = resolve_inner_loop(config, config_path, attitude_synth) if config.loop == "position" else None
    return build_loop_model(config, inner)

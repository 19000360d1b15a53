"""indihinf: INDI + H-infinity multirotor flight control, from flight logs to verified controllers.

The pipeline, and the names a script or notebook needs for each step::

    import indihinf as ih

    config = ih.load_design_config("configs/attitude.yaml")      # a validated design config
    model = ih.build_loop_model(config)                          # INDI loop models (lti, pure models)
    result = ih.synthesize(config)                               # pd, full-order LMI, structured designs
    ih.hinf_norm(...)                                            # an independent H-infinity norm
    ih.analyse(model, result.controllers["reduced"].continuous)  # goals, margins, poles
    ih.simulate(ih.load_scenario_config(path), path)             # nonlinear 6-DoF flights at 500 Hz
    ih.identify_flight(ih.read_log(log_path), options)           # G12 and tau_m from a flight log

Every name is imported on first use, so ``import indihinf`` stays fast and ``import indihinf.lti`` loads the
model layer only.
"""

from importlib import import_module as _import_module
from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("indihinf")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

# public name -> (module, attribute)
_SURFACE = {
    "load_design_config": ("indihinf.config", "load_design_config"),
    "load_scenario_config": ("indihinf.config", "load_scenario_config"),
    "load_identify_config": ("indihinf.config", "load_identify_config"),
    "GeneralizedPlant": ("indihinf.lti.plant", "GeneralizedPlant"),
    "Controller": ("indihinf.lti.controller", "Controller"),
    "build_loop_model": ("indihinf.lti.loops", "build_loop_model"),
    "loop_model": ("indihinf.synth.inner", "loop_model"),
    "hinf_norm": ("indihinf.lti.norms", "hinf_norm"),
    "analyse": ("indihinf.lti.analysis", "analyse"),
    "synthesize": ("indihinf.synth.design", "synthesize_config"),
    "synthesize_plant": ("indihinf.synth.design", "synthesize_plant"),
    "tune": ("indihinf.synth.structured.tune", "tune"),
    "simulate": ("indihinf.sim.scenario", "run_scenario"),
    "read_log": ("indihinf.identify.log", "read_log"),
    # not "identify": that is the name of the subpackage, which its own import would put in its place
    "identify_flight": ("indihinf.identify.method", "identify"),
    "InputError": ("indihinf.errors", "InputError"),
    "DesignError": ("indihinf.errors", "DesignError"),
    "SimulationError": ("indihinf.errors", "SimulationError"),
}

__all__ = ["__version__", *_SURFACE]


def __getattr__(name: str):
    if name not in _SURFACE:
        raise AttributeError(f"module 'indihinf' has no attribute {name!r}")
    module, attribute = _SURFACE[name]
    value = getattr(_import_module(module), attribute)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

"""Loading and validating configuration files."""

from __future__ import annotations

import difflib
import hashlib
import json
from pathlib import Path

import yaml
from pydantic import BaseModel, ValidationError

from indihinf.config.identification import DEFAULT as DEFAULT_IDENTIFY
from indihinf.config.identification import IdentifiedFile, IdentifyConfig
from indihinf.config.models import DesignConfig
from indihinf.config.pipeline import PipelineConfig
from indihinf.config.simulation import ScenarioConfig, VehicleConfig
from indihinf.config.sweep import SweepConfig
from indihinf.errors import InputError

__all__ = ["DesignConfig", "ScenarioConfig", "VehicleConfig", "canonical_dump", "config_hash",
           "load_design_config", "load_scenario_config", "load_vehicle_config"]


def _known_keys(loc: tuple, model: type[BaseModel]) -> list[str]:
    """Field names of the model that holds the key at ``loc`` (for a did-you-mean hint)."""
    mapping_key = False  # the next part is a key of a dict[str, Model] field, not a field name
    for part in loc[:-1]:
        if isinstance(part, int) or mapping_key:
            mapping_key = False
            continue
        field = model.model_fields.get(str(part))
        annotation = getattr(field, "annotation", None)
        candidates = [a for a in getattr(annotation, "__args__", (annotation,)) if hasattr(a, "model_fields")]
        if not candidates:
            return []
        mapping_key = getattr(annotation, "__origin__", None) is dict
        model = candidates[0]
    return list(model.model_fields)


def _first_error(exc: ValidationError, source: Path, model: type[BaseModel] = DesignConfig) -> str:
    # an unknown key explains a "missing" sibling (a typo), so it is reported first
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    err = errors[0]
    where = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        close = difflib.get_close_matches(str(err["loc"][-1]), _known_keys(err["loc"], model), n=1)
        hint = f"did you mean '{close[0]}'?" if close else "check its spelling against the shipped configs"
        return f"{source}: unknown key '{where}' ({hint})"
    if err["type"] == "missing":
        return f"{source}: missing key '{where}'"
    msg = err["msg"].removeprefix("Value error, ")
    if not err["loc"]:  # a check across keys names them in its message
        return f"{source}: {msg}"
    # a model-level check has no single input to quote
    got = f" (got {err.get('input')!r})" if err["loc"] and not isinstance(err.get("input"), dict) else ""
    return f"{source}: {where}: {msg}{got}"


def load_yaml(path: Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputError(f"{path}: malformed YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping of keys at the top level, found {type(data).__name__}")
    return data


def merge(base: dict, override: dict) -> dict:
    """``base`` with ``override`` merged in, mappings recursively (a pipeline's quick-run edits)."""
    merged = dict(base)
    for key, value in override.items():
        merged[key] = merge(merged[key], value) if isinstance(value, dict) and isinstance(merged.get(key), dict) \
            else value
    return merged


def _load(path: Path, model: type[BaseModel], override: dict | None = None):
    path = Path(path)
    data = load_yaml(path)
    if override:
        data = merge(data, override)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise InputError(_first_error(exc, path, model)) from None


def load_design_config(path: Path, override: dict | None = None) -> DesignConfig:
    """Read and validate a design configuration (``configs/attitude.yaml``, ``configs/position.yaml``, ...).

    Parameters
    ----------
    path : path-like
        The YAML file; files it names (``plant.identified``, ``plant.inner_loop.config``) are relative to it.
    override : dict, optional
        Keys merged into the file's contents before validation (nested dicts merge, other values replace).

    Returns
    -------
    DesignConfig
        Validated, defaults filled in; a ``plant.identified`` file (written by ``indihinf identify``) has
        supplied ``plant.tau_m_s``.

    Raises
    ------
    InputError
        One line naming the file and the offending key (unknown keys are refused, with a did-you-mean hint).

    Examples
    --------
    >>> config = load_design_config("configs/attitude.yaml", {"templates": {"Md": 300.0}})
    >>> config.loop, config.templates.Md, config.controllers.pd.K_rate
    ('attitude', 300.0, 28.0)
    """
    config = _load(path, DesignConfig, override)
    if config.plant.identified is None:
        return config
    if config.plant.tau_m_s is not None:
        raise InputError(f"{path}: give exactly one of plant.tau_m_s (s) and plant.identified (an identified.yaml)")
    identified = load_identified(Path(path).parent / config.plant.identified)
    plant = config.plant.model_copy(update={"tau_m_s": identified.tau_m_s})
    return config.model_copy(update={"plant": plant})


def load_identified(path: Path) -> IdentifiedFile:
    """An ``identified.yaml`` referenced by a design or scenario config."""
    return _load(path, IdentifiedFile)


def load_scenario_config(path: Path, override: dict | None = None) -> ScenarioConfig:
    """Read and validate a scenario config (``configs/scenarios/*.yaml``): a flight of the simulator.

    Parameters
    ----------
    path : path-like
        The YAML file; its ``vehicle`` and ``synth`` files are relative to it.
    override : dict, optional
        Keys merged into the file's contents before validation (e.g. ``{"duration_s": 4.0}``).

    Returns
    -------
    ScenarioConfig
    """
    return _load(path, ScenarioConfig, override)


def load_pipeline_config(path: Path) -> PipelineConfig:
    return _load(path, PipelineConfig)


def load_sweep_config(path: Path, override: dict | None = None) -> SweepConfig:
    """A Monte-Carlo sweep (``configs/sweeps/*.yaml``), ``override`` merged in; its scenario is loaded when the
    sweep is planned."""
    return _load(path, SweepConfig, override)


def load_vehicle_config(path: Path) -> VehicleConfig:
    return _load(path, VehicleConfig)


def load_identify_config(path: Path | None) -> IdentifyConfig:
    """Options of ``identify`` (filter, search ranges, interval level).

    Parameters
    ----------
    path : path-like or None
        An options file (``configs/identify.yaml``); None gives the defaults (the paper's filter).

    Returns
    -------
    IdentifyConfig
    """
    return DEFAULT_IDENTIFY if path is None else _load(path, IdentifyConfig)


def canonical_dump(config: BaseModel) -> dict:
    """The resolved configuration, defaults filled in, as written next to every result."""
    return config.model_dump(mode="json")


def config_hash(config: BaseModel) -> str:
    text = json.dumps(canonical_dump(config), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]

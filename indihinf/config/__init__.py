"""Loading and validating configuration files."""

from __future__ import annotations

import difflib
import hashlib
import json
import re
import reprlib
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


# Limits on what a config may cost to read: real configs are a few kB with a handful of anchors. A YAML alias
# is a reference, so a few kB of nested aliases can stand for billions of nodes ("billion laughs"); the budget
# counts nodes as if every alias were expanded.
MAX_CONFIG_BYTES = 1_000_000
MAX_EXPANDED_NODES = 100_000
MAX_QUOTE_CHARS = 80

_quote_repr = reprlib.Repr()
_quote_repr.maxlevel, _quote_repr.maxdict, _quote_repr.maxlist, _quote_repr.maxtuple = 2, 4, 4, 4
_quote_repr.maxstring = _quote_repr.maxother = MAX_QUOTE_CHARS


def cut(text: str) -> str:
    """``text`` cut to ``MAX_QUOTE_CHARS``: an error message never grows with its input."""
    return text if len(text) <= MAX_QUOTE_CHARS else text[:MAX_QUOTE_CHARS - 3] + "..."


def quote(value) -> str:
    """``repr(value)``, cut (``cut``); containers show their first few elements."""
    return cut(_quote_repr.repr(value))


def _first_error(exc: ValidationError, source: Path, model: type[BaseModel] = DesignConfig) -> str:
    # an unknown key explains a "missing" sibling (a typo), so it is reported first
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    err = errors[0]
    where = ".".join(str(p) for p in err["loc"]) or "(top level)"
    where = cut(where)
    if err["type"] == "extra_forbidden":
        close = difflib.get_close_matches(str(err["loc"][-1]), _known_keys(err["loc"], model), n=1)
        hint = f"did you mean '{close[0]}'?" if close else "check its spelling against the shipped configs"
        return f"{source}: unknown key '{where}' ({hint})"
    if err["type"] == "missing":
        return f"{source}: missing key '{where}'"
    msg = err["msg"].removeprefix("Value error, ")
    if not err["loc"]:  # a check across keys names them in its message
        return f"{source}: {msg}"
    if err["type"] in ("float_type", "int_type") and isinstance(err.get("input"), bool):
        msg += " (YAML reads an unquoted true/false/yes/no/on/off as a boolean)"
    # a model-level check has no single input to quote
    got = f" (got {quote(err.get('input'))})" if not isinstance(err.get("input"), dict) else ""
    return f"{source}: {where}: {msg}{got}"


class _Refused(yaml.YAMLError):
    """Well-formed YAML that a config may not use (duplicate keys, an alias bomb)."""

    def __init__(self, message: str, mark):
        super().__init__(message)
        self.line = mark.line + 1


class _ConfigLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses duplicate keys (YAML would keep the last one silently) and bounds
    alias expansion."""

    def __init__(self, stream):
        super().__init__(stream)
        self._sizes: dict[int, int] = {}  # node id -> its size with aliases expanded
        self._expanded = 0

    def compose_node(self, parent, index):
        is_alias = self.check_event(yaml.AliasEvent)
        mark = self.peek_event().start_mark
        node = super().compose_node(parent, index)
        if is_alias:
            self._expanded += self._size(node)
            if self._expanded > MAX_EXPANDED_NODES:
                raise _Refused(f"aliases expand to more than {MAX_EXPANDED_NODES} nodes; write the values out or "
                               f"use fewer anchors", mark)
        return node

    def _size(self, node) -> int:
        if id(node) not in self._sizes:
            if isinstance(node, yaml.MappingNode):
                size = 1 + sum(self._size(k) + self._size(v) for k, v in node.value)
            elif isinstance(node, yaml.SequenceNode):
                size = 1 + sum(self._size(v) for v in node.value)
            else:
                size = 1
            self._sizes[id(node)] = min(size, MAX_EXPANDED_NODES + 1)
        return self._sizes[id(node)]

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: PyYAML's own check names it
                break
            if first is not None:
                raise _Refused(f"duplicate key {quote(key)} (first at line {first}); YAML would keep only the last "
                               f"one", key_node.start_mark)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads 1e3 and 1.0e3 as strings (it wants a signed exponent); YAML 1.2 and every user read
# them as numbers, and the strict models would refuse the string
_ConfigLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def read_text_file(path: Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``, or an ``InputError`` naming the file: missing, a folder, unreadable,
    larger than ``MAX_CONFIG_BYTES`` or not UTF-8."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a {what}")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise InputError(f"{path}: {size} bytes; a {what} is at most {MAX_CONFIG_BYTES} bytes")
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at line {line}); save it as "
                         f"UTF-8") from None


def load_yaml(path: Path) -> dict:
    """A YAML config as a mapping; every failure is an ``InputError`` naming the file (and line)."""
    path = Path(path)
    text = read_text_file(path, "config file")
    try:
        data = yaml.load(text, Loader=_ConfigLoader)  # noqa: S506 - a SafeLoader subclass
    except _Refused as exc:
        raise InputError(f"{path}: line {exc.line}: {exc}") from None
    except yaml.reader.ReaderError as exc:  # a control character: YAML allows none outside quotes
        line = text[:exc.position].count("\n") + 1
        raise InputError(f"{path}: character #x{ord(exc.character) if isinstance(exc.character, str) else 0:04x} "
                         f"at line {line} is not allowed in YAML") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError(f"{path}: malformed YAML{where}: {cut(' '.join(str(problem).split()))}") from None
    except RecursionError:
        raise InputError(f"{path}: nested too deeply to be a config") from None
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

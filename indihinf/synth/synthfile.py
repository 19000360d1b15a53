"""Reading ``synth.json``: the one reader every consumer uses (an inner attitude loop, the simulator, export,
robust analysis), so that a missing, truncated or foreign file gives the same one-line error everywhere."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from indihinf.errors import IndihinfError, InputError
from indihinf.lti.controller import Controller

Form = Literal["continuous", "discrete"]


@dataclass(frozen=True)
class SynthFile:
    """A parsed ``synth.json``.

    Parameters
    ----------
    path : Path
        Where it was read from (named in every error).
    document : dict
        The whole JSON document (``config``, ``plant``, ``controllers``, ...).
    """

    path: Path
    document: dict

    @property
    def loop(self) -> str | None:
        """``attitude``, ``position`` or None (a plant file)."""
        return self.document.get("loop")

    @property
    def controller_names(self) -> list[str]:
        return list(self.document["controllers"])

    @property
    def config(self) -> dict:
        """The resolved design config the file was made from (empty for a plant file)."""
        config = self.document.get("config")
        return config if isinstance(config, dict) else {}

    def entry(self, name: str, where: str = "controller") -> dict:
        """The ``controllers.<name>`` entry; ``where`` names the setting that asked for it."""
        entry = self.document["controllers"].get(name)
        if not isinstance(entry, dict):
            raise InputError(f"{where}: '{name}' is not a controller of {self.path} (it has "
                             f"{sorted(self.document['controllers'])})")
        return entry

    def controller(self, name: str, form: Form = "continuous", where: str = "controller") -> Controller:
        """Controller ``name`` in its continuous or (Tustin) discrete form.

        Parameters
        ----------
        name : str
            A key of ``controllers`` (``pd``, ``full``, a structured controller's name, ``K``).
        form : {"continuous", "discrete"}
            Which realization to return.
        where : str
            The setting that names the controller, for the error message.

        Returns
        -------
        Controller
        """
        data = self.entry(name, where).get(form)
        if not isinstance(data, dict):
            raise InputError(f"{self.path}: controllers.{name} has no '{form}' realization; rerun 'indihinf synth'")
        try:
            return Controller.from_dict(data)
        except IndihinfError as exc:
            raise InputError(f"{self.path}: controllers.{name}.{form}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{self.path}: controllers.{name}.{form} is not a state-space controller "
                             f"({type(exc).__name__}: {str(exc)[:120]})") from None


def read_synth_file(path: Path, setting: str = "synth") -> SynthFile:
    """Read and check a ``synth.json``.

    Parameters
    ----------
    path : Path
        The file.
    setting : str
        The config key or option that named it (``plant.inner_loop.synth``, ``synth.attitude``, ...).

    Returns
    -------
    SynthFile

    Raises
    ------
    InputError
        One line naming ``setting`` and the file: missing, a folder, unreadable, not UTF-8, not JSON, or not a
        synth.json (no ``controllers`` object).
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{setting}: {path} is a folder; give the synth.json inside it")
    if not path.is_file():
        raise InputError(f"{setting}: {path} does not exist (run 'indihinf synth' on its config with --out "
                         f"{path.parent} first)")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{setting}: {path} is not UTF-8 text (not a synth.json)") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{setting}: {path} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}); "
                         f"it may be truncated: rerun 'indihinf synth'") from None
    except OSError as exc:
        raise InputError(f"{setting}: {path} cannot be read ({exc.strerror})") from None
    if not isinstance(document, dict) or not isinstance(document.get("controllers"), dict):
        raise InputError(f"{setting}: {path} is not a synth.json (no 'controllers' object)")
    return SynthFile(path=path, document=document)

"""The generalized plant P(s) of Fig. 1/Fig. 2: an immutable type with named partitions w, u, z, y.

    x' = A x + B1 w + B2 u
    z  = C1 x + D11 w + D12 u          convention of COMPleib and python-control: u = K y
    y  = C2 x + D21 w + D22 u
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from indihinf.errors import InputError
from indihinf.lti.norms import as_matrix

_MATRICES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


@dataclass(frozen=True)
class GeneralizedPlant:
    """P(s) with named partitions; every matrix is validated (`indihinf.lti.norms.as_matrix`) and frozen.

    Signal names default to ``w1.., u1.., z1.., y1..``.
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    w: tuple[str, ...] = field(default=())
    u: tuple[str, ...] = field(default=())
    z: tuple[str, ...] = field(default=())
    y: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        for name in _MATRICES:
            raw = getattr(self, name)
            value = as_matrix(f"plant {name}", raw if np.ndim(raw) != 1 else np.atleast_2d(raw))
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        nx = self.A.shape[0]
        if self.A.shape != (nx, nx):
            raise InputError(f"A must be square, is {self.A.shape[0]}x{self.A.shape[1]}")
        nw, nu, nz, ny = self.B1.shape[1], self.B2.shape[1], self.C1.shape[0], self.C2.shape[0]
        expected = {"B1": (nx, nw), "B2": (nx, nu), "C1": (nz, nx), "C2": (ny, nx), "D11": (nz, nw),
                    "D12": (nz, nu), "D21": (ny, nw), "D22": (ny, nu)}
        for name, shape in expected.items():
            got = getattr(self, name).shape
            if got != shape:
                raise InputError(f"{name} must be {shape[0]}x{shape[1]} to match the other matrices "
                                 f"(nx={nx}, nw={nw}, nu={nu}, nz={nz}, ny={ny}), is {got[0]}x{got[1]}")
        defaults = {"w": ("w", nw), "u": ("u", nu), "z": ("z", nz), "y": ("y", ny)}
        for part, (prefix, size) in defaults.items():
            names = tuple(getattr(self, part)) or tuple(f"{prefix}{i + 1}" for i in range(size))
            if len(names) != size:
                raise InputError(f"{part} has {size} signals but {len(names)} names were given")
            object.__setattr__(self, part, names)

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nw(self) -> int:
        return self.B1.shape[1]

    @property
    def nu(self) -> int:
        return self.B2.shape[1]

    @property
    def nz(self) -> int:
        return self.C1.shape[0]

    @property
    def ny(self) -> int:
        return self.C2.shape[0]

    def matrices(self) -> tuple[np.ndarray, ...]:
        """(A, B1, B2, C1, C2, D11, D12, D21, D22) in this order."""
        return tuple(getattr(self, name) for name in _MATRICES)

    def to_dict(self) -> dict:
        """Matrices as nested lists, sizes and signal names: JSON-ready, read back by `from_dict`."""
        out = {name: getattr(self, name).tolist() for name in _MATRICES}
        out["sizes"] = {"nx": self.nx, "nw": self.nw, "nu": self.nu, "nz": self.nz, "ny": self.ny}
        out["signals"] = {"w": list(self.w), "u": list(self.u), "z": list(self.z), "y": list(self.y)}
        return out

    @classmethod
    def from_dict(cls, data: dict, where: str = "plant") -> GeneralizedPlant:
        """The inverse of `to_dict` (e.g. the ``plant`` of a ``synth.json``).

        Parameters
        ----------
        data : dict
            ``A`` .. ``D22`` as nested lists; optional ``sizes`` (needed only where a partition is empty,
            which a nested list cannot show) and ``signals`` (names of w, u, z, y).
        where : str, optional
            How the document is named in error messages.

        Returns
        -------
        GeneralizedPlant

        Raises
        ------
        InputError
            Not a mapping, a matrix missing, sizes or signal names inconsistent with the matrices.
        """
        if not isinstance(data, dict):
            raise InputError(f"{where}: must be a mapping of the plant matrices, is {type(data).__name__}")
        missing = [m for m in _MATRICES if m not in data]
        if missing:
            raise InputError(f"{where}: missing matrix {', '.join(missing)}")
        sizes = data.get("sizes") or {}
        if not isinstance(sizes, dict):
            raise InputError(f"{where}.sizes: must be a mapping nx, nw, nu, nz, ny")
        shapes = {"A": ("nx", "nx"), "B1": ("nx", "nw"), "B2": ("nx", "nu"), "C1": ("nz", "nx"),
                  "C2": ("ny", "nx"), "D11": ("nz", "nw"), "D12": ("nz", "nu"), "D21": ("ny", "nw"),
                  "D22": ("ny", "nu")}
        mats = {}
        for name in _MATRICES:
            value = data[name]
            if np.size(value) == 0 and all(k in sizes for k in shapes[name]):
                value = np.zeros(tuple(int(sizes[k]) for k in shapes[name]))
            mats[name] = as_matrix(f"{where}.{name}", value)
        signals = data.get("signals") or {}
        if not isinstance(signals, dict):
            raise InputError(f"{where}.signals: must be a mapping w, u, z, y -> names")
        plant = cls(**mats, **{part: tuple(signals.get(part, ())) for part in ("w", "u", "z", "y")})
        for key, value in sizes.items():
            if getattr(plant, key, None) != value:
                raise InputError(f"{where}.sizes.{key} = {value} does not match the matrices "
                                 f"({key} = {getattr(plant, key, 'unknown')})")
        return plant

    @classmethod
    def from_statespace(cls, sys, w, u, z, y) -> GeneralizedPlant:
        """Partition a python-control system by signal name."""
        ins, outs = list(sys.input_labels), list(sys.output_labels)
        wi, ui = [ins.index(s) for s in w], [ins.index(s) for s in u]
        zi, yi = [outs.index(s) for s in z], [outs.index(s) for s in y]
        A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
        return cls(A=A, B1=B[:, wi], B2=B[:, ui], C1=C[zi], C2=C[yi], D11=D[np.ix_(zi, wi)],
                   D12=D[np.ix_(zi, ui)], D21=D[np.ix_(yi, wi)], D22=D[np.ix_(yi, ui)],
                   w=tuple(w), u=tuple(u), z=tuple(z), y=tuple(y))


def load_plant_file(path: Path) -> GeneralizedPlant:
    """Read a plant from ``.npz`` or ``.mat`` holding A, B1, B2, C1, C2, D11, D12, D21 and optionally D22."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                raw = {k: np.array(data[k]) for k in data.files}
        elif path.suffix == ".mat":
            from scipy.io import loadmat

            raw = {k: v for k, v in loadmat(path).items() if not k.startswith("__")}
        else:
            raise InputError(f"{path}: plant files must be .npz or .mat")
    except InputError:
        raise
    except Exception as exc:  # a corrupt archive: say so in one line
        raise InputError(f"{path}: cannot read plant file ({exc})") from None
    missing = [m for m in _MATRICES[:-1] if m not in raw]
    if missing:
        raise InputError(f"{path}: missing matrix {', '.join(missing)} (need A, B1, B2, C1, C2, D11, D12, D21)")
    mats = {m: as_matrix(f"{path}: {m}", np.atleast_2d(raw[m])) for m in _MATRICES[:-1]}
    # empty matrices stored by MATLAB as 0x0 still need their partition sizes
    nw, nu, nz, ny = mats["B1"].shape[1], mats["B2"].shape[1], mats["C1"].shape[0], mats["C2"].shape[0]
    for name, shape in {"D11": (nz, nw), "D12": (nz, nu), "D21": (ny, nw)}.items():
        if mats[name].size == 0 and 0 in shape:
            mats[name] = np.zeros(shape)
    mats["D22"] = as_matrix(f"{path}: D22", np.atleast_2d(raw["D22"])) if "D22" in raw else np.zeros((ny, nu))
    return GeneralizedPlant(**mats)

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
from indihinf.lti.controller import Controller
from indihinf.lti.norms import ClosedLoop, as_matrix, closed_loop

_MATRICES = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


@dataclass(frozen=True)
class GeneralizedPlant:
    """P(s) with named partitions; every matrix is validated (`indihinf.lti.norms.as_matrix`) and frozen.

    x' = A x + B1 w + B2 u,  z = C1 x + D11 w + D12 u,  y = C2 x + D21 w + D22 u; the controller closes
    u = K y (the COMPleib convention).

    Parameters
    ----------
    A, B1, B2, C1, C2, D11, D12, D21, D22 : array_like
        The partitioned realization; a constructor error names the matrix whose size does not fit.
    w, u, z, y : tuple of str, optional
        Names of the exogenous inputs, control inputs, performance outputs and measurements (default
        ``w1.., u1.., z1.., y1..``); goals and controllers refer to signals by these names.

    Examples
    --------
    >>> P = GeneralizedPlant(A=[[-1.0]], B1=[[1.0]], B2=[[1.0]], C1=[[1.0]], C2=[[1.0]], D11=[[0.0]],
    ...                      D12=[[0.1]], D21=[[0.1]], D22=[[0.0]], w=("d",), u=("u",), z=("e",), y=("y",))
    >>> P.nx, P.w, GeneralizedPlant.from_dict(P.to_dict()).y
    (1, ('d',), ('y',))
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


# A plant file's size on disk and unpacked: 64 MB holds the matrices of a plant with a few thousand states, far
# beyond what the synthesis can solve; a compressed archive that unpacks to more is refused before it is read.
MAX_PLANT_FILE_BYTES = 64_000_000
_KINDS = {"b": "boolean", "c": "complex", "O": "object (a MATLAB cell or struct)", "U": "text", "S": "text",
          "V": "record", "M": "date", "m": "time-interval"}


def _npz_members(path: Path) -> dict[str, np.ndarray]:
    import zipfile

    with zipfile.ZipFile(path) as archive:
        unpacked = sum(info.file_size for info in archive.infolist())
        if unpacked > MAX_PLANT_FILE_BYTES:
            raise InputError(f"{path}: unpacks to {unpacked} bytes, more than the {MAX_PLANT_FILE_BYTES} bytes a "
                             f"plant file may hold")
        for info in archive.infolist():
            _check_npy_header(path, archive, info)
    with np.load(path, allow_pickle=False) as data:
        return {k: np.array(data[k]) for k in data.files}


def _check_npy_header(path: Path, archive, info) -> None:
    """A member's header may claim any shape over a short body (numpy would allocate what it claims): the size
    it declares must fit the limit too."""
    if not info.filename.endswith(".npy"):
        return
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                       (2, 0): np.lib.format.read_array_header_2_0}.get(version)
        if read_header is None:
            raise InputError(f"{path}: {info.filename} is an .npy file of version {version}; save with numpy's "
                             f"default format")
        shape, _, dtype = read_header(member)
    declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if declared > MAX_PLANT_FILE_BYTES:
        raise InputError(f"{path}: {info.filename} declares a {'x'.join(map(str, shape))} array ({declared} bytes), "
                         f"more than the {MAX_PLANT_FILE_BYTES} bytes a plant file may hold")


def _real_matrix(path: Path, name: str, value) -> np.ndarray:
    """``value`` as a real 2-D float matrix, or an ``InputError`` naming the matrix and what it holds."""
    value = np.asarray(value)
    kind = value.dtype.kind
    if kind == "c":
        imag = float(np.max(np.abs(value.imag))) if value.size else 0.0
        if imag != 0.0:
            raise InputError(f"{path}: matrix {name} is complex (largest imaginary part {imag:.3g}); a plant's "
                             f"state-space matrices are real")
        value = value.real
    elif kind not in "iuf":
        raise InputError(f"{path}: matrix {name} holds {_KINDS.get(kind, kind)} values, not numbers")
    if value.ndim > 2:
        raise InputError(f"{path}: matrix {name} has {value.ndim} dimensions {value.shape}; a matrix has 2")
    try:
        return as_matrix(name, np.atleast_2d(value))  # the project's one validator: finite, real, 2-D
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def load_plant_file(path: Path) -> GeneralizedPlant:
    """Read a plant from ``.npz`` or ``.mat`` holding A, B1, B2, C1, C2, D11, D12, D21 and optionally D22.

    Parameters
    ----------
    path : Path
        The file (at most ``MAX_PLANT_FILE_BYTES``, also once unpacked; no pickled objects).

    Returns
    -------
    GeneralizedPlant

    Raises
    ------
    InputError
        One line naming the file and, where it applies, the matrix: missing, a folder, too large, corrupt,
        a matrix that is complex, text or an object, of the wrong shape, or not finite.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a plant file")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.suffix not in (".npz", ".mat"):
        raise InputError(f"{path}: plant files must be .npz or .mat")
    try:
        size = path.stat().st_size
        if size > MAX_PLANT_FILE_BYTES:
            raise InputError(f"{path}: {size} bytes, more than the {MAX_PLANT_FILE_BYTES} bytes a plant file may "
                             f"hold")
        if path.suffix == ".npz":
            raw = _npz_members(path)
        else:
            from scipy.io import loadmat

            raw = {k: v for k, v in loadmat(path).items() if not k.startswith("__")}
    except InputError:
        raise
    except MemoryError:
        raise InputError(f"{path}: its matrices do not fit in memory") from None
    except Exception as exc:  # a corrupt archive: say so in one line
        raise InputError(f"{path}: cannot read plant file ({type(exc).__name__}: {str(exc)[:120]})") from None
    missing = [m for m in _MATRICES[:-1] if m not in raw]
    if missing:
        raise InputError(f"{path}: missing matrix {', '.join(missing)} (need A, B1, B2, C1, C2, D11, D12, D21)")
    mats = {m: _real_matrix(path, m, raw[m]) for m in _MATRICES[:-1]}
    # empty matrices stored by MATLAB as 0x0 still need their partition sizes
    nw, nu, nz, ny = mats["B1"].shape[1], mats["B2"].shape[1], mats["C1"].shape[0], mats["C2"].shape[0]
    for name, shape in {"D11": (nz, nw), "D12": (nz, nu), "D21": (ny, nw)}.items():
        if mats[name].size == 0 and 0 in shape:
            mats[name] = np.zeros(shape)
    mats["D22"] = _real_matrix(path, "D22", raw["D22"]) if "D22" in raw else np.zeros((ny, nu))
    try:
        return GeneralizedPlant(**mats)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def closed_loop_of(plant: GeneralizedPlant, controller: Controller, *,
                   well_posedness_tol: float = 1e-10) -> ClosedLoop:
    """Lower LFT F_l(P, K) of a generalized plant and a controller u = K y.

    Parameters
    ----------
    plant : GeneralizedPlant
        The plant with partitions w, u, z, y.
    controller : Controller
        Any object with state-space matrices ``A, B, C, D`` (a `Controller`), from y to u.
    well_posedness_tol : float, optional
        See `closed_loop`.

    Returns
    -------
    ClosedLoop
        Realization from w to z with state [x; x_K].

    Raises
    ------
    InputError
        If the controller's sizes do not match the plant's y and u, or the loop is ill-posed.
    """
    K = controller
    return closed_loop(*plant.matrices(), K.A, K.B, K.C, K.D, well_posedness_tol=well_posedness_tol)

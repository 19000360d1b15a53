"""Any discrete controller as a C99 header or a JSON document: float32 state space in firmware order
(``y = C x + D u; x = A x + B u``), with a test vector computed by the same float32 arithmetic."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

import numpy as np

from indihinf.lti.controller import Controller

TEST_SAMPLES = 200
TEST_SEED = 0


@dataclass(frozen=True)
class Float32Controller:
    """The exported numbers: float32 matrices (A is nx x nx, possibly 0 x 0), names and sample time."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    dt: float

    @classmethod
    def of(cls, K: Controller) -> Float32Controller:
        f = np.float32
        return cls(K.A.astype(f), K.B.astype(f), K.C.astype(f), K.D.astype(f), K.inputs, K.outputs, K.dt)

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    def run(self, u: np.ndarray) -> np.ndarray:
        """y[k] for inputs u[k] (N x nu), in float32 and in the C function's order of summation."""
        u = np.asarray(u, dtype=np.float32)
        nx, ny = self.nx, self.D.shape[0]
        x = np.zeros(nx, dtype=np.float32)
        y = np.zeros((len(u), ny), dtype=np.float32)
        for k in range(len(u)):
            for i in range(ny):
                acc = np.float32(0)
                for j in range(nx):
                    acc = np.float32(acc + self.C[i, j] * x[j])
                for j in range(u.shape[1]):
                    acc = np.float32(acc + self.D[i, j] * u[k, j])
                y[k, i] = acc
            xn = np.zeros(nx, dtype=np.float32)
            for i in range(nx):
                acc = np.float32(0)
                for j in range(nx):
                    acc = np.float32(acc + self.A[i, j] * x[j])
                for j in range(u.shape[1]):
                    acc = np.float32(acc + self.B[i, j] * u[k, j])
                xn[i] = acc
            x = xn
        return y


def test_inputs(n_inputs: int, samples: int = TEST_SAMPLES, seed: int = TEST_SEED) -> np.ndarray:
    """Steps on every input at different times plus seeded noise: excites the states and the feedthrough."""
    rng = np.random.default_rng(seed)
    k = np.arange(samples)[:, None]
    steps = np.where(k >= 10 + 40 * np.arange(n_inputs)[None, :], 0.1 * (-1.0) ** np.arange(n_inputs), 0.0)
    return (steps + 0.01 * rng.standard_normal((samples, n_inputs))).astype(np.float32)


def _c_float(v) -> str:
    return f"{float(v):.9e}f"


def _c_matrix(M: np.ndarray, rows: int, cols: int) -> str:
    """A C initializer of at least 1 x 1 (C99 has no empty arrays; unused entries are 0)."""
    full = np.zeros((max(rows, 1), max(cols, 1)), dtype=np.float32)
    full[:M.shape[0], :M.shape[1]] = M
    return "{" + ", ".join("{" + ", ".join(_c_float(v) for v in row) + "}" for row in full) + "}"


def c_identifier(name: str) -> str:
    """A controller name made a C identifier (the header's prefix)."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return ident if re.match(r"[A-Za-z_]", ident) else f"k_{ident}"


def c_header(K: Float32Controller, name: str, provenance: str, input_notes: dict[str, str]) -> str:
    """The header: sizes, matrices, a state type, ``<name>_init`` and ``<name>_step``, and the test vector."""
    p = c_identifier(name).lower()
    P = p.upper()
    nx, nu, ny = K.nx, K.B.shape[1], K.D.shape[0]
    u = test_inputs(nu)
    y = K.run(u)
    def signal(kind: str, i: int, n: str) -> str:
        return f" *   {kind}[{i}] = {n}" + (f": {input_notes[n]}" if input_notes.get(n) else "")

    inputs = "\n".join(signal("u", i, n) for i, n in enumerate(K.inputs))
    outputs = "\n".join(signal("y", i, n) for i, n in enumerate(K.outputs))
    return f"""/* {provenance}
 * Discrete controller, sample time {K.dt:.9g} s ({1 / K.dt:.9g} Hz), float32, plain C99. Call {p}_step once
 * per sample: y = C x + D u, then x = A x + B u (output first).
{inputs}
{outputs}
 * {P}_TEST_U / {P}_TEST_Y: {len(u)} samples from the zero state (steps and noise, seed {TEST_SEED}),
 * computed by the same float32 arithmetic.
 */
#ifndef {P}_H
#define {P}_H

#define {P}_NX {nx}
#define {P}_NU {nu}
#define {P}_NY {ny}
#define {P}_NX_ALLOC {max(nx, 1)}
#define {P}_DT_S {_c_float(K.dt)}

static const float {p}_A[{P}_NX_ALLOC][{P}_NX_ALLOC] = {_c_matrix(K.A, nx, nx)};
static const float {p}_B[{P}_NX_ALLOC][{P}_NU] = {_c_matrix(K.B, nx, nu)};
static const float {p}_C[{P}_NY][{P}_NX_ALLOC] = {_c_matrix(K.C, ny, nx)};
static const float {p}_D[{P}_NY][{P}_NU] = {_c_matrix(K.D, ny, nu)};

typedef struct {{
  float x[{P}_NX_ALLOC];
}} {p}_state;

static inline void {p}_init({p}_state *s)
{{
  for (int i = 0; i < {P}_NX_ALLOC; i++) {{
    s->x[i] = 0.0f;
  }}
}}

static inline void {p}_step({p}_state *s, const float u[{P}_NU], float y[{P}_NY])
{{
  float xn[{P}_NX_ALLOC];
  for (int i = 0; i < {P}_NY; i++) {{
    float acc = 0.0f;
    for (int j = 0; j < {P}_NX; j++) {{
      acc = acc + {p}_C[i][j] * s->x[j];
    }}
    for (int j = 0; j < {P}_NU; j++) {{
      acc = acc + {p}_D[i][j] * u[j];
    }}
    y[i] = acc;
  }}
  for (int i = 0; i < {P}_NX; i++) {{
    float acc = 0.0f;
    for (int j = 0; j < {P}_NX; j++) {{
      acc = acc + {p}_A[i][j] * s->x[j];
    }}
    for (int j = 0; j < {P}_NU; j++) {{
      acc = acc + {p}_B[i][j] * u[j];
    }}
    xn[i] = acc;
  }}
  for (int i = 0; i < {P}_NX; i++) {{
    s->x[i] = xn[i];
  }}
}}

#define {P}_TEST_N {len(u)}
static const float {p}_test_u[{P}_TEST_N][{P}_NU] = {_c_matrix(u, len(u), nu)};
static const float {p}_test_y[{P}_TEST_N][{P}_NY] = {_c_matrix(y, len(y), ny)};

#endif /* {P}_H */
"""


def json_document(K: Float32Controller, name: str, provenance: dict, input_notes: dict[str, str]) -> str:
    """The same numbers as JSON (float32 values written with 9 significant digits) and the test vector."""
    u = test_inputs(K.B.shape[1])
    y = K.run(u)

    def mat(M):
        return [[float(f"{float(v):.9g}") for v in row] for row in np.asarray(M)]

    doc = {"format_version": 1, "kind": "indihinf.export", **provenance,
           "convention": "y = C x + D u; x = A x + B u (output first), float32",
           "dt_s": K.dt, "rate_hz": 1.0 / K.dt, "inputs": list(K.inputs), "outputs": list(K.outputs),
           "signals": {n: input_notes.get(n, "") for n in K.inputs + K.outputs},
           "A": mat(K.A), "B": mat(K.B), "C": mat(K.C), "D": mat(K.D),
           "test_vector": {"seed": TEST_SEED, "u": mat(u), "y": mat(y)}}
    return json.dumps(doc, indent=1) + "\n"


def read_json_controller(text: str) -> Float32Controller:
    """The exported numbers of a JSON export, as the autopilot would hold them (float32)."""
    d = json.loads(text)
    nx = len(d["A"])
    nu, ny = len(d["inputs"]), len(d["outputs"])

    def mat(key, rows, cols):
        return np.array(d[key], dtype=np.float32).reshape(rows, cols)

    return Float32Controller(mat("A", nx, nx), mat("B", nx, nu), mat("C", ny, nx), mat("D", ny, nu),
                             tuple(d["inputs"]), tuple(d["outputs"]), float(d["dt_s"]))

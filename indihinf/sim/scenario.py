"""A scenario: every listed controller flown through the same references, disturbances, wind and noise.

The controllers come from ``synth.json`` files in their discrete form; each one flies as one vehicle of a
batch with the same noise seed, so that the flights differ by their controller only.
"""

from __future__ import annotations

import fcntl
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numba
import numpy as np

from indihinf.config import canonical_dump, config_hash, load_identified, load_vehicle_config
from indihinf.config.models import resolve_relative
from indihinf.config.simulation import ScenarioConfig, VehicleConfig
from indihinf.errors import InputError, SimulationError
from indihinf.sim import kernel as K
from indihinf.sim.vehicle import (Effectiveness, filter_zoh, hover_command, hover_effectiveness,
                                  truth_parameters)
from indihinf.lti.controller import Controller, cascaded_pd
from indihinf.synth.synthfile import SynthFile, read_synth_file

CHUNK_VEHICLES = 8
AXIS_CODE = {"roll": K.AXIS_ROLL, "pitch": K.AXIS_PITCH, "yaw": K.AXIS_YAW, "x": K.AXIS_X, "y": K.AXIS_Y,
             "z": K.AXIS_Z, "cross_track": K.AXIS_CROSS_TRACK}
# the recorded channel of each metric axis, its reference channel and a plot label
AXIS_CHANNEL = {"roll": ("phi", "phi_ref", "roll $\\phi$ (rad)"), "pitch": ("theta", "theta_ref", "pitch (rad)"),
                "yaw": ("psi", "psi_ref", "yaw (rad)"), "x": ("x", "x_ref", "x (m)"), "y": ("y", "y_ref", "y (m)"),
                "z": ("z", "z_ref", "z (m, down)"), "cross_track": ("x", "x_ref", "x (m)")}
AXIS_UNIT = {"roll": "rad", "pitch": "rad", "yaw": "rad", "x": "m", "y": "m", "z": "m", "cross_track": "m"}
DISTURBANCE_CODE = {"force": K.D_FORCE, "torque": K.D_TORQUE, "attitude_input": K.D_ATT_INPUT,
                    "position_input": K.D_POS_INPUT}
DIVERGENCE = {K.DIVERGED_NONFINITE: "a state became NaN or inf",
              K.DIVERGED_RATE: f"a body rate exceeded {K.MAX_RATE_RAD_S:g} rad/s (tumbling)",
              K.DIVERGED_FLIPPED: "the tilt passed 90 deg (upside down)",
              K.DIVERGED_POSITION: f"the position error passed {K.MAX_POSITION_ERROR_M:g} m"}


@dataclass(frozen=True)
class FlownController:
    """The discrete linear controllers one flight uses, by loop."""

    name: str
    attitude: Controller
    yaw: Controller
    position: Controller | None
    vertical: Controller


@dataclass(frozen=True)
class Batch:
    """Everything the kernel needs: one row per vehicle (``fleet``), schedules and options shared."""

    names: tuple[str, ...]
    fleet: K.Fleet
    schedules: K.Schedules
    options: K.Options

    @property
    def dt(self) -> float:
        return self.options.dt

    @property
    def n_steps(self) -> int:
        return self.options.n_steps

    def with_options(self, **changes) -> Batch:
        """A copy with some kernel options changed (e.g. ``rec_every=0`` for a metrics-only sweep)."""
        return replace(self, options=K.make_options(**{**self.options._asdict(), **changes}))

    def with_schedules(self, **changes) -> Batch:
        return replace(self, schedules=self.schedules._replace(**changes))

    def repeated(self, n: int, seed: int | None = None) -> Batch:
        """The same vehicles n times over (n x len(names) vehicles). With ``seed``, every repeat draws its own
        noise (Monte Carlo); without, the repeats are identical flights (benchmarks)."""
        fleet = K.Fleet(*(np.concatenate([a] * n) for a in self.fleet))
        if seed is not None:
            per_repeat = np.random.default_rng(seed).integers(0, 2 ** 63, size=n, dtype=np.uint64)
            fleet = fleet._replace(seeds=np.repeat(per_repeat, len(self.names)))
        return replace(self, fleet=fleet, names=self.names * n)


@dataclass(frozen=True)
class BuiltBatch:
    """``build_batch``'s result: the kernel's batch, the vehicle it flies and what INDI believes of it."""

    batch: Batch
    vehicle: VehicleConfig
    controller_model: dict


@dataclass(frozen=True)
class Flight:
    """One controller's flight: recorded channels (``kernel.CHANNELS``) and its metrics."""

    name: str
    record: np.ndarray
    metrics: dict

    def channel(self, name: str) -> np.ndarray:
        return self.record[:, [c for c, _ in K.CHANNELS].index(name)]


@dataclass(frozen=True)
class ScenarioResult:
    config: ScenarioConfig
    config_hash: str
    vehicle: VehicleConfig
    flights: dict[str, Flight]
    windows: list[tuple[float, float]]
    controller_model: dict
    wall_time_s: float
    notes: list[str] = field(default_factory=list)
    inputs: tuple[Path, ...] = ()

    def metrics(self) -> dict:
        cfg = self.config
        out = {
            "format_version": 1, "kind": "indihinf.simulate", "scenario": cfg.name, "figure": cfg.figure,
            "seed": cfg.seed, "config_hash": self.config_hash, "vehicle": self.vehicle.name,
            "axis": cfg.metrics.axis, "unit": AXIS_UNIT[cfg.metrics.axis],
            "windows_s": [list(w) for w in self.windows], "controller_model": self.controller_model,
            "controllers": {n: f.metrics for n, f in self.flights.items()},
        }
        if "pd" in self.flights and self.flights["pd"].metrics["peak_deviation"] > 0:
            pd_peak = self.flights["pd"].metrics["peak_deviation"]
            out["improvement_percent"] = {n: 100.0 * (1 - f.metrics["peak_deviation"] / pd_peak)
                                          for n, f in self.flights.items() if n != "pd"}
        out["wall_time_s"] = self.wall_time_s
        out["config"] = canonical_dump(cfg)
        return out


# ---- building the batch ---------------------------------------------------------------------------------

def _discrete(synth: SynthFile, name: str, what: str, dt: float) -> Controller:
    ctrl = synth.controller(name, "discrete", where="controllers")
    if abs(ctrl.dt - dt) > 1e-12 * max(1.0, dt):
        raise InputError(f"controllers: '{name}' of {synth.path} is discretized at {1 / ctrl.dt:g} Hz but "
                         f"indi.rate_hz is {1 / dt:g} Hz")
    if ctrl.inputs != ("e", "rate") or ctrl.outputs != ("nu",):
        raise InputError(f"controllers: '{name}' of {synth.path} maps {list(ctrl.inputs)} -> {list(ctrl.outputs)}, "
                         f"expected ['e', 'rate'] -> ['nu'] ({what} loop)")
    return ctrl


def _static_pd(K_angle: float, K_rate: float, dt: float) -> Controller:
    c = cascaded_pd(K_angle, K_rate)
    return Controller(c.A, c.B, c.C, c.D, c.inputs, c.outputs, dt=dt)


def _schedule(rows: list, n_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise-constant value per control step, and the value before the last change of this channel."""
    t = np.arange(n_steps) * dt
    times = np.array([r[0] for r in rows])
    values = np.array([r[1] for r in rows])
    idx = np.searchsorted(times, t + 1e-12, side="right") - 1
    return values[idx], values[np.maximum(idx - 1, 0)]


def _previous_waypoint(position_ref: np.ndarray) -> np.ndarray:
    """Per step, the reference position before its last change on any axis (the start of the current leg)."""
    prev = position_ref.copy()
    changed = np.flatnonzero(np.any(np.diff(position_ref, axis=0) != 0, axis=1)) + 1
    for a, b in zip(changed, list(changed[1:]) + [len(position_ref)]):
        prev[a:b] = position_ref[a - 1]
    return prev


def _windows(cfg: ScenarioConfig) -> list[tuple[float, float]]:
    if cfg.metrics.windows is not None:
        return [(float(a), float(b)) for a, b in cfg.metrics.windows]
    events = [(d.start_s, d.end_s) for d in cfg.disturbances] + [(w.start_s, w.end_s) for w in cfg.wind]
    return [(a, min(cfg.duration_s, (b if b is not None else cfg.duration_s) + cfg.metrics.settle_s))
            for a, b in events]


def _identified_model(path: Path, dt: float) -> tuple[Effectiveness, float]:
    """INDI's G1, G2 and tau_m from an identified.yaml; G2 (per sample of the log) is rescaled to the control
    period, G1 does not depend on it."""
    ident = load_identified(path)
    if ident.actuator != "model":
        raise InputError(f"{path}: G12 was identified per measured rotor-speed unit (actuator: rpm); the simulated "
                         f"INDI needs it per motor-command unit (identify a log without rpm columns)")
    G12, G2 = np.array(ident.G12), np.array(ident.G2)
    G2_ctrl = G2 * (1.0 / ident.sample_rate_hz) / dt
    return Effectiveness(G12 - G2, G2_ctrl), ident.tau_m_s


def scenario_inputs(cfg: ScenarioConfig, path: Path) -> tuple[Path, ...]:
    """Every file a flight of ``cfg`` reads (the scenario at ``path``, vehicle, synth files, identified model):
    an output must never overwrite one of them."""
    files = [Path(path), resolve_relative(path, cfg.vehicle), resolve_relative(path, cfg.synth.attitude)]
    if cfg.synth.position is not None:
        files.append(resolve_relative(path, cfg.synth.position))
    if cfg.indi.model.identified is not None:
        files.append(resolve_relative(path, cfg.indi.model.identified))
    return tuple(files)


def build_batch(cfg: ScenarioConfig, path: Path, *, record: bool = True) -> BuiltBatch:
    """The kernel's inputs for ``cfg``.

    Parameters
    ----------
    cfg : ScenarioConfig
        The scenario.
    path : Path
        Its file (resolves the relative files it names).
    record : bool
        Record the channels at ``record_rate_hz`` (else metrics only).

    Returns
    -------
    BuiltBatch
    """
    vehicle = load_vehicle_config(resolve_relative(path, cfg.vehicle))
    dt = 1.0 / cfg.indi.rate_hz
    n_steps = int(round(cfg.duration_s / dt))
    att_synth = read_synth_file(resolve_relative(path, cfg.synth.attitude), "synth.attitude")
    pos_synth = (read_synth_file(resolve_relative(path, cfg.synth.position), "synth.position")
                 if cfg.synth.position else None)

    flown = []
    for name, pair in cfg.pairs().items():
        att = _discrete(att_synth, pair.attitude, "attitude", dt)
        yaw = att if cfg.yaw == "same" else _discrete(att_synth, "pd", "attitude", dt)
        pos = None
        if cfg.mode == "position":
            pos = _discrete(pos_synth, pair.position or name, "position", dt)
        if cfg.vertical == "same" and pos is not None:
            vert = pos
        else:
            vert = _static_pd(cfg.vertical_pd.K_angle, cfg.vertical_pd.K_rate, dt)
        flown.append(FlownController(name, att, yaw, pos, vert))

    # INDI's model of the vehicle: the truth at hover with the configured errors (Sec. V-A)
    model = cfg.indi.model
    truth = hover_effectiveness(vehicle, dt)
    # a wrong mass reaches the motors through the believed thrust effectiveness (thrust per command / mass);
    # in eqs. (18)-(19) alone it would cancel, as the thrust there comes from the measured specific force
    believed = truth.scaled(model.G12_scale).thrust_scaled(1.0 / model.mass_scale)
    tau_ctrl = vehicle.motors.tau_m_s * model.tau_m_scale
    if model.identified is not None:
        believed, tau_ctrl = _identified_model(resolve_relative(path, model.identified), dt)
    filt = cfg.indi.filter
    if filt is None:
        f = att_synth.config.get("plant", {}).get("filter", {"omega_n_rad_s": 50.0, "zeta": 0.55})
        omega_n, zeta = float(f["omega_n_rad_s"]), float(f["zeta"])
    else:
        omega_n, zeta = filt.omega_n_rad_s, filt.zeta
    p = truth_parameters(vehicle)
    p[K.P_CTRL_MASS] = vehicle.body.mass_kg * model.mass_scale
    p[K.P_ALPHA_ACT] = 1.0 - math.exp(-dt / tau_ctrl)
    p[K.P_FILT:K.P_FILT + 6] = filter_zoh(omega_n, zeta, dt)
    p[K.P_MAX_TILT] = cfg.indi.max_tilt_rad
    # eq. (8)'s thrust coefficient as INDI believes it: the vehicle's, or, flying an identified model, scaled as the
    # identified thrust per command (in N) is to the truth's (Sec. V-B: f_B depends on the estimated G12).
    # G12_scale is an error of the inverted effectiveness only
    p[K.P_CTRL_KT] = vehicle.rotors.thrust_coefficient_n_s2
    if model.identified is not None:
        p[K.P_CTRL_KT] *= float(believed.G12[3].sum() * p[K.P_CTRL_MASS] / (truth.G12[3].sum() * vehicle.body.mass_kg))
    controller_model = {"G12": believed.G12.tolist(), "G2": believed.G2.tolist(), "G12_truth": truth.G12.tolist(),
                        "G12_scale": model.G12_scale, "tau_m_s": tau_ctrl, "tau_m_truth_s": vehicle.motors.tau_m_s,
                        "mass_kg": p[K.P_CTRL_MASS], "filter": {"omega_n_rad_s": omega_n, "zeta": zeta},
                        "actuator_feedback": cfg.indi.actuator_feedback, "use_G2": cfg.indi.use_G2,
                        "hover_command": hover_command(vehicle)}
    G12inv = np.linalg.inv(believed.G12)

    n_max = max(1, max(max(c.order for c in (f.attitude, f.yaw, f.vertical) + ((f.position,) if f.position else ()))
                       for f in flown))
    V = len(flown)
    K_A, K_B = np.zeros((V, 6, n_max, n_max)), np.zeros((V, 6, n_max, 2))
    K_C, K_D, K_n = np.zeros((V, 6, n_max)), np.zeros((V, 6, 2)), np.zeros((V, 6), dtype=np.int64)
    for v, f in enumerate(flown):
        loops = [f.attitude, f.attitude, f.yaw, f.position or f.vertical, f.position or f.vertical, f.vertical]
        for i, c in enumerate(loops):
            n = c.order
            K_A[v, i, :n, :n], K_B[v, i, :n], K_C[v, i, :n], K_D[v, i] = c.A, c.B, c.C[0], c.D[0]
            K_n[v, i] = n

    ref = np.zeros((n_steps, K.N_REF))
    rc = cfg.reference
    for col, rows in ((K.R_ROLL, rc.roll_rad), (K.R_PITCH, rc.pitch_rad), (K.R_YAW, rc.yaw_rad)):
        ref[:, col], _ = _schedule(rows, n_steps, dt)
    for a, rows in enumerate((rc.x_m, rc.y_m, rc.z_m)):
        ref[:, K.R_X + a], _ = _schedule(rows, n_steps, dt)
    ref[:, K.R_PREV:K.R_PREV + 3] = _previous_waypoint(ref[:, K.R_X:K.R_X + 3])

    dist = cfg.disturbances
    box = np.tile([-np.inf, np.inf], (len(cfg.wind), 3))
    for j, w in enumerate(cfg.wind):
        if w.region is not None:
            for a, lim in enumerate((w.region.x_m, w.region.y_m, w.region.z_m)):
                if lim is not None:
                    box[j, 2 * a:2 * a + 2] = sorted(lim)
    schedule_arrays = dict(
        d_kind=np.array([DISTURBANCE_CODE[d.kind] for d in dist], dtype=np.int64),
        d_t0=np.array([d.start_s for d in dist], dtype=float),
        d_t1=np.array([d.end_s if d.end_s is not None else np.inf for d in dist], dtype=float),
        d_val=np.array([d.value for d in dist], dtype=float).reshape(len(dist), 3),
        w_t0=np.array([w.start_s for w in cfg.wind], dtype=float),
        w_t1=np.array([w.end_s if w.end_s is not None else np.inf for w in cfg.wind], dtype=float),
        w_vel=np.array([w.velocity_m_s for w in cfg.wind], dtype=float).reshape(len(cfg.wind), 3),
        w_shape=np.array([1 if w.shape == "gust" else 0 for w in cfg.wind], dtype=np.int64),
        w_box=box.reshape(len(cfg.wind), 6),
        w_edge=np.array([w.region.edge_m if w.region else 0.0 for w in cfg.wind], dtype=float))

    t = np.arange(n_steps) * dt
    window = np.zeros(n_steps, dtype=np.bool_)
    for a, b in _windows(cfg):
        window |= (t >= a) & (t < b)
    if not window.any():
        raise InputError("metrics: no control step lies in a metric window (give metrics.windows inside the "
                         "flight, or disturbances / wind whose windows are)")

    rec_every = max(1, int(round(cfg.indi.rate_hz / cfg.record_rate_hz))) if record else 0
    options = K.make_options(
        mode=K.MODE_POSITION if cfg.mode == "position" else K.MODE_ATTITUDE, n_steps=n_steps, substeps=cfg.substeps,
        pos_every=max(1, int(round(cfg.indi.rate_hz / vehicle.sensors.position_rate_hz))),
        rpm_feedback=cfg.indi.actuator_feedback == "rpm", use_g2=cfg.indi.use_G2, rec_every=rec_every,
        axis=AXIS_CODE[cfg.metrics.axis], dt=dt, noise=K.NOISE_EXACT if cfg.noise == "exact" else K.NOISE_TABLE,
        thrust_estimate=K.THRUST_ROTOR_SPEEDS if cfg.indi.thrust_estimate == "rotor_speeds" else K.THRUST_ACCELEROMETER,
        thrust_increment=K.INCREMENT_NORM if cfg.indi.thrust_increment == "norm" else K.INCREMENT_SIGNED)

    # identical conditions: every flight draws the same noise sequence
    seed = np.random.default_rng(cfg.seed).integers(0, 2 ** 63, dtype=np.uint64)
    G2 = believed.G2 if cfg.indi.use_G2 else np.zeros((4, 4))
    fleet = K.Fleet(par=np.tile(p, (V, 1)), G12inv=np.tile(G12inv, (V, 1, 1)), G2=np.tile(G2, (V, 1, 1)),
                    K_A=K_A, K_B=K_B, K_C=K_C, K_D=K_D, K_n=K_n, seeds=np.full(V, seed, dtype=np.uint64))
    batch = Batch(names=tuple(f.name for f in flown), fleet=fleet,
                  schedules=K.Schedules(ref=ref, window=window, **schedule_arrays), options=options)
    return BuiltBatch(batch=batch, vehicle=vehicle, controller_model=controller_model)


# ---- flying ---------------------------------------------------------------------------------------------

def fly(batch: Batch, kernel=K) -> K.Outputs:
    """Run the kernel: the online metrics (V x N_MET, columns ``kernel.M_*``) and the record (V x samples x
    N_CH, channels ``kernel.CHANNELS``; no samples without recording). ``kernel``: another version of the kernel
    module (same ``simulate_batch`` signature), for comparing versions."""
    rec_every = batch.options.rec_every
    n_rec = -(-batch.n_steps // rec_every) if rec_every > 0 else 0
    out = K.Outputs(met=np.zeros((len(batch.names), K.N_MET)),
                    rec=np.full((len(batch.names), n_rec, K.N_CH), np.nan))
    # small chunks handed out as threads come free: on cores shared with other work, a fixed half of the
    # batch per thread leaves the faster thread idle at the end (a kernel flying groups of vehicles in lock
    # step says how many of its parallel iterations make a chunk)
    with _one_compilation_at_a_time(kernel), numba.parallel_chunksize(getattr(kernel, "PARALLEL_CHUNK",
                                                                                 CHUNK_VEHICLES)):
        kernel.simulate_batch(batch.fleet, batch.schedules, batch.options, kernel.NORMAL_TABLE, out)
    return out


@contextmanager
def _one_compilation_at_a_time(kernel) -> Iterator[None]:
    """Processes that fly together on a fresh install (test workers, Dask workers, CLI runs side by side) would
    each compile the kernel, a minute of CPU apiece; instead the first takes a lock beside numba's cache and
    compiles, and the others wait for it and then load what it wrote (numba reads its cache index when it
    compiles, so a waiter finds the new entry)."""
    if kernel is not K or not kernel_needs_compiling():
        yield
        return
    try:
        cache = Path(K.simulate_batch._cache._cache_path)
        cache.mkdir(parents=True, exist_ok=True)
        lock = open(cache / "simulate_batch.compile-lock", "a")
    except (AttributeError, OSError):   # another numba, or a cache we cannot write: compile without the lock
        yield
        return
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)   # released when the file is closed, or by the OS if the process dies
        yield


def divergence_message(batch: Batch, met: np.ndarray, v: int) -> str | None:
    step = int(met[v, K.M_DIVERGED_STEP])
    if step < 0:
        return None
    code = int(met[v, K.M_DIVERGED_CODE])
    what = DIVERGENCE[code]
    if code == K.DIVERGED_NONFINITE:
        what += f" (first: {K.STATE_NAMES[int(met[v, K.M_DIVERGED_STATE])]})"
    return f"controller '{batch.names[v]}' diverged at t = {step * batch.dt:.3f} s: {what}"


def flight_metrics(batch: Batch, met_row: np.ndarray) -> dict:
    n = met_row[K.M_N]
    return {
        "peak_deviation": float(met_row[K.M_PEAK]),
        "rms_deviation": float(math.sqrt(met_row[K.M_SUMSQ] / n)) if n else 0.0,
        "max_tilt_rad": float(met_row[K.M_MAX_TILT]),
        "max_pitch_cmd_rad": float(met_row[K.M_MAX_PITCH_CMD]),
        "max_roll_cmd_rad": float(met_row[K.M_MAX_ROLL_CMD]),
        "saturation_s": float(met_row[K.M_SAT_STEPS] * batch.dt),
        "tilt_limit_s": float(met_row[K.M_TILT_LIMIT_STEPS] * batch.dt),
        "max_tilt_demand_rad": float(met_row[K.M_MAX_TILT_DEMAND]),
        "rotor_speed_min_rad_s": float(met_row[K.M_MIN_ROTOR]),
        "rotor_speed_max_rad_s": float(met_row[K.M_MAX_ROTOR]),
    }


def step_response(flight: Flight, axis: str) -> dict | None:
    """Rise time (10-90 %) and overshoot of the first reference step of ``axis`` (Fig. 7a: about 0.2 s)."""
    if axis not in ("roll", "pitch", "yaw", "x", "y", "z"):
        return None
    value, reference, _ = AXIS_CHANNEL[axis]
    t, y, r = flight.channel("t"), flight.channel(value), flight.channel(reference)
    changes = np.flatnonzero(np.diff(r) != 0)
    if changes.size == 0:
        return None
    i0 = changes[0] + 1
    i1 = changes[1] + 1 if changes.size > 1 else t.size
    y0, step = r[i0 - 1], r[i0] - r[i0 - 1]
    x = (y[i0:i1] - y0) / step
    above10, above90 = np.flatnonzero(x >= 0.1), np.flatnonzero(x >= 0.9)
    rise = float(t[i0 + above90[0]] - t[i0 + above10[0]]) if above90.size and above10.size else None
    return {"start_s": float(t[i0]), "amplitude": float(step), "rise_time_s": rise,
            "overshoot_percent": float(100 * max(0.0, x.max() - 1))}


def check_hover_trim(batch: Batch, duration_s: float = 1.0) -> None:
    """Self-check: with no input (no noise, disturbance, wind or reference change, level start) every flight
    holds its hover trim to 1e-6 m and 1e-6 rad."""
    n = int(round(duration_s / batch.dt))
    par = batch.fleet.par.copy()
    par[:, K.P_SIG_GYRO:K.P_SIG_RPM + 1] = 0.0
    par[:, K.P_BIAS_GYRO:K.P_BIAS_ACC + 3] = 0.0
    ref = np.repeat(batch.schedules.ref[:1], n, axis=0)
    ref[:, K.R_ROLL] = ref[:, K.R_PITCH] = 0.0
    ref[:, K.R_PREV:] = ref[:, K.R_X:K.R_X + 3]
    quiet = replace(batch.with_schedules(
        ref=ref, window=np.ones(n, dtype=np.bool_), d_kind=np.zeros(0, dtype=np.int64), d_t0=np.zeros(0),
        d_t1=np.zeros(0), d_val=np.zeros((0, 3)), w_t0=np.zeros(0), w_t1=np.zeros(0), w_vel=np.zeros((0, 3)),
        w_shape=np.zeros(0, dtype=np.int64), w_box=np.zeros((0, 6)), w_edge=np.zeros(0)
    ).with_options(n_steps=n, rec_every=10), fleet=batch.fleet._replace(par=par))
    met, rec = fly(quiet)
    names = [c for c, _ in K.CHANNELS]
    pos = rec[:, :, [names.index(c) for c in ("x", "y", "z")]]
    for v, name in enumerate(batch.names):
        drift = float(np.abs(pos[v] - ref[0, K.R_X:K.R_X + 3]).max())
        tilt = float(met[v, K.M_MAX_TILT])
        if divergence_message(quiet, met, v) or not drift <= 1e-6 or not tilt <= 1e-6:
            raise SimulationError(f"hover trim check failed for controller '{name}': with zero input the "
                                  f"vehicle moved {drift:.3g} m and tilted {tilt:.3g} rad in {duration_s} s: either "
                                  f"the loop is unstable at hover (rounding errors grow) or the vehicle's trim and "
                                  f"the INDI initial state disagree")


def kernel_needs_compiling() -> bool:
    """True when the next flight compiles the kernel (about a minute): not yet compiled in this process, and no
    fresh copy in numba's on-disk cache (written by the first compilation, reused by later processes)."""
    if not hasattr(K.simulate_batch, "signatures"):   # NUMBA_DISABLE_JIT=1: plain Python, nothing compiles
        return False
    if K.simulate_batch.signatures:
        return False
    try:
        # numba's cache index is empty when missing or older than kernel.py
        return not K.simulate_batch._cache._cache_file._load_index()
    except (AttributeError, OSError, ValueError):  # another numba: assume the worst, say it may compile
        return True


def run_scenario(cfg: ScenarioConfig, path: Path, *, on_compile: Callable[[str], None] | None = None
                 ) -> ScenarioResult:
    """Fly every controller of ``cfg``.

    Parameters
    ----------
    cfg, path : ScenarioConfig, Path
        The scenario and its file, as for ``build_batch``.
    on_compile : callable, optional
        Called with a one-line notice before a flight that first compiles the kernel (the CLI prints it).

    Returns
    -------
    ScenarioResult

    Raises
    ------
    SimulationError
        A flight diverged or broke an invariant (the hover trim check).
    """
    start = time.perf_counter()
    built = build_batch(cfg, path)
    batch, vehicle, controller_model = built.batch, built.vehicle, built.controller_model
    if on_compile is not None and kernel_needs_compiling():
        on_compile("compiling the simulator kernel (first run only, about a minute; numba caches it)")
    met, rec = fly(batch)
    for v in range(len(batch.names)):
        msg = divergence_message(batch, met, v)
        if msg:
            raise SimulationError(f"{cfg.name}: {msg}")
    check_hover_trim(batch)
    flights = {name: Flight(name, rec[v], flight_metrics(batch, met[v])) for v, name in enumerate(batch.names)}
    for f in flights.values():
        step = step_response(f, cfg.metrics.axis)
        if step is not None:
            f.metrics["step_response"] = step
    return ScenarioResult(config=cfg, config_hash=config_hash(cfg), vehicle=vehicle, flights=flights,
                          windows=_windows(cfg), controller_model=controller_model,
                          wall_time_s=time.perf_counter() - start, inputs=scenario_inputs(cfg, path))

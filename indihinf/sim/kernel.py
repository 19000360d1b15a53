"""The compiled hot loop: a batch of quadrotors, each with its own sensors and INDI/linear controllers.

One code path for one vehicle and for N: the outer loop runs over groups of up to LANES vehicles (in
parallel), the inner loop over 500 Hz control steps, each step first through the controller's phases, each
phase over the group's vehicles (the plain arithmetic vectorized across them, the libm calls, linear controllers
and metrics one vehicle at a time), then the truth of all of them at once (RK4 vectorized across vehicles).
Everything a vehicle needs is in its row of the arrays below or its lane of the group's, so vehicles never
interact and the result depends neither on the number of threads nor on the grouping.

Conventions: world frame NED, body frame FRD, ZYX Euler angles, quaternion scalar first (w, x, y, z),
rotating body to world. Motors (paper eq. 9, Fig. 3): 1 front right, 2 front left, 3 back left, 4 back
right; 1 and 3 spin counter-clockwise seen from above (their reaction torque yaws the body positively).
Motor commands are in Paparazzi's command unit, 0..u_max (9600), mapped linearly to rotor speed.

State (17): position (3, m), velocity (3, m/s), quaternion (4), body rates (3, rad/s), rotor speeds (4, rad/s).

The truth is integrated by RK4 with ``substeps`` steps per control period, the motor commands held
(zero-order hold) over the period after a per-vehicle transport delay (``P_DELAY``). Why numba: the controller
is sequential in time at 500 Hz, so numpy cannot vectorize across steps, and its per-call overhead (~1 us) times
a few hundred operations per step is 100x slower than compiled code; numba compiles this same Python source
(``simulate_batch.py_func`` runs it uncompiled, the baseline of the benchmark).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange
from numba.core import ir_utils
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import NopythonRewrites
from scipy.special import ndtri

# ---- per-vehicle parameters: columns of ``par`` ---------------------------------------------------------
P_MASS, P_IXX, P_IYY, P_IZZ, P_LX, P_LY, P_KT, P_KQ, P_IR, P_TAU = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
P_WMIN, P_WMAX, P_DRAG, P_G, P_DRAG_LIN = 10, 11, 12, 13, 14
P_SIG_GYRO, P_SIG_ACC, P_SIG_POS, P_SIG_VEL, P_SIG_ATT, P_SIG_RPM = 15, 16, 17, 18, 19, 20
P_BIAS_GYRO, P_BIAS_ACC = 21, 24          # 3 columns each
P_CTRL_MASS, P_ALPHA_ACT = 27, 28         # controller's model: mass (guidance), actuator step alpha
P_FILT = 29                               # 6 columns: ZOH H(s) phi00 phi01 phi10 phi11 gamma0 gamma1
P_UMAX, P_MAX_TILT = 35, 36
P_CTRL_KT = 37                            # controller's model: thrust coefficient of eq. (8), N/(rad/s)^2
P_DELAY = 38                              # transport delay of the motor commands, s (INDI ignores it)
N_PAR = 39

MODE_ATTITUDE, MODE_POSITION = 0, 1
THRUST_ACCELEROMETER, THRUST_ROTOR_SPEEDS = 0, 1   # where the guidance INDI's f_Bf comes from
INCREMENT_SIGNED, INCREMENT_NORM = 0, 1            # the thrust increment: signed, or eq. (19)'s norm

# ---- controller loops: index of the first axis of K_* ----------------------------------------------------
LOOP_ROLL, LOOP_PITCH, LOOP_YAW, LOOP_X, LOOP_Y, LOOP_Z = 0, 1, 2, 3, 4, 5

# ---- reference columns (per control step): attitude (rad), position (m), previous waypoint (m) -----------
R_ROLL, R_PITCH, R_YAW, R_X, R_Y, R_Z, R_PREV = 0, 1, 2, 3, 4, 5, 6
N_REF = 9

# ---- disturbance kinds ----------------------------------------------------------------------------------
D_FORCE, D_TORQUE, D_ATT_INPUT, D_POS_INPUT = 0, 1, 2, 3

# ---- deviation measured by the metrics --------------------------------------------------------------------
AXIS_ROLL, AXIS_PITCH, AXIS_YAW, AXIS_X, AXIS_Y, AXIS_Z, AXIS_CROSS_TRACK = 0, 1, 2, 3, 4, 5, 6

# ---- online metrics: columns of ``met`` -----------------------------------------------------------------
M_PEAK, M_SUMSQ, M_N, M_MAX_TILT, M_MAX_PITCH_CMD, M_MAX_ROLL_CMD, M_SAT_STEPS = 0, 1, 2, 3, 4, 5, 6
M_MIN_ROTOR, M_MAX_ROTOR, M_TILT_LIMIT_STEPS, M_DIVERGED_STEP, M_DIVERGED_CODE, M_DIVERGED_STATE = 7, 8, 9, 10, 11, 12
M_MAX_TILT_DEMAND = 13    # the tilt the guidance law asks for before the max_tilt clamp
N_MET = 14
DIVERGED_NONFINITE, DIVERGED_RATE, DIVERGED_FLIPPED, DIVERGED_POSITION = 1, 2, 3, 4
MAX_RATE_RAD_S = 60.0        # beyond any manoeuvre of these scenarios: the vehicle is tumbling
MAX_POSITION_ERROR_M = 50.0

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r", "w1", "w2", "w3", "w4")

# ---- recorded channels (columns of ``rec``) ---------------------------------------------------------------
CHANNELS = (
    ("t", "s"), ("x", "m"), ("y", "m"), ("z", "m"), ("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"),
    ("phi", "rad"), ("theta", "rad"), ("psi", "rad"), ("p", "rad/s"), ("q", "rad/s"), ("r", "rad/s"),
    ("w1", "rad/s"), ("w2", "rad/s"), ("w3", "rad/s"), ("w4", "rad/s"),
    ("u1", "cmd"), ("u2", "cmd"), ("u3", "cmd"), ("u4", "cmd"),
    ("phi_c", "rad"), ("theta_c", "rad"), ("psi_c", "rad"), ("thrust_c", "N"),
    ("nu_p", "rad/s^2"), ("nu_q", "rad/s^2"), ("nu_r", "rad/s^2"),
    ("nu_ax", "m/s^2"), ("nu_ay", "m/s^2"), ("nu_az", "m/s^2"),
    ("x_ref", "m"), ("y_ref", "m"), ("z_ref", "m"), ("phi_ref", "rad"), ("theta_ref", "rad"), ("psi_ref", "rad"),
    ("wind_x", "m/s"), ("wind_y", "m/s"), ("wind_z", "m/s"),
    ("fd_x", "N"), ("fd_y", "N"), ("fd_z", "N"), ("taud_x", "N m"), ("taud_y", "N m"), ("taud_z", "N m"),
    ("gyro_p", "rad/s"), ("gyro_q", "rad/s"), ("gyro_r", "rad/s"),
    ("acc_x", "m/s^2"), ("acc_y", "m/s^2"), ("acc_z", "m/s^2"), ("deviation", "axis unit"),
)
N_CH = len(CHANNELS)

# motor geometry of eq. (9): sign of x, sign of y, yaw reaction sign (+1: counter-clockwise from above)
SIGN_X = (1.0, 1.0, -1.0, -1.0)
SIGN_Y = (1.0, -1.0, -1.0, 1.0)
SIGN_YAW = (1.0, -1.0, 1.0, -1.0)
MOTOR_SX, MOTOR_SY, MOTOR_YAW = np.array(SIGN_X), np.array(SIGN_Y), np.array(SIGN_YAW)


# ---- the kernel's inputs and outputs (named tuples: numba compiles their field access away) ---------------
Fleet = namedtuple("Fleet", ("par", "G12inv", "G2", "K_A", "K_B", "K_C", "K_D", "K_n", "seeds"))
Fleet.__doc__ = """Per vehicle (first axis): parameters ``par`` (columns P_*); INDI's model G12inv = (G1 + G2)^-1 of
eq. (14) and G2 (V x 4 x 4; rows p_dot, q_dot, r_dot, a_z; columns motors; per command increment per sample);
the discrete linear controllers of the six loops K_A, K_B, K_C, K_D (V x 6 x ...; loops LOOP_*) with their
orders K_n; the noise seed."""
Schedules = namedtuple("Schedules", ("ref", "window", "d_kind", "d_t0", "d_t1", "d_val",
                                     "w_t0", "w_t1", "w_vel", "w_shape", "w_box", "w_edge"))
Schedules.__doc__ = """Shared by the batch: the reference per control step (columns R_*); ``window`` marks the
steps inside a metric window; disturbances (kind D_*, start, end, value) and wind components (start, end,
velocity, shape 0 step / 1 gust, region box [x0 x1 y0 y1 z0 z1], edge width)."""
Options = namedtuple("Options", ("mode", "n_steps", "substeps", "pos_every", "rpm_feedback", "use_g2",
                                 "rec_every", "axis", "dt", "noise", "thrust_estimate", "thrust_increment"))
Options.__doc__ = """Shared by the batch: MODE_*, control steps, RK4 steps per step, control steps per position
sample, 1 for rotor-speed feedback (else the actuator model), 1 to use G2, control steps per recorded row (0:
no recording), the metric axis (AXIS_*), the control period (s), the normal draws (NOISE_*), THRUST_* (f_Bf of
the guidance INDI) and INCREMENT_* (the thrust increment)."""
Outputs = namedtuple("Outputs", ("met", "rec"))
Outputs.__doc__ = """Filled by the kernel: online metrics (V x N_MET, columns M_*) and the record (V x rows x
N_CH, channels CHANNELS)."""


def make_options(*, mode: int, n_steps: int, substeps: int, pos_every: int, rpm_feedback: bool, use_g2: bool,
                 rec_every: int, axis: int, dt: float, noise: int = 0, thrust_estimate: int = THRUST_ROTOR_SPEEDS,
                 thrust_increment: int = INCREMENT_SIGNED) -> Options:
    """Options with the types the compiled kernel is specialized for (a different type would recompile it)."""
    return Options(int(mode), int(n_steps), int(substeps), int(pos_every), int(rpm_feedback), int(use_g2),
                   int(rec_every), int(axis), float(dt), int(noise), int(thrust_estimate), int(thrust_increment))


# ---- random numbers: splitmix64, one stream per vehicle ------------------------------------------------------
# numpy's Generator cannot be stepped per vehicle inside compiled parallel code; this counter-based stream
# is, and its seed comes from numpy.random.default_rng(config seed). Two ways to a standard normal:
# NOISE_TABLE, the quantile of 16 random bits: 65536 equiprobable values (tails cut at 4.32 sigma, variance
# 0.99997), ten times cheaper than Box-Muller, which was a third of the simulator's time; NOISE_EXACT,
# Box-Muller on 53-bit uniforms (both values of each pair used; tails out to 8.6 sigma), for statistics of
# rare events (the table never draws beyond 4.32 sigma).
NOISE_TABLE, NOISE_EXACT = 0, 1
NORMAL_TABLE = ndtri((np.arange(65536) + 0.5) / 65536)


# The step loop takes no array views and calls no function it does not inline: a view (``s[6:10]``,
# ``f_gyro[a]``, ``ref[k]``) or an array passed to a function that is not inlined costs a reference-count
# update each time, and in this loop those updates took most of the time (measured). So the helpers take
# scalars and whole arrays with indices, return tuples of scalars, and are all ``inline="always"`` (a helper
# of scalars only could be a call without reference counts, but the derivative as a call leaves the RK4 loop
# scalar, 0.8x to 0.9x the speed, measured); the vehicle's state lives in a few small arrays allocated once per
# group and in scalars. Only ``_fly_group``, called once per group, is a function of its own (see there).

@njit(cache=True, error_model="numpy", inline="always")
def _bits(state):
    """splitmix64: the next state and its 64 random bits."""
    state += np.uint64(0x9E3779B97F4A7C15)
    z = state
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return state, z ^ (z >> np.uint64(31))


@njit(cache=True, error_model="numpy", inline="always")
def _draw(noise, state, spare, table):
    """One standard normal of the vehicle's stream: returns the new stream state, the new spare (the second
    value of a Box-Muller pair, NaN if none) and the draw."""
    if noise == NOISE_EXACT:
        if spare == spare:
            return state, np.nan, spare
        state, b1 = _bits(state)
        state, b2 = _bits(state)
        u1 = (float(b1 >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)   # (0, 1), 53 bits
        u2 = float(b2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
        rad = math.sqrt(-2.0 * math.log(u1))
        return state, rad * math.sin(2 * math.pi * u2), rad * math.cos(2 * math.pi * u2)
    state, b = _bits(state)
    return state, spare, table[b >> np.uint64(48)]


@njit(cache=True, error_model="numpy")
def normal_samples(n, seed, noise, table):
    """``n`` draws of the kernel's normal stream from ``seed`` (``noise``: NOISE_TABLE or NOISE_EXACT), for
    checking its distribution."""
    state = np.uint64(seed)
    spare = np.nan
    out = np.empty(n)
    for i in range(n):
        state, spare, out[i] = _draw(noise, state, spare, table)
    return out


# ---- rotations ----------------------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _rotation(w, x, y, z):
    """Body-to-world rotation matrix of the unit quaternion (w, x, y, z), row by row."""
    return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))


@njit(cache=True, error_model="numpy", inline="always")
def _euler(w, x, y, z):
    """ZYX Euler angles (phi, theta, psi) of the quaternion."""
    return (math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
            math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


@njit(cache=True, error_model="numpy", inline="always")
def _quat_from_euler_cs(phi, theta, cy, sy):
    """Quaternion of the ZYX Euler angles, given cos and sin of psi / 2."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@njit(cache=True, error_model="numpy", inline="always")
def _perturb(w, x, y, z, ex, ey, ez):
    """The quaternion rotated by the small body-axis angles (ex, ey, ez) (first order), normalized."""
    hx, hy, hz = ex / 2, ey / 2, ez / 2
    o0 = w - x * hx - y * hy - z * hz
    o1 = x + w * hx + y * hz - z * hy
    o2 = y + w * hy - x * hz + z * hx
    o3 = z + w * hz + x * hy - y * hx
    n = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2 + o3 * o3)   # x * x: the square root vectorizes (see _rk4_update)
    return o0 / n, o1 / n, o2 / n, o3 / n


@njit(cache=True, error_model="numpy", inline="always")
def _attitude_error(q0, q1, q2, q3, c0, c1, c2, c3):
    """Body-axis attitude error 2 sign(w) vec(q^-1 qc): ~ (phi_c - phi, theta_c - theta, psi_c - psi) near level."""
    w = q0 * c0 + q1 * c1 + q2 * c2 + q3 * c3
    x = q0 * c1 - q1 * c0 - q2 * c3 + q3 * c2
    y = q0 * c2 + q1 * c3 - q2 * c0 - q3 * c1
    z = q0 * c3 - q1 * c2 + q2 * c1 - q3 * c0
    s = 2.0 if w >= 0 else -2.0
    return s * x, s * y, s * z


@njit(cache=True, inline="always")
def _body_z(phi, theta, psi):
    """b_z of eq. (17), the body's vertical axis in the world frame."""
    sph, cph, sth, cth, sps, cps = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), \
        math.sin(psi), math.cos(psi)
    return sph * sps + cph * cps * sth, cph * sps * sth - cps * sph, cph * cth


# ---- environment ------------------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _smooth_box(value, lo, hi, edge):
    """1 inside [lo, hi], 0 outside, a linear ramp of width ``edge`` at each side."""
    if edge <= 0:
        return 1.0 if lo <= value <= hi else 0.0
    return max(0.0, min(1.0, (value - lo) / edge + 0.5, (hi - value) / edge + 0.5))


@njit(cache=True, error_model="numpy", inline="always")
def _wind(t, x, y, z, sch):
    """Wind velocity (world, m/s) at time t and position (x, y, z): the sum of the configured components."""
    w_t0, w_t1, w_vel, w_box, w_edge = sch.w_t0, sch.w_t1, sch.w_vel, sch.w_box, sch.w_edge
    o0 = o1 = o2 = 0.0
    for j in range(w_t0.size):
        if t < w_t0[j] or t >= w_t1[j]:
            continue
        s = 1.0
        if sch.w_shape[j] == 1:  # 1 - cos gust over the window
            s = 0.5 * (1 - math.cos(2 * math.pi * (t - w_t0[j]) / (w_t1[j] - w_t0[j])))
        s *= _smooth_box(x, w_box[j, 0], w_box[j, 1], w_edge[j])
        s *= _smooth_box(y, w_box[j, 2], w_box[j, 3], w_edge[j])
        s *= _smooth_box(z, w_box[j, 4], w_box[j, 5], w_edge[j])
        o0 += s * w_vel[j, 0]
        o1 += s * w_vel[j, 1]
        o2 += s * w_vel[j, 2]
    return o0, o1, o2


@njit(cache=True, error_model="numpy", inline="always")
def _disturbance(t, kind, sch):
    """Sum of the disturbances of ``kind`` active at t."""
    d_kind, d_t0, d_t1, d_val = sch.d_kind, sch.d_t0, sch.d_t1, sch.d_val
    o0 = o1 = o2 = 0.0
    for j in range(d_kind.size):
        if d_kind[j] == kind and d_t0[j] <= t < d_t1[j]:
            o0 += d_val[j, 0]
            o1 += d_val[j, 1]
            o2 += d_val[j, 2]
    return o0, o1, o2


# ---- rigid body, rotors and motors: eqs. (6)-(9) -----------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _thrust_axis(s):
    """Third column of the body-to-world rotation: the thrust direction is -b_z."""
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    return 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)


@njit(cache=True, error_model="numpy", inline="always")
def _body(p):
    """The vehicle's constants the derivative uses, as a tuple of scalars read (and reciprocals taken) once per
    flight: in the loop every read of ``p`` is a load (numba cannot tell that the loop's stores leave it alone)."""
    return (p[P_IXX], p[P_IYY], p[P_IZZ], p[P_KT], p[P_KQ], p[P_IR], 1.0 / p[P_TAU], 1.0 / p[P_MASS], p[P_G],
            p[P_DRAG], p[P_DRAG_LIN], p[P_LX], p[P_LY])


@njit(cache=True, error_model="numpy", inline="always")
def _acceleration(v0, v1, v2, thrust, r02, r12, r22, fd0, fd1, fd2, wi0, wi1, wi2, body):
    """World acceleration, eq. (6), with aerodynamic drag on the air-relative velocity: quadratic (body) +
    linear (rotor drag)."""
    _, _, _, _, _, _, _, inv_m, g, drag, drag_lin, _, _ = body
    vr0, vr1, vr2 = v0 - wi0, v1 - wi1, v2 - wi2
    c = drag * math.sqrt(vr0 * vr0 + vr1 * vr1 + vr2 * vr2) + drag_lin
    return ((-thrust * r02 - c * vr0 + fd0) * inv_m, (-thrust * r12 - c * vr1 + fd1) * inv_m,
            g + (-thrust * r22 - c * vr2 + fd2) * inv_m)


@njit(cache=True, error_model="numpy", inline="always")
def _specific_force_acceleration(s, fd0, fd1, fd2, wi0, wi1, wi2, body):
    """The world acceleration alone (what the accelerometer needs): the rotors' thrust, no torques."""
    kT = body[3]
    thrust = 0.0   # the four rotors written out, in their order (a loop here kept the lanes' loop scalar)
    thrust += kT * s[13] * s[13]
    thrust += kT * s[14] * s[14]
    thrust += kT * s[15] * s[15]
    thrust += kT * s[16] * s[16]
    r02, r12, r22 = _thrust_axis(s)
    return _acceleration(s[3], s[4], s[5], thrust, r02, r12, r22, fd0, fd1, fd2, wi0, wi1, wi2, body)


# ---- the truth of a group of vehicles: structure of arrays ------------------------------------------------
# Vehicles fly in groups of up to LANES, in lock step; their truth lives in one array per group, ``G``, a row
# of LANES values per quantity: the 17 states (G_S), the commanded rotor speeds (G_W, 4) and the body's
# constants of ``_body`` (G_B, 13). The RK4 loop runs over the lanes with every index a constant offset from
# the lane, so LLVM vectorizes it (4 lanes per AVX2 instruction): the stages stay in registers (tuples), no
# call is left in the loop, and each lane computes exactly what one vehicle computed alone (no reassociation,
# no fused multiply-add), so the result is the same bit for bit.
LANES = 8
PARALLEL_CHUNK = 1      # groups handed to a thread at a time (scenario.fly)
# The controller's phases keep their rows there too (see ``_fly_group``): the attitude estimate's quaternion
# (G_Q, 4), the applied motor commands (G_U, 4), the motor map's constants (G_C: the lowest rotor speed, the speed
# range, the command range), the filters' states (G_F, two rows per filter, see ``_fx``), inputs (G_FU, one per
# filter) and coefficients (G_FC, 6: the columns P_FILT of ``par``), the sensors' readings: gyro (G_GY, 3),
# accelerometer (G_AC, 3), position and velocity (G_PM, G_VM, 3 each), the actuators' state (G_UA, 4: the
# model's or the rotor-speed sensor's commands), the wind at the vehicle (G_WI, 3), the sensors' constants (G_PS,
# 12: see ``_sensor_constants``) and the step's normal draws (G_Z, 19: see ``_draws_lane``); for the stabilization
# INDI (``_stabilization_group``) the increments (G_IN, 4), INDI's model G2 and G12inv (G_G2, G_GI, 16 each, row
# by row), the actuator model's alpha (G_AL), the motor commands and their last increments (G_UC, G_DU, 4 each)
# and whether a command saturated (G_SAT, 1.0 or 0.0); for the guidance's tilt limit (``_tilt_group``) its inputs
# (G_T, 3: the thrust vector T_c of eq. 18; G_MC, the controller's mass; G_TT, tan of max_tilt; G_TD, tan of the
# largest tilt demand so far) and results (G_TH, thrust_c; G_SA, asin's argument of eq. 20; G_AY, G_AX, atan2's;
# G_UP, G_HZ, the vertical and horizontal thrust before the limit; G_FD, 1.0 where the tilt demand may have risen;
# G_FL, 1.0 where the limit acted); the arguments of the attitude estimate's Euler angles (G_EA, 5: see
# ``_estimates_group``).
G_S, G_W, G_B, G_Q, G_U, G_C = 0, 17 * LANES, 21 * LANES, 34 * LANES, 38 * LANES, 42 * LANES
G_F, G_FU, G_FC = 45 * LANES, 73 * LANES, 87 * LANES
G_GY, G_AC, G_PM, G_VM, G_UA, G_WI = 93 * LANES, 96 * LANES, 99 * LANES, 102 * LANES, 105 * LANES, 109 * LANES
G_PS, G_Z = 112 * LANES, 124 * LANES
G_IN, G_G2, G_GI, G_AL, G_UC, G_DU, G_SAT = 143 * LANES, 147 * LANES, 163 * LANES, 179 * LANES, 180 * LANES, \
    184 * LANES, 188 * LANES
G_T, G_MC, G_TT, G_TD, G_TH, G_SA, G_AY, G_AX = 189 * LANES, 192 * LANES, 193 * LANES, 194 * LANES, 195 * LANES, \
    196 * LANES, 197 * LANES, 198 * LANES
G_UP, G_HZ, G_FD, G_FL, G_EA = 199 * LANES, 200 * LANES, 201 * LANES, 202 * LANES, 203 * LANES
N_G = 208 * LANES


@njit(cache=True, error_model="numpy", inline="always")
def _rotor(w, w_cmd, inv_tau, kT, kQ, ir, sign_x, sign_y, sign_yaw, thrust, tx, ty, tz, h_rotor):
    """Rotor speed derivative of one motor and its thrust and torques added to the sums."""
    w_dot = (w_cmd - w) * inv_tau
    T = kT * w * w
    thrust += T
    tx -= sign_y * T              # a thrust at +y rolls the body negatively
    ty += sign_x * T
    # drag reaction and spin-up reaction (the G2 term of eqs. 8-9) of the rotor
    tz += sign_yaw * (kQ * w * w + ir * w_dot)
    h_rotor -= sign_yaw * ir * w
    return w_dot, thrust, tx, ty, tz, h_rotor


@njit(cache=True, error_model="numpy", inline="always")
def _derivative(s, w_cmd, fd0, fd1, fd2, td0, td1, td2, wi0, wi1, wi2, body):
    """The derivative f(s) of the 17-state ``s`` (a tuple), as a tuple.

    Written out by hand (the motor signs as constants, only the third column of the rotation, reciprocals):
    RK4 evaluates it four times per step and it is most of the truth's time."""
    ixx, iyy, izz, kT, kQ, ir, inv_tau, _, _, _, _, lx, ly = body
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    r02, r12, r22 = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)
    thrust = tx = ty = tz = 0.0
    h_rotor = 0.0  # rotor angular momentum along body z
    d13, thrust, tx, ty, tz, h_rotor = _rotor(s[13], w_cmd[0], inv_tau, kT, kQ, ir, SIGN_X[0], SIGN_Y[0],
                                              SIGN_YAW[0], thrust, tx, ty, tz, h_rotor)
    d14, thrust, tx, ty, tz, h_rotor = _rotor(s[14], w_cmd[1], inv_tau, kT, kQ, ir, SIGN_X[1], SIGN_Y[1],
                                              SIGN_YAW[1], thrust, tx, ty, tz, h_rotor)
    d15, thrust, tx, ty, tz, h_rotor = _rotor(s[15], w_cmd[2], inv_tau, kT, kQ, ir, SIGN_X[2], SIGN_Y[2],
                                              SIGN_YAW[2], thrust, tx, ty, tz, h_rotor)
    d16, thrust, tx, ty, tz, h_rotor = _rotor(s[16], w_cmd[3], inv_tau, kT, kQ, ir, SIGN_X[3], SIGN_Y[3],
                                              SIGN_YAW[3], thrust, tx, ty, tz, h_rotor)
    tx *= ly
    ty *= lx
    a0, a1, a2 = _acceleration(s[3], s[4], s[5], thrust, r02, r12, r22, fd0, fd1, fd2, wi0, wi1, wi2, body)
    wx, wy, wz = s[10], s[11], s[12]
    # eq. (7) with the rotors' angular momentum: I w_dot = tau - w x (I w + h) + tau_d
    Lx, Ly, Lz = ixx * wx, iyy * wy, izz * wz + h_rotor
    return (s[3], s[4], s[5], a0, a1, a2,
            0.5 * (-qx * wx - qy * wy - qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx), 0.5 * (qw * wz + qx * wy - qy * wx),
            (tx - (wy * Lz - wz * Ly) + td0) / ixx, (ty - (wz * Lx - wx * Lz) + td1) / iyy,
            (tz - (wx * Ly - wy * Lx) + td2) / izz, d13, d14, d15, d16)


@njit(cache=True, error_model="numpy", inline="always")
def _stage(s, a, k):
    """The stage state s + a k (17-tuples)."""
    return (s[0] + a * k[0], s[1] + a * k[1], s[2] + a * k[2], s[3] + a * k[3], s[4] + a * k[4], s[5] + a * k[5],
            s[6] + a * k[6], s[7] + a * k[7], s[8] + a * k[8], s[9] + a * k[9], s[10] + a * k[10],
            s[11] + a * k[11], s[12] + a * k[12], s[13] + a * k[13], s[14] + a * k[14], s[15] + a * k[15],
            s[16] + a * k[16])


@njit(cache=True, error_model="numpy", inline="always")
def _lane(G, l):
    """Lane l of the group array: its state (17), commanded rotor speeds (4) and body constants (13), as tuples."""
    L = LANES
    s = (G[G_S + l], G[G_S + L + l], G[G_S + 2 * L + l], G[G_S + 3 * L + l], G[G_S + 4 * L + l],
         G[G_S + 5 * L + l], G[G_S + 6 * L + l], G[G_S + 7 * L + l], G[G_S + 8 * L + l], G[G_S + 9 * L + l],
         G[G_S + 10 * L + l], G[G_S + 11 * L + l], G[G_S + 12 * L + l], G[G_S + 13 * L + l],
         G[G_S + 14 * L + l], G[G_S + 15 * L + l], G[G_S + 16 * L + l])
    w_cmd = (G[G_W + l], G[G_W + L + l], G[G_W + 2 * L + l], G[G_W + 3 * L + l])
    body = (G[G_B + l], G[G_B + L + l], G[G_B + 2 * L + l], G[G_B + 3 * L + l], G[G_B + 4 * L + l],
            G[G_B + 5 * L + l], G[G_B + 6 * L + l], G[G_B + 7 * L + l], G[G_B + 8 * L + l], G[G_B + 9 * L + l],
            G[G_B + 10 * L + l], G[G_B + 11 * L + l], G[G_B + 12 * L + l])
    return s, w_cmd, body


@njit(cache=True, error_model="numpy", inline="always")
def _rk4_update(G, l, s, h, k1, k2, k3, k4):
    """Lane l's state after the RK4 step of length h from ``s`` with stage derivatives k1..k4, the quaternion
    normalized, stored in G."""
    L = LANES
    c = h / 6
    G[G_S + l] = s[0] + c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    G[G_S + L + l] = s[1] + c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    G[G_S + 2 * L + l] = s[2] + c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    G[G_S + 3 * L + l] = s[3] + c * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
    G[G_S + 4 * L + l] = s[4] + c * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
    G[G_S + 5 * L + l] = s[5] + c * (k1[5] + 2 * k2[5] + 2 * k3[5] + k4[5])
    q0 = s[6] + c * (k1[6] + 2 * k2[6] + 2 * k3[6] + k4[6])
    q1 = s[7] + c * (k1[7] + 2 * k2[7] + 2 * k3[7] + k4[7])
    q2 = s[8] + c * (k1[8] + 2 * k2[8] + 2 * k3[8] + k4[8])
    q3 = s[9] + c * (k1[9] + 2 * k2[9] + 2 * k3[9] + k4[9])
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)   # x * x, not x ** 2: that is a call LLVM keeps scalar
    G[G_S + 6 * L + l] = q0 / n
    G[G_S + 7 * L + l] = q1 / n
    G[G_S + 8 * L + l] = q2 / n
    G[G_S + 9 * L + l] = q3 / n
    G[G_S + 10 * L + l] = s[10] + c * (k1[10] + 2 * k2[10] + 2 * k3[10] + k4[10])
    G[G_S + 11 * L + l] = s[11] + c * (k1[11] + 2 * k2[11] + 2 * k3[11] + k4[11])
    G[G_S + 12 * L + l] = s[12] + c * (k1[12] + 2 * k2[12] + 2 * k3[12] + k4[12])
    G[G_S + 13 * L + l] = s[13] + c * (k1[13] + 2 * k2[13] + 2 * k3[13] + k4[13])
    G[G_S + 14 * L + l] = s[14] + c * (k1[14] + 2 * k2[14] + 2 * k3[14] + k4[14])
    G[G_S + 15 * L + l] = s[15] + c * (k1[15] + 2 * k2[15] + 2 * k3[15] + k4[15])
    G[G_S + 16 * L + l] = s[16] + c * (k1[16] + 2 * k2[16] + 2 * k3[16] + k4[16])


@njit(cache=True, error_model="numpy", inline="always")
def _rk4_lane(G, l, h, fd0, fd1, fd2, td0, td1, td2):
    """One RK4 step of length h of lane l of the group array ``G`` in still air, in place: the four stages
    written out (tuples in registers, no call left), so that the loop over the lanes vectorizes."""
    s, w_cmd, body = _lane(G, l)
    k1 = _derivative(s, w_cmd, fd0, fd1, fd2, td0, td1, td2, 0.0, 0.0, 0.0, body)
    k2 = _derivative(_stage(s, h / 2, k1), w_cmd, fd0, fd1, fd2, td0, td1, td2, 0.0, 0.0, 0.0, body)
    k3 = _derivative(_stage(s, h / 2, k2), w_cmd, fd0, fd1, fd2, td0, td1, td2, 0.0, 0.0, 0.0, body)
    k4 = _derivative(_stage(s, h, k3), w_cmd, fd0, fd1, fd2, td0, td1, td2, 0.0, 0.0, 0.0, body)
    _rk4_update(G, l, s, h, k1, k2, k3, k4)


@njit(cache=True, error_model="numpy", inline="always")
def _rk4_lane_windy(G, l, t, h, fd0, fd1, fd2, td0, td1, td2, sch):
    """The same step with the wind at every stage's time and position: the wind (a loop over its components,
    a cosine) keeps this loop scalar anyway, so its stages are a loop (one derivative to compile, not four)."""
    s, w_cmd, body = _lane(G, l)
    x = k1 = k2 = k3 = k4 = s
    for stage in range(4):
        ts = t if stage == 0 else (t + h if stage == 3 else t + h / 2)
        wi0, wi1, wi2 = _wind(ts, x[0], x[1], x[2], sch)
        k = _derivative(x, w_cmd, fd0, fd1, fd2, td0, td1, td2, wi0, wi1, wi2, body)
        if stage == 0:
            k1 = k
        elif stage == 1:
            k2 = k
        elif stage == 2:
            k3 = k
        else:
            k4 = k
        if stage < 3:
            x = _stage(s, h if stage == 2 else h / 2, k)
    _rk4_update(G, l, s, h, k1, k2, k3, k4)


@njit(cache=True, error_model="numpy", inline="always")
def _rk4_group(G, n_lanes, t, h, sch):
    """One RK4 step of every lane of the group. Force and torque disturbances are taken at the middle of the
    step (they are steps: exact unless an edge falls inside it)."""
    fd0, fd1, fd2 = _disturbance(t + h / 2, D_FORCE, sch)
    td0, td1, td2 = _disturbance(t + h / 2, D_TORQUE, sch)
    if sch.w_t0.size > 0:
        for l in range(n_lanes):
            _rk4_lane_windy(G, l, t, h, fd0, fd1, fd2, td0, td1, td2, sch)
    else:
        for l in range(n_lanes):
            _rk4_lane(G, l, h, fd0, fd1, fd2, td0, td1, td2)


# the commanded attitude and thrust of a lane, as its phases hand them on: columns of ``cmd_l`` in ``_fly_group``
C_PHI, C_THETA, C_THRUST, C_FBF, C_BZF = 0, 1, 2, 3, 4   # phi_c, theta_c, thrust_c, f_Bf, b_zf (3)
N_CMD = 7


# ---- discrete controller pieces ------------------------------------------------------------------------
# The controller's filters H(s), eq. (15), in states (y, y_dot): two rows of the group's array per filtered
# signal.
F_GYRO, F_ACC, F_ATT, F_FZ, F_ACT = 0, 3, 6, 9, 10   # gyro (3), world acceleration (3), Euler angles (3),
N_FILT = 14                                          # body-z specific force, actuators (4)


@njit(cache=True, error_model="numpy", inline="always")
def _fx(i, j):
    """The row of the group's array of filter i's state j (0: the filtered value, 1: its derivative)."""
    return G_F + (2 * i + j) * LANES


# ---- sensors of a lane: noise draws from its stream, in the order of the vehicle's own flight ------------------
S_BIAS_GYRO, S_BIAS_ACC, S_SIG_GYRO, S_SIG_ACC, S_SIG_POS, S_SIG_VEL, S_SIG_ATT, S_SIG_RPM = 0, 3, 6, 7, 8, 9, 10, 11


@njit(cache=True, error_model="numpy", inline="always")
def _sensor_constants(G, l, p):
    """Lane l's sensor constants from its parameters ``p`` into the rows G_PS + S_* of the group's array."""
    for a in range(3):
        G[G_PS + (S_BIAS_GYRO + a) * LANES + l] = p[P_BIAS_GYRO + a]
        G[G_PS + (S_BIAS_ACC + a) * LANES + l] = p[P_BIAS_ACC + a]
    G[G_PS + S_SIG_GYRO * LANES + l], G[G_PS + S_SIG_ACC * LANES + l] = p[P_SIG_GYRO], p[P_SIG_ACC]
    G[G_PS + S_SIG_POS * LANES + l], G[G_PS + S_SIG_VEL * LANES + l] = p[P_SIG_POS], p[P_SIG_VEL]
    G[G_PS + S_SIG_ATT * LANES + l], G[G_PS + S_SIG_RPM * LANES + l] = p[P_SIG_ATT], p[P_SIG_RPM]


# the lane's normal draws of a step, rows G_Z + Z_* of the group's array, in the order of its stream: gyro and
# accelerometer per axis (6), position and velocity per axis (6, every pos_every steps), the attitude estimate's
# error (3), the rotor speeds (4, with rotor-speed feedback)
Z_IMU, Z_POS, Z_ATT, Z_RPM = 0, 6, 12, 15


@njit(cache=True, error_model="numpy", inline="always")
def _draws_lane(G, l, rng_l, spare_l, normals, noise, pos_now, rpm_feedback):
    """Lane l's normal draws of the step (rows G_Z), from its stream."""
    L = LANES
    rng, spare = rng_l[l], spare_l[l]
    for j in range(Z_IMU, Z_POS):
        rng, spare, G[G_Z + j * L + l] = _draw(noise, rng, spare, normals)
    if pos_now:
        for j in range(Z_POS, Z_ATT):
            rng, spare, G[G_Z + j * L + l] = _draw(noise, rng, spare, normals)
    for j in range(Z_ATT, Z_RPM):
        rng, spare, G[G_Z + j * L + l] = _draw(noise, rng, spare, normals)
    if rpm_feedback == 1:
        for j in range(Z_RPM, Z_RPM + 4):
            rng, spare, G[G_Z + j * L + l] = _draw(noise, rng, spare, normals)
    rng_l[l], spare_l[l] = rng, spare


@njit(cache=True, error_model="numpy", inline="always")
def _gyro_acc_axis(G, l, a, s, Rt, aw0, aw1, aw2, g):
    """Axis a of lane l's gyro and accelerometer (bias, noise)."""
    L = LANES
    z_gyro, z_acc = G[G_Z + (Z_IMU + 2 * a) * L + l], G[G_Z + (Z_IMU + 2 * a + 1) * L + l]
    G[G_GY + a * L + l] = s[10 + a] + G[G_PS + (S_BIAS_GYRO + a) * L + l] + G[G_PS + S_SIG_GYRO * L + l] * z_gyro
    sf = (aw0 * Rt[a] + aw1 * Rt[3 + a] + (aw2 - g) * Rt[6 + a])  # R^T (a - g e_z)
    G[G_AC + a * L + l] = sf + G[G_PS + (S_BIAS_ACC + a) * L + l] + G[G_PS + S_SIG_ACC * L + l] * z_acc


@njit(cache=True, error_model="numpy", inline="always")
def _sense_imu(G, l, fd0, fd1, fd2, wi0, wi1, wi2):
    """Lane l's gyro and accelerometer in the wind (wi0, wi1, wi2) at the vehicle."""
    L = LANES
    s, _, body = _lane(G, l)
    G[G_WI + l], G[G_WI + L + l], G[G_WI + 2 * L + l] = wi0, wi1, wi2
    aw0, aw1, aw2 = _specific_force_acceleration(s, fd0, fd1, fd2, wi0, wi1, wi2, body)
    Rt = _rotation(s[6], s[7], s[8], s[9])
    g = body[8]
    _gyro_acc_axis(G, l, 0, s, Rt, aw0, aw1, aw2, g)
    _gyro_acc_axis(G, l, 1, s, Rt, aw0, aw1, aw2, g)
    _gyro_acc_axis(G, l, 2, s, Rt, aw0, aw1, aw2, g)


@njit(cache=True, error_model="numpy", inline="always")
def _position_axis(G, l, a):
    """Axis a of lane l's position and velocity measurement."""
    L = LANES
    G[G_PM + a * L + l] = G[G_S + a * L + l] + G[G_PS + S_SIG_POS * L + l] * G[G_Z + (Z_POS + 2 * a) * L + l]
    G[G_VM + a * L + l] = (G[G_S + (3 + a) * L + l]
                           + G[G_PS + S_SIG_VEL * L + l] * G[G_Z + (Z_POS + 2 * a + 1) * L + l])


@njit(cache=True, error_model="numpy", inline="always")
def _rpm_motor(G, l, i):
    """Motor i's rotor-speed measurement of lane l as a command (G_UA)."""
    L = LANES
    w_meas = G[G_S + (13 + i) * L + l] + G[G_PS + S_SIG_RPM * L + l] * G[G_Z + (Z_RPM + i) * L + l]
    G[G_UA + i * L + l] = (w_meas - G[G_C + l]) / G[G_C + L + l] * G[G_C + 2 * L + l]


# The sensors of every lane: first each lane's draws from its stream (scalar: with the table's reads the loop
# stays scalar), then their arithmetic, one function per loop over the lanes (vectorized; in one function
# together only some of the loops were). In wind the gyro and accelerometer are the caller's: the wind is a loop
# of its own per lane.

@njit(cache=True, error_model="numpy")
def _draws_group(G, n_lanes, rng_l, spare_l, normals, noise, pos_now, rpm_feedback):
    """Every lane's normal draws of the step (rows G_Z)."""
    for l in range(n_lanes):
        _draws_lane(G, l, rng_l, spare_l, normals, noise, pos_now, rpm_feedback)


@njit(cache=True, error_model="numpy")
def _imu_group(G, n_lanes, fd0, fd1, fd2):
    """Every lane's gyro and accelerometer in still air."""
    for l in range(n_lanes):
        _sense_imu(G, l, fd0, fd1, fd2, 0.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def _position_group(G, n_lanes):
    """Every lane's position and velocity measurements."""
    for l in range(n_lanes):
        _position_axis(G, l, 0)
        _position_axis(G, l, 1)
        _position_axis(G, l, 2)


@njit(cache=True, error_model="numpy")
def _rpm_group(G, n_lanes):
    """Every lane's rotor-speed sensor."""
    for l in range(n_lanes):
        _rpm_motor(G, l, 0)
        _rpm_motor(G, l, 1)
        _rpm_motor(G, l, 2)
        _rpm_motor(G, l, 3)


# The phases of the group's step that are plain arithmetic, over every lane (``_fly_group``): functions of their
# own, called once per step, because inlined into the group's flight their loops stayed scalar (measured in the
# object code), and alone they vectorize as the RK4 does. A stopped lane goes through them too (its values are no
# longer read).

@njit(cache=True, error_model="numpy")
def _estimates_group(G, n_lanes):
    """The attitude estimate of every lane: the truth's quaternion rotated by small random angles (an ideal AHRS
    with noise); from it the inputs of the filters but the Euler angles', and the arguments of the Euler angles'
    atan2, asin, atan2 (``_euler``; rows G_EA: roll's y and x, pitch's, yaw's y and x), which the caller takes."""
    L = LANES
    for l in range(n_lanes):
        sig = G[G_PS + S_SIG_ATT * L + l]
        z0, z1, z2 = G[G_Z + Z_ATT * L + l], G[G_Z + (Z_ATT + 1) * L + l], G[G_Z + (Z_ATT + 2) * L + l]
        w, x, y, z = _perturb(G[G_S + 6 * L + l], G[G_S + 7 * L + l], G[G_S + 8 * L + l], G[G_S + 9 * L + l],
                              sig * z0, sig * z1, sig * z2)
        G[G_Q + l], G[G_Q + L + l], G[G_Q + 2 * L + l], G[G_Q + 3 * L + l] = w, x, y, z
        G[G_EA + l], G[G_EA + L + l] = 2 * (w * x + y * z), 1 - 2 * (x * x + y * y)
        G[G_EA + 2 * L + l] = max(-1.0, min(1.0, 2 * (w * y - z * x)))
        G[G_EA + 3 * L + l], G[G_EA + 4 * L + l] = 2 * (w * z + x * y), 1 - 2 * (y * y + z * z)
        Re = _rotation(w, x, y, z)
        a0, a1, a2 = G[G_AC + l], G[G_AC + L + l], G[G_AC + 2 * L + l]
        G[G_FU + F_ACC * L + l] = Re[0] * a0 + Re[1] * a1 + Re[2] * a2 + 0.0   # the world acceleration
        G[G_FU + (F_ACC + 1) * L + l] = Re[3] * a0 + Re[4] * a1 + Re[5] * a2 + 0.0
        G[G_FU + (F_ACC + 2) * L + l] = Re[6] * a0 + Re[7] * a1 + Re[8] * a2 + G[G_B + 8 * L + l]
        G[G_FU + F_GYRO * L + l] = G[G_GY + l]
        G[G_FU + (F_GYRO + 1) * L + l] = G[G_GY + L + l]
        G[G_FU + (F_GYRO + 2) * L + l] = G[G_GY + 2 * L + l]
        G[G_FU + F_FZ * L + l] = a2
        G[G_FU + F_ACT * L + l] = G[G_UA + l]
        G[G_FU + (F_ACT + 1) * L + l] = G[G_UA + L + l]
        G[G_FU + (F_ACT + 2) * L + l] = G[G_UA + 2 * L + l]
        G[G_FU + (F_ACT + 3) * L + l] = G[G_UA + 3 * L + l]


@njit(cache=True, error_model="numpy", inline="always")
def _filter_lane(G, l, i, c):
    """One ZOH step of H(s) of filter i of lane l (coefficients ``c``, the columns P_FILT of ``par``)."""
    y, yd, u = G[_fx(i, 0) + l], G[_fx(i, 1) + l], G[G_FU + i * LANES + l]
    G[_fx(i, 0) + l] = c[0] * y + c[1] * yd + c[4] * u
    G[_fx(i, 1) + l] = c[2] * y + c[3] * yd + c[5] * u


@njit(cache=True, error_model="numpy")
def _filters_group(G, n_lanes):
    """One ZOH step of H(s) of every filter of every lane, its input in row G_FU + i (the filters written out:
    with a loop over them inside the loop over the lanes, the lanes' loop stays scalar)."""
    L = LANES
    for l in range(n_lanes):
        c = (G[G_FC + l], G[G_FC + L + l], G[G_FC + 2 * L + l], G[G_FC + 3 * L + l], G[G_FC + 4 * L + l],
             G[G_FC + 5 * L + l])
        _filter_lane(G, l, 0, c)
        _filter_lane(G, l, 1, c)
        _filter_lane(G, l, 2, c)
        _filter_lane(G, l, 3, c)
        _filter_lane(G, l, 4, c)
        _filter_lane(G, l, 5, c)
        _filter_lane(G, l, 6, c)
        _filter_lane(G, l, 7, c)
        _filter_lane(G, l, 8, c)
        _filter_lane(G, l, 9, c)
        _filter_lane(G, l, 10, c)
        _filter_lane(G, l, 11, c)
        _filter_lane(G, l, 12, c)
        _filter_lane(G, l, 13, c)


@njit(cache=True, error_model="numpy")
def _rotor_commands_group(G, n_lanes):
    """The commanded rotor speeds of every lane: its applied commands (row G_U) mapped linearly."""
    L = LANES
    for l in range(n_lanes):
        w0, dw, umax = G[G_C + l], G[G_C + L + l], G[G_C + 2 * L + l]
        G[G_W + l] = w0 + dw * G[G_U + l] / umax
        G[G_W + L + l] = w0 + dw * G[G_U + L + l] / umax
        G[G_W + 2 * L + l] = w0 + dw * G[G_U + 2 * L + l] / umax
        G[G_W + 3 * L + l] = w0 + dw * G[G_U + 3 * L + l] / umax


@njit(cache=True, error_model="numpy", inline="always")
def _g2_row(G, l, row):
    """Row ``row`` of lane l's increment plus G2 times its last command increments (eq. 14's G2 term)."""
    L = LANES
    acc2 = 0.0
    acc2 += G[G_G2 + 4 * row * L + l] * G[G_DU + l]
    acc2 += G[G_G2 + (4 * row + 1) * L + l] * G[G_DU + L + l]
    acc2 += G[G_G2 + (4 * row + 2) * L + l] * G[G_DU + 2 * L + l]
    acc2 += G[G_G2 + (4 * row + 3) * L + l] * G[G_DU + 3 * L + l]
    G[G_IN + row * L + l] += acc2


@njit(cache=True, error_model="numpy", inline="always")
def _motor_command(G, l, i):
    """Motor i's command of lane l before the clamp, eq. (14): the filtered actuator state plus G12inv times the
    increments; and that filtered state."""
    L = LANES
    du = 0.0
    du += G[G_GI + 4 * i * L + l] * G[G_IN + l]
    du += G[G_GI + (4 * i + 1) * L + l] * G[G_IN + L + l]
    du += G[G_GI + (4 * i + 2) * L + l] * G[G_IN + 2 * L + l]
    du += G[G_GI + (4 * i + 3) * L + l] * G[G_IN + 3 * L + l]
    u_f = G[_fx(F_ACT + i, 0) + l]
    return u_f + du, u_f


@njit(cache=True, error_model="numpy", inline="always")
def _actuator_model(G, l, i):
    """Motor i's actuator model of lane l, eq. (23): a first-order step toward its command."""
    L = LANES
    u_a = G[G_UA + i * L + l]
    G[G_UA + i * L + l] = u_a + G[G_AL + l] * (G[G_UC + i * L + l] - u_a)


@njit(cache=True, error_model="numpy")
def _stabilization_group(G, n_lanes, use_g2, rpm_feedback):
    """The stabilization INDI of every lane after its increments (G_IN): the G2 term (``use_g2``), the motor
    commands (G_SAT 1.0 if one saturated) and, without rotor-speed feedback, the actuator model (each loop
    vectorized)."""
    if use_g2 == 1:
        for l in range(n_lanes):
            _g2_row(G, l, 0)
            _g2_row(G, l, 1)
            _g2_row(G, l, 2)
            _g2_row(G, l, 3)
    # the clamps written out in the loop: min and max inside an inlined helper left the loop scalar
    L = LANES
    for l in range(n_lanes):
        umax = G[G_C + 2 * L + l]
        u0, f0 = _motor_command(G, l, 0)
        u1, f1 = _motor_command(G, l, 1)
        u2, f2 = _motor_command(G, l, 2)
        u3, f3 = _motor_command(G, l, 3)
        c0, c1, c2, c3 = min(umax, max(0.0, u0)), min(umax, max(0.0, u1)), min(umax, max(0.0, u2)), \
            min(umax, max(0.0, u3))
        G[G_UC + l], G[G_UC + L + l], G[G_UC + 2 * L + l], G[G_UC + 3 * L + l] = c0, c1, c2, c3
        G[G_DU + l], G[G_DU + L + l], G[G_DU + 2 * L + l], G[G_DU + 3 * L + l] = c0 - f0, c1 - f1, c2 - f2, c3 - f3
        saturated = ((u0 <= 0.0) | (u0 >= umax) | (u1 <= 0.0) | (u1 >= umax) | (u2 <= 0.0) | (u2 >= umax)
                     | (u3 <= 0.0) | (u3 >= umax))
        G[G_SAT + l] = 1.0 if saturated else 0.0
    if rpm_feedback == 0:
        for l in range(n_lanes):
            _actuator_model(G, l, 0)
            _actuator_model(G, l, 1)
            _actuator_model(G, l, 2)
            _actuator_model(G, l, 3)


@njit(cache=True, error_model="numpy")
def _tilt_group(G, n_lanes, h_sin, h_cos):
    """The guidance of every lane in position mode from its thrust vector T_c (eq. 18, rows G_T) to the arguments
    of eq. (20)'s asin and atan2 (heading trig h_sin, h_cos): thrust must point up, the tilt of -T_c from the
    vertical is limited to max_tilt (vectorized; the min and max written in the loop, not in a helper, which
    left it scalar)."""
    L = LANES
    for l in range(n_lanes):
        T_c0, T_c1, T_c2 = G[G_T + l], G[G_T + L + l], G[G_T + 2 * L + l]
        mc, g = G[G_MC + l], G[G_B + 8 * L + l]
        up = max(-T_c2, 1e-3 * mc * g)
        horiz = math.sqrt(T_c0 * T_c0 + T_c1 * T_c1)
        # the tilt demand's maximum: atan2 (the caller's) only when horiz / up may pass tan(max so far), with a
        # margin of 1e-9 (below a tan of 1e5 that is at least 1e-14 rad, far beyond atan2's and tan's rounding: a
        # skipped step could not have raised the maximum)
        tan_demand = G[G_TD + l]
        G[G_FD + l] = 1.0 if (tan_demand > 1e5) | (horiz >= up * tan_demand * (1.0 - 1e-9)) else 0.0
        lim = up * G[G_TT + l]
        limited = horiz > lim
        G[G_FL + l] = 1.0 if limited else 0.0
        scale = lim / horiz
        T_c0 = T_c0 * scale if limited else T_c0
        T_c1 = T_c1 * scale if limited else T_c1
        T_c2 = -up
        thrust_c = math.sqrt(T_c0 * T_c0 + T_c1 * T_c1 + T_c2 * T_c2)
        bx, by, bz = -T_c0 / thrust_c, -T_c1 / thrust_c, -T_c2 / thrust_c
        G[G_TH + l], G[G_UP + l], G[G_HZ + l] = thrust_c, up, horiz
        G[G_SA + l] = max(-1.0, min(1.0, h_sin * bx - h_cos * by))
        G[G_AY + l], G[G_AX + l] = h_cos * bx + h_sin * by, bz


@njit(cache=True, error_model="numpy", inline="always")
def _linear_controller(K_A, K_B, K_C, K_D, K_n, v, loop, xK, l, xn, e, rate):
    """Loop ``loop`` of vehicle v (lane l): nu = C x + D [e, rate]; x <- A x + B [e, rate] (output first, as
    Paparazzi's hinf modules)."""
    n = K_n[v, loop]
    nu = K_D[v, loop, 0] * e + K_D[v, loop, 1] * rate
    for i in range(n):
        nu += K_C[v, loop, i] * xK[l, loop, i]
    for i in range(n):
        acc = K_B[v, loop, i, 0] * e + K_B[v, loop, i, 1] * rate
        for j in range(n):
            acc += K_A[v, loop, i, j] * xK[l, loop, j]
        xn[i] = acc
    for i in range(n):
        xK[l, loop, i] = xn[i]
    return nu


@njit(cache=True, error_model="numpy", inline="always")
def _delayed_commands(k, lag, hist, n_hist, l, G, row):
    """The commands the motors receive over [t_k, t_k+1) under the transport delay d = lag dt = (n + f) dt:
    the delayed zero-order hold switches from u_(k-n-1) to u_(k-n) at t_k + f dt, and its mean over the
    period, (1 - f) u_(k-n) + f u_(k-n-1), is held (the command's integral over each period is exact; d = 0
    gives u_k itself), into G[row + i LANES + l] for motor i. ``hist[l]`` keeps lane l's last ``n_hist``
    commands, the trim before the first step."""
    for i in range(4):
        hist[l, k % n_hist, i] = G[G_UC + i * LANES + l]
    n = int(lag)
    f = lag - n
    now, before = (k - n) % n_hist, (k - n - 1) % n_hist
    for i in range(4):
        G[row + i * LANES + l] = hist[l, now, i] if f == 0.0 else (1.0 - f) * hist[l, now, i] + f * hist[l, before, i]


# ---- a group of vehicles' flights ---------------------------------------------------------------------------
# A group's flight is a function of its own, called once per group by the parallel loop of ``simulate_batch``, not
# inlined into it: numba's parallel-loop passes over a body this size took most of the first compile (measured in
# fresh caches side by side with the kernel of one vehicle per parallel iteration: inlined, 3.2x its CPU; not
# inlined, 0.7x; with the windy RK4 a loop of stages as well, 0.4x to 0.6x in two measurements). One thing those
# passes did for the inlined body kept its step fast, so this function's pipeline does it too: copy propagation,
# which removes the copies of array variables that inlining makes (``K_A`` as ``_linear_controller``'s, ...) and
# with them their reference-count updates in the step loop (without it the step took about a fifth longer,
# measured). The array arguments are also declared ``noalias`` to LLVM, as numba declares them for the body of a
# parallel loop: they are distinct arrays, the batch's inputs and outputs (alone this bought a few percent, within
# the noise of the measurement).

@register_pass(mutates_CFG=True, analysis_only=False)
class _CopyPropagation(FunctionPass):
    """Copy propagation and dead-code removal on the typed IR (numba's ``ir_utils.simplify``, what its
    parallel-loop pass runs on a parallel function)."""

    _name = "indihinf_copy_propagation"

    def __init__(self):
        FunctionPass.__init__(self)

    def run_pass(self, state):
        ir_utils.simplify(state.func_ir, state.typemap, state.calltypes, state.metadata)
        return True


class _GroupPipeline(CompilerBase):
    """numba's nopython pipeline with ``_CopyPropagation`` after the typed rewrites (where the parallel-loop
    passes would run), and the array arguments declared ``noalias`` (as numba declares them for the body of a
    parallel loop whose arrays do not alias)."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(_CopyPropagation, NopythonRewrites)
        pm.finalize()
        return [pm]


@njit(cache=True, error_model="numpy", pipeline_class=_GroupPipeline)
def _fly_group(v0, n_lanes, fleet, sch, opt, normals, met, rec):
    """The flights of vehicles v0 .. v0 + n_lanes - 1 (n_lanes <= LANES), in lock step: per step, each lane
    senses, filters, guides, stabilizes and measures as it would alone (phase by phase, every lane through a phase
    before the next), then the truth of all lanes is integrated to the next step with the commands held
    (``_rk4_group``). A vehicle starts at the hover trim:
    level, at the first reference position, rotors at the speed that carries the weight, the filters at the
    trim (no start-up transient). A diverged lane stops; the group stops when all have."""
    par, ref, window = fleet.par, sch.ref, sch.window
    K_A, K_B, K_C, K_D, K_n = fleet.K_A, fleet.K_B, fleet.K_C, fleet.K_D, fleet.K_n
    G12inv, G2 = fleet.G12inv, fleet.G2
    mode, noise, axis, rec_every, rpm_feedback = opt.mode, opt.noise, opt.axis, opt.rec_every, opt.rpm_feedback
    L = LANES
    G = np.zeros(N_G)
    s = np.zeros(17)                     # the lane's state, copied from G for its metrics and record
    rng_l = np.zeros(LANES, np.uint64)   # the streams and the second values of Box-Muller pairs
    spare_l = np.full(LANES, np.nan)
    lag_l = np.zeros(LANES)
    n_hist_l = np.zeros(LANES, np.int64)
    n_hist_max = 2
    for l in range(n_lanes):
        lag_l[l] = par[v0 + l, P_DELAY] / opt.dt
        n_hist_l[l] = int(lag_l[l]) + 2
        n_hist_max = max(n_hist_max, n_hist_l[l])
    u_hist = np.zeros((LANES, n_hist_max, 4))
    xK, xn = np.zeros((LANES, 6, K_A.shape[2])), np.zeros(K_A.shape[2])
    # what a lane's phases hand on to the next ones (and to the record) besides the rows of G: its virtual
    # accelerations and commanded attitude and thrust (columns C_*)
    nu_att_l, nu_pos_l, cmd_l = np.zeros((LANES, 3)), np.zeros((LANES, 3)), np.zeros((LANES, N_CMD))
    # caches: the heading's trig and the attitude mode's thrust tilt factor (functions of the shared reference);
    # per lane the commanded quaternion (qc_l: phi_c, theta_c, psi_c it is of, then the quaternion)
    h_psi = h_cos = h_sin = h_cos_half = h_sin_half = np.nan
    qc_l = np.zeros((LANES, 7))
    tilt_of0 = tilt_of1 = np.nan
    tilt_cos = 1.0
    done = np.zeros(LANES, np.bool_)
    n_done = 0
    for l in range(n_lanes):
        v = v0 + l
        g, umax, wmin, wmax = par[v, P_G], par[v, P_UMAX], par[v, P_WMIN], par[v, P_WMAX]
        G[G_TT + l], G[G_MC + l] = math.tan(par[v, P_MAX_TILT]), par[v, P_CTRL_MASS]
        G[G_C + l], G[G_C + L + l], G[G_C + 2 * L + l] = wmin, wmax - wmin, umax
        _sensor_constants(G, l, par[v])
        G[G_AL + l] = par[v, P_ALPHA_ACT]
        for row in range(4):
            for i in range(4):
                G[G_G2 + (4 * row + i) * L + l] = G2[v, row, i]
                G[G_GI + (4 * i + row) * L + l] = G12inv[v, i, row]
        for c in range(6):
            G[G_FC + c * L + l] = par[v, P_FILT + c]
        body = _body(par[v])
        for c in range(13):
            G[G_B + c * L + l] = body[c]
        rng_l[l] = fleet.seeds[v]
        w_hover = math.sqrt(par[v, P_MASS] * g / (4 * par[v, P_KT]))
        u_hover = (w_hover - wmin) / (wmax - wmin) * umax
        G[G_S + l], G[G_S + L + l], G[G_S + 2 * L + l] = ref[0, R_X], ref[0, R_Y], ref[0, R_Z]
        psi0 = ref[0, R_YAW]
        q0, q1, q2, q3 = _quat_from_euler_cs(ref[0, R_ROLL] * (mode == MODE_ATTITUDE),
                                             ref[0, R_PITCH] * (mode == MODE_ATTITUDE),
                                             math.cos(psi0 / 2), math.sin(psi0 / 2))
        G[G_S + 6 * L + l], G[G_S + 7 * L + l], G[G_S + 8 * L + l], G[G_S + 9 * L + l] = q0, q1, q2, q3
        for i in range(4):
            G[G_S + (13 + i) * L + l] = w_hover
        for a in range(3):
            G[_fx(F_ATT + a, 0) + l] = ref[0, R_ROLL + a] if (mode == MODE_ATTITUDE or a == 2) else 0.0
        G[_fx(F_FZ, 0) + l] = -g
        for i in range(4):
            G[_fx(F_ACT + i, 0) + l] = u_hover
            G[G_UA + i * L + l] = G[G_UC + i * L + l] = u_hover
            for j in range(n_hist_max):
                u_hist[l, j, i] = u_hover
        for a in range(3):
            G[G_PM + a * L + l], G[G_VM + a * L + l] = G[G_S + a * L + l], G[G_S + (3 + a) * L + l]
        for c in range(3):
            qc_l[l, c] = np.nan
        met[v, M_MIN_ROTOR] = np.inf
        met[v, M_MAX_TILT] = -1.0
        met[v, M_MAX_ROTOR] = 0.0
        met[v, M_DIVERGED_STEP] = -1.0
    h = opt.dt / opt.substeps
    windy = sch.w_t0.size > 0
    for k in range(opt.n_steps):
        t = k * opt.dt
        fd0, fd1, fd2 = _disturbance(t, D_FORCE, sch)
        td0, td1, td2 = _disturbance(t, D_TORQUE, sch)
        dp0, dp1, dp2 = _disturbance(t, D_POS_INPUT, sch)
        da = _disturbance(t, D_ATT_INPUT, sch)
        psi_c = ref[k, R_YAW]
        if psi_c != h_psi:
            h_psi, h_cos, h_sin = psi_c, math.cos(psi_c), math.sin(psi_c)
            h_cos_half, h_sin_half = math.cos(psi_c / 2), math.sin(psi_c / 2)
        # The step runs in phases, each a loop over the group's lanes, so that the plain arithmetic of the lanes
        # runs at once: the sensors' arithmetic (the gyro and accelerometer in still air), the attitude
        # estimate's quaternion, the filters and the commanded rotor speeds run over every lane of the group's
        # array ``G`` in functions of their own and vectorize as the RK4 does; the noise draws and the
        # phases with libm calls (Euler angles, guidance, the commanded quaternion) stay scalar, lane by lane. Each
        # lane still does exactly the arithmetic of one vehicle alone, in the same order; a stopped lane goes
        # through the vectorized phases too (its values are no longer read).
        pos_now = k % opt.pos_every == 0
        # ---- sensors at t_k: gyro and accelerometer (bias, noise), position and velocity every pos_every
        # steps, the attitude estimate's error (the truth rotated by a small random error: an ideal AHRS with
        # noise), the rotor speeds
        _draws_group(G, n_lanes, rng_l, spare_l, normals, noise, pos_now, rpm_feedback)
        if windy:
            for l in range(n_lanes):
                wi0, wi1, wi2 = _wind(t, G[G_S + l], G[G_S + L + l], G[G_S + 2 * L + l], sch)
                _sense_imu(G, l, fd0, fd1, fd2, wi0, wi1, wi2)
        else:
            _imu_group(G, n_lanes, fd0, fd1, fd2)
        if pos_now:
            _position_group(G, n_lanes)
        if rpm_feedback == 1:
            _rpm_group(G, n_lanes)
        _estimates_group(G, n_lanes)
        # ---- filters H(s), eq. (15): the same filter on every signal the INDI laws increment; the inputs of the
        # Euler angles' (the others are ``_estimates_group``'s)
        for l in range(n_lanes):
            if done[l]:
                continue
            G[G_FU + F_ATT * L + l] = math.atan2(G[G_EA + l], G[G_EA + L + l])
            G[G_FU + (F_ATT + 1) * L + l] = math.asin(G[G_EA + 2 * L + l])
            # yaw is unwrapped against the filter's state: across +/-pi a wrapped input would drag the filtered
            # heading (and b_zf of eq. 17) through zero
            ang = math.atan2(G[G_EA + 3 * L + l], G[G_EA + 4 * L + l])
            yaw_f = G[_fx(F_ATT + 2, 0) + l]
            turn = ang - yaw_f
            G[G_FU + (F_ATT + 2) * L + l] = yaw_f + turn - 2 * math.pi * round(turn / (2 * math.pi))
        _filters_group(G, n_lanes)
        # ---- position (or vertical) controllers: the virtual accelerations; guidance INDI, eqs. (16)-(20):
        # the commanded attitude and thrust
        for l in range(n_lanes):
            if done[l]:
                continue
            v = v0 + l
            g, mc, umax, wmin, wmax = par[v, P_G], par[v, P_CTRL_MASS], par[v, P_UMAX], par[v, P_WMIN], par[v, P_WMAX]
            if mode == MODE_POSITION:
                for a in range(3):
                    nu_pos_l[l, a] = _linear_controller(K_A, K_B, K_C, K_D, K_n, v, LOOP_X + a, xK, l, xn,
                                                        ref[k, R_X + a] - G[G_PM + a * L + l], G[G_VM + a * L + l])
            else:
                nu_pos_l[l, 0] = nu_pos_l[l, 1] = 0.0
                nu_pos_l[l, 2] = _linear_controller(K_A, K_B, K_C, K_D, K_n, v, LOOP_Z, xK, l, xn,
                                                    ref[k, R_Z] - G[G_PM + 2 * L + l], G[G_VM + 2 * L + l])
            nu_pos_l[l, 0] += dp0
            nu_pos_l[l, 1] += dp1
            nu_pos_l[l, 2] += dp2
            # filtered thrust vector T_f = -f_Bf b_zf
            if opt.thrust_estimate == THRUST_ROTOR_SPEEDS:
                # eq. (8): f_B = K_T sum w_i^2, the speeds from the filtered actuator state (the model or the RPM
                # sensor)
                f_Bf = 0.0
                for i in range(4):
                    w_f = wmin + G[_fx(F_ACT + i, 0) + l] / umax * (wmax - wmin)
                    f_Bf += par[v, P_CTRL_KT] * w_f * w_f
            else:
                # the filtered body-z specific force (Smeur's guidance INDI): no thrust model, in sync with a_f
                f_Bf = -mc * G[_fx(F_FZ, 0) + l]
            bzf0, bzf1, bzf2 = _body_z(G[_fx(F_ATT, 0) + l], G[_fx(F_ATT + 1, 0) + l], G[_fx(F_ATT + 2, 0) + l])
            T_c0 = mc * (nu_pos_l[l, 0] - G[_fx(F_ACC, 0) + l]) - f_Bf * bzf0                    # eq. (18)
            T_c1 = mc * (nu_pos_l[l, 1] - G[_fx(F_ACC + 1, 0) + l]) - f_Bf * bzf1
            T_c2 = mc * (nu_pos_l[l, 2] - G[_fx(F_ACC + 2, 0) + l]) - f_Bf * bzf2
            cmd_l[l, C_FBF], cmd_l[l, C_BZF], cmd_l[l, C_BZF + 1], cmd_l[l, C_BZF + 2] = f_Bf, bzf0, bzf1, bzf2
            if mode == MODE_POSITION:
                G[G_T + l], G[G_T + L + l], G[G_T + 2 * L + l] = T_c0, T_c1, T_c2
            else:
                phi_c, theta_c = ref[k, R_ROLL], ref[k, R_PITCH]
                if phi_c != tilt_of0 or theta_c != tilt_of1:
                    tilt_of0, tilt_of1, tilt_cos = phi_c, theta_c, math.cos(phi_c) * math.cos(theta_c)
                thrust_c = max(-T_c2, 1e-3 * mc * g) / tilt_cos
                met[v, M_MAX_TILT_DEMAND] = max(met[v, M_MAX_TILT_DEMAND], 0.0)
                cmd_l[l, C_PHI], cmd_l[l, C_THETA], cmd_l[l, C_THRUST] = phi_c, theta_c, thrust_c
        if mode == MODE_POSITION:
            _tilt_group(G, n_lanes, h_sin, h_cos)
            for l in range(n_lanes):
                if done[l]:
                    continue
                v = v0 + l
                if G[G_FD + l] != 0.0:
                    demand = math.atan2(G[G_HZ + l], G[G_UP + l])
                    if demand > met[v, M_MAX_TILT_DEMAND]:
                        met[v, M_MAX_TILT_DEMAND] = demand
                        G[G_TD + l] = math.tan(demand)
                if G[G_FL + l] != 0.0:
                    met[v, M_TILT_LIMIT_STEPS] += 1
                cmd_l[l, C_PHI] = math.asin(G[G_SA + l])                                       # eq. (20)
                cmd_l[l, C_THETA] = math.atan2(G[G_AY + l], G[G_AX + l])
                cmd_l[l, C_THRUST] = G[G_TH + l]
        # ---- attitude loop: linear controllers on the attitude error and the gyro; stabilization INDI, eq.
        # (14): the motor commands
        for l in range(n_lanes):
            if done[l]:
                continue
            v = v0 + l
            mc = par[v, P_CTRL_MASS]
            phi_c, theta_c, thrust_c = cmd_l[l, C_PHI], cmd_l[l, C_THETA], cmd_l[l, C_THRUST]
            if phi_c != qc_l[l, 0] or theta_c != qc_l[l, 1] or psi_c != qc_l[l, 2]:
                qc_l[l, 3], qc_l[l, 4], qc_l[l, 5], qc_l[l, 6] = _quat_from_euler_cs(phi_c, theta_c, h_cos_half,
                                                                                     h_sin_half)
                qc_l[l, 0], qc_l[l, 1], qc_l[l, 2] = phi_c, theta_c, psi_c
            e_att = _attitude_error(G[G_Q + l], G[G_Q + L + l], G[G_Q + 2 * L + l], G[G_Q + 3 * L + l],
                                    qc_l[l, 3], qc_l[l, 4], qc_l[l, 5], qc_l[l, 6])
            for a in range(3):
                nu_att_l[l, a] = _linear_controller(K_A, K_B, K_C, K_D, K_n, v, LOOP_ROLL + a, xK, l, xn,
                                                    e_att[a], G[G_GY + a * L + l]) + da[a]
            for a in range(3):
                G[G_IN + a * L + l] = nu_att_l[l, a] - G[_fx(F_GYRO + a, 1) + l]
            if opt.thrust_increment == INCREMENT_NORM:
                # eq. (19) as written: the norm of the thrust-vector increment, which can never ask for less thrust
                f_Bf, bzf0, bzf1, bzf2 = cmd_l[l, C_FBF], cmd_l[l, C_BZF], cmd_l[l, C_BZF + 1], cmd_l[l, C_BZF + 2]
                bzc0, bzc1, bzc2 = _body_z(phi_c, theta_c, psi_c)
                G[G_IN + 3 * L + l] = -math.sqrt((thrust_c * bzc0 - f_Bf * bzf0) ** 2
                                                 + (thrust_c * bzc1 - f_Bf * bzf1) ** 2
                                                 + (thrust_c * bzc2 - f_Bf * bzf2) ** 2) / mc
            else:
                # body-z specific-force increment of the thrust change, signed
                G[G_IN + 3 * L + l] = -(thrust_c - cmd_l[l, C_FBF]) / mc
        _stabilization_group(G, n_lanes, opt.use_g2, rpm_feedback)
        # ---- metrics at t_k: the metric axis minus its reference; divergence: stop the vehicle and say when
        # and which state; the (delayed) commands held from t_k to t_k+1
        record_now = rec_every > 0 and k % rec_every == 0
        for l in range(n_lanes):
            if done[l]:
                continue
            v = v0 + l
            for i in range(17):
                s[i] = G[G_S + i * L + l]
            phi_c, theta_c = cmd_l[l, C_PHI], cmd_l[l, C_THETA]
            phi = theta = psi = 0.0
            if axis <= AXIS_YAW or rec_every > 0:
                phi, theta, psi = _euler(s[6], s[7], s[8], s[9])
            if axis == AXIS_CROSS_TRACK:
                ax, ay = ref[k, R_PREV], ref[k, R_PREV + 1]
                lx, ly = ref[k, R_X] - ax, ref[k, R_Y] - ay
                ln = math.sqrt(lx * lx + ly * ly)
                dev = abs((s[0] - ax) * ly - (s[1] - ay) * lx) / ln if ln > 0 else math.hypot(s[0] - ax, s[1] - ay)
            elif axis == AXIS_ROLL:
                dev = phi - ref[k, R_ROLL]
            elif axis == AXIS_PITCH:
                dev = theta - ref[k, R_PITCH]
            elif axis == AXIS_YAW:
                dev = psi - ref[k, R_YAW]
            else:
                dev = s[axis - AXIS_X] - ref[k, R_X + axis - AXIS_X]
            if G[G_SAT + l] != 0.0:
                met[v, M_SAT_STEPS] += 1
            if window[k]:
                met[v, M_PEAK] = max(met[v, M_PEAK], abs(dev))
                met[v, M_SUMSQ] += dev * dev
                met[v, M_N] += 1
            cos_tilt = 1 - 2 * (s[7] ** 2 + s[8] ** 2)
            met[v, M_MAX_TILT] = max(met[v, M_MAX_TILT], -cos_tilt)   # stored as -cos, turned into an angle at the end
            met[v, M_MAX_PITCH_CMD] = max(met[v, M_MAX_PITCH_CMD], abs(theta_c))
            met[v, M_MAX_ROLL_CMD] = max(met[v, M_MAX_ROLL_CMD], abs(phi_c))
            for i in range(4):
                met[v, M_MIN_ROTOR] = min(met[v, M_MIN_ROTOR], s[13 + i])
                met[v, M_MAX_ROTOR] = max(met[v, M_MAX_ROTOR], s[13 + i])
            if record_now:
                _record(rec, v, k // rec_every, t, ref, k, cmd_l[l, C_THRUST], dev, s, phi, theta, psi, l,
                        phi_c, theta_c, psi_c, nu_att_l, nu_pos_l, G, fd0, fd1, fd2, td0, td1, td2)
            code = 0
            for i in range(16, -1, -1):
                if not math.isfinite(s[i]):
                    code = DIVERGED_NONFINITE
                    met[v, M_DIVERGED_STATE] = i
            if code == 0:
                if max(abs(s[10]), abs(s[11]), abs(s[12])) > MAX_RATE_RAD_S:
                    code = DIVERGED_RATE
                elif cos_tilt < 0.0:
                    code = DIVERGED_FLIPPED
                else:
                    err2 = (s[0] - ref[k, R_X]) ** 2 + (s[1] - ref[k, R_Y]) ** 2 + (s[2] - ref[k, R_Z]) ** 2
                    if err2 > MAX_POSITION_ERROR_M ** 2:
                        code = DIVERGED_POSITION
            if code != 0:
                met[v, M_DIVERGED_STEP] = k
                met[v, M_DIVERGED_CODE] = code
                done[l] = True
                n_done += 1
                continue
            _delayed_commands(k, lag_l[l], u_hist, n_hist_l[l], l, G, G_U)
        _rotor_commands_group(G, n_lanes)   # a stopped lane's are unchanged (so are its applied commands)
        if n_done == n_lanes:
            break
        # ---- the truth of every lane from t_k to t_k+1
        for sub in range(opt.substeps):
            _rk4_group(G, n_lanes, t + sub * h, h, sch)
    for l in range(n_lanes):
        v = v0 + l
        met[v, M_MAX_TILT] = math.acos(max(-1.0, min(1.0, -met[v, M_MAX_TILT])))


@njit(cache=True, error_model="numpy", inline="always")
def _record(rec, v, j, t, ref, k, thrust_c, dev, s, phi, theta, psi, l, phi_c, theta_c, psi_c, nu_att, nu_pos, G,
            fd0, fd1, fd2, td0, td1, td2):
    """Row j of vehicle v's record (channels CHANNELS); row l of ``nu_att`` and ``nu_pos`` its virtual
    accelerations, lane l of the group's array ``G`` its commands, wind and sensors."""
    rec[v, j, 0] = t
    for i in range(6):
        rec[v, j, 1 + i] = s[i]
    rec[v, j, 7], rec[v, j, 8], rec[v, j, 9] = phi, theta, psi
    for i in range(7):
        rec[v, j, 10 + i] = s[10 + i]
    for i in range(4):
        rec[v, j, 17 + i] = G[G_UC + i * LANES + l]
    rec[v, j, 21], rec[v, j, 22], rec[v, j, 23], rec[v, j, 24] = phi_c, theta_c, psi_c, thrust_c
    for i in range(3):
        rec[v, j, 25 + i] = nu_att[l, i]
        rec[v, j, 28 + i] = nu_pos[l, i]
    rec[v, j, 31], rec[v, j, 32], rec[v, j, 33] = ref[k, R_X], ref[k, R_Y], ref[k, R_Z]
    rec[v, j, 34], rec[v, j, 35], rec[v, j, 36] = ref[k, R_ROLL], ref[k, R_PITCH], ref[k, R_YAW]
    rec[v, j, 37], rec[v, j, 38], rec[v, j, 39] = G[G_WI + l], G[G_WI + LANES + l], G[G_WI + 2 * LANES + l]
    rec[v, j, 40], rec[v, j, 41], rec[v, j, 42] = fd0, fd1, fd2
    rec[v, j, 43], rec[v, j, 44], rec[v, j, 45] = td0, td1, td2
    for i in range(3):
        rec[v, j, 46 + i] = G[G_GY + i * LANES + l]
        rec[v, j, 49 + i] = G[G_AC + i * LANES + l]
    rec[v, j, 52] = dev


@njit(parallel=True, cache=True, error_model="numpy")
def simulate_batch(fleet, schedules, options, normals, out):
    """Fly every vehicle of ``fleet`` through the same ``schedules``; fills ``out`` (an Outputs) in place.

    Parameters
    ----------
    fleet : Fleet
        One row per vehicle.
    schedules : Schedules
        References, disturbances, wind and metric windows, shared by the batch.
    options : Options
        From ``make_options``.
    normals : ndarray
        NORMAL_TABLE (quantiles of the standard normal).
    out : Outputs
        ``met`` (V x N_MET) zeroed, ``rec`` (V x rows x N_CH): arrays of their own, sharing no memory with the
        inputs (the group's flight is compiled with its array arguments declared not to alias).
    """
    n = fleet.par.shape[0]
    for group in prange((n + LANES - 1) // LANES):
        v0 = group * LANES
        _fly_group(v0, min(LANES, n - v0), fleet, schedules, options, normals, out.met, out.rec)

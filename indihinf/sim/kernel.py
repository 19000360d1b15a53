"""The compiled hot loop: a batch of quadrotors, each with its own sensors and INDI/linear controllers.

One code path for one vehicle and for N: the outer loop runs over vehicles (in parallel), the inner loop
over 500 Hz control steps. Everything a vehicle needs is in its row of the arrays below, so vehicles never
interact and the result does not depend on the number of threads.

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


@njit(cache=True, error_model="numpy", inline="always")
def _bits(state):
    state[0] += np.uint64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, error_model="numpy", inline="always")
def _normal(state, table):
    return table[_bits(state) >> np.uint64(48)]


@njit(cache=True, error_model="numpy", inline="always")
def _normal_exact(state, spare):
    if spare[0] == spare[0]:          # the second value of the last pair
        z = spare[0]
        spare[0] = np.nan
        return z
    u1 = (float(_bits(state) >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)   # (0, 1), 53 bits
    u2 = float(_bits(state) >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    rad = math.sqrt(-2.0 * math.log(u1))
    spare[0] = rad * math.sin(2 * math.pi * u2)
    return rad * math.cos(2 * math.pi * u2)


@njit(cache=True, error_model="numpy", inline="always")
def _draw(noise, state, spare, table):
    """One standard normal of the vehicle's stream."""
    if noise == NOISE_EXACT:
        return _normal_exact(state, spare)
    return _normal(state, table)


@njit(cache=True, error_model="numpy")
def normal_samples(n, seed, noise, table):
    """``n`` draws of the kernel's normal stream from ``seed`` (``noise``: NOISE_TABLE or NOISE_EXACT), for
    checking its distribution."""
    state = np.full(1, np.uint64(seed))
    spare = np.full(1, np.nan)
    out = np.empty(n)
    for i in range(n):
        out[i] = _draw(noise, state, spare, table)
    return out


# ---- rotations ----------------------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _rotation(q, R):
    """Body-to-world rotation matrix of the unit quaternion q (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z); R[0, 1] = 2 * (x * y - w * z); R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z); R[1, 1] = 1 - 2 * (x * x + z * z); R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y); R[2, 1] = 2 * (y * z + w * x); R[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, error_model="numpy", inline="always")
def _euler(q, out):
    """ZYX Euler angles (phi, theta, psi) of q."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0] = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    out[1] = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    out[2] = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@njit(cache=True, error_model="numpy", inline="always")
def _quat_from_euler(phi, theta, psi, q):
    _quat_from_euler_cs(phi, theta, math.cos(psi / 2), math.sin(psi / 2), q)


@njit(cache=True, error_model="numpy", inline="always")
def _quat_from_euler_cs(phi, theta, cy, sy, q):
    """As ``_quat_from_euler``, given cos and sin of psi / 2."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy


@njit(cache=True, error_model="numpy", inline="always")
def _perturb(q, ex, ey, ez, out):
    """q rotated by the small body-axis angles (ex, ey, ez) (first order), normalized."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    hx, hy, hz = ex / 2, ey / 2, ez / 2
    out[0] = w - x * hx - y * hy - z * hz
    out[1] = x + w * hx + y * hz - z * hy
    out[2] = y + w * hy - x * hz + z * hx
    out[3] = z + w * hz + x * hy - y * hx
    n = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for i in range(4):
        out[i] /= n


@njit(cache=True, error_model="numpy", inline="always")
def _attitude_error(q, qc, e):
    """Body-axis attitude error 2 sign(w) vec(q^-1 qc): ~ (phi_c - phi, theta_c - theta, psi_c - psi) near level."""
    w = q[0] * qc[0] + q[1] * qc[1] + q[2] * qc[2] + q[3] * qc[3]
    x = q[0] * qc[1] - q[1] * qc[0] - q[2] * qc[3] + q[3] * qc[2]
    y = q[0] * qc[2] + q[1] * qc[3] - q[2] * qc[0] - q[3] * qc[1]
    z = q[0] * qc[3] - q[1] * qc[2] + q[2] * qc[1] - q[3] * qc[0]
    s = 2.0 if w >= 0 else -2.0
    e[0], e[1], e[2] = s * x, s * y, s * z


# ---- environment ------------------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _smooth_box(value, lo, hi, edge):
    """1 inside [lo, hi], 0 outside, a linear ramp of width ``edge`` at each side."""
    if edge <= 0:
        return 1.0 if lo <= value <= hi else 0.0
    return max(0.0, min(1.0, (value - lo) / edge + 0.5, (hi - value) / edge + 0.5))


@njit(cache=True, error_model="numpy")
def _wind(t, pos, w_t0, w_t1, w_vel, w_shape, w_box, w_edge, out):
    """Wind velocity (world, m/s) at time t and position pos: the sum of the configured components."""
    out[0] = out[1] = out[2] = 0.0
    for j in range(w_t0.size):
        if t < w_t0[j] or t >= w_t1[j]:
            continue
        s = 1.0
        if w_shape[j] == 1:  # 1 - cos gust over the window
            s = 0.5 * (1 - math.cos(2 * math.pi * (t - w_t0[j]) / (w_t1[j] - w_t0[j])))
        for a in range(3):
            s *= _smooth_box(pos[a], w_box[j, 2 * a], w_box[j, 2 * a + 1], w_edge[j])
        for a in range(3):
            out[a] += s * w_vel[j, a]


@njit(cache=True, error_model="numpy", inline="always")
def _disturbance(t, kind, d_kind, d_t0, d_t1, d_val, out):
    """Sum of the disturbances of ``kind`` active at t."""
    out[0] = out[1] = out[2] = 0.0
    for j in range(d_kind.size):
        if d_kind[j] == kind and d_t0[j] <= t < d_t1[j]:
            for a in range(3):
                out[a] += d_val[j, a]


# ---- rigid body, rotors and motors: eqs. (6)-(9) -----------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _thrust_axis(s):
    """Third column of the body-to-world rotation: the thrust direction is -b_z."""
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    return 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)


@njit(cache=True, error_model="numpy", inline="always")
def _acceleration(s, thrust, r02, r12, r22, f_d, wind, p, acc):
    """World acceleration, eq. (6), with aerodynamic drag on the air-relative velocity: quadratic (body) +
    linear (rotor drag)."""
    inv_m, g = 1.0 / p[P_MASS], p[P_G]
    vr0, vr1, vr2 = s[3] - wind[0], s[4] - wind[1], s[5] - wind[2]
    c = p[P_DRAG] * math.sqrt(vr0 * vr0 + vr1 * vr1 + vr2 * vr2) + p[P_DRAG_LIN]
    acc[0] = (-thrust * r02 - c * vr0 + f_d[0]) * inv_m
    acc[1] = (-thrust * r12 - c * vr1 + f_d[1]) * inv_m
    acc[2] = g + (-thrust * r22 - c * vr2 + f_d[2]) * inv_m


@njit(cache=True, error_model="numpy", inline="always")
def _specific_force_acceleration(s, f_d, wind, p, acc):
    """The world acceleration alone (what the accelerometer needs): the rotors' thrust, no torques."""
    kT = p[P_KT]
    thrust = 0.0
    for i in range(4):
        w = s[13 + i]
        thrust += kT * w * w
    r02, r12, r22 = _thrust_axis(s)
    _acceleration(s, thrust, r02, r12, r22, f_d, wind, p, acc)


@njit(cache=True, error_model="numpy", inline="always")
def _derivative(s, w_cmd, f_d, tau_d, wind, p, ds, acc):
    """ds = f(s) for the 17-state; also returns the world acceleration in ``acc`` (for the accelerometer).

    Written out by hand (tuples for the motor signs, only the third column of the rotation, reciprocals):
    this function is evaluated four times per step and is most of the simulator's time."""
    ixx, iyy, izz = p[P_IXX], p[P_IYY], p[P_IZZ]
    kT, kQ, ir, inv_tau = p[P_KT], p[P_KQ], p[P_IR], 1.0 / p[P_TAU]
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    r02, r12, r22 = _thrust_axis(s)
    thrust = tx = ty = tz = 0.0
    h_rotor = 0.0  # rotor angular momentum along body z
    for i in range(4):
        w = s[13 + i]
        w_dot = (w_cmd[i] - w) * inv_tau
        ds[13 + i] = w_dot
        T = kT * w * w
        thrust += T
        tx -= SIGN_Y[i] * T              # a thrust at +y rolls the body negatively
        ty += SIGN_X[i] * T
        # drag reaction and spin-up reaction (the G2 term of eqs. 8-9) of rotor i
        tz += SIGN_YAW[i] * (kQ * w * w + ir * w_dot)
        h_rotor -= SIGN_YAW[i] * ir * w
    tx *= p[P_LY]
    ty *= p[P_LX]
    _acceleration(s, thrust, r02, r12, r22, f_d, wind, p, acc)
    ds[0], ds[1], ds[2] = s[3], s[4], s[5]
    ds[3], ds[4], ds[5] = acc[0], acc[1], acc[2]
    wx, wy, wz = s[10], s[11], s[12]
    ds[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    ds[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    ds[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    ds[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    # eq. (7) with the rotors' angular momentum: I w_dot = tau - w x (I w + h) + tau_d
    Lx, Ly, Lz = ixx * wx, iyy * wy, izz * wz + h_rotor
    ds[10] = (tx - (wy * Lz - wz * Ly) + tau_d[0]) / ixx
    ds[11] = (ty - (wz * Lx - wx * Lz) + tau_d[1]) / iyy
    ds[12] = (tz - (wx * Ly - wy * Lx) + tau_d[2]) / izz


@njit(cache=True, error_model="numpy")
def _rk4(s, t, h, w_cmd, p, d_kind, d_t0, d_t1, d_val, w_t0, w_t1, w_vel, w_shape, w_box, w_edge, work):
    """One RK4 step of length h; ``work`` holds scratch rows. Force and torque disturbances are taken at the
    middle of the step (they are steps: exact unless an edge falls inside it); the wind at every stage."""
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    f_d, tau_d, wind, acc = work[5, :3], work[5, 3:6], work[5, 6:9], work[5, 9:12]
    wind[:] = 0.0
    _disturbance(t + h / 2, D_FORCE, d_kind, d_t0, d_t1, d_val, f_d)
    _disturbance(t + h / 2, D_TORQUE, d_kind, d_t0, d_t1, d_val, tau_d)
    for stage in range(4):
        # stage state without temporaries (an allocation per stage would cost more than the derivative)
        if stage == 0:
            ts = t
            for i in range(17):
                tmp[i] = s[i]
            kk = k1
        elif stage == 1:
            ts = t + h / 2
            for i in range(17):
                tmp[i] = s[i] + (h / 2) * k1[i]
            kk = k2
        elif stage == 2:
            ts = t + h / 2
            for i in range(17):
                tmp[i] = s[i] + (h / 2) * k2[i]
            kk = k3
        else:
            ts = t + h
            for i in range(17):
                tmp[i] = s[i] + h * k3[i]
            kk = k4
        if w_t0.size:
            _wind(ts, tmp[0:3], w_t0, w_t1, w_vel, w_shape, w_box, w_edge, wind)
        _derivative(tmp, w_cmd, f_d, tau_d, wind, p, kk, acc)
    for i in range(17):
        s[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
    n = math.sqrt(s[6] ** 2 + s[7] ** 2 + s[8] ** 2 + s[9] ** 2)
    for i in range(6, 10):
        s[i] /= n


# ---- discrete controller pieces ------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _filter_step(p, x, u):
    """One ZOH step of H(s) in states (y, y_dot): the filtered value and its derivative stay in x."""
    y, yd = x[0], x[1]
    x[0] = p[P_FILT] * y + p[P_FILT + 1] * yd + p[P_FILT + 4] * u
    x[1] = p[P_FILT + 2] * y + p[P_FILT + 3] * yd + p[P_FILT + 5] * u


@njit(cache=True, error_model="numpy", inline="always")
def _linear_controller(A, B, C, D, n, x, e, rate, xn):
    """nu = C x + D [e, rate]; x <- A x + B [e, rate] (output first, as Paparazzi's hinf modules)."""
    nu = D[0] * e + D[1] * rate
    for i in range(n):
        nu += C[i] * x[i]
    for i in range(n):
        acc = B[i, 0] * e + B[i, 1] * rate
        for j in range(n):
            acc += A[i, j] * x[j]
        xn[i] = acc
    x[:n] = xn[:n]
    return nu


# ---- one vehicle's flight, step by step ---------------------------------------------------------------------
# The steps take their arrays one by one, not as named tuples: reading an array out of a tuple costs a
# reference-count update, and in this loop those updates took most of the time (measured: 3x slower).
# The controller's memory of one vehicle (allocated in ``_fly``): the filters H(s) in states (y, y_dot)
# f_gyro, f_acc (world acceleration), f_att (Euler angles), f_fz (body-z specific force), f_act (actuators);
# the linear controllers' states xK; the actuator estimate u_act, the commands u_cmd and their increments
# du_prev; the heading's trig (H_*) and the Euler angles the commanded quaternion was computed for.
H_PSI, H_COS, H_SIN, H_COS_HALF, H_SIN_HALF = 0, 1, 2, 3, 4


@njit(cache=True, error_model="numpy", inline="always")
def _motor_speeds(p, u_cmd, w_cmd):
    """Commanded rotor speeds of the commands (linear map)."""
    wmin, wmax, umax = p[P_WMIN], p[P_WMAX], p[P_UMAX]
    for i in range(4):
        w_cmd[i] = wmin + (wmax - wmin) * u_cmd[i] / umax


@njit(cache=True, error_model="numpy", inline="always")
def _delayed_commands(k, lag, u_cmd, hist, u_applied):
    """The commands the motors receive over [t_k, t_k+1) under the transport delay d = lag dt = (n + f) dt:
    the delayed zero-order hold switches from u_(k-n-1) to u_(k-n) at t_k + f dt, and its mean over the
    period, (1 - f) u_(k-n) + f u_(k-n-1), is held (the command's integral over each period is exact; d = 0
    gives u_k itself). ``hist`` keeps the last commands, the trim before the first step."""
    n_hist = hist.shape[0]
    hist[k % n_hist, :] = u_cmd
    n = int(lag)
    f = lag - n
    now, before = hist[(k - n) % n_hist], hist[(k - n - 1) % n_hist]
    for i in range(4):
        u_applied[i] = now[i] if f == 0.0 else (1.0 - f) * now[i] + f * before[i]


@njit(cache=True, error_model="numpy", inline="always")
def _sense(k, t, p, opt, normals, rng, spare, d_kind, d_t0, d_t1, d_val, w_t0, w_t1, w_vel, w_shape, w_box,
           w_edge, s, work, wind, acc_w, R, gyro, acc_b, pos_m, vel_m, q_est, eul, R_est):
    """Sensors at t_k: gyro and accelerometer (with bias and noise), position and velocity every pos_every
    steps, the attitude estimate (the truth rotated by a small random error: an ideal AHRS with noise)."""
    g, noise = p[P_G], opt.noise
    _disturbance(t, D_FORCE, d_kind, d_t0, d_t1, d_val, work[5, :3])
    _disturbance(t, D_TORQUE, d_kind, d_t0, d_t1, d_val, work[5, 3:6])
    _wind(t, s[0:3], w_t0, w_t1, w_vel, w_shape, w_box, w_edge, wind)
    _specific_force_acceleration(s, work[5, :3], wind, p, acc_w)
    _rotation(s[6:10], R)
    for a in range(3):
        gyro[a] = s[10 + a] + p[P_BIAS_GYRO + a] + p[P_SIG_GYRO] * _draw(noise, rng, spare, normals)
        sf = (acc_w[0] * R[0, a] + acc_w[1] * R[1, a] + (acc_w[2] - g) * R[2, a])  # R^T (a - g e_z)
        acc_b[a] = sf + p[P_BIAS_ACC + a] + p[P_SIG_ACC] * _draw(noise, rng, spare, normals)
    if k % opt.pos_every == 0:
        for a in range(3):
            pos_m[a] = s[a] + p[P_SIG_POS] * _draw(noise, rng, spare, normals)
            vel_m[a] = s[3 + a] + p[P_SIG_VEL] * _draw(noise, rng, spare, normals)
    sig = p[P_SIG_ATT]
    _perturb(s[6:10], sig * _draw(noise, rng, spare, normals), sig * _draw(noise, rng, spare, normals),
             sig * _draw(noise, rng, spare, normals), q_est)
    _euler(q_est, eul)
    _rotation(q_est, R_est)


@njit(cache=True, error_model="numpy", inline="always")
def _filter_measurements(p, opt, normals, rng, spare, s, gyro, acc_b, eul, R_est, u_act,
                         f_gyro, f_acc, f_att, f_fz, f_act):
    """The filters H(s), eq. (15): the same filter on every signal the INDI laws increment."""
    g = p[P_G]
    for a in range(3):
        _filter_step(p, f_gyro[a], gyro[a])
        aw = R_est[a, 0] * acc_b[0] + R_est[a, 1] * acc_b[1] + R_est[a, 2] * acc_b[2] + (g if a == 2 else 0.0)
        _filter_step(p, f_acc[a], aw)
        # yaw is unwrapped against the filter's state: across +/-pi a wrapped input would drag the
        # filtered heading (and b_zf of eq. 17) through zero
        ang = eul[a]
        if a == 2:
            turn = ang - f_att[2, 0]
            ang = f_att[2, 0] + turn - 2 * math.pi * round(turn / (2 * math.pi))
        _filter_step(p, f_att[a], ang)
    _filter_step(p, f_fz, acc_b[2])
    wmin, wmax, umax = p[P_WMIN], p[P_WMAX], p[P_UMAX]
    for i in range(4):
        if opt.rpm_feedback == 1:
            w_meas = s[13 + i] + p[P_SIG_RPM] * _draw(opt.noise, rng, spare, normals)
            u_act[i] = (w_meas - wmin) / (wmax - wmin) * umax
        _filter_step(p, f_act[i], u_act[i])


@njit(cache=True, error_model="numpy", inline="always")
def _guidance(r, p, opt, nu_pos, f_att, f_acc, f_fz, f_act, T_c, eul_c, heading):
    """Guidance INDI, eqs. (16)-(20), given the virtual accelerations ``nu_pos``: the commanded attitude (in
    ``eul_c``); returns the commanded thrust, the filtered thrust, whether the tilt limit acted and the tilt
    asked for before the limit (rad; 0 in attitude mode)."""
    g = p[P_G]
    # filtered thrust vector T_f = -f_Bf b_zf
    if opt.thrust_estimate == THRUST_ROTOR_SPEEDS:
        # eq. (8): f_B = K_T sum w_i^2, the speeds from the filtered actuator state (the model or the RPM sensor)
        f_Bf = 0.0
        for i in range(4):
            w_f = p[P_WMIN] + f_act[i, 0] / p[P_UMAX] * (p[P_WMAX] - p[P_WMIN])
            f_Bf += p[P_CTRL_KT] * w_f * w_f
    else:
        # the filtered body-z specific force (Smeur's guidance INDI): no thrust model, in sync with a_f
        f_Bf = -p[P_CTRL_MASS] * f_fz[0]
    bzf0, bzf1, bzf2 = _body_z(f_att[0, 0], f_att[1, 0], f_att[2, 0])
    mc = p[P_CTRL_MASS]
    T_c[0] = mc * (nu_pos[0] - f_acc[0, 0]) - f_Bf * bzf0                                  # eq. (18)
    T_c[1] = mc * (nu_pos[1] - f_acc[1, 0]) - f_Bf * bzf1
    T_c[2] = mc * (nu_pos[2] - f_acc[2, 0]) - f_Bf * bzf2
    psi_c = r[R_YAW]
    if psi_c != heading[H_PSI]:
        heading[H_PSI], heading[H_COS], heading[H_SIN] = psi_c, math.cos(psi_c), math.sin(psi_c)
        heading[H_COS_HALF], heading[H_SIN_HALF] = math.cos(psi_c / 2), math.sin(psi_c / 2)
    limited = False
    demand = 0.0
    if opt.mode == MODE_POSITION:
        # thrust must point up; the tilt of -T_c from the vertical is limited to max_tilt
        up = max(-T_c[2], 1e-3 * mc * g)
        horiz = math.sqrt(T_c[0] ** 2 + T_c[1] ** 2)
        demand = math.atan2(horiz, up)
        lim = up * math.tan(p[P_MAX_TILT])
        if horiz > lim:
            T_c[0] *= lim / horiz
            T_c[1] *= lim / horiz
            limited = True
        T_c[2] = -up
        thrust_c = math.sqrt(T_c[0] ** 2 + T_c[1] ** 2 + T_c[2] ** 2)
        bx, by, bz = -T_c[0] / thrust_c, -T_c[1] / thrust_c, -T_c[2] / thrust_c
        spc, cpc = heading[H_SIN], heading[H_COS]
        eul_c[0] = math.asin(max(-1.0, min(1.0, spc * bx - cpc * by)))                   # eq. (20)
        eul_c[1] = math.atan2(cpc * bx + spc * by, bz)
    else:
        eul_c[0], eul_c[1] = r[R_ROLL], r[R_PITCH]
        thrust_c = max(-T_c[2], 1e-3 * mc * g) / (math.cos(eul_c[0]) * math.cos(eul_c[1]))
    eul_c[2] = psi_c
    return thrust_c, f_Bf, limited, demand


@njit(cache=True, inline="always")
def _body_z(phi, theta, psi):
    """b_z of eq. (17), the body's vertical axis in the world frame."""
    sph, cph, sth, cth, sps, cps = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), \
        math.sin(psi), math.cos(psi)
    return sph * sps + cph * cps * sth, cph * sps * sth - cps * sph, cph * cth


@njit(cache=True, error_model="numpy", inline="always")
def _commanded_quaternion(eul_c, heading, qc_of, qc):
    """qc of the commanded Euler angles, recomputed only when they change."""
    if eul_c[0] != qc_of[0] or eul_c[1] != qc_of[1] or eul_c[2] != qc_of[2]:
        _quat_from_euler_cs(eul_c[0], eul_c[1], heading[H_COS_HALF], heading[H_SIN_HALF], qc)
        qc_of[:] = eul_c


@njit(cache=True, error_model="numpy", inline="always")
def _stabilization(p, opt, G12inv, G2, nu_att, f_gyro, thrust_c, f_Bf, f_act, incr, u_cmd, u_act, du_prev, eul_c,
                   f_att):
    """Stabilization INDI, eq. (14): the motor commands ``u_cmd``; returns whether a command saturated."""
    umax, mc = p[P_UMAX], p[P_CTRL_MASS]
    for a in range(3):
        incr[a] = nu_att[a] - f_gyro[a, 1]
    if opt.thrust_increment == INCREMENT_NORM:
        # eq. (19) as written: the norm of the thrust-vector increment, which can never ask for less thrust
        bzc0, bzc1, bzc2 = _body_z(eul_c[0], eul_c[1], eul_c[2])
        bzf0, bzf1, bzf2 = _body_z(f_att[0, 0], f_att[1, 0], f_att[2, 0])
        incr[3] = -math.sqrt((thrust_c * bzc0 - f_Bf * bzf0) ** 2 + (thrust_c * bzc1 - f_Bf * bzf1) ** 2
                             + (thrust_c * bzc2 - f_Bf * bzf2) ** 2) / mc
    else:
        # body-z specific-force increment of the thrust change, signed
        incr[3] = -(thrust_c - f_Bf) / mc
    if opt.use_g2 == 1:
        for row in range(4):
            acc2 = 0.0
            for i in range(4):
                acc2 += G2[row, i] * du_prev[i]
            incr[row] += acc2
    saturated = False
    for i in range(4):
        du = 0.0
        for row in range(4):
            du += G12inv[i, row] * incr[row]
        u = f_act[i, 0] + du
        if u <= 0.0 or u >= umax:
            saturated = True
        u_cmd[i] = min(umax, max(0.0, u))
        du_prev[i] = u_cmd[i] - f_act[i, 0]
        if opt.rpm_feedback == 0:
            u_act[i] += p[P_ALPHA_ACT] * (u_cmd[i] - u_act[i])      # actuator model, eq. (23)
    return saturated


@njit(cache=True, error_model="numpy", inline="always")
def _deviation(r, opt, s, eul):
    """The metric axis minus its reference at t_k (the truth's Euler angles are left in ``eul``)."""
    axis = opt.axis
    if axis <= AXIS_YAW or opt.rec_every > 0:
        _euler(s[6:10], eul)
    if axis == AXIS_CROSS_TRACK:
        ax, ay = r[R_PREV], r[R_PREV + 1]
        lx, ly = r[R_X] - ax, r[R_Y] - ay
        ln = math.sqrt(lx * lx + ly * ly)
        return abs((s[0] - ax) * ly - (s[1] - ay) * lx) / ln if ln > 0 else math.hypot(s[0] - ax, s[1] - ay)
    if axis <= AXIS_YAW:
        return eul[axis] - r[R_ROLL + axis]
    return s[axis - AXIS_X] - r[R_X + axis - AXIS_X]


@njit(cache=True, error_model="numpy", inline="always")
def _update_metrics(met, in_window, dev, saturated, s, eul_c):
    if in_window:
        met[M_PEAK] = max(met[M_PEAK], abs(dev))
        met[M_SUMSQ] += dev * dev
        met[M_N] += 1
    cos_tilt = 1 - 2 * (s[7] ** 2 + s[8] ** 2)
    met[M_MAX_TILT] = max(met[M_MAX_TILT], -cos_tilt)   # stored as -cos, turned into an angle at the end
    met[M_MAX_PITCH_CMD] = max(met[M_MAX_PITCH_CMD], abs(eul_c[1]))
    met[M_MAX_ROLL_CMD] = max(met[M_MAX_ROLL_CMD], abs(eul_c[0]))
    if saturated:
        met[M_SAT_STEPS] += 1
    for i in range(4):
        met[M_MIN_ROTOR] = min(met[M_MIN_ROTOR], s[13 + i])
        met[M_MAX_ROTOR] = max(met[M_MAX_ROTOR], s[13 + i])


@njit(cache=True, error_model="numpy")
def _record(row, t, r, thrust_c, dev, s, eul, u_cmd, eul_c, nu_att, nu_pos, wind, work, gyro, acc_b):
    """One row of the record (channels CHANNELS)."""
    row[0] = t
    row[1:7] = s[0:6]
    row[7:10] = eul
    row[10:13] = s[10:13]
    row[13:17] = s[13:17]
    row[17:21] = u_cmd
    row[21:24] = eul_c
    row[24] = thrust_c
    row[25:28] = nu_att
    row[28:31] = nu_pos
    row[31], row[32], row[33] = r[R_X], r[R_Y], r[R_Z]
    row[34], row[35], row[36] = r[R_ROLL], r[R_PITCH], r[R_YAW]
    row[37:40] = wind
    row[40:46] = work[5, :6]
    row[46:49] = gyro
    row[49:52] = acc_b
    row[52] = dev


@njit(cache=True, error_model="numpy", inline="always")
def _divergence(s, r, met):
    """0, or the DIVERGED_* code of a state past its limit (a NaN also names its state in ``met``)."""
    code = 0
    for i in range(16, -1, -1):
        if not math.isfinite(s[i]):
            code = DIVERGED_NONFINITE
            met[M_DIVERGED_STATE] = i
    if code == 0:
        if max(abs(s[10]), abs(s[11]), abs(s[12])) > MAX_RATE_RAD_S:
            code = DIVERGED_RATE
        elif 1 - 2 * (s[7] ** 2 + s[8] ** 2) < 0.0:
            code = DIVERGED_FLIPPED
        else:
            err2 = (s[0] - r[R_X]) ** 2 + (s[1] - r[R_Y]) ** 2 + (s[2] - r[R_Z]) ** 2
            if err2 > MAX_POSITION_ERROR_M ** 2:
                code = DIVERGED_POSITION
    return code


@njit(cache=True, error_model="numpy")
def _fly(v, fleet, sch, opt, normals, met, rec):
    """One vehicle's flight: sense, filter, guide, stabilize, measure, then integrate the truth to the next
    step with the commands held. It starts at the hover trim: level, at the first reference position, rotors
    at the speed that carries the weight, the filters at the trim (no start-up transient)."""
    p, ref, window, mode = fleet.par[v], sch.ref, sch.window, opt.mode
    d_kind, d_t0, d_t1, d_val = sch.d_kind, sch.d_t0, sch.d_t1, sch.d_val
    w_t0, w_t1, w_vel, w_shape, w_box, w_edge = sch.w_t0, sch.w_t1, sch.w_vel, sch.w_shape, sch.w_box, sch.w_edge
    K_A, K_B, K_C, K_D, K_n = fleet.K_A[v], fleet.K_B[v], fleet.K_C[v], fleet.K_D[v], fleet.K_n[v]
    G12inv, G2 = fleet.G12inv[v], fleet.G2[v]
    g = p[P_G]
    rng = np.full(1, fleet.seeds[v])
    spare = np.full(1, np.nan)     # the second value of a Box-Muller pair
    s = np.zeros(17)
    work = np.zeros((6, 17))
    w_hover = math.sqrt(p[P_MASS] * g / (4 * p[P_KT]))
    u_hover = (w_hover - p[P_WMIN]) / (p[P_WMAX] - p[P_WMIN]) * p[P_UMAX]
    s[0], s[1], s[2] = ref[0, R_X], ref[0, R_Y], ref[0, R_Z]
    _quat_from_euler(ref[0, R_ROLL] * (mode == MODE_ATTITUDE), ref[0, R_PITCH] * (mode == MODE_ATTITUDE),
                     ref[0, R_YAW], s[6:10])
    for i in range(4):
        s[13 + i] = w_hover
    f_gyro, f_acc, f_att = np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2))
    f_fz, f_act = np.zeros(2), np.zeros((4, 2))
    for a in range(3):
        f_att[a, 0] = ref[0, R_ROLL + a] if (mode == MODE_ATTITUDE or a == 2) else 0.0
    f_fz[0] = -g
    for i in range(4):
        f_act[i, 0] = u_hover
    u_act, u_cmd, du_prev, incr = np.full(4, u_hover), np.full(4, u_hover), np.zeros(4), np.zeros(4)
    lag = p[P_DELAY] / opt.dt
    u_hist, u_applied = np.full((int(lag) + 2, 4), u_hover), np.full(4, u_hover)
    xK, xn = np.zeros((6, K_A.shape[1])), np.zeros(K_A.shape[1])
    pos_m, vel_m = s[0:3].copy(), s[3:6].copy()
    gyro, acc_b, acc_w, wind = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    q_est, qc, eul, eul_c, e_att = np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3), np.zeros(3)
    nu_att, nu_pos, T_c, dvec = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    R, R_est = np.zeros((3, 3)), np.zeros((3, 3))
    heading, qc_of = np.full(5, np.nan), np.full(3, np.nan)
    met[M_MIN_ROTOR] = np.inf
    met[M_MAX_TILT] = -1.0
    met[M_MAX_ROTOR] = 0.0
    met[M_DIVERGED_STEP] = -1.0
    h = opt.dt / opt.substeps
    for k in range(opt.n_steps):
        t = k * opt.dt
        r = ref[k]
        _sense(k, t, p, opt, normals, rng, spare, d_kind, d_t0, d_t1, d_val, w_t0, w_t1, w_vel, w_shape, w_box,
               w_edge, s, work, wind, acc_w, R, gyro, acc_b, pos_m, vel_m, q_est, eul, R_est)
        _filter_measurements(p, opt, normals, rng, spare, s, gyro, acc_b, eul, R_est, u_act,
                             f_gyro, f_acc, f_att, f_fz, f_act)
        # position (or vertical) controllers: the virtual accelerations
        if mode == MODE_POSITION:
            for a in range(3):
                loop = LOOP_X + a
                nu_pos[a] = _linear_controller(K_A[loop], K_B[loop], K_C[loop], K_D[loop], K_n[loop], xK[loop],
                                               r[R_X + a] - pos_m[a], vel_m[a], xn)
        else:
            nu_pos[0] = nu_pos[1] = 0.0
            nu_pos[2] = _linear_controller(K_A[LOOP_Z], K_B[LOOP_Z], K_C[LOOP_Z], K_D[LOOP_Z], K_n[LOOP_Z],
                                           xK[LOOP_Z], r[R_Z] - pos_m[2], vel_m[2], xn)
        _disturbance(t, D_POS_INPUT, d_kind, d_t0, d_t1, d_val, dvec)
        for a in range(3):
            nu_pos[a] += dvec[a]
        thrust_c, f_Bf, limited, demand = _guidance(r, p, opt, nu_pos, f_att, f_acc, f_fz, f_act, T_c, eul_c,
                                                    heading)
        if limited:
            met[M_TILT_LIMIT_STEPS] += 1
        met[M_MAX_TILT_DEMAND] = max(met[M_MAX_TILT_DEMAND], demand)
        # attitude loop: linear controllers on the attitude error and the gyro
        _commanded_quaternion(eul_c, heading, qc_of, qc)
        _attitude_error(q_est, qc, e_att)
        _disturbance(t, D_ATT_INPUT, d_kind, d_t0, d_t1, d_val, dvec)
        for a in range(3):
            loop = LOOP_ROLL + a
            nu_att[a] = _linear_controller(K_A[loop], K_B[loop], K_C[loop], K_D[loop], K_n[loop], xK[loop],
                                           e_att[a], gyro[a], xn) + dvec[a]
        saturated = _stabilization(p, opt, G12inv, G2, nu_att, f_gyro, thrust_c, f_Bf, f_act, incr, u_cmd, u_act,
                                   du_prev, eul_c, f_att)
        dev = _deviation(r, opt, s, eul)
        _update_metrics(met, window[k], dev, saturated, s, eul_c)
        if opt.rec_every > 0 and k % opt.rec_every == 0:
            _record(rec[k // opt.rec_every], t, r, thrust_c, dev, s, eul, u_cmd, eul_c, nu_att, nu_pos, wind, work,
                    gyro, acc_b)
        code = _divergence(s, r, met)
        if code != 0:
            met[M_DIVERGED_STEP] = k
            met[M_DIVERGED_CODE] = code
            break
        # the truth from t_k to t_k+1, the (delayed) commands held
        w_cmd = work[5, 12:16]
        _delayed_commands(k, lag, u_cmd, u_hist, u_applied)
        _motor_speeds(p, u_applied, w_cmd)
        for sub in range(opt.substeps):
            _rk4(s, t + sub * h, h, w_cmd, p, d_kind, d_t0, d_t1, d_val, w_t0, w_t1, w_vel, w_shape, w_box, w_edge,
                 work)
    met[M_MAX_TILT] = math.acos(max(-1.0, min(1.0, -met[M_MAX_TILT])))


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
        ``met`` (V x N_MET) zeroed, ``rec`` (V x rows x N_CH).
    """
    for v in prange(fleet.par.shape[0]):
        _fly(v, fleet, schedules, options, normals, out.met[v], out.rec[v])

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
(zero-order hold) over the period. Why numba: the controller is sequential in time at 500 Hz, so numpy
cannot vectorise across steps, and its per-call overhead (~1 us) times a few hundred operations per step
is 100x slower than compiled code; numba compiles this same Python source (``simulate_batch.py_func`` runs
it uncompiled, the baseline of the benchmark).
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
N_PAR = 37

MODE_ATTITUDE, MODE_POSITION = 0, 1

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
N_MET = 13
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
                                 "rec_every", "axis", "dt", "noise"))
Options.__doc__ = """Shared by the batch: MODE_*, control steps, RK4 steps per step, control steps per position
sample, 1 for rotor-speed feedback (else the actuator model), 1 to use G2, control steps per recorded row (0:
no recording), the metric axis (AXIS_*), the control period (s), the normal draws (NOISE_*)."""
Outputs = namedtuple("Outputs", ("met", "rec"))
Outputs.__doc__ = """Filled by the kernel: online metrics (V x N_MET, columns M_*) and the record (V x rows x
N_CH, channels CHANNELS)."""


def make_options(*, mode: int, n_steps: int, substeps: int, pos_every: int, rpm_feedback: bool, use_g2: bool,
                 rec_every: int, axis: int, dt: float, noise: int = 0) -> Options:
    """Options with the types the compiled kernel is specialised for (a different type would recompile it)."""
    return Options(int(mode), int(n_steps), int(substeps), int(pos_every), int(rpm_feedback), int(use_g2),
                   int(rec_every), int(axis), float(dt), int(noise))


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
    """q rotated by the small body-axis angles (ex, ey, ez) (first order), normalised."""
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


@njit(parallel=True, cache=True, error_model="numpy")
def simulate_batch(fleet, schedules, options, normals, out):
    """Fly every vehicle of ``fleet`` through the same ``schedules``; fills ``out`` (an Outputs) in place.

    Each vehicle: sensors, filters H(s), guidance (eqs. 16-20), attitude loop, stabilisation INDI (eq. 14),
    metrics and record at t_k, then RK4 to t_k+1 with the commands held.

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
    # the named inputs as locals: reading an array out of a tuple inside the loop costs a reference-count
    # update each time, and so does passing arrays to helper functions; in this loop those updates made a
    # version split into step functions three times slower (measured), so the steps are sections here
    par, G12inv, G2, K_A, K_B, K_C, K_D, K_n, seeds = fleet
    ref, window, d_kind, d_t0, d_t1, d_val, w_t0, w_t1, w_vel, w_shape, w_box, w_edge = schedules
    mode, n_steps, substeps, pos_every, rpm_feedback, use_g2, rec_every, axis, dt, noise = options
    met, rec = out
    n_veh = par.shape[0]
    h = dt / substeps
    for v in prange(n_veh):
        p = par[v]
        m, g, umax = p[P_MASS], p[P_G], p[P_UMAX]
        wmin, wmax = p[P_WMIN], p[P_WMAX]
        rng = np.zeros(1, dtype=np.uint64)
        rng[0] = seeds[v]
        spare = np.full(1, np.nan)     # the second value of a Box-Muller pair
        work = np.zeros((6, 17))
        s = np.zeros(17)
        # hover trim: level, at the first reference position, rotors at the speed that carries the weight
        w_hover = math.sqrt(m * g / (4 * p[P_KT]))
        u_hover = (w_hover - wmin) / (wmax - wmin) * umax
        s[0], s[1], s[2] = ref[0, R_X], ref[0, R_Y], ref[0, R_Z]
        _quat_from_euler(ref[0, R_ROLL] * (mode == MODE_ATTITUDE), ref[0, R_PITCH] * (mode == MODE_ATTITUDE),
                         ref[0, R_YAW], s[6:10])
        for i in range(4):
            s[13 + i] = w_hover
        # controller state, started at the trim so that the filters have no start-up transient
        f_gyro = np.zeros((3, 2))
        f_act = np.zeros((4, 2))
        f_acc = np.zeros((3, 2))       # world acceleration
        f_att = np.zeros((3, 2))       # Euler angles
        f_fz = np.zeros(2)             # body-z specific force
        f_fz[0] = -g
        for a in range(3):
            f_att[a, 0] = ref[0, R_ROLL + a] if (mode == MODE_ATTITUDE or a == 2) else 0.0
        u_act = np.full(4, u_hover)
        for i in range(4):
            f_act[i, 0] = u_hover
        u_cmd = np.full(4, u_hover)
        du_prev = np.zeros(4)
        xK = np.zeros((6, K_A.shape[2]))
        xn = np.zeros(K_A.shape[2])
        incr = np.zeros(4)
        pos_m = s[0:3].copy()
        vel_m = s[3:6].copy()
        gyro = np.zeros(3)
        acc_b = np.zeros(3)
        q_est = np.zeros(4)
        qc = np.zeros(4)
        eul = np.zeros(3)
        eul_c = np.zeros(3)
        e_att = np.zeros(3)
        nu_att = np.zeros(3)
        nu_pos = np.zeros(3)
        T_c = np.zeros(3)
        dvec = np.zeros(3)
        wind = np.zeros(3)
        acc_w = np.zeros(3)
        R = np.zeros((3, 3))
        R_est = np.zeros((3, 3))
        met[v, M_MIN_ROTOR] = np.inf
        met[v, M_MAX_TILT] = -1.0
        met[v, M_MAX_ROTOR] = 0.0
        met[v, M_DIVERGED_STEP] = -1.0
        for k in range(n_steps):
            t = k * dt
            # ---- sensors at t_k -------------------------------------------------------------------
            _disturbance(t, D_FORCE, d_kind, d_t0, d_t1, d_val, work[5, :3])
            _disturbance(t, D_TORQUE, d_kind, d_t0, d_t1, d_val, work[5, 3:6])
            _wind(t, s[0:3], w_t0, w_t1, w_vel, w_shape, w_box, w_edge, wind)
            _specific_force_acceleration(s, work[5, :3], wind, p, acc_w)
            _rotation(s[6:10], R)
            for a in range(3):
                gyro[a] = s[10 + a] + p[P_BIAS_GYRO + a] + p[P_SIG_GYRO] * _draw(noise, rng, spare, normals)
                sf = (acc_w[0] * R[0, a] + acc_w[1] * R[1, a] + (acc_w[2] - g) * R[2, a])  # R^T (a - g e_z)
                acc_b[a] = sf + p[P_BIAS_ACC + a] + p[P_SIG_ACC] * _draw(noise, rng, spare, normals)
            if k % pos_every == 0:
                for a in range(3):
                    pos_m[a] = s[a] + p[P_SIG_POS] * _draw(noise, rng, spare, normals)
                    vel_m[a] = s[3 + a] + p[P_SIG_VEL] * _draw(noise, rng, spare, normals)
            # attitude estimate: the truth rotated by a small random error (an ideal AHRS with noise)
            sig = p[P_SIG_ATT]
            _perturb(s[6:10], sig * _draw(noise, rng, spare, normals), sig * _draw(noise, rng, spare, normals),
                     sig * _draw(noise, rng, spare, normals), q_est)
            _euler(q_est, eul)
            _rotation(q_est, R_est)
            # ---- filters H(s), eq. (15): the same filter on every signal the INDI laws increment -----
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
            for i in range(4):
                if rpm_feedback == 1:
                    w_meas = s[13 + i] + p[P_SIG_RPM] * _draw(noise, rng, spare, normals)
                    u_act[i] = (w_meas - wmin) / (wmax - wmin) * umax
                _filter_step(p, f_act[i], u_act[i])
            # ---- guidance: virtual accelerations and INDI, eqs. (16)-(20) ---------------------------
            r = ref[k]
            if mode == MODE_POSITION:
                for a in range(3):
                    loop = LOOP_X + a
                    nu_pos[a] = _linear_controller(K_A[v, loop], K_B[v, loop], K_C[v, loop], K_D[v, loop],
                                                   K_n[v, loop], xK[loop], r[R_X + a] - pos_m[a], vel_m[a], xn)
            else:
                nu_pos[0] = nu_pos[1] = 0.0
                nu_pos[2] = _linear_controller(K_A[v, LOOP_Z], K_B[v, LOOP_Z], K_C[v, LOOP_Z], K_D[v, LOOP_Z],
                                               K_n[v, LOOP_Z], xK[LOOP_Z], r[R_Z] - pos_m[2], vel_m[2], xn)
            _disturbance(t, D_POS_INPUT, d_kind, d_t0, d_t1, d_val, dvec)
            for a in range(3):
                nu_pos[a] += dvec[a]
            # filtered thrust vector T_f = -f_Bf b_zf. f_Bf is taken from the filtered body-z specific force (as
            # Smeur's guidance INDI does) rather than from eq. (8) with the rotor speeds: it needs no thrust
            # model and is in sync with a_f by construction
            sph, cph = math.sin(f_att[0, 0]), math.cos(f_att[0, 0])
            sth, cth = math.sin(f_att[1, 0]), math.cos(f_att[1, 0])
            sps, cps = math.sin(f_att[2, 0]), math.cos(f_att[2, 0])
            f_Bf = -p[P_CTRL_MASS] * f_fz[0]
            bzf0 = sph * sps + cph * cps * sth                                                     # eq. (17)
            bzf1 = cph * sps * sth - cps * sph
            bzf2 = cph * cth
            mc = p[P_CTRL_MASS]
            T_c[0] = mc * (nu_pos[0] - f_acc[0, 0]) - f_Bf * bzf0                                  # eq. (18)
            T_c[1] = mc * (nu_pos[1] - f_acc[1, 0]) - f_Bf * bzf1
            T_c[2] = mc * (nu_pos[2] - f_acc[2, 0]) - f_Bf * bzf2
            psi_c = r[R_YAW]
            if mode == MODE_POSITION:
                # thrust must point up; the tilt of -T_c from the vertical is limited to max_tilt
                up = max(-T_c[2], 1e-3 * mc * g)
                horiz = math.sqrt(T_c[0] ** 2 + T_c[1] ** 2)
                lim = up * math.tan(p[P_MAX_TILT])
                if horiz > lim:
                    T_c[0] *= lim / horiz
                    T_c[1] *= lim / horiz
                    met[v, M_TILT_LIMIT_STEPS] += 1
                T_c[2] = -up
                thrust_c = math.sqrt(T_c[0] ** 2 + T_c[1] ** 2 + T_c[2] ** 2)
                bx, by, bz = -T_c[0] / thrust_c, -T_c[1] / thrust_c, -T_c[2] / thrust_c
                spc, cpc = math.sin(psi_c), math.cos(psi_c)
                eul_c[0] = math.asin(max(-1.0, min(1.0, spc * bx - cpc * by)))                   # eq. (20)
                eul_c[1] = math.atan2(cpc * bx + spc * by, bz)
            else:
                eul_c[0], eul_c[1] = r[R_ROLL], r[R_PITCH]
                thrust_c = max(-T_c[2], 1e-3 * mc * g) / (math.cos(eul_c[0]) * math.cos(eul_c[1]))
            eul_c[2] = psi_c
            # ---- attitude loop: linear controllers on the attitude error and the gyro ------------------
            _quat_from_euler(eul_c[0], eul_c[1], eul_c[2], qc)
            _attitude_error(q_est, qc, e_att)
            _disturbance(t, D_ATT_INPUT, d_kind, d_t0, d_t1, d_val, dvec)
            for a in range(3):
                loop = LOOP_ROLL + a
                nu_att[a] = _linear_controller(K_A[v, loop], K_B[v, loop], K_C[v, loop], K_D[v, loop], K_n[v, loop],
                                               xK[loop], e_att[a], gyro[a], xn) + dvec[a]
            # ---- stabilisation INDI, eq. (14) --------------------------------------------------------
            for a in range(3):
                incr[a] = nu_att[a] - f_gyro[a, 1]
            # body-z specific-force increment of the thrust change: signed, where eq. (19) writes a norm (which
            # could never ask for less thrust)
            incr[3] = -(thrust_c - f_Bf) / mc
            if use_g2 == 1:
                for row in range(4):
                    acc2 = 0.0
                    for i in range(4):
                        acc2 += G2[v, row, i] * du_prev[i]
                    incr[row] += acc2
            saturated = False
            for i in range(4):
                du = 0.0
                for row in range(4):
                    du += G12inv[v, i, row] * incr[row]
                u = f_act[i, 0] + du
                if u <= 0.0 or u >= umax:
                    saturated = True
                u_cmd[i] = min(umax, max(0.0, u))
                du_prev[i] = u_cmd[i] - f_act[i, 0]
                if rpm_feedback == 0:
                    u_act[i] += p[P_ALPHA_ACT] * (u_cmd[i] - u_act[i])      # actuator model, eq. (23)
            # ---- metrics at t_k ----------------------------------------------------------------------
            if axis <= AXIS_YAW or rec_every > 0:
                _euler(s[6:10], eul)
            if axis == AXIS_CROSS_TRACK:
                ax, ay = r[R_PREV], r[R_PREV + 1]
                lx, ly = r[R_X] - ax, r[R_Y] - ay
                ln = math.sqrt(lx * lx + ly * ly)
                dev = abs((s[0] - ax) * ly - (s[1] - ay) * lx) / ln if ln > 0 else math.hypot(s[0] - ax, s[1] - ay)
            elif axis <= AXIS_YAW:
                dev = eul[axis] - r[R_ROLL + axis]
            else:
                dev = s[axis - AXIS_X] - r[R_X + axis - AXIS_X]
            if window[k]:
                met[v, M_PEAK] = max(met[v, M_PEAK], abs(dev))
                met[v, M_SUMSQ] += dev * dev
                met[v, M_N] += 1
            cos_tilt = 1 - 2 * (s[7] ** 2 + s[8] ** 2)
            met[v, M_MAX_TILT] = max(met[v, M_MAX_TILT], -cos_tilt)   # stored as -cos, turned into an angle below
            met[v, M_MAX_PITCH_CMD] = max(met[v, M_MAX_PITCH_CMD], abs(eul_c[1]))
            met[v, M_MAX_ROLL_CMD] = max(met[v, M_MAX_ROLL_CMD], abs(eul_c[0]))
            if saturated:
                met[v, M_SAT_STEPS] += 1
            for i in range(4):
                met[v, M_MIN_ROTOR] = min(met[v, M_MIN_ROTOR], s[13 + i])
                met[v, M_MAX_ROTOR] = max(met[v, M_MAX_ROTOR], s[13 + i])
            if rec_every > 0 and k % rec_every == 0:
                j = k // rec_every
                row = rec[v, j]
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
            # ---- divergence: stop this vehicle and say when and which state --------------------------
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
                    err2 = (s[0] - r[R_X]) ** 2 + (s[1] - r[R_Y]) ** 2 + (s[2] - r[R_Z]) ** 2
                    if err2 > MAX_POSITION_ERROR_M ** 2:
                        code = DIVERGED_POSITION
            if code != 0:
                met[v, M_DIVERGED_STEP] = k
                met[v, M_DIVERGED_CODE] = code
                break
            # ---- truth from t_k to t_k+1, commands held ----------------------------------------------
            w_cmd = work[5, 12:16]
            for i in range(4):
                w_cmd[i] = wmin + (wmax - wmin) * u_cmd[i] / umax
            for sub in range(substeps):
                _rk4(s, t + sub * h, h, w_cmd, p, d_kind, d_t0, d_t1, d_val, w_t0, w_t1, w_vel, w_shape, w_box,
                     w_edge, work)
        met[v, M_MAX_TILT] = math.acos(max(-1.0, min(1.0, -met[v, M_MAX_TILT])))

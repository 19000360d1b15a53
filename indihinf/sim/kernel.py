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


# The loop below takes no array views and calls no function it does not inline: a view (``s[6:10]``,
# ``f_gyro[a]``, ``ref[k]``) or an array passed to a function that is not inlined costs a reference-count
# update each time, and in this loop those updates took most of the time (measured). So the helpers take
# scalars and whole arrays with indices, return tuples of scalars, and are all ``inline="always"``; the
# vehicle's state lives in a few small arrays allocated once per flight and in scalars.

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
    n = math.sqrt(o0 ** 2 + o1 ** 2 + o2 ** 2 + o3 ** 2)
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
    thrust = 0.0
    for i in range(4):
        w = s[13 + i]
        thrust += kT * w * w
    r02, r12, r22 = _thrust_axis(s)
    return _acceleration(s[3], s[4], s[5], thrust, r02, r12, r22, fd0, fd1, fd2, wi0, wi1, wi2, body)


@njit(cache=True, error_model="numpy", inline="always")
def _rk4(s, t, h, w_cmd, body, sch, work):
    """One RK4 step of length h; ``work`` (5 x 17) holds the stage derivatives and the stage state. Force and
    torque disturbances are taken at the middle of the step (they are steps: exact unless an edge falls inside
    it); the wind at every stage."""
    fd0, fd1, fd2 = _disturbance(t + h / 2, D_FORCE, sch)
    td0, td1, td2 = _disturbance(t + h / 2, D_TORQUE, sch)
    wi0 = wi1 = wi2 = 0.0
    windy = sch.w_t0.size > 0
    for stage in range(4):
        # stage state without temporaries (an allocation per stage would cost more than the derivative)
        if stage == 0:
            ts = t
            for i in range(17):
                work[4, i] = s[i]
        elif stage == 1:
            ts = t + h / 2
            for i in range(17):
                work[4, i] = s[i] + (h / 2) * work[0, i]
        elif stage == 2:
            ts = t + h / 2
            for i in range(17):
                work[4, i] = s[i] + (h / 2) * work[1, i]
        else:
            ts = t + h
            for i in range(17):
                work[4, i] = s[i] + h * work[2, i]
        if windy:
            wi0, wi1, wi2 = _wind(ts, work[4, 0], work[4, 1], work[4, 2], sch)
        _derivative(work, stage, w_cmd, fd0, fd1, fd2, td0, td1, td2, wi0, wi1, wi2, body)
    for i in range(17):
        s[i] += h / 6 * (work[0, i] + 2 * work[1, i] + 2 * work[2, i] + work[3, i])
    n = math.sqrt(s[6] ** 2 + s[7] ** 2 + s[8] ** 2 + s[9] ** 2)
    for i in range(6, 10):
        s[i] /= n


@njit(cache=True, error_model="numpy", inline="always")
def _derivative(work, row, w_cmd, fd0, fd1, fd2, td0, td1, td2, wi0, wi1, wi2, body):
    """The derivative f(s) of the 17-state, s the stage state ``work[4]``, into ``work[row]``.

    Written out by hand (tuples for the motor signs, only the third column of the rotation, reciprocals):
    this function is evaluated four times per step and is most of the simulator's time."""
    ixx, iyy, izz, kT, kQ, ir, inv_tau, _, _, _, _, lx, ly = body
    qw, qx, qy, qz = work[4, 6], work[4, 7], work[4, 8], work[4, 9]
    r02, r12, r22 = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)
    thrust = tx = ty = tz = 0.0
    h_rotor = 0.0  # rotor angular momentum along body z
    for i in range(4):
        w = work[4, 13 + i]
        w_dot = (w_cmd[i] - w) * inv_tau
        work[row, 13 + i] = w_dot
        T = kT * w * w
        thrust += T
        tx -= SIGN_Y[i] * T              # a thrust at +y rolls the body negatively
        ty += SIGN_X[i] * T
        # drag reaction and spin-up reaction (the G2 term of eqs. 8-9) of rotor i
        tz += SIGN_YAW[i] * (kQ * w * w + ir * w_dot)
        h_rotor -= SIGN_YAW[i] * ir * w
    tx *= ly
    ty *= lx
    work[row, 0], work[row, 1], work[row, 2] = work[4, 3], work[4, 4], work[4, 5]
    work[row, 3], work[row, 4], work[row, 5] = _acceleration(work[4, 3], work[4, 4], work[4, 5], thrust, r02, r12,
                                                             r22, fd0, fd1, fd2, wi0, wi1, wi2, body)
    wx, wy, wz = work[4, 10], work[4, 11], work[4, 12]
    work[row, 6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    work[row, 7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    work[row, 8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    work[row, 9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    # eq. (7) with the rotors' angular momentum: I w_dot = tau - w x (I w + h) + tau_d
    Lx, Ly, Lz = ixx * wx, iyy * wy, izz * wz + h_rotor
    work[row, 10] = (tx - (wy * Lz - wz * Ly) + td0) / ixx
    work[row, 11] = (ty - (wz * Lx - wx * Lz) + td1) / iyy
    work[row, 12] = (tz - (wx * Ly - wy * Lx) + td2) / izz


# ---- discrete controller pieces ------------------------------------------------------------------------
# The controller's filters H(s), eq. (15), in states (y, y_dot): one row of ``fx`` per filtered signal.
F_GYRO, F_ACC, F_ATT, F_FZ, F_ACT = 0, 3, 6, 9, 10   # gyro (3), world acceleration (3), Euler angles (3),
N_FILT = 14                                          # body-z specific force, actuators (4)


@njit(cache=True, error_model="numpy", inline="always")
def _filter_step(p, fx, i, u):
    """One ZOH step of H(s) of row i: the filtered value and its derivative stay in fx[i]."""
    y, yd = fx[i, 0], fx[i, 1]
    fx[i, 0] = p[P_FILT] * y + p[P_FILT + 1] * yd + p[P_FILT + 4] * u
    fx[i, 1] = p[P_FILT + 2] * y + p[P_FILT + 3] * yd + p[P_FILT + 5] * u


@njit(cache=True, error_model="numpy", inline="always")
def _linear_controller(K_A, K_B, K_C, K_D, K_n, loop, xK, xn, e, rate):
    """Loop ``loop``: nu = C x + D [e, rate]; x <- A x + B [e, rate] (output first, as Paparazzi's hinf
    modules)."""
    n = K_n[loop]
    nu = K_D[loop, 0] * e + K_D[loop, 1] * rate
    for i in range(n):
        nu += K_C[loop, i] * xK[loop, i]
    for i in range(n):
        acc = K_B[loop, i, 0] * e + K_B[loop, i, 1] * rate
        for j in range(n):
            acc += K_A[loop, i, j] * xK[loop, j]
        xn[i] = acc
    for i in range(n):
        xK[loop, i] = xn[i]
    return nu


@njit(cache=True, error_model="numpy", inline="always")
def _delayed_commands(k, lag, u_cmd, hist, u_applied):
    """The commands the motors receive over [t_k, t_k+1) under the transport delay d = lag dt = (n + f) dt:
    the delayed zero-order hold switches from u_(k-n-1) to u_(k-n) at t_k + f dt, and its mean over the
    period, (1 - f) u_(k-n) + f u_(k-n-1), is held (the command's integral over each period is exact; d = 0
    gives u_k itself). ``hist`` keeps the last commands, the trim before the first step."""
    n_hist = hist.shape[0]
    for i in range(4):
        hist[k % n_hist, i] = u_cmd[i]
    n = int(lag)
    f = lag - n
    now, before = (k - n) % n_hist, (k - n - 1) % n_hist
    for i in range(4):
        u_applied[i] = hist[now, i] if f == 0.0 else (1.0 - f) * hist[now, i] + f * hist[before, i]


# ---- one vehicle's flight -----------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def _fly(v, fleet, sch, opt, normals, met, rec):
    """One vehicle's flight: sense, filter, guide, stabilize, measure, then integrate the truth to the next
    step with the commands held. It starts at the hover trim: level, at the first reference position, rotors
    at the speed that carries the weight, the filters at the trim (no start-up transient)."""
    p, ref, window = fleet.par[v], sch.ref, sch.window
    K_A, K_B, K_C, K_D, K_n = fleet.K_A[v], fleet.K_B[v], fleet.K_C[v], fleet.K_D[v], fleet.K_n[v]
    G12inv, G2 = fleet.G12inv[v], fleet.G2[v]
    mode, noise, axis, rec_every, rpm_feedback = opt.mode, opt.noise, opt.axis, opt.rec_every, opt.rpm_feedback
    g, mc, umax, wmin, wmax = p[P_G], p[P_CTRL_MASS], p[P_UMAX], p[P_WMIN], p[P_WMAX]
    tan_max_tilt = math.tan(p[P_MAX_TILT])
    body = _body(p)
    rng, spare = fleet.seeds[v], np.nan       # the stream and the second value of a Box-Muller pair
    s = np.zeros(17)
    work = np.zeros((5, 17))
    w_hover = math.sqrt(p[P_MASS] * g / (4 * p[P_KT]))
    u_hover = (w_hover - wmin) / (wmax - wmin) * umax
    s[0], s[1], s[2] = ref[0, R_X], ref[0, R_Y], ref[0, R_Z]
    psi0 = ref[0, R_YAW]
    s[6], s[7], s[8], s[9] = _quat_from_euler_cs(ref[0, R_ROLL] * (mode == MODE_ATTITUDE),
                                                 ref[0, R_PITCH] * (mode == MODE_ATTITUDE),
                                                 math.cos(psi0 / 2), math.sin(psi0 / 2))
    for i in range(4):
        s[13 + i] = w_hover
    fx = np.zeros((N_FILT, 2))
    for a in range(3):
        fx[F_ATT + a, 0] = ref[0, R_ROLL + a] if (mode == MODE_ATTITUDE or a == 2) else 0.0
    fx[F_FZ, 0] = -g
    for i in range(4):
        fx[F_ACT + i, 0] = u_hover
    u_act, u_cmd, du_prev, incr = np.full(4, u_hover), np.full(4, u_hover), np.zeros(4), np.zeros(4)
    lag = p[P_DELAY] / opt.dt
    u_hist, u_applied, w_cmd = np.full((int(lag) + 2, 4), u_hover), np.full(4, u_hover), np.zeros(4)
    xK, xn = np.zeros((6, K_A.shape[1])), np.zeros(K_A.shape[1])
    pos_m, vel_m = np.zeros(3), np.zeros(3)
    for a in range(3):
        pos_m[a], vel_m[a] = s[a], s[3 + a]
    gyro, acc_b, nu_att, nu_pos = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    # caches: the heading's trig, the commanded quaternion and the attitude mode's thrust tilt factor
    h_psi = h_cos = h_sin = h_cos_half = h_sin_half = np.nan
    qc_of0 = qc_of1 = qc_of2 = np.nan
    qc0 = qc1 = qc2 = qc3 = 0.0
    tilt_of0 = tilt_of1 = np.nan
    tilt_cos = 1.0
    tan_demand = 0.0      # tan of the largest tilt demand so far
    met[M_MIN_ROTOR] = np.inf
    met[M_MAX_TILT] = -1.0
    met[M_MAX_ROTOR] = 0.0
    met[M_DIVERGED_STEP] = -1.0
    h = opt.dt / opt.substeps
    for k in range(opt.n_steps):
        t = k * opt.dt
        # ---- sensors at t_k: gyro and accelerometer (bias, noise), position and velocity every pos_every
        # steps, the attitude estimate (the truth rotated by a small random error: an ideal AHRS with noise)
        fd0, fd1, fd2 = _disturbance(t, D_FORCE, sch)
        td0, td1, td2 = _disturbance(t, D_TORQUE, sch)
        wi0, wi1, wi2 = _wind(t, s[0], s[1], s[2], sch)
        aw0, aw1, aw2 = _specific_force_acceleration(s, fd0, fd1, fd2, wi0, wi1, wi2, body)
        Rt = _rotation(s[6], s[7], s[8], s[9])
        for a in range(3):
            rng, spare, z = _draw(noise, rng, spare, normals)
            gyro[a] = s[10 + a] + p[P_BIAS_GYRO + a] + p[P_SIG_GYRO] * z
            sf = (aw0 * Rt[a] + aw1 * Rt[3 + a] + (aw2 - g) * Rt[6 + a])  # R^T (a - g e_z)
            rng, spare, z = _draw(noise, rng, spare, normals)
            acc_b[a] = sf + p[P_BIAS_ACC + a] + p[P_SIG_ACC] * z
        if k % opt.pos_every == 0:
            for a in range(3):
                rng, spare, z = _draw(noise, rng, spare, normals)
                pos_m[a] = s[a] + p[P_SIG_POS] * z
                rng, spare, z = _draw(noise, rng, spare, normals)
                vel_m[a] = s[3 + a] + p[P_SIG_VEL] * z
        sig = p[P_SIG_ATT]
        rng, spare, z0 = _draw(noise, rng, spare, normals)
        rng, spare, z1 = _draw(noise, rng, spare, normals)
        rng, spare, z2 = _draw(noise, rng, spare, normals)
        qe0, qe1, qe2, qe3 = _perturb(s[6], s[7], s[8], s[9], sig * z0, sig * z1, sig * z2)
        eul_est = _euler(qe0, qe1, qe2, qe3)
        Re = _rotation(qe0, qe1, qe2, qe3)
        # ---- filters H(s), eq. (15): the same filter on every signal the INDI laws increment
        for a in range(3):
            _filter_step(p, fx, F_GYRO + a, gyro[a])
            aw = Re[3 * a] * acc_b[0] + Re[3 * a + 1] * acc_b[1] + Re[3 * a + 2] * acc_b[2] + (g if a == 2 else 0.0)
            _filter_step(p, fx, F_ACC + a, aw)
            # yaw is unwrapped against the filter's state: across +/-pi a wrapped input would drag the
            # filtered heading (and b_zf of eq. 17) through zero
            ang = eul_est[a]
            if a == 2:
                turn = ang - fx[F_ATT + 2, 0]
                ang = fx[F_ATT + 2, 0] + turn - 2 * math.pi * round(turn / (2 * math.pi))
            _filter_step(p, fx, F_ATT + a, ang)
        _filter_step(p, fx, F_FZ, acc_b[2])
        for i in range(4):
            if rpm_feedback == 1:
                rng, spare, z = _draw(noise, rng, spare, normals)
                w_meas = s[13 + i] + p[P_SIG_RPM] * z
                u_act[i] = (w_meas - wmin) / (wmax - wmin) * umax
            _filter_step(p, fx, F_ACT + i, u_act[i])
        # ---- position (or vertical) controllers: the virtual accelerations
        if mode == MODE_POSITION:
            for a in range(3):
                nu_pos[a] = _linear_controller(K_A, K_B, K_C, K_D, K_n, LOOP_X + a, xK, xn,
                                               ref[k, R_X + a] - pos_m[a], vel_m[a])
        else:
            nu_pos[0] = nu_pos[1] = 0.0
            nu_pos[2] = _linear_controller(K_A, K_B, K_C, K_D, K_n, LOOP_Z, xK, xn, ref[k, R_Z] - pos_m[2], vel_m[2])
        dp0, dp1, dp2 = _disturbance(t, D_POS_INPUT, sch)
        nu_pos[0] += dp0
        nu_pos[1] += dp1
        nu_pos[2] += dp2
        # ---- guidance INDI, eqs. (16)-(20): the commanded attitude and thrust
        # filtered thrust vector T_f = -f_Bf b_zf
        if opt.thrust_estimate == THRUST_ROTOR_SPEEDS:
            # eq. (8): f_B = K_T sum w_i^2, the speeds from the filtered actuator state (the model or the RPM sensor)
            f_Bf = 0.0
            for i in range(4):
                w_f = wmin + fx[F_ACT + i, 0] / umax * (wmax - wmin)
                f_Bf += p[P_CTRL_KT] * w_f * w_f
        else:
            # the filtered body-z specific force (Smeur's guidance INDI): no thrust model, in sync with a_f
            f_Bf = -mc * fx[F_FZ, 0]
        bzf0, bzf1, bzf2 = _body_z(fx[F_ATT, 0], fx[F_ATT + 1, 0], fx[F_ATT + 2, 0])
        T_c0 = mc * (nu_pos[0] - fx[F_ACC, 0]) - f_Bf * bzf0                                  # eq. (18)
        T_c1 = mc * (nu_pos[1] - fx[F_ACC + 1, 0]) - f_Bf * bzf1
        T_c2 = mc * (nu_pos[2] - fx[F_ACC + 2, 0]) - f_Bf * bzf2
        psi_c = ref[k, R_YAW]
        if psi_c != h_psi:
            h_psi, h_cos, h_sin = psi_c, math.cos(psi_c), math.sin(psi_c)
            h_cos_half, h_sin_half = math.cos(psi_c / 2), math.sin(psi_c / 2)
        if mode == MODE_POSITION:
            # thrust must point up; the tilt of -T_c from the vertical is limited to max_tilt
            up = max(-T_c2, 1e-3 * mc * g)
            horiz = math.sqrt(T_c0 ** 2 + T_c1 ** 2)
            # the tilt demand's maximum: atan2 only when horiz / up may pass tan(max so far), with a margin of
            # 1e-9 (below a tan of 1e5 that is at least 1e-14 rad, far beyond atan2's and tan's rounding: a
            # skipped step could not have raised the maximum)
            if tan_demand > 1e5 or horiz >= up * tan_demand * (1.0 - 1e-9):
                demand = math.atan2(horiz, up)
                if demand > met[M_MAX_TILT_DEMAND]:
                    met[M_MAX_TILT_DEMAND] = demand
                    tan_demand = math.tan(demand)
            lim = up * tan_max_tilt
            if horiz > lim:
                T_c0 *= lim / horiz
                T_c1 *= lim / horiz
                met[M_TILT_LIMIT_STEPS] += 1
            T_c2 = -up
            thrust_c = math.sqrt(T_c0 ** 2 + T_c1 ** 2 + T_c2 ** 2)
            bx, by, bz = -T_c0 / thrust_c, -T_c1 / thrust_c, -T_c2 / thrust_c
            phi_c = math.asin(max(-1.0, min(1.0, h_sin * bx - h_cos * by)))                   # eq. (20)
            theta_c = math.atan2(h_cos * bx + h_sin * by, bz)
        else:
            phi_c, theta_c = ref[k, R_ROLL], ref[k, R_PITCH]
            if phi_c != tilt_of0 or theta_c != tilt_of1:
                tilt_of0, tilt_of1, tilt_cos = phi_c, theta_c, math.cos(phi_c) * math.cos(theta_c)
            thrust_c = max(-T_c2, 1e-3 * mc * g) / tilt_cos
            met[M_MAX_TILT_DEMAND] = max(met[M_MAX_TILT_DEMAND], 0.0)
        # ---- attitude loop: linear controllers on the attitude error and the gyro
        if phi_c != qc_of0 or theta_c != qc_of1 or psi_c != qc_of2:
            qc0, qc1, qc2, qc3 = _quat_from_euler_cs(phi_c, theta_c, h_cos_half, h_sin_half)
            qc_of0, qc_of1, qc_of2 = phi_c, theta_c, psi_c
        e_att = _attitude_error(qe0, qe1, qe2, qe3, qc0, qc1, qc2, qc3)
        da = _disturbance(t, D_ATT_INPUT, sch)
        for a in range(3):
            nu_att[a] = _linear_controller(K_A, K_B, K_C, K_D, K_n, LOOP_ROLL + a, xK, xn, e_att[a], gyro[a]) + da[a]
        # ---- stabilization INDI, eq. (14): the motor commands
        for a in range(3):
            incr[a] = nu_att[a] - fx[F_GYRO + a, 1]
        if opt.thrust_increment == INCREMENT_NORM:
            # eq. (19) as written: the norm of the thrust-vector increment, which can never ask for less thrust
            bzc0, bzc1, bzc2 = _body_z(phi_c, theta_c, psi_c)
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
            u = fx[F_ACT + i, 0] + du
            if u <= 0.0 or u >= umax:
                saturated = True
            u_cmd[i] = min(umax, max(0.0, u))
            du_prev[i] = u_cmd[i] - fx[F_ACT + i, 0]
            if rpm_feedback == 0:
                u_act[i] += p[P_ALPHA_ACT] * (u_cmd[i] - u_act[i])      # actuator model, eq. (23)
        # ---- metrics at t_k: the metric axis minus its reference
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
        if window[k]:
            met[M_PEAK] = max(met[M_PEAK], abs(dev))
            met[M_SUMSQ] += dev * dev
            met[M_N] += 1
        cos_tilt = 1 - 2 * (s[7] ** 2 + s[8] ** 2)
        met[M_MAX_TILT] = max(met[M_MAX_TILT], -cos_tilt)   # stored as -cos, turned into an angle at the end
        met[M_MAX_PITCH_CMD] = max(met[M_MAX_PITCH_CMD], abs(theta_c))
        met[M_MAX_ROLL_CMD] = max(met[M_MAX_ROLL_CMD], abs(phi_c))
        if saturated:
            met[M_SAT_STEPS] += 1
        for i in range(4):
            met[M_MIN_ROTOR] = min(met[M_MIN_ROTOR], s[13 + i])
            met[M_MAX_ROTOR] = max(met[M_MAX_ROTOR], s[13 + i])
        if rec_every > 0 and k % rec_every == 0:
            _record(rec, k // rec_every, t, ref, k, thrust_c, dev, s, phi, theta, psi, u_cmd, phi_c, theta_c, psi_c,
                    nu_att, nu_pos, wi0, wi1, wi2, fd0, fd1, fd2, td0, td1, td2, gyro, acc_b)
        # ---- divergence: stop this vehicle and say when and which state
        code = 0
        for i in range(16, -1, -1):
            if not math.isfinite(s[i]):
                code = DIVERGED_NONFINITE
                met[M_DIVERGED_STATE] = i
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
            met[M_DIVERGED_STEP] = k
            met[M_DIVERGED_CODE] = code
            break
        # ---- the truth from t_k to t_k+1, the (delayed) commands held
        _delayed_commands(k, lag, u_cmd, u_hist, u_applied)
        for i in range(4):
            w_cmd[i] = wmin + (wmax - wmin) * u_applied[i] / umax        # commanded rotor speeds (linear map)
        for sub in range(opt.substeps):
            _rk4(s, t + sub * h, h, w_cmd, body, sch, work)
    met[M_MAX_TILT] = math.acos(max(-1.0, min(1.0, -met[M_MAX_TILT])))


@njit(cache=True, error_model="numpy", inline="always")
def _record(rec, j, t, ref, k, thrust_c, dev, s, phi, theta, psi, u_cmd, phi_c, theta_c, psi_c, nu_att, nu_pos,
            wi0, wi1, wi2, fd0, fd1, fd2, td0, td1, td2, gyro, acc_b):
    """Row j of the record (channels CHANNELS)."""
    rec[j, 0] = t
    for i in range(6):
        rec[j, 1 + i] = s[i]
    rec[j, 7], rec[j, 8], rec[j, 9] = phi, theta, psi
    for i in range(7):
        rec[j, 10 + i] = s[10 + i]
    for i in range(4):
        rec[j, 17 + i] = u_cmd[i]
    rec[j, 21], rec[j, 22], rec[j, 23], rec[j, 24] = phi_c, theta_c, psi_c, thrust_c
    for i in range(3):
        rec[j, 25 + i] = nu_att[i]
        rec[j, 28 + i] = nu_pos[i]
    rec[j, 31], rec[j, 32], rec[j, 33] = ref[k, R_X], ref[k, R_Y], ref[k, R_Z]
    rec[j, 34], rec[j, 35], rec[j, 36] = ref[k, R_ROLL], ref[k, R_PITCH], ref[k, R_YAW]
    rec[j, 37], rec[j, 38], rec[j, 39] = wi0, wi1, wi2
    rec[j, 40], rec[j, 41], rec[j, 42], rec[j, 43], rec[j, 44], rec[j, 45] = fd0, fd1, fd2, td0, td1, td2
    for i in range(3):
        rec[j, 46 + i] = gyro[i]
        rec[j, 49 + i] = acc_b[i]
    rec[j, 52] = dev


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

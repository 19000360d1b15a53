"""A self-contained log generator for tests and benchmarks of ``identify``: a linear hovering quadrotor with
known G1, G2, tau_m and command delay, driven by random steps on every motor, sampled exactly. A rate
damper on the true (noise-free) body rates keeps it hovering; being noise-free it does not bias the fit.

The continuous model (the linearization of eqs. 8-9 at hover that eq. 22 assumes):

    w' = (u(t - delay) - w) / tau_m                     (rotor state in command units, eq. 23)
    Omega' = G1 w + G2c w'                              (rad/s^2; G2c: rotor-inertia yaw reaction, s)
    az = -g + Gaz w                                     (body-z specific force, m/s^2)

with the commands held over each sample. In the per-sample convention of ``identify``, G2 = G2c / T.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm

# Bebop-like effectiveness per command unit (the simulator's hover values, configs/vehicles/bebop.yaml)
G1_BEBOP = np.array([[-0.02832, 0.02832, 0.02832, -0.02832],
                     [0.01714, 0.01714, -0.01714, -0.01714],
                     [0.000972, -0.000972, 0.000972, -0.000972],
                     [-0.000667, -0.000667, -0.000667, -0.000667]])
G2C_YAW_BEBOP = 5.42e-4 * np.array([1.0, -1.0, 1.0, -1.0])   # s: 0.271 per sample at 500 Hz


@dataclass(frozen=True)
class SyntheticLog:
    t: np.ndarray
    rates: np.ndarray
    az: np.ndarray
    commands: np.ndarray
    rotor_speeds: np.ndarray
    G1: np.ndarray
    G2: np.ndarray          # per sample, the convention of identify
    tau_m_s: float
    delay_s: float

    @property
    def G12(self) -> np.ndarray:
        return self.G1 + self.G2

    def write_csv(self, path: Path, *, with_rpm: bool = False, rpm_gain: float = 1.0, rpm_offset: float = 0.0):
        N = self.commands.shape[1]
        columns = [self.t, *self.rates.T, self.az, *self.commands.T]
        header = ["t", "p", "q", "r", "az"] + [f"u{j + 1}" for j in range(N)]
        if with_rpm:
            columns += list((rpm_offset + rpm_gain * self.rotor_speeds).T)
            header += [f"rpm{j + 1}" for j in range(N)]
        np.savetxt(path, np.column_stack(columns), delimiter=",", header=",".join(header), comments="",
                   fmt="%.10g")
        return Path(path)


def generate(duration_s: float = 60.0, rate_hz: float = 500.0, *, tau_m_s: float = 0.0185,
             delay_samples: int = 0, command_scale: float = 1.0, step_amplitude: float = 300.0,
             mean_hold_s: float = 0.25, gyro_noise_rad_s: float = 0.003, accel_noise_m_s2: float = 0.05,
             rpm_noise: float = 0.0, G1: np.ndarray = G1_BEBOP, G2c_yaw: np.ndarray = G2C_YAW_BEBOP,
             hover_command: float = 4148.0, rate_damping_1_s: float = 5.0, seed: int = 0,
             gravity_m_s2: float = 9.81, excited_s: tuple[float, float] | None = None) -> SyntheticLog:
    """Random steps (exponential hold times around ``mean_hold_s``) of ``step_amplitude`` command units on
    each motor about ``hover_command``; ``command_scale`` multiplies the commands (a unit change). ``G1`` may
    have any number of motor columns. With ``excited_s`` the steps are only inside that window."""
    rng = np.random.default_rng(seed)
    T = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz))
    N = G1.shape[1]  # motors
    du = np.zeros((n, N))
    for j in range(N):
        k = 0
        while k < n:
            hold = max(1, int(rng.exponential(mean_hold_s) * rate_hz))
            du[k:k + hold, j] = step_amplitude * rng.uniform(-1, 1)
            k += hold
    if excited_s is not None:  # steps only inside the window; outside, hover with a small dither
        t = np.arange(n) * T
        outside = (t < excited_s[0]) | (t > excited_s[1])
        du[outside] *= 0.01
    # exact ZOH discretization of x = [w - w0 (N), Omega (3)]: x' = A x + B du
    A = np.zeros((N + 3, N + 3))
    B = np.zeros((N + 3, N))
    A[:N, :N] = -np.eye(N) / tau_m_s
    B[:N] = np.eye(N) / tau_m_s
    G2c = np.zeros((3, N))
    G2c[2] = G2c_yaw
    A[N:, :N] = G1[:3] - G2c / tau_m_s
    B[N:] = G2c / tau_m_s
    M = expm(np.block([[A, B], [np.zeros((N, 2 * N + 3))]]) * T)
    Ad, Bd = M[:N + 3, :N + 3], M[:N + 3, N + 3:]
    damper = -np.linalg.pinv(G1[:3]) * rate_damping_1_s   # commands that decelerate the body rates
    applied = np.zeros((n + delay_samples, N))
    x = np.zeros((n, N + 3))
    for k in range(n - 1):
        du[k] += damper @ x[k, N:]
        applied[k + delay_samples] = du[k]
        x[k + 1] = Ad @ x[k] + Bd @ applied[k]
    rates = x[:, N:] + gyro_noise_rad_s * rng.standard_normal((n, 3))
    az = -gravity_m_s2 + x[:, :N] @ G1[3] + accel_noise_m_s2 * rng.standard_normal(n)
    commands = (hover_command + du) * command_scale
    rotor = (hover_command + x[:, :N]) * command_scale + rpm_noise * rng.standard_normal((n, N))
    G2 = np.zeros((4, N))
    G2[2] = G2c_yaw / T
    return SyntheticLog(t=np.arange(n) * T, rates=rates, az=az, commands=commands, rotor_speeds=rotor,
                        G1=G1 / command_scale, G2=G2 / command_scale, tau_m_s=tau_m_s, delay_s=delay_samples * T)

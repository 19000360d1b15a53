"""The vehicle's truth as kernel parameters, its hover trim and its control effectiveness (eq. 9).

Motor commands u (0..command_max) map linearly to the commanded rotor speed; the effectiveness is the
derivative of eq. (8) at hover with respect to u, in the paper's normalization (accelerations, not forces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from indihinf.config.simulation import VehicleConfig
from indihinf.sim import kernel as K


@dataclass(frozen=True)
class Effectiveness:
    """G1 (per command unit) and G2 (per command increment per sample) of eq. (13); rows p_dot, q_dot, r_dot,
    a_z (body specific force, m/s^2), columns motors 1-4."""

    G1: np.ndarray
    G2: np.ndarray

    @property
    def G12(self) -> np.ndarray:
        return self.G1 + self.G2

    def scaled(self, factor: float) -> Effectiveness:
        return Effectiveness(self.G1 * factor, self.G2 * factor)

    def thrust_scaled(self, factor: float) -> Effectiveness:
        """The a_z row (specific force per command: thrust per command over the mass) times ``factor``."""
        G1, G2 = self.G1.copy(), self.G2.copy()
        G1[3] *= factor
        G2[3] *= factor
        return Effectiveness(G1, G2)


def hover_speed_rad_s(vehicle: VehicleConfig) -> float:
    return math.sqrt(vehicle.body.mass_kg * vehicle.gravity_m_s2 / (4 * vehicle.rotors.thrust_coefficient_n_s2))


def hover_command(vehicle: VehicleConfig) -> float:
    m = vehicle.motors
    return (hover_speed_rad_s(vehicle) - m.speed_min_rad_s) / (m.speed_max_rad_s - m.speed_min_rad_s) * m.command_max


def hover_effectiveness(vehicle: VehicleConfig, sample_time_s: float) -> Effectiveness:
    """G1 and G2 of eq. (9) linearized at hover, in command units (truth, before any model error)."""
    b, r, mot = vehicle.body, vehicle.rotors, vehicle.motors
    ixx, iyy, izz = b.inertia_kg_m2
    w_h = hover_speed_rad_s(vehicle)
    dw_du = (mot.speed_max_rad_s - mot.speed_min_rad_s) / mot.command_max
    dT_du = 2 * r.thrust_coefficient_n_s2 * w_h * dw_du
    dQ_du = 2 * r.torque_coefficient_n_m_s2 * w_h * dw_du
    G1 = np.vstack([-K.MOTOR_SY * b.arm_y_m * dT_du / ixx,
                    K.MOTOR_SX * b.arm_x_m * dT_du / iyy,
                    K.MOTOR_YAW * dQ_du / izz,
                    -np.full(4, dT_du / b.mass_kg)])
    G2 = np.zeros((4, 4))
    G2[2] = K.MOTOR_YAW * r.inertia_kg_m2 * dw_du / (izz * sample_time_s)
    return Effectiveness(G1, G2)


def filter_zoh(omega_n_rad_s: float, zeta: float, sample_time_s: float) -> np.ndarray:
    """H(s) of eq. (15) in states (y, y_dot), zero-order-hold discretized: [phi00 phi01 phi10 phi11 g0 g1]."""
    wn = omega_n_rad_s
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    B = np.array([[0.0], [wn * wn]])
    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * sample_time_s)
    return np.concatenate([M[:2, :2].ravel(), M[:2, 2]])


def truth_parameters(vehicle: VehicleConfig) -> np.ndarray:
    """The vehicle columns of a kernel parameter row (the controller columns are filled by the caller)."""
    b, r, mot, s = vehicle.body, vehicle.rotors, vehicle.motors, vehicle.sensors
    p = np.zeros(K.N_PAR)
    p[K.P_MASS] = b.mass_kg
    p[K.P_IXX], p[K.P_IYY], p[K.P_IZZ] = b.inertia_kg_m2
    p[K.P_LX], p[K.P_LY] = b.arm_x_m, b.arm_y_m
    p[K.P_KT], p[K.P_KQ], p[K.P_IR] = r.thrust_coefficient_n_s2, r.torque_coefficient_n_m_s2, r.inertia_kg_m2
    p[K.P_TAU] = mot.tau_m_s
    p[K.P_WMIN], p[K.P_WMAX], p[K.P_UMAX] = mot.speed_min_rad_s, mot.speed_max_rad_s, mot.command_max
    p[K.P_DRAG] = 0.5 * vehicle.air_density_kg_m3 * b.drag_area_m2
    p[K.P_DRAG_LIN] = b.rotor_drag_n_s_m
    p[K.P_G] = vehicle.gravity_m_s2
    p[K.P_SIG_GYRO], p[K.P_SIG_ACC] = s.gyro_noise_rad_s, s.accel_noise_m_s2
    p[K.P_SIG_POS], p[K.P_SIG_VEL], p[K.P_SIG_ATT] = s.position_noise_m, s.velocity_noise_m_s, s.attitude_noise_rad
    p[K.P_SIG_RPM] = s.rotor_speed_noise_rad_s
    p[K.P_BIAS_GYRO:K.P_BIAS_GYRO + 3] = s.gyro_bias_rad_s
    p[K.P_BIAS_ACC:K.P_BIAS_ACC + 3] = s.accel_bias_m_s2
    return p

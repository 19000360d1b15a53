# The Bebop scaled to carry the paper's Fig. 10 forces (1.5 to 6 N) below 45 deg of tilt: mass, inertia and the
# rotor coefficients x4, so that the hover speed, the accelerations per motor command and the INDI loops are
# the Bebop's, and 6 N is 0.40 g as 1.5 N is on the Bebop. Used by the Fig. 10 ablation of configs/paper.yaml.
format_version: 1
name: bebop-heavy
description: the Bebop with mass, inertia and rotor coefficients x4 (1.52 kg; same hover speed and accelerations)
body:
  mass_kg: 1.524                 # 4 x 0.381
  inertia_kg_m2: [3.412e-3, 4.600e-3, 7.972e-3]   # 4 x the Bebop's
  arm_x_m: 0.0775
  arm_y_m: 0.095
  drag_area_m2: 0.0604           # 4 x: the same drag per unit mass
  rotor_drag_n_s_m: 0.0
rotors:
  thrust_coefficient_n_s2: 7.1816e-6   # 4 x: hover at the Bebop's 721 rad/s
  torque_coefficient_n_m_s2: 5.488e-8  # 4 x
  inertia_kg_m2: 4.4e-5                # 4 x: the same G2 / G1
motors:
  tau_m_s: 0.018539117538005190
  speed_min_rad_s: 314.16
  speed_max_rad_s: 1256.6
  command_max: 9600
sensors:
  gyro_noise_rad_s: 0.003
  accel_noise_m_s2: 0.05
  attitude_noise_rad: 0.001
  position_rate_hz: 100.0
  position_noise_m: 0.0005
  velocity_noise_m_s: 0.005
  rotor_speed_noise_rad_s: 2.0
gravity_m_s2: 9.81
air_density_kg_m3: 1.225

# Parrot Bebop, the vehicle of the paper's simulations (Sec. IV-A3: "a Bebop quadcopter model using the same
# parameters as [13]"). Sources per number (docs/conventions.md, section 2); SI units; frames NED / FRD.
format_version: 1
name: bebop
description: Parrot Bebop 1 (Paparazzi JSBSim model), Smeur's rotor thrust curve, Bebop 2 propeller inertia
body:
  mass_kg: 0.381                 # Paparazzi conf/simulator/jsbsim/aircraft/bebop.xml, converted to SI
  inertia_kg_m2: [8.53e-4, 1.150e-3, 1.993e-3]   # bebop.xml Ixx, Iyy, Izz
  arm_x_m: 0.0775                # bebop.xml rotor positions x +/- 0.0775 m
  arm_y_m: 0.095                 # bebop.xml rotor positions y +/- 0.095 m
  drag_area_m2: 0.0151           # bebop.xml C_D A
  rotor_drag_n_s_m: 0.0          # not modelled (no source)
rotors:
  # Smeur's guidance_indi.c thrust curve T = 0.08 - 0.002283 rps + 7.088e-5 rps^2 N: its quadratic
  # coefficient, 7.088e-5 N/rps^2 = 7.088e-5 / (2 pi)^2 N/(rad/s)^2 (hover at 721 rad/s = 6890 rpm)
  thrust_coefficient_n_s2: 1.7954e-6
  # K_q / K_tau = 7.64e-3 m, from the ratio G1_R / G1_P = 0.0022 / 0.0639 of Paparazzi bebop_indi.xml
  # (K_q/K_tau = G1_R/G1_P * l_y * Izz/Ixx)
  torque_coefficient_n_m_s2: 1.372e-8
  # Bebop 2 propeller inertia (LADAC-Examples-Data, Silano 2019) on the Bebop 1 body: the yaw spin-up term
  # G2 is then 278 x the yaw G1 (Paparazzi's Bebop: G2_R / G1_R = 66), so yaw leans on the G2 term of eq. (14)
  inertia_kg_m2: 1.1e-5
motors:
  tau_m_s: 0.018539117538005190  # 1/53.94 s: Paparazzi bebop_indi.xml ACT_DYN 0.1 at 512 Hz (paper Sec. IV-A3)
  speed_min_rad_s: 314.16        # 3000 rpm idle (assumed: Bebop ESC range 3000-12000 rpm)
  speed_max_rad_s: 1256.6        # 12000 rpm (assumed, same range); thrust/weight 3.0
  command_max: 9600              # Paparazzi MAX_PPRZ command unit
sensors:
  gyro_noise_rad_s: 0.003        # per sample at 500 Hz (MPU-6050 class IMU, 0.005 deg/s/sqrt(Hz) x 2)
  accel_noise_m_s2: 0.05         # per sample at 500 Hz (400 ug/sqrt(Hz))
  attitude_noise_rad: 0.001      # AHRS estimate error per axis
  position_rate_hz: 100.0        # motion capture (the paper's flight arena)
  position_noise_m: 0.0005
  velocity_noise_m_s: 0.005
  rotor_speed_noise_rad_s: 2.0
gravity_m_s2: 9.81
air_density_kg_m3: 1.225

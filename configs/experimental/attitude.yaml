# Attitude loop of the experimental drone (Sec. V-A, Table III, stabilization column).
# Same reading of the templates as configs/attitude.yaml: We, Wd and Wn weights, Wu a bound.
format_version: 1
name: experimental-attitude
loop: attitude
description: ENAC custom quadrotor, identified actuator tau_m = 1/25.65 s, Table III
plant:
  tau_m_s: 0.038986354775828460   # 1/25.65 s, identified from flight logs (Sec. V-A)
  filter:
    omega_n_rad_s: 50.0
    zeta: 0.55
templates:
  We: {Ms: 2.0, omega_b_hz: 1.0, eps: 1.0e-4}   # (s/2 + 2 pi)/(s + 2 pi 1e-4)
  Md: 10.0
  Wu: {value: 400.0, reading: bound}
  Wn: {value: 0.1, reading: weight}
  # not in the paper: a noise on the rate measurement (gyro), weighted like Wn. Without it the rate is measured
  # perfectly in the design model (D21 rank deficient), and the full-order optimum puts a gain of ~1e4 on the
  # gyro above 100 rad/s: in simulation, gyro noise of 0.003 rad/s then saturates the motors half of the time.
  Wn_rate: 0.1
controllers:
  pd:                     # modal placement: damping 0.6, 14 rad/s (Sec. V-A)
    K_angle: 5.2
    K_rate: 13.3
    source: "paper Sec. V-A"
  full:
    # Full-order H-infinity by LMIs against the stacked goals of eq. (5).
    enabled: true
    # gamma (relative) the synthesis may give up for a controller that also flies at the sampling rate
    backoff: 0.005
  structured:
    reduced:
      # K(s) = K_Omega(s) [K_mu(s), -1] with two first-order blocks, started from the PD above
      blocks:
        K_mu: {type: first_order, input: e, start: {b1: 5.2, b0: 52, a0: 10.0}}
        K_Omega: {type: first_order, input: K_mu - rate, start: {b1: 13.3, b0: 133, a0: 10.0}}
      output: K_Omega
      goals: {We_S: soft, Wd_S_di: soft, KS: soft, S_n: soft}
      starts: 10
      seed: 0
    pd_hinf:
      # Sec. V-B: the PD "tuned using the proposed H-infinity design framework": static gains, the templates We
      # and Wu of the reduced design, the disturbance and noise goals excluded. Started from 1 / 1 (not from the
      # modal gains it is compared with) and 9 random starts
      blocks:
        K_mu: {type: gain, input: e, start: {k: 1.0}}
        K_Omega: {type: gain, input: K_mu - rate, start: {k: 1.0}}
      output: K_Omega
      goals: {We_S: soft, Wd_S_di: off, KS: soft, S_n: off}
      starts: 10
      seed: 0
discretization:
  rate_hz: 500.0
analysis:
  frequency_min_rad_s: 1.0e-3
  frequency_max_rad_s: 1.0e4

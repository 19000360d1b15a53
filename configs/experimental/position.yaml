# Position loop of the experimental drone (Sec. V-A, Table III, guidance column); the attitude loop inside
# is the experimental attitude design. Wu is a bound as in configs/position.yaml; Wn = 0.1 is small enough
# to be a weight on S_n (as in the attitude loops), unlike Table II's Wn = 4.
format_version: 1
name: experimental-position
loop: position
description: ENAC custom quadrotor guidance loop, Table III
plant:
  tau_m_s: 0.038986354775828460   # 1/25.65 s (carried by the attitude config)
  filter:
    omega_n_rad_s: 50.0
    zeta: 0.55
  gravity_m_s2: 9.81
  inner_loop:
    config: attitude.yaml
    controller: pd
templates:
  We: {Ms: 2.0, omega_b_hz: 0.15, eps: 1.0e-4}
  Md: 2.0
  Wu: {value: 2.0, reading: bound}
  Wn: {value: 0.1, reading: weight}            # here 0.1 works as a weight (peak |S_n| of the PD is 1.4)
  # not in the paper: a noise on the velocity measurement (as in configs/position.yaml); without it the
  # full-order optimum puts a gain of 9e4 on v_x above 300 rad/s. Md = Wu here, so the stacked floor Md / Wu
  # is 1 and the KS bound needs no corner.
  Wn_rate: 0.1
controllers:
  pd:
    K_angle: 0.8
    K_rate: 1.8
    source: "paper Sec. V-A"
  full:
    # Full-order H-infinity by LMIs against the stacked goals of eq. (5).
    enabled: true
    # gamma (relative) the synthesis may give up for a controller that also flies at the sampling rate
    backoff: 0.005
    # regular with Wn_rate: the Riccati solution
    solver: riccati
  structured:
    reduced:
      # K(s) = K_v(s) [K_xi(s), -1] with two first-order blocks, started from the PD above
      blocks:
        K_xi: {type: first_order, input: e, start: {b1: 0.8, b0: 0.8, a0: 1.0}}
        K_v: {type: first_order, input: K_xi - rate, start: {b1: 1.8, b0: 1.8, a0: 1.0}}
      output: K_v
      goals: {We_S: soft, Wd_S_di: soft, KS: soft, S_n: soft}
      starts: 10
      seed: 0
discretization:
  rate_hz: 500.0
analysis:
  frequency_min_rad_s: 1.0e-4
  frequency_max_rad_s: 1.0e3

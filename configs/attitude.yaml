# Attitude (roll) loop of the INDI/H-infinity design, simulation set-up of the paper (Sec. IV-A, Table I).
# Reading of the templates (docs/conventions.md, section 1), chosen because it reproduces the paper's statements:
# the PD fits the We template, Wu = 800 is not violated by the PD (a *bound* on |KS|), and Wn = 0.1 leaves
# the noise channel "almost not penalized" (a *weight* on S_n).
format_version: 1
name: attitude
loop: attitude
description: Bebop roll loop, Table I templates, PD of Smeur et al. [13]
plant:
  # A(s) = 1/(tau_m s + 1): tau_m = 1/53.94 s, the continuous equivalent of Paparazzi's discrete actuator
  # u_act += 0.1 (u_in - u_act) at 512 Hz (-ln(0.9) * 512 = 53.94 rad/s; bebop_indi.xml ACT_DYN 0.1)
  tau_m_s: 0.018539117538005190
  filter:                 # H(s) of eq. (15): Paparazzi bebop_indi.xml FILT_OMEGA 50 rad/s, FILT_ZETA 0.55
    omega_n_rad_s: 50.0
    zeta: 0.55
templates:                # Table I
  We: {Ms: 2.0, omega_b_hz: 1.8, eps: 1.0e-4}   # weight on S: (s/2 + 2 pi 1.8)/(s + 2 pi 1.8 1e-4)
  Md: 400.0                                      # Wd = 400 We, weight on S_di
  Wu: {value: 800.0, reading: bound}             # |KS| <= 800 gamma (peak |KS| of the PD is 464)
  Wn: {value: 0.1, reading: weight}              # |0.1 S_n| <= gamma
  # not in the paper: a noise on the rate measurement (gyro), weighted like Wn. Without it the rate is measured
  # perfectly in the design model (D21 rank deficient), and the full-order optimum puts a gain of ~1e4 on the
  # gyro above 100 rad/s: in simulation, gyro noise of 0.003 rad/s then saturates the motors half of the time.
  Wn_rate: 0.1
controllers:
  pd:                     # Smeur et al. [13] / Paparazzi bebop_indi.xml: REF_RATE 28, K_mu = 600 * 0.5 / 28
    K_angle: 10.7         # 1/s (K_mu)
    K_rate: 28.0          # 1/s (K_Omega)
    source: "Smeur, de Croon, Chu 2016 [13]; Paparazzi conf/airframes/examples/bebop_indi.xml"
  full:
    # Full-order H-infinity by LMIs against the stacked goals of eq. (5).
    enabled: true
    # gamma (relative) the synthesis may give up for a controller that also flies at the sampling rate
    backoff: 0.005
  structured:
    # Low-order controllers tuned by nonsmooth optimization (indihinf's systune), minimizing the maximum
    # of the eq. (5) goals; block poles kept stable or integrating, so the controller can fly.
    reduced:
      # K(s) = K_Omega(s) [K_mu(s), -1] with two first-order blocks (b1 s + b0)/(s + a0) (Sec. IV-A2);
      # the given start is the PD (b0 = a0 b1 makes each block static)
      blocks:
        K_mu: {type: first_order, input: e, start: {b1: 10.7, b0: 107.0, a0: 10.0}}
        K_Omega: {type: first_order, input: K_mu - rate, start: {b1: 28.0, b0: 280.0, a0: 10.0}}
      output: K_Omega
      goals: {We_S: soft, Wd_S_di: soft, KS: soft, S_n: soft}
      starts: 10          # the PD and 9 random starts drawn from the seed
      seed: 0
    pd_tuned:
      # the same cascade with static blocks. Without integral action ||Wd S_di|| cannot come near 1, and
      # minimizing it would only raise the gains until |KS| equals it: it is left out, and the control
      # sensitivity is a hard bound instead (|KS| <= Wu)
      blocks:
        K_mu: {type: gain, input: e, start: {k: 10.7}}
        K_Omega: {type: gain, input: K_mu - rate, start: {k: 28.0}}
      output: K_Omega
      goals: {We_S: soft, Wd_S_di: off, KS: hard, S_n: soft}
      starts: 10
      seed: 0
    reduced_robust:
      # the structure of reduced, designed for a vehicle off its model: every point of the uncertainty box below
      # (effectiveness k in [0.7, 1.3], true/modelled motor time constant in [1, 2], the paper's identification
      # found 2.1; a command delay of 0 to 4 ms, two control periods) must stay stable with a peak roll after an
      # input-disturbance step at most half the PD's there, and the nominal disk margin must be at least the PD's
      # 0.76 (reduced has 0.50 and loses stability at a time-constant ratio of 1.68). Multi-model: the plant at
      # the box's eight vertices besides the nominal one; S_di and S_n count on every model, the tracking/
      # control-effort trade-off (We_S, KS) and the margin on the nominal one (off-nominal, they would only tie
      # the nominal design to the worst vertex's |S| and |KS|).
      # The start is the design over k and the time constant alone (no delay; from the PD start it reaches soft
      # maximum 1.389): from the PD start itself, the delay vertices (where the PD is unstable, at 24 rad/s) lead
      # the optimizer to a point without integral action (soft maximum 1.8e4, peak roll 1.45 times the PD's)
      blocks:
        K_mu: {type: first_order, input: e, start: {b1: 10.7, b0: 74.0, a0: 0.001}}
        K_Omega: {type: first_order, input: K_mu - rate, start: {b1: 94.0, b0: 4100.0, a0: 87.0}}
      output: K_Omega
      goals: {We_S: soft, Wd_S_di: soft, KS: soft, S_n: soft}
      disk_margin: {min: 0.76, kind: hard}
      models: vertices
      nominal_only: [We_S, KS, disk_margin]
      # one start: random starts end without integral action on this problem (Wd_S_di ~ 1e4)
      starts: 1
      seed: 0
discretization:
  rate_hz: 500.0          # Sec. V-A: Tustin at 500 Hz
analysis:
  frequency_min_rad_s: 1.0e-3
  frequency_max_rad_s: 1.0e4
uncertainty:
  # how far the vehicle may be from the design model (indihinf robust, and the multi-model design of
  # reduced_robust): the roll and pitch effectiveness
  # k = G12_true / G12_model within 30 %, motors up to twice as slow as modelled (the paper's own
  # identification found 1/25.65 s against the datasheet's 1/53.94 s), and a transport delay of the motor
  # commands of up to two control periods (INDI assumes none; the box of the Monte-Carlo sweep)
  effectiveness_scale: {roll: [0.7, 1.3], pitch: [0.7, 1.3]}
  tau_m_ratio: [1.0, 2.0]
  command_delay_s: [0.0, 0.004]
  seed: 0

# Options of `indihinf identify LOG.csv --out DIR --config configs/identify.yaml` (all optional; these are the
# defaults). The method is the paper's (Sec. V-A, eqs. 22-24); see the README section "Identification".
format_version: 1
filter:                    # the H(s) of eq. (15) on every signal; use the filter your INDI runs
  omega_n_rad_s: 50.0
  zeta: 0.55
tau_m_bounds_s: [0.002, 0.1]   # search range of the motor time constant, s
delay_max_s: 0.02          # largest command-to-motor delay searched, s (a delay ignored biases tau_m upwards)
g2: yaw                    # fit the rotor-inertia yaw term G2 of eq. (22); 'off' drops it as the paper does
tau_m_initial_s: 0.02      # datasheet value: the paper's pseudo-inverse starting point, reported for comparison
min_duration_s: 2.0        # shortest usable log after the filter start-up, s
interval_level: 0.95
block_s: 0.4               # block length of the autocorrelation-robust covariance, s
min_fit_percent: 50.0      # warn when p_dot, q_dot or r_dot fit below this (a hover-only log)
max_condition: 100.0       # warn when the regression's condition number exceeds this

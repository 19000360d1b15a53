# Attitude (roll) loop of the INDI/H-infinity design, simulation set-up of the paper (Sec. IV-A, Table I).
# Reading of the templates (REFERENCE.md section 1), chosen because it reproduces the paper's statements:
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
discretization:
  rate_hz: 500.0          # Sec. V-A: Tustin at 500 Hz
analysis:
  frequency_min_rad_s: 1.0e-3
  frequency_max_rad_s: 1.0e4

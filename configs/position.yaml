# Position (x axis) loop around hover, simulation set-up of the paper (Sec. IV-B, Table II, Fig. 8).
# The design plant G(s) holds the two integrators, the two H(s) filters of the guidance INDI law and the
# closed attitude loop named below: order 9 with the PD attitude loop, 11 with a 2nd-order attitude
# controller (the paper's statement).
# Reading of the templates: We, Wd are weights as in Table I; Wu = 1.2 is a *bound* on |KS| (it is the PD's
# own peak |KS| = 1.21, docs/conventions.md); Wn = 4 cannot be a weight on S_n (that would force gamma >= 4, since
# |S_n| -> 1 at high frequency), so it is read as a *bound*: |S_n| <= 4 gamma, a loose robustness bound the
# PD satisfies (peak |S_n| about 1.2).
format_version: 1
name: position
loop: position
description: Bebop x-axis guidance loop, Table II templates, PD of Smeur et al. [13]
plant:
  tau_m_s: 0.018539117538005190   # unused by the position loop itself (the attitude config carries it)
  filter:                 # the same H(s) on acceleration and attitude (eq. 15, [13])
    omega_n_rad_s: 50.0
    zeta: 0.55
  gravity_m_s2: 9.81
  inner_loop:
    config: attitude.yaml # the attitude design closed inside (Fig. 8)
    controller: pd        # or 'reduced' (designed from attitude.yaml on the fly: G(s) of order 11, as in the paper)
templates:                # Table II
  We: {Ms: 2.0, omega_b_hz: 0.1, eps: 1.0e-4}
  Md: 10.0
  Wu: {value: 1.2, reading: bound}
  Wn: {value: 4.0, reading: bound}
  # not in the paper (the full-order design only needs them; the eq. (5) goals and pd/reduced are unchanged):
  # a noise on the velocity measurement, as Wn_rate in attitude.yaml: without it v_x is measured perfectly in the
  # design model and the full-order optimum puts a gain of 1.3e5 on it above 300 rad/s (saturating on 5 mm/s of
  # velocity noise).
  Wn_rate: 0.1
  # the stacked channel d -> z2 is Md T_i / Wu >= Md / Wu = 8.3 (T_i(0) = 1 behind the integrators): with a
  # constant Wu the stacked optimum is gamma 8.4 and every goal gets 8.4 times its template (||We S|| = 2.8).
  # The full-order synthesis therefore bounds KS by Md below 20 rad/s and by Wu above (above the loop's
  # bandwidth, where a reference step's KS lives).
  KS_corner_rad_s: 20.0
controllers:
  pd:                     # Smeur's guidance INDI (guidance_indi.c): pos gain 0.7, speed gain 1.5
    K_angle: 0.7
    K_rate: 1.5
    source: "Smeur et al. [13]; EwoudSmeur/paparazzi guidance_indi.c"
  full:
    # Full-order H-infinity by LMIs against the stacked goals of eq. (5).
    enabled: true
    # gamma (relative) the synthesis may give up for a controller that also flies at the sampling rate
    backoff: 0.005
    # regular with Wn_rate: the Riccati solution; solver: lmi solves it too (2.1461 against 2.1542 here) but
    # would change the flown controller and the flight results
    solver: riccati
  structured:
    reduced:
      # K(s) = K_v(s) [K_xi(s), -1] with two first-order blocks; the given start is the PD
      blocks:
        K_xi: {type: first_order, input: e, start: {b1: 0.7, b0: 0.7, a0: 1.0}}
        K_v: {type: first_order, input: K_xi - rate, start: {b1: 1.5, b0: 1.5, a0: 1.0}}
      output: K_v
      goals: {We_S: soft, Wd_S_di: soft, KS: soft, S_n: soft}
      starts: 10
      seed: 0
    pd_tuned:
      # static blocks: as in attitude.yaml, S_di is left out and |KS| <= Wu is a hard bound
      blocks:
        K_xi: {type: gain, input: e, start: {k: 0.7}}
        K_v: {type: gain, input: K_xi - rate, start: {k: 1.5}}
      output: K_v
      goals: {We_S: soft, Wd_S_di: off, KS: hard, S_n: soft}
      starts: 10
      seed: 0
    reduced_robust:
      # the structure of reduced, designed for a vehicle off its model: the uncertainty box below applies inside
      # the attitude loop this design holds (Fig. 8); multi-model over the box's vertices as in attitude.yaml.
      # Not the whole box: at k = 0.7 with twice the modelled time constant the PD attitude loop inside is itself
      # unstable (a real pole at +0.07 rad/s), and every design tuned to stabilize that corner from outside
      # has a nominal disk margin <= 0.16 and a worst peak 2.7 times the PD's (the front of
      # indihinf.synth.structured.front: 8 margins at box_scale 1, 8 box scales). At box_scale 0.98 (k in
      # [0.706, 1.294], ratio in [1, 1.98]) the design keeps the margin 0.76 and a worst peak 0.11 times the PD's,
      # stable everywhere but in that corner
      blocks:
        K_xi: {type: first_order, input: e, start: {b1: 0.7, b0: 0.7, a0: 1.0}}
        K_v: {type: first_order, input: K_xi - rate, start: {b1: 1.5, b0: 1.5, a0: 1.0}}
      output: K_v
      goals: {We_S: soft, Wd_S_di: soft, KS: soft, S_n: soft}
      disk_margin: {min: 0.76, kind: hard}
      models: vertices
      nominal_only: [We_S, KS, disk_margin]
      box_scale: 0.98
      starts: 1
      seed: 0
discretization:
  rate_hz: 500.0
analysis:
  frequency_min_rad_s: 1.0e-4
  frequency_max_rad_s: 1.0e3
uncertainty:
  # the attitude config's box without its command delay, applied to the attitude loop inside this design
  # (indihinf robust, and the multi-model design of reduced_robust)
  effectiveness_scale: {roll: [0.7, 1.3], pitch: [0.7, 1.3]}
  tau_m_ratio: [1.0, 2.0]
  seed: 0

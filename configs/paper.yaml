# The main job: every design and flight of the paper, and its claims checked against what this run measures.
#   indihinf run configs/paper.yaml --out results/paper [--check] [--force]
# Claims: `paper_value` is the paper's statement (text, never computed with); the check is the threshold the
# measured number must meet. `required` checks make `run --check` fail (exit code 5): those are the claims this
# reproduction stands behind; the others are shown with the reason they differ.
format_version: 1
name: paper
description: "Hachem, Roos, Miquel, Bronz: Improving INDI robustness using robust control in aerial robotics."
designs:
  simulation/attitude: {config: attitude.yaml}                     # Table I
  # Fig. 8 / Sec. IV-B: G(s) holds the 2nd-order H-infinity attitude loop the vehicle flies with (order 11),
  # read from the attitude stage's synth.json, not re-tuned
  simulation/position:                                             # Table II
    config: position.yaml
    inner_loop: simulation/attitude
    # reduced_robust of position.yaml is designed around the PD attitude loop (its box includes motors twice as
    # slow, where the reduced attitude loop inside is itself unstable): it is designed in the PD-inside stage
    override: {plant: {inner_loop: {controller: reduced}}, controllers: {structured: {reduced_robust: {enabled: false}}}}
  # the same templates around the PD attitude loop (G(s) order 9): shown for comparison, not flown
  simulation/position-pd-inner: {config: position.yaml, inner_loop: simulation/attitude}
  # Sec. V: designed after the identification, with its tau_m (Table III)
  experimental/attitude: {config: experimental/attitude.yaml, identified: true}
  experimental/position:
    config: experimental/position.yaml
    inner_loop: experimental/attitude
    override: {plant: {inner_loop: {controller: reduced}}}
# Sec. V-A: an identification flight of the experimental vehicle (motors of tau_m = 1/25.65 s) with the PD of
# Table I; its identified.yaml gives the experimental designs their tau_m and the wind flights their INDI model
identification:
  scenario:
    config: scenarios/identification-flight.yaml
    attitude: simulation/attitude
    override: {vehicle: ../vehicles/bebop-experimental.yaml}
scenarios:
  attitude-step: {config: scenarios/attitude-step.yaml, attitude: simulation/attitude}                       # Fig. 7a
  attitude-disturbance: {config: scenarios/attitude-disturbance.yaml, attitude: simulation/attitude}         # Fig. 7b
  attitude-input-disturbance: {config: scenarios/attitude-input-disturbance.yaml, attitude: simulation/attitude}
  position-disturbance:                                                                                      # Fig. 10
    {config: scenarios/position-disturbance.yaml, attitude: simulation/attitude, position: simulation/position}
  position-input-disturbance:
    {config: scenarios/position-input-disturbance.yaml, attitude: simulation/attitude, position: simulation/position}
  # Sec. V-B/C: INDI flies with the identified G12, G2 and tau_m (not the vehicle's truth)
  wind-hover:                                                                                                # Fig. 12
    {config: scenarios/wind-hover.yaml, attitude: experimental/attitude, position: experimental/position,
     identified: true}
  wind-waypoints:                                                                                            # Fig. 13
    {config: scenarios/wind-waypoints.yaml, attitude: experimental/attitude, position: experimental/position,
     identified: true}
  # ---- ablations of Fig. 10 and Fig. 7b (the report's ablation tables): what makes 70 % and 50 % ---------
  ablation-position-heavy:         # the paper's 1.5-6 N on a vehicle that can carry them
    config: scenarios/position-disturbance.yaml
    attitude: simulation/attitude
    position: simulation/position
    override:
      name: position-disturbance-heavy
      vehicle: ../vehicles/bebop-heavy.yaml
      controllers: [pd, reduced]
      disturbances:
        - {kind: force, start_s: 7.0, end_s: 10.0, value: [1.5, 0.0, 0.0]}
        - {kind: force, start_s: 19.0, end_s: 22.0, value: [-3.0, 0.0, 0.0]}
        - {kind: force, start_s: 31.0, end_s: 34.0, value: [6.0, 0.0, 0.0]}
        - {kind: force, start_s: 42.0, end_s: 45.0, value: [-4.5, 0.0, 0.0]}
  ablation-position-accelerometer:  # f_Bf from the accelerometer (Smeur's guidance INDI) in place of eq. (8)
    config: scenarios/position-disturbance.yaml
    attitude: simulation/attitude
    position: simulation/position
    override: {name: position-disturbance-accelerometer, controllers: [pd, reduced],
               indi: {thrust_estimate: accelerometer}}
  ablation-attitude-rpm:           # INDI with measured rotor speeds in place of the actuator model
    config: scenarios/attitude-disturbance.yaml
    attitude: simulation/attitude
    override: {name: attitude-disturbance-rpm, controllers: [pd, reduced], indi: {actuator_feedback: rpm}}
ablations:
  - title: "Fig. 10, reduced-order position H-infinity against PD"
    paper_value: "about 70 % (forces of 1.5 to 6 N)"
    note: "Not a row, as it cannot fly: eq. (19) as a norm (indi.thrust_increment: norm) never asks for less thrust, and pd climbs away 3 s into the flight (position error past 50 m); the paper's 1.5-6 N on the 0.38 kg Bebop is not a row either: reduced is pushed 50 m away by the 6 N step (it needs 58 deg of tilt). No set-up with a force on the body reaches 70 %; the acceleration at nu_a, which INDI cannot see, exceeds it."
    rows:
      - {label: "force on the body, 0.5-1.5 N, f_Bf from the rotor speeds by eq. (8) (the default)", scenario: position-disturbance}
      - {label: "the same, f_Bf from the filtered accelerometer", scenario: ablation-position-accelerometer}
      - {label: "the paper's 1.5-6 N on a vehicle that can carry them (the Bebop x4, 1.52 kg)", scenario: ablation-position-heavy}
      - {label: "acceleration added at nu_a (the d_i of the design, which INDI cannot see)", scenario: position-input-disturbance}
  - title: "Fig. 7b, reduced-order attitude H-infinity against PD"
    paper_value: "nearly 50 %"
    note: "The torque rows are alike: INDI measures the torque through the gyro-derived angular acceleration, so what is left for the linear controller is the same whatever the actuator estimate; only the disturbance at nu, which INDI cannot see, exceeds 50 %."
    rows:
      - {label: "torque on the body (the default)", scenario: attitude-disturbance}
      - {label: "torque on the body, INDI with measured rotor speeds", scenario: ablation-attitude-rpm}
      - {label: "angular acceleration added at nu (the d_i of the design)", scenario: attitude-input-disturbance}
sweeps:   # Monte-Carlo robustness (indihinf sweep): a tenth of configs/sweeps/attitude-robustness.yaml
  attitude-robustness:
    config: sweeps/attitude-robustness.yaml
    attitude: simulation/attitude
    # 0 failures in 1024 flights bound a rate by 3.6e-3 (95 %): the limit is set above it
    override: {samples: 1024, chunk_size: 256, check: {max_failure_rate: {reduced_robust: 0.01}}}
# indihinf robust on the run's designs (robust/<design>/, the report's Robustness sections): disk margins, the
# worst case of each eq. (5) goal over the design config's uncertainty: box, and the robust stability margin
# (certified by the mixed mu bound on the whole frequency axis .. the destabilizing point found)
robust:
  simulation/attitude: {controllers: [pd, full, reduced, reduced_robust], points_per_decade: 5}
  # (simulation/position, the paper's pairing, costs another ~17 s: indihinf robust on its synth.json shows that
  # its reduced attitude loop inside loses stability at a box scaling of 0.51)
  # position.yaml's reduced_robust, designed around the PD attitude loop, and its front (16 designs trading the
  # nominal disk margin against the worst-case rejection over the box): too long for this run, it is written by
  # 'python -m benchmarks.structured --front' (then copied into docs/) and copied here
  simulation/position-pd-inner:
    controllers: [pd, reduced_robust]
    points_per_decade: 5
    front: ../docs/robust_front_position.json
goal_threshold: 1.0
required_goals: [simulation/attitude/reduced]
claims:
  - statement: "reduced-order attitude H-infinity attenuates disturbances by nearly 50 % against PD (input disturbance on nu)"
    quantity: improvement_percent
    scenario: attitude-input-disturbance
    controller: reduced
    at_least: 40
    paper_value: "nearly 50 %"
    required: true
    note: "the disturbance the H-infinity design assumes (d_i), which INDI cannot see; linear loops predict 59 %"
  - statement: "reduced-order attitude H-infinity attenuates disturbances by nearly 50 % against PD (physical torque)"
    quantity: improvement_percent
    scenario: attitude-disturbance
    controller: reduced
    at_least: 40
    paper_value: "nearly 50 %"
    note: "INDI measures a torque and rejects most of it by itself, so less is left to gain; linear loops predict 29 %; see the ablation table"
  - statement: "full-order attitude H-infinity attenuates disturbances by more than 70 % against PD (input disturbance)"
    quantity: improvement_percent
    scenario: attitude-input-disturbance
    controller: full
    at_least: 70
    paper_value: "more than 70 %"
    required: true
    note: "needs the gyro-noise input Wn_rate (not in the paper) to fly without saturating"
  - statement: "full-order attitude H-infinity attenuates disturbances by more than 70 % against PD (physical torque)"
    quantity: improvement_percent
    scenario: attitude-disturbance
    controller: full
    at_least: 70
    paper_value: "more than 70 %"
  - statement: "reduced-order position H-infinity attenuates disturbances by about 70 % against PD (input disturbance on nu_a)"
    quantity: improvement_percent
    scenario: position-input-disturbance
    controller: reduced
    at_least: 60
    paper_value: "about 70 %"
    required: true
    note: "linear loops predict 83 %"
  - statement: "reduced-order position H-infinity attenuates disturbances by about 70 % against PD (physical force)"
    quantity: improvement_percent
    scenario: position-disturbance
    controller: reduced
    at_least: 60
    paper_value: "about 70 %"
    note: "INDI measures the force and rejects most of it itself; forces 0.5-1.5 N, as the paper's 6 N cannot be held by a 0.38 kg Bebop at 0.78 rad; see the ablation table (the paper's 1.5-6 N on a vehicle that carries them)"
  - statement: "the pitch angle generated is always below saturation (45 deg = 0.78 rad): time the demanded tilt spends at the clamp"
    quantity: tilt_limit_s
    scenarios: [position-disturbance, position-input-disturbance, wind-hover, wind-waypoints]
    controllers: [pd, reduced, full]
    at_most: 0.0
    paper_value: "always below saturation"
    required: true
    note: "the guidance law clamps the commanded tilt at indi.max_tilt_rad, so the commanded pitch itself cannot exceed 0.78 rad; the demand stays below saturation exactly when no time is spent at the clamp"
  - statement: "the pitch angle generated is always below saturation (45 deg = 0.78 rad): the tilt the guidance law demands, before the clamp"
    quantity: max_tilt_demand_rad
    scenarios: [position-disturbance, position-input-disturbance, wind-hover, wind-waypoints]
    controllers: [pd, reduced, full]
    at_most: 0.78
    paper_value: "always below saturation"
    required: true
    note: "the tilt of the thrust vector of eq. (18) from the vertical, before indi.max_tilt_rad limits it (the pitch alone is at most this)"
  - statement: "the commanded pitch stays below 0.78 rad in the position flights"
    quantity: max_pitch_cmd_rad
    scenarios: [position-disturbance, position-input-disturbance, wind-hover, wind-waypoints]
    controllers: [pd, reduced, full]
    at_most: 0.78
    paper_value: "< 0.78 rad"
    note: "bounded by the clamp at 0.78 rad (the row above checks that the clamp is never reached)"
  - statement: "the full-order attitude controller has order 4"
    quantity: controller_order
    design: simulation/attitude
    controller: full
    equals: 4
    paper_value: "4"
    required: true
    by_construction: true
    note: "the order of P(s): the attitude G(s) (order 3) and the first-order W_e"
  - statement: "the full-order position controller has order 12"
    quantity: controller_order
    design: simulation/position
    controller: full
    equals: 12
    paper_value: "12"
    by_construction: true
    note: "with the paper's pairing G(s) has order 11 and P(s) 12, as the paper states; the full-order design adds one state, the KS-corner weight of templates.KS_corner_rad_s (not in the paper; without it no controller has a stacked gamma below Md / Wu = 8.3, see README): 13"
  - statement: "the structured attitude controller has order 2"
    quantity: controller_order
    design: simulation/attitude
    controller: reduced
    equals: 2
    paper_value: "2"
    required: true
    by_construction: true
  - statement: "the structured position controller has order 2"
    quantity: controller_order
    design: simulation/position
    controller: reduced
    equals: 2
    paper_value: "2"
    required: true
    by_construction: true
  - statement: "PD and H-infinity attitude loops have a similar rise time (ratio to PD)"
    quantity: rise_time_ratio
    scenario: attitude-step
    controllers: [reduced, full]
    at_least: 0.7
    at_most: 1.3
    paper_value: "similar (Fig. 7a)"
    required: true
  - statement: "the attitude rise time is about 0.2 s"
    quantity: rise_time_s
    scenario: attitude-step
    controllers: [pd, reduced, full]
    at_least: 0.15
    at_most: 0.25
    paper_value: "about 0.2 s"
    note: "ours are about 0.1 s for all controllers alike; the paper's value is read off Fig. 7a, whose step and loop details are not given"
  - statement: "PD and H-infinity attitude loops have a bandwidth of about 9 rad/s"
    quantity: bandwidth_rad_s
    design: simulation/attitude
    controllers: [pd, reduced, full]
    at_least: 7
    at_most: 11
    paper_value: "about 9 rad/s"
    required: true
    note: "omega_B, where |S| first reaches -3 dB, of the continuous design loop"
  - statement: "reduced-order H-infinity reduces the deviation in the wind-generator gusts against PD (hover, Fig. 12)"
    quantity: improvement_percent
    scenario: wind-hover
    controller: reduced
    at_least: 50
    paper_value: "0.45 m -> 0.15 m (67 %)"
    tolerance: "each deviation read off Fig. 12 to +/- 0.05 m: 1 - 0.20/0.40 = 50 %"
    required: true
    note: "the paper flies a real Bebop in front of a wind generator; ours is the simulator with uniform wind steps of the same speeds and a 1 - cos gust"
  - statement: "reduced-order H-infinity reduces the lateral deviation crossing the wind zone against PD (Fig. 13)"
    quantity: improvement_percent
    scenario: wind-waypoints
    controller: reduced
    at_least: 35
    paper_value: "0.75 m -> 0.4 m (47 %)"
    tolerance: "each deviation read off Fig. 13 to +/- 0.05 m: 1 - 0.45/0.70 = 36 %"
    required: true
  - statement: "(not flown in the paper) the full-order position controller in the wind beats PD"
    quantity: improvement_percent
    scenarios: [wind-hover, wind-waypoints]
    controller: full
    at_least: 0
    paper_value: "-"
    note: "it overshoots each waypoint step by about 9 % and creeps back over about 10 s; the corners of the triangle are such steps"
  # ---- Sec. V-B: the modal PD and its H-infinity twin ------------------------------------------------------
  - statement: "the PD tuned with the H-infinity framework (static gains, We and Wu only) has almost exactly the modal gains 5.2 / 13.3"
    quantity: static_gain_error_percent
    design: experimental/attitude
    controller: pd_hinf
    at_most: 10
    paper_value: "almost exactly 5.2 / 13.3"
    tolerance: "10 % on the larger of the two gain errors"
    note: "minimizing max(||We S||, ||KS|| / Wu) over two static gains (10 starts, none from the modal gains) gives 7.06 / 25.7, not 5.2 / 13.3: the modal PD is not a feasible point of this problem (||We S|| = 1.21, row below), so the optimum lies elsewhere; the paper may have stopped at the first feasible point or used other templates"
  - statement: "the modal PD 5.2 / 13.3 places the closed-loop poles at -8.85 and -8.4 +/- 11.2i rad/s"
    quantity: pd_pole_error_percent
    design: experimental/attitude
    controller: pd
    at_most: 10
    paper_value: "-8.85, -8.4 +/- 11.2i"
    tolerance: "10 % of each stated pole's modulus (the gains are given to 2-3 digits)"
    note: "from tau_m s^3 + s^2 + K_Omega s + K_Omega K_mu = 0 with the identified tau_m: -8.11 +/- 11.06i and -9.42 rad/s. The paper's pair -8.4 +/- 11.2i is the 2nd-order placement (damping 0.6, 14 rad/s) and its -8.85 = -1/tau_m + 2 x 8.4 (the s^2 coefficient); the rounded gains 5.2 / 13.3 move the pair by 0.32 rad/s (2.3 %) and the real pole by 0.57 rad/s (6.5 %)"
  - statement: "the modal PD meets the We template of Table III (a feasible point of the We/Wu problem)"
    quantity: goal_value
    goal: We_S
    design: experimental/attitude
    controller: pd
    at_most: 1.0
    paper_value: "feasible"
    note: "||We S|| = 1.21: Table III's We (Ms = 2, 1 Hz) asks for more bandwidth than the 14 rad/s placement gives"
  # ---- Fig. 6 / Sec. IV-A3: the attitude sensitivities -----------------------------------------------------
  - statement: "the sensitivity S is below its template for all three attitude controllers (Fig. 6)"
    quantity: goal_value
    goal: We_S
    design: simulation/attitude
    controllers: [pd, reduced, full]
    at_most: 1.0
    paper_value: "below the template"
    note: "pd 1.06 (its gains come from [13], not from these templates); full 1.006 (the stacked optimum, 0.6 % over); reduced meets it"
  - statement: "the attitude control sensitivity KS stays within the actuator limit Wu (Fig. 6)"
    quantity: goal_value
    goal: KS
    design: simulation/attitude
    controllers: [pd, reduced, full]
    at_most: 1.0
    paper_value: "within the saturation limits"
  - statement: "the full-order attitude controller attenuates input disturbances better than the reduced one, by a marginal advantage (|S_di| at 1 rad/s, full / reduced)"
    quantity: sensitivity_gain
    channel: S_di
    frequency_rad_s: 1.0
    design: simulation/attitude
    controller: full
    compare: ratio
    reference: reduced
    at_least: 0.5
    at_most: 1.0
    paper_value: "superior, marginal advantage (Fig. 6)"
    tolerance: "'marginal' read as less than 6 dB"
    note: "ours is far more than marginal: |S_di| of full is 21 times (26 dB) below reduced at 1 rad/s; with the gyro-noise input Wn_rate the full-order optimum puts much more low-frequency gain on the angle error than the two first-order blocks can"
  - statement: "output disturbances are better rejected than input ones for every attitude controller (|S_do| / |S_di| at 1 rad/s)"
    quantity: sdo_to_sdi
    frequency_rad_s: 1.0
    design: simulation/attitude
    controllers: [pd, reduced, full]
    at_most: 1.0
    paper_value: "S_do below S_di"
    note: "the ratio is the INDI law's own rejection of a disturbance it measures (the same for every controller: S_do = S_di x (1 - H A))"
  - statement: "the attitude bandwidth of T (omega_BT, where |T| falls below -3 dB), for comparison with the 9 rad/s of S"
    quantity: bandwidth_T_rad_s
    design: simulation/attitude
    controllers: [pd, reduced, full]
    at_least: 7
    at_most: 11
    paper_value: "omega_T ~ 9 rad/s"
    note: "Fig. 6 plots S, KS, S_di and S_do, not T: the 9 rad/s is read off S, i.e. omega_B (row above); T of the same loops crosses -3 dB near 20 rad/s, so this row is not the paper's quantity and is shown so that the two are not confused"
  - statement: "the attitude rise time is about 0.2 s (0-100 %: from the step to the first crossing of the new reference)"
    quantity: rise_time_0_100_s
    scenario: attitude-step
    controllers: [pd, reduced, full]
    at_least: 0.15
    at_most: 0.25
    paper_value: "about 0.2 s"
    note: "neither definition gives 0.2 s for all three: 10-90 % gives 0.09-0.12 s (row above), 0-100 % 0.24-0.63 s (pd creeps to the reference). 0.2 s is the 10-90 % rise of a first-order T of 11 rad/s (2.2 / omega), the paper's '9 rad/s' read as a T bandwidth; ours has omega_BT = 18-24 rad/s"
  - statement: "the reduced-order attitude controller has a very small overshoot (Fig. 7a)"
    quantity: overshoot_percent
    scenario: attitude-step
    controller: reduced
    at_most: 5
    paper_value: "very small"
    tolerance: "'very small' read as at most 5 %"
  # ---- Fig. 9 / Sec. IV-B: the position loop ---------------------------------------------------------------
  - statement: "the position sensitivity S is below its template for the three controllers (Fig. 9)"
    quantity: goal_value
    goal: We_S
    design: simulation/position
    controllers: [pd, reduced, full]
    at_most: 1.0
    paper_value: "very similar, below the template"
    note: "pd 1.002 (Table II was tuned to it); reduced 1.031 (the minimax puts all four goals at 1.031: Table II is 3 % too tight for two first-order blocks); full 1.05 (the stacked problem, see README)"
  - statement: "the position control sensitivity KS is below its template in the entire frequency range (Fig. 9)"
    quantity: goal_value
    goal: KS
    design: simulation/position
    controllers: [pd, reduced, full]
    at_most: 1.0
    paper_value: "below the template"
    note: "reduced 1.031 (as above); full 1.23: the stacked full-order optimum, not the eq. (5) goals"
  - statement: "no steady-state error in position (|S| at 1e-3 rad/s)"
    quantity: sensitivity_gain
    channel: S
    frequency_rad_s: 1.0e-3
    design: simulation/position
    controllers: [pd, reduced, full]
    at_most: 0.01
    paper_value: "no steady-state error"
    tolerance: "-40 dB at 1e-3 rad/s"
  - statement: "the position bandwidth is the same for the three controllers (omega_B of S, ratio to PD)"
    quantity: bandwidth_ratio
    design: simulation/position
    controllers: [reduced, full]
    at_least: 0.8
    at_most: 1.25
    paper_value: "the same"
    tolerance: "within 25 %"
  - statement: "INDI improves robustness to output disturbances in the position loop too (|S_do| / |S_di| at 0.1 rad/s)"
    quantity: sdo_to_sdi
    frequency_rad_s: 0.1
    design: simulation/position
    controllers: [pd, reduced, full]
    at_most: 1.0
    paper_value: "S_do below S_di (Fig. 9)"
  - statement: "the reduced-order position controller has almost the same nominal rise time as PD (Fig. 10a, first waypoint step)"
    quantity: rise_time_ratio
    scenario: position-disturbance
    controller: reduced
    at_least: 0.8
    at_most: 1.25
    paper_value: "almost the same"
    tolerance: "within 25 %"
  - statement: "the reduced-order position controller has almost the same nominal overshoot as PD (Fig. 10a, percentage points)"
    quantity: overshoot_percent
    scenario: position-disturbance
    controller: reduced
    compare: difference
    at_least: -5
    at_most: 5
    paper_value: "almost the same"
    tolerance: "within 5 percentage points"
  - statement: "the commanded pitch is only slightly larger with H-infinity than with PD (Fig. 10b, ratio of the peaks)"
    quantity: max_pitch_cmd_rad
    scenario: position-disturbance
    controller: reduced
    compare: ratio
    at_least: 1.0
    at_most: 1.3
    paper_value: "only slightly larger"
    tolerance: "'slightly' read as at most 30 % larger"
    note: "about 0.59 rad (reduced) against 0.46 rad (pd) on the 1.5 N step, close to the 30 % read as 'slightly' (33 % with f_Bf from the accelerometer)"
  - statement: "(not in the paper) the full-order position controller designed around the PD attitude loop has the order of its P(s)"
    quantity: controller_order
    design: simulation/position-pd-inner
    controller: full
    equals: 11
    paper_value: "-"
    by_construction: true
    note: "the PD-inside variant: G(s) of order 9, P(s) 10, plus the KS-corner state of the full-order design"
  # ---- Sec. V-A: identification -----------------------------------------------------------------------------
  - statement: "the identified actuator time constant is 1/25.65 s (our identification flight of a vehicle with those motors)"
    quantity: identified_tau_m_s
    at_least: 0.0351
    at_most: 0.0429
    paper_value: "1/25.65 s = 0.0390 s"
    tolerance: "10 %"
    note: "a reproduced procedure: the simulated vehicle's motors are given tau_m = 1/25.65 s, and this checks that the identification of eqs. (22)-(24) recovers it from an onboard-style log; the paper's value comes from a real drone"
  - statement: "the fit between measured and simulated angular accelerations is 37.5 % (ours: the worst of p_dot, q_dot, r_dot of our fit on our log)"
    quantity: identification_fit_percent
    at_least: 37.5
    paper_value: "37.5 %"
    note: "our log is a simulated flight (no vibration, no unmodelled aerodynamics), so a fit well above the paper's is expected; the row checks that the procedure reaches at least the paper's quality"
  # ---- Sec. V-B: wind hover, Fig. 12 -------------------------------------------------------------------------
  - statement: "the gust deviation is about 1 m with PD and 0.3 m with H-infinity (Fig. 12, ratio of the peaks during the gust)"
    quantity: window_peak
    signal: deviation
    window_s: [75.0, 85.0]
    scenario: wind-hover
    controller: reduced
    compare: ratio
    at_most: 0.37
    paper_value: "1 m -> 0.3 m (ratio 0.3)"
    tolerance: "each deviation read off Fig. 12 to +/- 0.05 m: 0.35 / 0.95 = 0.37"
    note: "ours: about 0.17 m (pd) and 0.11 m (reduced) in a 9 m/s 1 - cos gust of 2 s over a uniform field; the paper's 1 m / 0.3 m come from a real jet, 6 times our deviations, with turbulence"
  - statement: "the INDI/PD controller shows a 0.15 m deviation on the y axis in front of the wind generator (Fig. 12b)"
    quantity: window_peak
    signal: y
    window_s: [5.0, 85.0]
    scenario: wind-hover
    controller: pd
    at_least: 0.1
    paper_value: "0.15 m"
    tolerance: "read off Fig. 12 to +/- 0.05 m"
    note: "the paper attributes it to turbulence of the indoor wind generator; the simulated wind is a uniform field along x, which moves y only through the coupling of the axes"
  # ---- the abstract and the conclusion ------------------------------------------------------------------------
  - statement: "H-infinity improves the rejection of disturbances by more than 50 % for both the rotational and the translational dynamics (reduced order, physical torque and force)"
    quantity: improvement_percent
    scenarios: [attitude-disturbance, position-disturbance]
    controller: reduced
    at_least: 50
    paper_value: "more than 50 %"
    note: "torque 32 %, force 55 %: above 50 % for the force and for both disturbances at nu (58 %, 90 %); see the ablation tables"

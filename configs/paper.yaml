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
  simulation/position: {config: position.yaml, inner_loop: simulation/attitude}   # Table II, PD attitude loop inside
  experimental/attitude: {config: experimental/attitude.yaml}      # Table III, tau_m = 1/25.65 s
  experimental/position: {config: experimental/position.yaml, inner_loop: experimental/attitude}
identification:
  scenario: {config: scenarios/identification-flight.yaml, attitude: simulation/attitude}
scenarios:
  attitude-step: {config: scenarios/attitude-step.yaml, attitude: simulation/attitude}                       # Fig. 7a
  attitude-disturbance: {config: scenarios/attitude-disturbance.yaml, attitude: simulation/attitude}         # Fig. 7b
  attitude-input-disturbance: {config: scenarios/attitude-input-disturbance.yaml, attitude: simulation/attitude}
  position-disturbance:                                                                                      # Fig. 10
    {config: scenarios/position-disturbance.yaml, attitude: simulation/attitude, position: simulation/position}
  position-input-disturbance:
    {config: scenarios/position-input-disturbance.yaml, attitude: simulation/attitude, position: simulation/position}
  wind-hover:                                                                                                # Fig. 12
    {config: scenarios/wind-hover.yaml, attitude: experimental/attitude, position: experimental/position}
  wind-waypoints:                                                                                            # Fig. 13
    {config: scenarios/wind-waypoints.yaml, attitude: experimental/attitude, position: experimental/position}
sweeps:   # Monte-Carlo robustness (indihinf sweep): a tenth of configs/sweeps/attitude-robustness.yaml
  attitude-robustness:
    config: sweeps/attitude-robustness.yaml
    attitude: simulation/attitude
    # 0 failures in 1024 flights bound a rate by 3.6e-3 (95 %): the limit is set above it
    override: {samples: 1024, chunk_size: 256, check: {max_failure_rate: {reduced_robust: 0.01}}}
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
    note: "INDI measures a torque and rejects most of it by itself, so less is left to gain; linear loops predict 29 %"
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
    note: "INDI measures the force and rejects most of it itself; linear loops predict 34 %; forces 0.5-1.5 N, as the paper's 6 N cannot be held by a 0.38 kg Bebop at 0.78 rad"
  - statement: "the commanded pitch stays below 0.78 rad in the position flights"
    quantity: max_pitch_cmd_rad
    scenarios: [position-disturbance, position-input-disturbance, wind-hover, wind-waypoints]
    controllers: [pd, reduced, full]
    at_most: 0.78
    paper_value: "< 0.78 rad"
    required: true
  - statement: "the full-order attitude controller has order 4"
    quantity: controller_order
    design: simulation/attitude
    controller: full
    equals: 4
    paper_value: "4"
    required: true
  - statement: "the full-order position controller has order 12"
    quantity: controller_order
    design: simulation/position
    controller: full
    equals: 12
    paper_value: "12"
    note: "the paper closes its 2nd-order H-infinity attitude loop inside G(s) (order 11, P(s) 12); ours closes the PD loop as docs/conventions.md does (G(s) order 9, P(s) 10) and adds the KS-corner state of the full-order design (11); plant.inner_loop.controller: reduced gives the paper's G(s)"
  - statement: "the structured attitude controller has order 2"
    quantity: controller_order
    design: simulation/attitude
    controller: reduced
    equals: 2
    paper_value: "2"
    required: true
  - statement: "the structured position controller has order 2"
    quantity: controller_order
    design: simulation/position
    controller: reduced
    equals: 2
    paper_value: "2"
    required: true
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
    at_least: 30
    paper_value: "0.45 m -> 0.15 m (67 %)"
    required: true
    note: "the paper flies a real Bebop in front of a wind generator; ours is the simulator with uniform wind steps of the same speeds and a 1 - cos gust"
  - statement: "reduced-order H-infinity reduces the lateral deviation crossing the wind zone against PD (Fig. 13)"
    quantity: improvement_percent
    scenario: wind-waypoints
    controller: reduced
    at_least: 0
    paper_value: "smaller deviation (Fig. 13)"
    required: true
  - statement: "(not flown in the paper) the full-order position controller in the wind beats PD"
    quantity: improvement_percent
    scenarios: [wind-hover, wind-waypoints]
    controller: full
    at_least: 0
    paper_value: "-"
    note: "it overshoots each waypoint step by about 9 % and creeps back over about 10 s; the corners of the triangle are such steps"

# Fig. 10 with the steps added to the guidance virtual input nu_a, the disturbance the H-infinity design
# assumes (d_i of Fig. 8) and the guidance INDI cannot see.
format_version: 1
name: position-input-disturbance
description: x waypoints -2..2 m, steps on the guidance virtual input nu_a (m/s^2) while holding a waypoint
figure: "Fig. 10 (input-disturbance variant)"
vehicle: ../vehicles/bebop.yaml
synth:
  attitude: ../../results/attitude/synth.json
  position: ../../results/position/synth.json
controllers: [pd, full, reduced]
mode: position
duration_s: 48.0
seed: 0
reference:
  x_m: [[0.0, 0.0], [1.0, 2.0], [13.0, -2.0], [25.0, 2.0], [37.0, 0.0]]
disturbances:
  - {kind: position_input, start_s: 7.0, end_s: 10.0, value: [0.5, 0.0, 0.0]}
  - {kind: position_input, start_s: 19.0, end_s: 22.0, value: [-1.0, 0.0, 0.0]}
  - {kind: position_input, start_s: 31.0, end_s: 34.0, value: [1.5, 0.0, 0.0]}
  - {kind: position_input, start_s: 42.0, end_s: 45.0, value: [-2.0, 0.0, 0.0]}
metrics:
  axis: x
  settle_s: 2.5

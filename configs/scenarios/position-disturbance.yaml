# Fig. 10: x waypoints between -2 and 2 m with external force steps while hovering at a waypoint.
# The paper's 1.5 to 6 N cannot be held by a 0.381 kg Bebop below 45 deg of pitch: a steady force F needs a
# tilt of atan(F / (m g)) (58 deg for 6 N), and the commanded pitch overshoots that by ~60 % at the onset of
# a step. The steps here are 0.5 to 1.5 N (0.13 to 0.40 g), which keeps the command below 0.78 rad; see README.
format_version: 1
name: position-disturbance
description: x waypoints -2..2 m, force steps along x (world, N) while holding a waypoint
figure: "Fig. 10"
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
  - {kind: force, start_s: 7.0, end_s: 10.0, value: [0.5, 0.0, 0.0]}
  - {kind: force, start_s: 19.0, end_s: 22.0, value: [-1.0, 0.0, 0.0]}
  - {kind: force, start_s: 31.0, end_s: 34.0, value: [1.5, 0.0, 0.0]}
  - {kind: force, start_s: 42.0, end_s: 45.0, value: [-0.75, 0.0, 0.0]}
metrics:
  axis: x
  settle_s: 2.5

# Fig. 13 (Sec. V-C): a triangle of waypoints; the first leg crosses the jet of a wind generator (7.2 m/s
# along +x, 1.5 m wide, fading over 0.5 m at its edges), the return leg crosses it diagonally.
format_version: 1
name: wind-waypoints
description: triangle of waypoints (x north, y east) crossing a 7.2 m/s wind zone; cross-track deviation
figure: "Fig. 13"
vehicle: ../vehicles/bebop-experimental.yaml
synth:
  attitude: ../../results/experimental/attitude/synth.json
  position: ../../results/experimental/position/synth.json
# 'full' is the Riccati design of experimental/position.yaml with the velocity-noise input (README, Simulation)
controllers: [pd, full, reduced]
mode: position
duration_s: 56.0
seed: 0
reference:
  x_m: [[0.0, 0.0], [8.0, 0.0], [16.0, 3.0], [24.0, 0.0], [32.0, 0.0], [40.0, 3.0], [48.0, 0.0]]
  y_m: [[0.0, -2.0], [8.0, 2.0], [16.0, 0.0], [24.0, -2.0], [32.0, 2.0], [40.0, 0.0], [48.0, -2.0]]
wind:
  - velocity_m_s: [7.2, 0.0, 0.0]
    region: {x_m: [-1.0, 2.0], y_m: [-0.75, 0.75], edge_m: 0.5}
metrics:
  axis: cross_track
  windows: [[8.0, 56.0]]

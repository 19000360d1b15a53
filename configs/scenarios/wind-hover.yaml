# Fig. 12 (Sec. V-B): hovering in front of a wind generator, 3.6, 7.2 and 10.8 m/s along x for 20 s each,
# then a 9 m/s gust. The experimental set-up: Table III designs, motors of tau_m = 1/25.65 s.
format_version: 1
name: wind-hover
description: hover in front of a wind generator blowing along +x; wind steps every 20 s, then a gust
figure: "Fig. 12"
vehicle: ../vehicles/bebop-experimental.yaml
synth:
  attitude: ../../results/experimental/attitude/synth.json
  position: ../../results/experimental/position/synth.json
# 'full' is the Riccati design of experimental/position.yaml with the velocity-noise input (README, Simulation)
controllers: [pd, full, reduced]
mode: position
duration_s: 85.0
seed: 0
wind:
  - {start_s: 5.0, end_s: 25.0, velocity_m_s: [3.6, 0.0, 0.0]}
  - {start_s: 25.0, end_s: 45.0, velocity_m_s: [7.2, 0.0, 0.0]}
  - {start_s: 45.0, end_s: 65.0, velocity_m_s: [10.8, 0.0, 0.0]}
  - {start_s: 75.0, end_s: 77.0, velocity_m_s: [9.0, 0.0, 0.0], shape: gust}
metrics:
  axis: x
  settle_s: 5.0

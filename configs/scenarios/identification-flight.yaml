# An identification flight for `indihinf identify` (paper Sec. V-A): hover with staggered attitude and
# altitude steps so that every motor-command combination of eq. (22) is excited (roll, pitch, yaw and
# thrust), as a test flight before tuning would be. Fly it with --log to get the onboard-style log:
#   indihinf simulate configs/scenarios/identification-flight.yaml --out results/sim/identification-flight \
#       --log results/identification-flight.csv
format_version: 1
name: identification-flight
description: hover with staggered roll, pitch, yaw and altitude steps (excitation for eqs. 22-24)
figure: "Sec. V-A (identification flight)"
vehicle: ../vehicles/bebop.yaml
synth:
  attitude: ../../results/attitude/synth.json
controllers: [pd]
mode: attitude
duration_s: 60.0
seed: 0
yaw: pd
reference:               # steps of 0.15 rad (roll, pitch), 0.1 rad (yaw), 0.3 m (altitude), at unequal intervals
  roll_rad:  [[0.0, 0.0], [1.0, 0.15], [1.6, -0.15], [2.0, 0.0], [5.3, 0.15], [5.7, -0.15], [6.5, 0.0],
              [10.1, -0.15], [10.4, 0.15], [11.2, 0.0], [15.6, 0.15], [16.3, 0.0], [20.2, -0.15], [20.9, 0.15],
              [21.2, 0.0], [25.4, 0.15], [25.9, -0.15], [26.7, 0.0], [30.3, -0.15], [30.8, 0.0], [35.5, 0.15],
              [35.8, -0.15], [36.6, 0.0], [40.2, 0.15], [41.0, 0.0], [45.4, -0.15], [45.9, 0.15], [46.3, 0.0],
              [50.1, 0.15], [50.7, -0.15], [51.5, 0.0], [55.3, -0.15], [55.8, 0.0]]
  pitch_rad: [[0.0, 0.0], [2.4, -0.15], [3.0, 0.15], [3.4, 0.0], [7.1, 0.15], [7.8, 0.0], [12.2, -0.15],
              [12.5, 0.15], [13.3, 0.0], [17.4, 0.15], [17.9, -0.15], [18.7, 0.0], [22.3, -0.15], [22.8, 0.0],
              [27.5, 0.15], [28.1, -0.15], [28.5, 0.0], [32.2, 0.15], [33.0, 0.0], [37.4, -0.15], [37.7, 0.15],
              [38.5, 0.0], [42.3, 0.15], [42.8, -0.15], [43.6, 0.0], [47.5, -0.15], [48.0, 0.0],
              [52.2, 0.15], [52.9, -0.15], [53.3, 0.0], [57.1, 0.15], [57.6, 0.0]]
  yaw_rad:   [[0.0, 0.0], [3.8, 0.1], [8.6, -0.1], [13.9, 0.1], [19.1, 0.0], [23.7, 0.1], [29.2, -0.1],
              [33.9, 0.0], [38.9, 0.1], [44.1, -0.1], [48.8, 0.1], [54.2, 0.0]]
  z_m:       [[0.0, -1.0], [4.5, -1.3], [9.2, -0.8], [14.6, -1.0], [18.3, -1.3], [24.3, -0.8], [29.7, -1.2],
              [34.6, -0.9], [39.6, -1.3], [44.7, -1.0], [49.4, -0.7], [54.7, -1.0]]
metrics:
  axis: roll
  windows: [[1.0, 59.0]]

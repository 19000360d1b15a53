# Fig. 7b: hover with roll torque steps, a physical disturbance that INDI measures (through the gyro-derived
# angular acceleration) and rejects on its own; the linear controller only sees what is left.
format_version: 1
name: attitude-disturbance
description: hover with roll torque steps (body x, N m)
figure: "Fig. 7b"
vehicle: ../vehicles/bebop.yaml
synth:
  attitude: ../../results/attitude/synth.json
controllers: [pd, full, reduced]
mode: attitude
duration_s: 8.0
seed: 0
disturbances:
  - {kind: torque, start_s: 1.0, end_s: 3.0, value: [0.02, 0.0, 0.0]}    # 23 rad/s^2 on Ixx = 8.53e-4
  - {kind: torque, start_s: 4.0, end_s: 6.0, value: [-0.03, 0.0, 0.0]}
metrics:
  axis: roll

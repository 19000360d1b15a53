format_version: 1
name: attitude-input-disturbance
description: hover; steps added to the virtual input nu of the roll loop, the disturbance the H-infinity design assumes and INDI cannot see
figure: "Fig. 7b (input-disturbance variant)"
vehicle: ../vehicles/bebop.yaml
synth:
  attitude: ../../results/attitude/synth.json
controllers: [pd, full, reduced]
mode: attitude
duration_s: 8.0
seed: 0
disturbances:
  - {kind: attitude_input, start_s: 1.0, end_s: 3.0, value: [20.0, 0.0, 0.0]}   # rad/s^2 on nu_p
  - {kind: attitude_input, start_s: 4.0, end_s: 6.0, value: [-30.0, 0.0, 0.0]}
metrics:
  axis: roll

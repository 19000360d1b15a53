# Roll step of Fig. 7a: tracking is meant to be alike for all controllers (rise time about 0.2 s, Sec. IV-A4).
format_version: 1
name: attitude-step
description: hover, then a roll step of 0.2 rad and back; the altitude is held by the vertical PD
figure: "Fig. 7a"
vehicle: ../vehicles/bebop.yaml
synth:
  attitude: ../../results/attitude/synth.json
controllers: [pd, full, reduced]
mode: attitude
duration_s: 5.0
seed: 0
reference:
  roll_rad: [[0.0, 0.0], [1.0, 0.2], [3.0, 0.0]]
metrics:
  axis: roll
  windows: [[1.5, 3.0], [3.5, 5.0]]   # tracking error once the steps have risen (rise time ~0.1 s)

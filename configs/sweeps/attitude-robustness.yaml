# Monte-Carlo robustness of the attitude controllers: the input-disturbance flight of Fig. 7 on vehicles whose
# motors and effectiveness differ from what INDI and the designs believe.
#   indihinf sweep configs/sweeps/attitude-robustness.yaml --out results/sweeps/attitude-robustness [--check]
# The box is the one the robust designs are made for: effectiveness k = G12_true / G12_model in [0.7, 1.3]
# (both roll and pitch), the true motor time constant 1 to 2 times the modelled one (the paper's own
# identification found 1/25.65 s against the datasheet's 1/53.94 s, a factor 2.1), and a transport delay of
# the motor commands of 0 to 4 ms (two control periods; INDI assumes none).
# The controllers: pd, full and reduced of configs/attitude.yaml (a robust structured design joins them when
# configs/attitude.yaml has one).
format_version: 1
name: attitude-robustness
description: attitude-input-disturbance over k in [0.7, 1.3], tau_true/tau_model in [1, 2], delay 0-4 ms
scenario: ../scenarios/attitude-input-disturbance.yaml
synth:
  attitude: ../../results/attitude/synth.json
controllers: [pd, full, reduced]
samples: 10000
seed: 0
sampler: sobol
chunk_size: 500
uncertainty:
  effectiveness_scale:
    roll: [0.7, 1.3]
    pitch: [0.7, 1.3]
  tau_m_ratio: [1.0, 2.0]
  command_delay_s: [0.0, 0.004]
failure:
  max_tilt_rad: 0.78       # the paper's saturation (45 deg)
  max_saturated_s: 0.5
check:
  max_failure_rate: {full: 0.01}
  confidence: 0.95

# Monte-Carlo robustness of the attitude controllers: the input-disturbance flight of Fig. 7 on vehicles whose
# motors and effectiveness differ from what INDI and the designs believe.
#   indihinf sweep configs/sweeps/attitude-robustness.yaml --out results/sweeps/attitude-robustness [--check]
# The box is the one the robust designs are made for: effectiveness k = G12_true / G12_model in [0.7, 1.3]
# (both roll and pitch), the true motor time constant 1 to 2 times the modelled one (the paper's own
# identification found 1/25.65 s against the datasheet's 1/53.94 s, a factor 2.1), and a transport delay of
# the motor commands of 0 to 4 ms (two control periods; INDI assumes none).
# The controllers: pd, reduced and reduced_robust of configs/attitude.yaml (reduced_robust: the structure of
# reduced designed over this box's k and tau_m ratio, not over the delay). Measured (all 10,000 samples): pd
# fails 166, reduced 5857, reduced_robust 11 (saturated 0.5-0.9 s, all at the corner its design box leaves
# out: delay >= 3.5 ms with tau ratio >= 1.93).
format_version: 1
name: attitude-robustness
description: attitude-input-disturbance over k in [0.7, 1.3], tau_true/tau_model in [1, 2], delay 0-4 ms
scenario: ../scenarios/attitude-input-disturbance.yaml
synth:
  attitude: ../../results/attitude/synth.json
controllers: [pd, reduced, reduced_robust]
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
  # the target: reduced_robust never fails in this box (0 failures in 10,000 flights bound the rate by 3.7e-4 at
  # 95 %). Not met yet: 11 of 10,000 fail (upper bound 2.0e-3), at delays its design box does not include
  max_failure_rate: {reduced_robust: 0.001}
  confidence: 0.95

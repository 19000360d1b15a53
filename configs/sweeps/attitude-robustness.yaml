# Monte-Carlo robustness of the attitude controllers: the input-disturbance flight of Fig. 7 on vehicles whose
# motors and effectiveness differ from what INDI and the designs believe.
#   indihinf sweep configs/sweeps/attitude-robustness.yaml --out results/sweeps/attitude-robustness [--check]
# The box is the one the robust designs are made for: effectiveness k = G12_true / G12_model in [0.7, 1.3]
# (both roll and pitch), the true motor time constant 1 to 2 times the modelled one (the paper's own
# identification found 1/25.65 s against the datasheet's 1/53.94 s, a factor 2.1), and a transport delay of
# the motor commands of 0 to 4 ms (two control periods; INDI assumes none).
# The controllers: pd, reduced and reduced_robust of configs/attitude.yaml (reduced_robust: the structure of
# reduced designed over this same box, delay included). Measured (all 10,000 samples): pd fails 165, reduced
# 5857, reduced_robust 0 (peak deviation at most 0.061 rad; 11 failed, all saturated at delays >= 3.5 ms, while
# its design box left the delay out).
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
  # the target: reduced_robust never fails in this box. 0 failures in 10,000 flights bound the rate by 3.7e-4 at
  # 95 % (one failure would give 5.6e-4): the limit asks for none
  max_failure_rate: {reduced_robust: 0.0004}
  confidence: 0.95

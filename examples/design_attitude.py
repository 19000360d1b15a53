"""Design the attitude controllers of Table I and check them yourself.

    python examples/design_attitude.py

Builds the INDI attitude loop of configs/attitude.yaml, designs every controller of the config (PD,
full-order LMI, the structured ones), then recomputes the stacked gamma of each from its closed loop with the
library's independent H-infinity norm: the number the design reports is the number you get.
"""

from pathlib import Path

import indihinf as ih
from indihinf.lti.norms import closed_loop

ROOT = Path(__file__).resolve().parents[1]
config = ih.load_design_config(ROOT / "configs/attitude.yaml")
model = ih.build_loop_model(config)
print(f"design plant G(s) of order {model.design_plant_order}, generalized plant of order {model.design.nx}")

result = ih.synthesize(config, ROOT / "configs/attitude.yaml")
for name, designed in result.controllers.items():
    K = designed.continuous
    cl = closed_loop(*model.design.matrices(), K.A, K.B, K.C, K.D)
    gamma = ih.hinf_norm(cl.A, cl.B, cl.C, cl.D).value
    reported = designed.analysis.gamma_stacked
    assert abs(gamma - reported) <= 1e-6 * reported, (name, gamma, reported)
    margin = designed.analysis.margins.disk_margin
    print(f"{name:10s} order {K.order}  stacked gamma {gamma:9.4f}  disk margin {margin:.3f}")

"""Fly a scenario of the paper on the nonlinear 6-DoF simulator (INDI at 500 Hz).

    python examples/fly_scenario.py

Designs the attitude controllers, writes their synth.json to a scratch folder, then flies the input-disturbance
scenario (Fig. 7) with each of them, shortened to 7 s, and prints the peak roll of each controller.
"""

import tempfile
from pathlib import Path

import indihinf as ih
from indihinf.config import load_scenario_config
from indihinf.synth.output import write_synth_outputs

ROOT = Path(__file__).resolve().parents[1]
with tempfile.TemporaryDirectory() as tmp:
    design = ih.synthesize(ih.load_design_config(ROOT / "configs/attitude.yaml"), ROOT / "configs/attitude.yaml")
    write_synth_outputs(design, Path(tmp) / "attitude")
    path = ROOT / "configs/scenarios/attitude-input-disturbance.yaml"
    scenario = load_scenario_config(path, {"duration_s": 7.0, "synth": {"attitude": str(Path(tmp) / "attitude" /
                                                                                       "synth.json")}})
    result = ih.simulate(scenario, path)
    for name, flight in result.flights.items():
        print(f"{name:10s} peak roll {flight.metrics['peak_deviation']:.4f} rad")

"""Identify G12 and tau_m from a flight log (Sec. V-A of the paper).

    python examples/identify_log.py

Makes a 20 s log of a hovering quadrotor with known effectiveness and motor time constant (random steps on
every motor), writes it as the CSV an autopilot would log, reads it back and identifies it: the estimates and
their 95 % intervals should hold the truth.
"""

import tempfile
from pathlib import Path

import indihinf as ih
from indihinf.identify.synthetic import generate

truth = generate(duration_s=20.0, seed=1)
with tempfile.TemporaryDirectory() as tmp:
    truth.write_csv(Path(tmp) / "flight.csv")
    log = ih.read_log(Path(tmp) / "flight.csv")
    found = ih.identify_flight(log, ih.load_identify_config(None))
print(f"tau_m: identified {found.fit.tau_m_s * 1000:.2f} ms, truth {truth.tau_m_s * 1000:.2f} ms")
assert abs(found.fit.tau_m_s - truth.tau_m_s) < 0.05 * truth.tau_m_s

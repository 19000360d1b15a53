"""Static output feedback on a benchmark plant (COMPleib AC4), as hinfstruct would do it.

    python examples/design_plant_file.py

A generalized plant file holds A, B1, B2, C1, C2, D11, D12, D21 (and D22) with the convention u = K y. The
structured synthesis tunes a static gain K by nonsmooth optimization from several starts; the full-order
synthesis (LMIs) gives the lower bound no static gain can beat.
"""

from pathlib import Path

import indihinf as ih
from indihinf.lti.plant import load_plant_file

ROOT = Path(__file__).resolve().parents[1]
plant = load_plant_file(ROOT / "tests/data/compleib/AC4.npz")
print(f"AC4: {plant.nx} states, {plant.nw} disturbances, {plant.nu} inputs, {plant.nz} errors, {plant.ny} outputs")

static = ih.synthesize_plant(plant, "AC4", order=0, starts=4, seed=0).controllers["K"]
full = ih.synthesize_plant(plant, "AC4", order="full").controllers["K"]
print(f"static output feedback: gamma {static.analysis.gamma_stacked:.4f}, K = {static.continuous.D.round(4).tolist()}")
print(f"full order ({full.continuous.order} states): gamma {full.analysis.gamma_stacked:.4f}")
assert full.analysis.gamma_stacked <= static.analysis.gamma_stacked * (1 + 1e-3)

"""Disk and classical margins at the plant input and, loop at a time, at each plant output.

Every margin comes from ``indihinf.lti.margins.loop_margins`` (the routine whose plant-input value ``synth.json``
reports, through ``indihinf.lti.analysis.input_margins``); this module only breaks the loop at another point.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import control as ct
import numpy as np

from indihinf.lti import blocks
from indihinf.lti.analysis import input_margins
from indihinf.lti.controller import Controller
from indihinf.lti.loops import LoopModel
from indihinf.lti.margins import Margins, loop_margins


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one controller: ``input`` (loop broken at nu) and ``outputs`` (one measurement broken, the other
    closed), keyed by the measured signal."""

    input: Margins
    outputs: dict[str, Margins]

    def to_dict(self) -> dict:
        return {"input": asdict(self.input), "outputs": {k: asdict(v) for k, v in self.outputs.items()}}


def output_margins(model: LoopModel, K: Controller, measurement: str) -> Margins:
    """Margins of the loop broken at the controller input ``measurement`` (``e`` or ``rate``), the other
    measurements closed: L = -(signal returned to the break) / (signal injected there)."""
    G = model.analysis
    inputs, outputs = list(G.input_labels), list(G.output_labels)
    j = inputs.index("nu")
    rows = [outputs.index(s) for s in K.inputs]
    plant = ct.ss(G.A, G.B[:, [j]], G.C[rows, :], G.D[rows][:, [j]], inputs=["nu"],
                  outputs=[f"m_{s}" for s in K.inputs], name="G")
    fed = [f"k_{s}" for s in K.inputs]
    Kss = ct.ss(K.A, K.B, K.C, K.D, inputs=fed, outputs=list(K.outputs), name="K")
    closed = [ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], inputs=[f"m_{s}"],
                    outputs=[f"k_{s}"], name=f"close_{s}") for s in K.inputs if s != measurement]
    L = blocks.connect_exact([plant, Kss, *closed], inputs=[f"k_{measurement}"], outputs=[f"m_{measurement}"],
                             name="L_out")
    return loop_margins(L.A, L.B, -L.C, -L.D)


def margins(model: LoopModel, K: Controller) -> LoopMargins:
    """Input margins (the synth.json numbers) and output margins at each measurement of ``K``."""
    return LoopMargins(input=input_margins(model, K), outputs={s: output_margins(model, K, s) for s in K.inputs})

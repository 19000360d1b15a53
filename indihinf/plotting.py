"""What every figure of the toolchain shares: a non-interactive backend and one colour and label per controller,
so that a controller looks the same in the design figures, the flights and the report."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only: a design on a server or in CI has no display

COLORS = {"pd": "tab:blue", "full": "tab:red", "reduced": "tab:green", "pd_tuned": "tab:purple",
          "reduced_robust": "tab:orange"}
LABELS = {"pd": "INDI/PD", "full": "full-order INDI/H$\\infty$", "reduced": "reduced-order INDI/H$\\infty$",
          "pd_tuned": "INDI/PD tuned (H$\\infty$ goals)", "reduced_robust": "robust reduced-order INDI/H$\\infty$"}

"""``numerics.accuracy``: the grid and tolerances that deliver a requested relative error in V.

Light (numpy only): the config layer resolves the accuracy into ``numerics.cells``/``rtol``/``atol`` when a
config is loaded, so a resolved config (an archive's, a sweep case's) says the numerics it actually ran with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AccuracySettings:
    cells: int
    rtol: float
    atol: float


#: Measured error model of the graded grid (``dedae bench``): the largest relative error of V(t) is
#: C_SPACE / N^2 from the space discretisation (second order, docs/numerics.md; err_V N^2 = 3.00 on S2, the ramp to
#: its critical voltage, and below that on S1) plus a time error of about rtol (atol = 1e-2 rtol; measured
#: 0.3-1 rtol on S1 and S2). The space part gets SPACE_SHARE of the budget, the time part RTOL_SHARE.
C_SPACE = 3.0
#: Measured error model of the curves' grid (graded, g = 3; docs/numerics.md, Grid): the largest relative error
#: of fig. 5's seven volumes (phi = 0.17, p = 1.47, the most localised states of the hyperelastic curves) is
#: C_CURVE / N^2, err N^2 = 11.8 at N = 60-120, 11.5 at 200, 11.4 at 400 and 800 (``dedae bench``, fig. 5's
#: volumes). A curve has no time error: the space part gets the whole budget.
C_CURVE = 12.0
SPACE_SHARE = 0.8
RTOL_SHARE = 0.1
MIN_CELLS, MAX_CELLS = 20, 4000


def accuracy_settings(accuracy: float, analysis: str = "transient") -> AccuracySettings:
    """N, rtol and atol for a requested relative error ``accuracy`` in V (numerics.accuracy).

    Runs in time: N = ceil(sqrt(C_SPACE / (SPACE_SHARE accuracy))) cells and rtol = RTOL_SHARE accuracy,
    atol = 1e-2 rtol (the states are O(1)). p-V curves (``analysis`` curve): N = ceil(sqrt(C_CURVE / accuracy))
    on their g = 3 grid, the same rtol and atol (unused there). Monotone: a smaller accuracy never gives fewer
    cells or a looser tolerance. The pole stretch converges with a larger constant (about 1.3 times V's error
    on S1 and S2)."""
    model = C_CURVE if analysis == "curve" else C_SPACE / SPACE_SHARE
    n = int(np.clip(np.ceil(np.sqrt(model / accuracy)), MIN_CELLS, MAX_CELLS))
    rtol = min(1e-3, float(f"{RTOL_SHARE * accuracy:.12g}"))  # 1e-06, not 1.0000000000000002e-06
    return AccuracySettings(n, rtol, float(f"{rtol / 100.0:.12g}"))



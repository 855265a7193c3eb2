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
    extrapolation: str = "none"  # richardson: runs on cells and 2 cells, extrapolated (fourth order)

    @property
    def cost(self) -> float:
        """The model's cost in cell-steps: (N + STEP_OVERHEAD_CELLS) per run, both runs for richardson."""
        runs = (self.cells, 2 * self.cells) if self.extrapolation == "richardson" else (self.cells,)
        return float(sum(n + STEP_OVERHEAD_CELLS for n in runs))


#: Measured error model of the graded grid (``dedae bench``): the largest relative error of V(t) is
#: C_SPACE / N^2 from the space discretisation (second order, docs/numerics.md; err_V N^2 = 8.3 at N = 40, 80
#: and 160 on S4, fig. 7b's relaxation to a snap-through; 3.0 on the ramp S2, 2.35 on S1) plus a time error of
#: at most C_TIME rtol (atol = 1e-2 rtol; measured 27-30 rtol on S4, where V after the snap inherits IDA's
#: global error in the snap time, and 0.3-1 rtol on S1 and S2). The space part gets SPACE_SHARE of the budget,
#: the time part the rest.
C_SPACE = 8.5
C_TIME = 30.0
#: Measured error model of the curves' grid (graded, g = 3; docs/numerics.md, Grid): the largest relative error
#: of fig. 5's seven volumes (phi = 0.17, p = 1.47, the most localised states of the hyperelastic curves) is
#: C_CURVE / N^2, err N^2 = 11.8 at N = 60-120, 11.5 at 200, 11.4 at 400 and 800 (``dedae bench``, fig. 5's
#: volumes). A curve has no time error: the space part gets the whole budget.
C_CURVE = 12.0
SPACE_SHARE = 0.7
RTOL_SHARE = (1.0 - SPACE_SHARE) / C_TIME  # rtol = accuracy / 100
MIN_CELLS, MAX_CELLS = 20, 4000
#: Measured error model of Richardson's extrapolation from N and 2N cells (analyses/extrapolation.py): the
#: largest relative error of the extrapolated V(t) is C_RICHARDSON / N^4 (fourth order; err N^4 = 7.6 at
#: N = 40 and 7.5 at N = 80 on S1, 9.8 and 10.4 on S2, 10.1 and 8.8 on S4, rtol 1e-8 and 1e-9,
#: docs/numerics.md, Richardson).
C_RICHARDSON = 10.5
#: Richardson's coarse grid has at least this many cells: below it the two grids may disagree on a fold
RICHARDSON_MIN_CELLS = 40
#: A step costs about (N + STEP_OVERHEAD_CELLS) cell-terms: 0.9 ms at N = 40, 1.3 ms at N = 100 on S1, the
#: part outside the kernels worth about 100 cells (docs/numerics.md, step cost); the step counts of the two
#: grids are alike (620-750 on S1 at rtol 1e-8 from 20 to 160 cells)
STEP_OVERHEAD_CELLS = 100


def accuracy_settings(accuracy: float, analysis: str = "transient", dashpots: bool = True) -> AccuracySettings:
    """N, rtol, atol and the extrapolation for a requested relative error ``accuracy`` in V (numerics.accuracy).

    Runs in time: N = ceil(sqrt(C_SPACE / (SPACE_SHARE accuracy))) cells and rtol = RTOL_SHARE accuracy
    (accuracy / 100), atol = 1e-2 rtol (the states are O(1)). p-V curves (``analysis`` curve): N = ceil(sqrt(C_CURVE / accuracy))
    on their g = 3 grid, the same rtol and atol (unused there). Runs in time of a membrane with ``dashpots`` take
    Richardson's extrapolation from N_c and 2 N_c cells, N_c = ceil((C_RICHARDSON / (SPACE_SHARE accuracy))^(1/4))
    (at least RICHARDSON_MIN_CELLS), where its modelled cost is lower (a hyperelastic membrane follows a
    quasi-static path, which is not extrapolated). Monotone: a smaller accuracy never gives a looser tolerance or
    a lower modelled cost, nor fewer cells with the same extrapolation. The pole stretch converges with a larger constant (about 1.3 times V's error
    on S1 and S2)."""
    model = C_CURVE if analysis == "curve" else C_SPACE / SPACE_SHARE
    n = int(np.clip(np.ceil(np.sqrt(model / accuracy)), MIN_CELLS, MAX_CELLS))
    rtol = min(1e-3, float(f"{RTOL_SHARE * accuracy:.12g}"))  # 1e-06, not 1.0000000000000002e-06
    atol = float(f"{rtol / 100.0:.12g}")
    plain = AccuracySettings(n, rtol, atol)
    if analysis != "transient" or not dashpots:
        return plain
    n_coarse = int(np.clip(np.ceil((C_RICHARDSON / (SPACE_SHARE * accuracy)) ** 0.25), RICHARDSON_MIN_CELLS,
                           MAX_CELLS // 2))
    extrapolated = AccuracySettings(n_coarse, rtol, atol, "richardson")
    return extrapolated if extrapolated.cost < plain.cost else plain



"""Results of a run: time series, equilibrium curves, events and solver statistics.

Plain frozen dataclasses of numpy arrays, produced by the solvers and consumed by the archive and the plots.
Nothing here knows how a result was computed or where it is stored.
"""

from __future__ import annotations

from dataclasses import dataclass, field, asdict
from typing import Any

import numpy as np

#: Scalars stored per output time, with their meaning (all dimensionless, docs/model.md).
SCALAR_META = {
    "V": "balloon volume V/R^3 above the clamp plane",
    "p": "gauge pressure pR/(mu H) under the membrane",
    "phi": "voltage Phi/(H sqrt(mu/eps))",
    "pole_stretch": "stretch at the pole (first cell, l1 = l2 there)",
    "potential": "total potential G: membrane + battery + gas",
    "stability": "smallest eigenvalue of the Hessian of G in the shape unknowns (snap-through indicator)",
}

#: Per-node and per-cell fields stored per output time.
NODE_FIELDS = {"x": "radial position x/R of node", "z": "height z/R of node"}
CELL_FIELDS = {
    "l1": "meridional stretch",
    "l2": "hoop stretch",
    "sigma1": "meridional true stress / mu",
    "sigma2": "hoop true stress / mu",
    "field": "true electric field E/sqrt(mu/eps)",
}
#: Dashpot stretches, shape (n_out, n_branches, n_cells); absent for a hyperelastic membrane.
BRANCH_FIELDS = {"xi1": "meridional dashpot stretch", "xi2": "hoop dashpot stretch"}


@dataclass(frozen=True)
class Event:
    """One event of a run. ``kind`` is one of snap_through, hoop_compression, breakdown, gent_lock,
    slack, runaway, fold (curves). ``data`` holds the kind-specific numbers (docs/archive.md), e.g.
    V_before, V_after, p_before, p_after, pole_stretch_before/after, G_before/after for a snap-through,
    X for hoop compression, breakdown and gent_lock."""

    kind: str
    t: float
    phi: float
    data: dict = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = {"kind": self.kind, "t": float(self.t), "phi": float(self.phi)}
        out.update({k: (float(v) if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) else v)
                    for k, v in self.data.items()})
        return out


@dataclass(frozen=True)
class Curve:
    """An equilibrium curve: p-V at fixed phi, or a quasi-static path in phi. One entry per point."""

    V: np.ndarray
    p: np.ndarray
    phi: np.ndarray
    pole_stretch: np.ndarray
    morse_index: np.ndarray  # negative eigenvalues of the pressure-controlled Hessian K
    convex: np.ndarray  # bool: meridian profile z(x) concave-down everywhere (no bulge)
    stable: np.ndarray  # bool: Hessian of G (with the gas term under fixed air) positive definite
    slack: np.ndarray  # bool: some sigma1 <= 0 (mesh dependent without a tension-field model)


@dataclass(frozen=True)
class SolverStats:
    steps: int = 0
    residual_evals: int = 0
    jacobian_evals: int = 0
    wall_s: float = 0.0
    linear_solver: str = ""
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Result:
    """What a run produced.

    ``t`` has one entry per stored output (output times plus event instants, sorted).
    ``scalars[name]`` has shape (n_out,); ``nodes[name]`` (n_out, n_nodes); ``cells[name]`` (n_out, n_cells);
    ``branches[name]`` (n_out, n_branches, n_cells).  ``status`` is "complete", "stopped: <why>",
    "failed: <why>" or "interrupted".
    """

    name: str
    analysis: str
    status: str
    X: np.ndarray  # node coordinates, shape (n_nodes,)
    t: np.ndarray
    scalars: dict
    nodes: dict
    cells: dict
    branches: dict
    events: tuple = ()
    curve: Curve | None = None
    critical: dict | None = None
    solver: SolverStats = SolverStats()
    info: dict = field(default_factory=dict)

    @property
    def X_mid(self) -> np.ndarray:
        return 0.5 * (self.X[1:] + self.X[:-1])

    def final(self) -> dict[str, float]:
        if len(self.t) == 0:
            return {k: float("nan") for k in ("t", "V", "p", "phi", "pole_stretch")}
        out = {"t": float(self.t[-1])}
        for k in ("V", "p", "phi", "pole_stretch"):
            out[k] = float(self.scalars[k][-1])
        return out

    def curve_dict(self) -> dict | None:
        if self.curve is None:
            return None
        return {k: np.asarray(v).tolist() for k, v in asdict(self.curve).items()}

"""Results of a run: time series, equilibrium curves, events and solver statistics.

Plain frozen dataclasses of numpy arrays, produced by the solvers and consumed by the archive and the plots.
Nothing here knows how a result was computed or where it is stored.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field, asdict
from typing import Any, Callable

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

    @property
    def after_start(self) -> bool:
        """The event happened on the run's path, not in the inflation at its start: t > 0, or on a quasi-static
        path (no time, ``t`` NaN) phi > 0."""
        if math.isfinite(self.t):
            return self.t > 0
        return self.data.get("stage") != "inflation" and self.phi > 0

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


#: The independent variables a Result can be stored over (``Result.axis``), with their meaning.
AXES = {
    "t": "output time t/t_v (output times and event instants, sorted; a jump's two states share its instant)",
    "phi": "voltage phi along the quasi-static path, its independent variable (no time exists; points in path "
           "order, a jump's two states share its phi)",
}

#: Set by :mod:`dedae.io.archive` when it is imported: ``writer(result, path) -> path`` (this stage cannot
#: import the archive; see :meth:`Result.save`).
_ARCHIVE_WRITER: list[Callable] = []


def register_archive_writer(writer: Callable) -> None:
    """Make ``writer(result, path)`` the one :meth:`Result.save` calls (the archive stage registers itself)."""
    _ARCHIVE_WRITER[:] = [writer]


@dataclass(frozen=True)
class Result:
    """What a run produced.

    ``t`` has one entry per stored output: the independent variable named by ``axis``, time t/t_v for runs in
    time (output times plus event instants, sorted), or phi for the quasi-static path (``axis == "phi"``:
    that analysis has no time; its events' ``t`` are NaN). ``scalars[name]`` has shape (n_out,);
    ``nodes[name]`` (n_out, n_nodes); ``cells[name]`` (n_out, n_cells); ``branches[name]``
    (n_out, n_branches, n_cells).  ``status`` is "complete", "stopped: <why>", "failed: <why>" or
    "interrupted". ``config`` is the validated :class:`dedae.io.config.Config` that produced the run (set by
    :func:`dedae.run` and :func:`dedae.load`; None for a Result built by hand).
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
    axis: str = "t"
    config: Any = None

    def __repr__(self) -> str:
        n_ev = len(self.events)
        span = ""
        if len(self.t):
            span = f", {self.axis} {float(self.t[0]):.4g} .. {float(self.t[-1]):.4g}"
        return (f"Result({self.name!r}, {self.analysis}, {self.status!r}, {len(self.t)} outputs{span}, "
                f"{max(len(self.X) - 1, 0)} cells, {n_ev} event{'s' if n_ev != 1 else ''})")

    def save(self, path) -> str:
        """Write this result to the HDF5 archive ``path`` (atomically; docs/archive.md) with its config, so
        that :func:`dedae.load` gives it back and the archive can be rerun. Returns the path written."""
        if not _ARCHIVE_WRITER:  # dedae.run and dedae.load import the archive stage, which registers itself
            raise RuntimeError("Result.save needs the archive stage: import dedae.io.archive first")
        return _ARCHIVE_WRITER[0](self, os.fspath(path))

    def to_xarray(self):
        """The run as an :class:`xarray.Dataset` (needs the optional ``xarray`` extra).

        Its dimension is the independent variable (``t``, or ``phi`` for a quasi-static path), strictly
        increasing, so ``ds["V"].interp(t=0.5)`` and ``ds.sel(t=..., method="nearest")`` work. Where the run
        stores two states at one instant (the two sides of a snap-through jump, the voltage switched on at
        t = 0), the later state sits one floating-point step later (``numpy.nextafter``) and the coordinate
        ``jump`` tells them apart ("before", "after", "" elsewhere); ``sample`` is each state's index in the
        archive. Fields are over ``X`` (nodes) or ``X_mid`` (cells), dashpot stretches also over ``branch``.
        Events, critical voltage, config and solver statistics are in ``attrs``."""
        from dedae.analyses.xarray_view import result_dataset

        return result_dataset(self)

    def on_phi_axis(self) -> "Result":
        """This quasi-static result over its independent variable phi: ``t`` becomes the stored phi, the events'
        and the critical voltage's times become NaN / None (the path has no time)."""
        phi = np.asarray(self.scalars.get("phi", np.zeros(len(self.t))), dtype=float)
        events = tuple(dataclasses.replace(e, t=float("nan")) for e in self.events)
        critical = None
        if self.critical is not None:
            critical = {k: (None if (k == "t" or k.endswith("_t")) else v) for k, v in self.critical.items()}
        return dataclasses.replace(self, t=phi.copy(), events=events, critical=critical, axis="phi")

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

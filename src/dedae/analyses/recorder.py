"""The recorder of a run: stored states (outputs and event instants), the step history, events, statistics.

It evaluates what an archive keeps of a state (scalars, node and cell fields, dashpot stretches) and builds the
:class:`~dedae.analyses.result.Result`, partial (a checkpoint) or final.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from dedae.analyses.result import Event, Result, SolverStats
from dedae.discrete.membrane import Membrane
from dedae.model.loading import FixedAir
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import IndicatorWarmStart, indicator


def zero_dashpots(mem: Membrane):
    """(zeta1, zeta2) of an undeformed dashpot field: xi = 1 in every branch and cell."""
    nb = mem.material.n_branches
    return np.zeros((nb, mem.grid.cells)), np.zeros((nb, mem.grid.cells))


def snap_event(t, phi, st_before: dict, st_after: dict, i_before: int, i_after: int) -> Event:
    """The ``snap_through`` event of a jump between two stored states (their indices in the recorder)."""
    return Event("snap_through", float(t), float(phi), {
        "V_before": st_before["V"], "V_after": st_after["V"], "p_before": st_before["p"], "p_after": st_after["p"],
        "pole_stretch_before": st_before["pole_stretch"], "pole_stretch_after": st_after["pole_stretch"],
        "G_before": st_before["potential"], "G_after": st_after["potential"],
        "index_before": int(i_before), "index_after": int(i_after)})


def gas_info(p0: float, V0: float, gas) -> dict:
    """What a run's info says about its air: the inflated state and the gas line(s) through it."""
    info = {"V0": float(V0), "p0": p0}
    if isinstance(gas, FixedAir):
        info["gas_lines"] = [{"Vc": gas.chamber_volume, "C": gas.content, "p_atm": gas.p_atm}]
    return info


class Recorder:
    """Accumulates stored states and builds (partial) Results.

    ``gas_of(p)`` gives the gas of a stored state with pressure p (the run's fixed air, or the pressure control
    of a curve). The step history (t, V, pole stretch, phi of every solver step or continuation point) is what
    the critical voltage is read from (:mod:`dedae.analyses.critical`)."""

    def __init__(self, scene, membrane: Membrane, gas_of: Callable):
        self.scene = scene
        self.mem = membrane
        self.gas_of = gas_of
        self.t, self.rows, self.nodes, self.cells, self.br = [], [], [], [], []
        self.events: list[Event] = []
        self.steps = 0
        self.nfev = 0
        self.njev = 0
        self.seg_nfev = 0
        self.seg_njev = 0
        self.t0 = time.perf_counter()
        self.step_t: list[float] = []
        self.step_V: list[float] = []
        self.step_pole: list[float] = []
        self.step_phi: list[float] = []
        self.info: dict = {}
        self.warm = IndicatorWarmStart()  # stored states follow the trajectory: warm-start their indicator
        self.event_warm: IndicatorWarmStart | None = None  # the event function's, for the statistics
        self.linear_solver = scene.linear_solver  # the one IDA used (numerics.linear_solver auto resolves per size)

    def store(self, t, q, z1, z2, p, phi) -> int:
        """Store the state (q, dashpots, p) at t and voltage phi; returns its index."""
        mem = self.mem
        prob = EquilibriumProblem(mem, self.gas_of(p), phi, z1, z2)
        T = prob.terms(q)
        f = mem.fields_of(T.cells.kin, T.cells.resp, phi)
        self.t.append(float(t))
        self.rows.append({"V": T.volume, "p": float(p), "phi": float(phi), "pole_stretch": mem.pole_stretch(q),
                          "potential": prob.potential_of(T.cells), "stability": indicator(mem, T, self.warm)})
        self.nodes.append((f["x"], f["z"]))
        self.cells.append((f["l1"], f["l2"], f["sigma1"], f["sigma2"], f["field"]))
        if z1 is not None and len(z1):
            self.br.append((np.exp(z1), np.exp(z2)))
        return len(self.t) - 1

    def record_step(self, t: float, V: float, pole_stretch: float, phi: float) -> None:
        """One point of the step history."""
        self.step_t.append(t)
        self.step_V.append(V)
        self.step_pole.append(pole_stretch)
        self.step_phi.append(phi)

    def record_state_event(self, spec, crossing: float, t: float, phi: float, cells, **data) -> None:
        """Record the crossing of a state event (``spec``: a :class:`dedae.transient.events.EventSpec`) at (t, phi),
        located at the cell its spec names in ``cells`` (the cell terms there)."""
        X = spec.locate(cells.kin, cells.resp, self.scene.grid.X_mid)
        self.events.append(Event(spec.kind(crossing), float(t), float(phi), {"X": X, **data}))

    def record_snap(self, t, phi, before, after, z1, z2, st_before: dict, st_after: dict, check=None) -> None:
        """Store the states before and after a jump at (t, phi) and record its ``snap_through`` event, with the
        verdict of ``check`` (a :class:`dedae.static.snapcheck.SnapCheck`, events.verify_snaps) in its data."""
        ib = self.store(t, before, z1, z2, st_before["p"], phi)
        ia = self.store(t, after, z1, z2, st_after["p"], phi)
        event = snap_event(t, phi, st_before, st_after, ib, ia)
        if check is not None:
            event.data.update(check.as_row())
        self.events.append(event)

    def close_segment(self) -> None:
        """Fold one solver segment's evaluation counts into the run's."""
        self.nfev += self.seg_nfev
        self.njev += self.seg_njev
        self.seg_nfev = self.seg_njev = 0

    def sort_by_time(self) -> None:
        """Order the stored states by time, stably (a quasi-static path appends its jump pairs after their
        segment); the events' state indices follow."""
        order = np.argsort(np.array(self.t), kind="stable")
        idx_map = {int(o): i for i, o in enumerate(order)}
        self.t = [self.t[i] for i in order]
        self.rows = [self.rows[i] for i in order]
        self.nodes = [self.nodes[i] for i in order]
        self.cells = [self.cells[i] for i in order]
        if self.br:
            self.br = [self.br[i] for i in order]
        new_events = []
        for e in self.events:
            d = dict(e.data)
            for key in ("index_before", "index_after"):
                if key in d:
                    d[key] = idx_map[int(d[key])]
            new_events.append(Event(e.kind, e.t, e.phi, d))
        self.events = new_events

    def result(self, status, curve=None, critical=None) -> Result:
        sc = self.scene
        n = len(self.t)
        keys = ("V", "p", "phi", "pole_stretch", "potential", "stability")
        scalars = {k: np.array([r[k] for r in self.rows], dtype=float) for k in keys}
        nn, ncell = sc.grid.cells + 1, sc.grid.cells
        nodes = {"x": np.array([a for a, _ in self.nodes]).reshape(n, nn),
                 "z": np.array([b for _, b in self.nodes]).reshape(n, nn)}
        names = ("l1", "l2", "sigma1", "sigma2", "field")
        cells = {k: np.array([c[i] for c in self.cells]).reshape(n, ncell) for i, k in enumerate(names)}
        branches = {}
        if self.br:
            nb = self.br[0][0].shape[0]
            branches = {"xi1": np.array([b[0] for b in self.br]).reshape(n, nb, ncell),
                        "xi2": np.array([b[1] for b in self.br]).reshape(n, nb, ncell)}
        extra = {}
        if self.event_warm is not None:  # event evaluations (each one indicator): warm-started and exact
            extra = {"event_evals": self.event_warm.fast + self.event_warm.exact,
                     "indicator_exact": self.event_warm.exact}
        stats = SolverStats(self.steps, self.nfev + self.seg_nfev, self.njev + self.seg_njev,
                            time.perf_counter() - self.t0, self.linear_solver, extra)
        return Result(sc.name, sc.analysis, status, sc.grid.nodes.copy(), np.array(self.t), scalars, nodes, cells,
                      branches, tuple(self.events), curve, critical, stats, dict(self.info))

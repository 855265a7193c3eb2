"""Small synthetic helpers for the I/O tests (config, archive, CLI): a Result with no physics, config keys."""

from __future__ import annotations

import numpy as np

from dedae.analyses.result import Curve, Event, Result, SolverStats


def make_result(name="synthetic", status="complete", analysis="transient", n_out=7, n_cells=6, n_branches=2,
                events=True, curve=True) -> Result:
    X = np.linspace(0.0, 1.0, n_cells + 1) ** 1.5
    t = np.linspace(0.0, 2.0, n_out)
    rng = np.random.default_rng(4)
    scalars = {k: rng.random(n_out) + i for i, k in
               enumerate(("V", "p", "phi", "pole_stretch", "potential", "stability"))}
    nodes = {k: rng.random((n_out, n_cells + 1)) for k in ("x", "z")}
    cells = {k: rng.random((n_out, n_cells)) for k in ("l1", "l2", "sigma1", "sigma2", "field")}
    branches = {k: 1 + rng.random((n_out, n_branches, n_cells)) for k in ("xi1", "xi2")} if n_branches else {}
    evs = ()
    if events:
        evs = (Event("snap_through", 0.5, 0.12, {"V_before": 10.0, "V_after": 60.0, "p_before": 1.8,
                                                  "p_after": 1.5, "G_before": -3.0, "G_after": -4.0}),
               Event("hoop_compression", 1.25, 0.12, {"X": 0.8}),
               Event("gent_lock", 1.9, 0.12, {"X": 0.1}))
    cv = None
    if curve:
        m = 9
        cv = Curve(V=np.linspace(0, 100, m), p=np.sin(np.linspace(0, 3, m)), phi=np.full(m, 0.12),
                   pole_stretch=np.linspace(1, 3, m), morse_index=np.arange(m) % 3,
                   convex=np.arange(m) % 2 == 0, stable=np.arange(m) % 3 == 0, slack=np.zeros(m, bool))
    return Result(name=name, analysis=analysis, status=status, X=X, t=t, scalars=scalars, nodes=nodes,
                  cells=cells, branches=branches, events=evs, curve=cv,
                  critical={"kind": "snap_through", "t": 0.5, "phi": 0.12, "V": 10.0},
                  solver=SolverStats(steps=42, residual_evals=300, jacobian_evals=12, wall_s=0.25,
                                     linear_solver="sparse", extra={"restarts": 1}),
                  info={"note": "synthetic"})


def make_curve_result(name="curve", status="complete") -> Result:
    """A curve analysis: no time series at all."""
    r = make_result(name=name, status=status, analysis="curve", n_out=0, n_branches=0, events=False)
    return r


def leaf_keys(tree, prefix=""):
    """The dotted keys of a nested config mapping's leaves (sections left out)."""
    for k, v in tree.items():
        if isinstance(v, dict):
            yield from leaf_keys(v, prefix + k + ".")
        else:
            yield prefix + k


class FakeSolver:
    """Stands in for the solvers behind the job runner (``dedae.studies.job.run_config``) and ``dedae
    equilibria``: records calls, returns a synthetic Result, can run a ``script(config, observer, partial)``
    first (its non-None return is the run's Result)."""

    def __init__(self):
        self.calls = []
        self.status = "complete"
        self.script = None
        self.equilibria_result = []
        self.equilibria_undecided = ""

    def run(self, config, observer=None):
        from dedae.analyses.observer import SILENT
        from dedae.io.config import Config

        observer = SILENT if observer is None else observer
        self.calls.append(config)
        assert isinstance(config, Config)
        partial = make_result(name=config.name, status="running", n_out=3)
        if self.script:
            out = self.script(config, observer, partial)
            if out is not None:
                return out
        observer.step(1.0, config.get("time.t_end"), 0)
        return make_result(name=config.name, status=self.status)

    def equilibria(self, phi, p, k, jlim, limit, cells):
        self.calls.append(dict(phi=phi, p=p, k=k, jlim=jlim, limit=limit, cells=cells))
        return self.equilibria_result

    def search(self, phi, p, k, jlim, limit, cells):
        from dedae.analyses.equilibria import EquilibriaAnswer

        return EquilibriaAnswer(self.equilibria(phi, p, k, jlim, limit, cells), self.equilibria_undecided)

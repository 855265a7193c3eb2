"""Equilibria under pressure control at fixed voltage: the whole p-V curve, and every state at one pressure.

The curve is traced by pseudo-arclength continuation from the first branch, both ways; every equilibrium at a
pressure is a crossing of that curve with the pressure, refined by Newton (docs/numerics.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dedae.discrete.grid import Grid
from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState, Material
from dedae.static.continuation import CurveFold, CurvePoints, follow_voltage, trace_pressure
from dedae.static.descent import inflate
from dedae.static.errors import NoConvergence
from dedae.static.newton import newton
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import equilibrium_state


@dataclass(frozen=True)
class TracedCurve:
    """A p-V curve: the membrane it was traced on and its points (rows and shape states)."""

    membrane: Membrane
    points: CurvePoints


def equilibrium_curve(material: Material, grid: Grid, phi: float, p_max: float = 2.5, V_max: float = 150.0,
                      max_points: int = 20000, p_start: float = 1.0, p_low: float = 0.0) -> TracedCurve:
    """The p-V curve at fixed phi under pressure control, from its low end (p = p_low, a slack state, or p = 0)
    to V_max, with its pressure folds located exactly (:func:`trace_pressure`).

    Start: inflate at phi = 0 to p_start on the first branch, switch the voltage on at fixed p, then trace
    both ways. Its points' rows hold V, p, morse_index, convex, stability, slack, in order of increasing
    arclength from the low end; ``points.folds`` lists the folds in the same order, with the Morse indices
    before and after in that order. ``max_points`` caps the traced points of each direction."""
    mem = Membrane(grid, material)
    p_start = p_start * material.k  # stay below the first peak, which scales with the equilibrium share
    q = inflate(mem, p_start).q
    if phi:
        q = follow_voltage(EquilibriumProblem(mem, Pressure(p_start), 0.0), q, phi, V_max=V_max).q
    p = float(p_start)
    ds_max = 0.08
    down = trace_pressure(mem, q, p, phi, direction=-1, ds=0.02, ds_max=ds_max, p_max=p_max, V_max=V_max,
                          max_points=max_points, p_min=p_low)
    up = trace_pressure(mem, q, p, phi, direction=+1, ds=0.02, ds_max=ds_max, p_max=p_max, V_max=V_max,
                        max_points=max_points)
    return TracedCurve(mem, join_traces(down, up))


def join_traces(down: CurvePoints, up: CurvePoints) -> CurvePoints:
    """One curve from two traces out of the same start point: ``down`` reversed, then ``up``; tangents
    oriented along the joined order, arclength from the first point, folds in order with the Morse indices
    on either side in that order."""
    m = len(down.rows)
    s_end = down.s[-1] if down.s else 0.0
    flip = [CurveFold(f.V, f.p, f.phi, f.pole_stretch, f.maximum, f.morse_after, f.morse_before, f.q)
            for f in down.folds]
    # a fold met going down after point k of ``down`` lies between joined points m-2-k and m-1-k
    # (a maximum seen in either direction is a maximum: p rises into it from both sides)
    folds = flip[::-1] + list(up.folds)
    after = [m - 2 - k for k in down.fold_after[::-1]] + [m - 1 + k for k in up.fold_after]
    return CurvePoints(rows=down.rows[::-1] + up.rows[1:], states=down.states[::-1] + up.states[1:],
                       tangents=[-t for t in down.tangents[::-1]] + up.tangents[1:],
                       s=[s_end - x for x in down.s[::-1]] + [s_end + x for x in up.s[1:]],
                       folds=folds, fold_after=after,
                       stop_reason=f"low end: {down.stop_reason}; high end: {up.stop_reason}")


def equilibria_at(material: Material, grid: Grid, phi: float, p: float, p_max: float = 2.5,
                  V_max: float = np.inf) -> list[dict]:
    """Every equilibrium at (p, phi) under pressure control: the traced curve crossed with p, refined by Newton.
    Sorted by V; each with V, p, phi, pole_stretch, convex, morse_index, stable, slack and the shape x, z."""
    traced = equilibrium_curve(material, grid, phi, p_max=max(p_max, p + 0.5), V_max=V_max, max_points=2000)
    mem, pts = traced.membrane, traced.points
    ps = np.array([r["p"] for r in pts.rows])
    out = []
    prob = EquilibriumProblem(mem, Pressure(p), phi)
    for i in range(len(ps) - 1):
        a, b = ps[i] - p, ps[i + 1] - p
        if a == 0 or a * b < 0:
            w = a / (a - b) if a != b else 0.0
            guess = (1 - w) * pts.states[i] + w * pts.states[i + 1]
            try:
                q = newton(prob, guess)
            except (NoConvergence, InadmissibleState):
                continue
            st = equilibrium_state(prob, q)
            if any(abs(st["V"] - o["V"]) < 1e-6 * max(1.0, st["V"]) for o in out):
                continue
            stable = st["morse_index"] == 0
            out.append({"V": st["V"], "p": p, "phi": phi, "pole_stretch": st["pole_stretch"], "convex": st["convex"],
                        "morse_index": st["morse_index"], "stable": stable, "slack": st["slack"],
                        "x": mem.grid.split(q)[0].tolist(), "z": mem.grid.split(q)[1].tolist()})
    out.sort(key=lambda r: r["V"])
    return out

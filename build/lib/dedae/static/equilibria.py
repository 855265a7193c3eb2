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
from dedae.static.continuation import CurvePoints, follow_voltage, trace_pressure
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
                      max_points: int = 400, p_start: float = 1.0) -> TracedCurve:
    """The p-V curve at fixed phi under pressure control, from V ~ 0.05 (or slack) to V_max.

    Start: inflate at phi = 0 to p_start on the first branch, switch the voltage on at fixed p, then trace
    both ways. Its points' rows hold V, p, morse_index, convex, stability, slack."""
    mem = Membrane(grid, material)
    p_start = p_start * material.k  # stay below the first peak, which scales with the equilibrium share
    q = inflate(mem, p_start).q
    if phi:
        q = follow_voltage(EquilibriumProblem(mem, Pressure(p_start), 0.0), q, phi, V_max=V_max).q
    p = float(p_start)
    ds_max = 0.08
    down = trace_pressure(mem, q, p, phi, direction=-1, ds=0.02, ds_max=ds_max, p_max=p_max, V_max=V_max,
                          max_points=max_points)
    up = trace_pressure(mem, q, p, phi, direction=+1, ds=0.02, ds_max=ds_max, p_max=p_max, V_max=V_max,
                        max_points=max_points)
    out = CurvePoints(rows=down.rows[::-1] + up.rows[1:], states=down.states[::-1] + up.states[1:],
                      stop_reason=f"low end: {down.stop_reason}; high end: {up.stop_reason}")
    return TracedCurve(mem, out)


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

"""Equilibria under pressure control at fixed voltage: the whole p-V curve, and every state at one pressure.

The curve is traced by pseudo-arclength continuation from the first branch, both ways; every equilibrium at a
pressure is a crossing of that curve with the pressure, refined by Newton (docs/numerics.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from dedae.discrete.grid import Grid
from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState, Material
from dedae.static.continuation import (STEP_FAILURES, CurveFold, CurvePoints, PressureArc, follow_voltage,
                                       trace_pressure)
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
                       fold_s=[s_end - x for x in down.fold_s[::-1]] + [s_end + x for x in up.fold_s],
                       stop_reason=f"low end: {down.stop_reason}; high end: {up.stop_reason}")


def sample_curve(traced: TracedCurve, phi: float, points: int) -> CurvePoints:
    """``points`` states of a traced curve equally spaced in its pseudo-arclength (both ends included), each
    solved for by the arclength corrector from the traced point before it, with the curve's folds inserted at
    their exact places (so the curve has points + len(folds) rows; ``fold_after`` indexes these rows)."""
    pts = traced.points
    s = np.asarray(pts.s, dtype=float)
    arc = PressureArc(traced.membrane, phi, float(pts.rows[0]["p"]))
    targets = np.linspace(s[0], s[-1], max(2, int(points)))
    seg = np.clip(np.searchsorted(s, targets, side="right") - 1, 0, len(s) - 1)
    out = CurvePoints(stop_reason=pts.stop_reason)
    fold_k = 0
    for target, j in zip(targets, seg):
        while fold_k < len(pts.folds) and pts.fold_s[fold_k] < target:
            f = pts.folds[fold_k]
            out.rows.append(arc.state(f.q, f.p))
            out.states.append(f.q.copy())
            out.s.append(pts.fold_s[fold_k])
            out.folds.append(f)
            out.fold_after.append(len(out.rows) - 2)
            out.fold_s.append(pts.fold_s[fold_k])
            fold_k += 1
        q, p = pts.states[j], float(pts.rows[j]["p"])
        sigma = float(target - s[j])
        if sigma > 1e-14 * max(1.0, abs(target)):
            try:
                sol = arc.point(q, p, pts.tangents[j], sigma, tol=1e-10)
                q, p = sol.q, sol.p
            except STEP_FAILURES:
                pass  # keep the traced point itself: an exact equilibrium, at most one step away
        out.rows.append(arc.state(q, p))
        out.states.append(np.array(q))
        out.s.append(float(target))
    return out


@dataclass(frozen=True)
class EquilibriumSearch:
    """Every equilibrium at (p, phi) the traced curve crosses, sorted by V, and what the search could not
    decide: ``undecided`` is empty when the list is complete for V below V_max, else it says which part of the
    state space was not resolved (e.g. the slack states below the pressure where the curve goes slack)."""

    states: list
    undecided: str = ""


_SEARCH_CURVES: dict = {}


def _search_curve(material: Material, grid: Grid, phi: float, p_max: float, V_max: float,
                  p_low: float) -> TracedCurve:
    """The traced curve of a search, kept for the next search with the same inputs (at most 8 curves)."""
    key = (repr(material), grid.nodes.tobytes(), float(phi), float(p_max), float(V_max), float(p_low))
    if key not in _SEARCH_CURVES:
        if len(_SEARCH_CURVES) >= 8:
            _SEARCH_CURVES.pop(next(iter(_SEARCH_CURVES)))
        _SEARCH_CURVES[key] = equilibrium_curve(material, grid, phi, p_max=p_max, V_max=V_max, p_low=p_low)
    return _SEARCH_CURVES[key]


def crossing_count(pts: CurvePoints, p: float) -> int:
    """How many times the traced curve crosses the pressure p: sign changes of p - p_target along its points
    with the folds inserted in order (between them p is monotone along the curve)."""
    seq = []
    folds_in = {}
    for k, j in enumerate(pts.fold_after):
        folds_in.setdefault(j, []).append(k)
    for j, r in enumerate(pts.rows):
        seq.append(float(r["p"]))
        seq.extend(pts.folds[k].p for k in folds_in.get(j, []))
    d = np.array(seq) - p
    return int(np.sum(d[:-1] * d[1:] < 0) + np.sum(d == 0.0))


def _undecided(pts: CurvePoints, p: float, p_max: float, V_max: float) -> str:
    """Why the traced curve cannot answer for pressure p, or ''."""
    low, high = pts.stop_reason.split("; high end: ")
    low = low.removeprefix("low end: ")
    notes = []
    p_low_end = float(pts.rows[0]["p"])
    if not low.startswith("p = ") and not low.startswith("V < ") and p <= p_low_end * (1 + 1e-12) + 1e-15:
        what = ("slack states (some sigma1 <= 0: wrinkled, not resolved without a tension-field model)"
                if low.startswith("slack") else f"the curve's low end ({low})")
        notes.append(f"below p = {p_low_end:.6g} the traced branch ends in {what}; equilibria there are not "
                     f"resolved")
    p_high_end = float(pts.rows[-1]["p"])
    # decided at the high end: the curve passed V_max, or rose past p_max (the Gent-stiffened branch)
    if not (high.startswith("V >") or (high.startswith("p outside") and p_high_end > p_max)):
        why = "it fell below p = 0" if high.startswith("p outside") else high
        notes.append(f"the traced curve's far end stopped at V = {pts.rows[-1]['V']:.6g} ({why}); states on its "
                     f"continuation beyond that point are not resolved")
    return "; ".join(notes)


def _crossings(mem: Membrane, phi: float, pts: CurvePoints, p: float) -> list:
    """The states where the traced curve crosses p: each piece of the curve between two points (split at a
    fold inside it) is monotone in p, so a sign change of p - p_target on a piece is one crossing, located by
    Brent on the pseudo-arclength from the piece's first point and polished by pressure-controlled Newton."""
    arc = PressureArc(mem, phi, p)
    wq = arc.wq
    folds_in = {}
    for k, j in enumerate(pts.fold_after):
        folds_in.setdefault(j, []).append(k)
    found = []
    for j in range(len(pts.rows) - 1):
        qa, pa, ta = pts.states[j], float(pts.rows[j]["p"]), pts.tangents[j]
        qb, pb = pts.states[j + 1], float(pts.rows[j + 1]["p"])
        n = len(qa)

        def sigma(q, pp):
            return float(wq * ta[:n] @ (q - qa) + ta[n] * (pp - pa))

        nodes = [(0.0, pa, qa)]
        for k in folds_in.get(j, []):
            f = pts.folds[k]
            nodes.append((sigma(f.q, f.p), f.p, f.q))
        nodes.append((sigma(qb, pb), pb, qb))
        nodes.sort(key=lambda x: x[0])
        for (s0, p0, q0), (s1, p1, q1) in zip(nodes[:-1], nodes[1:]):
            a, b = p0 - p, p1 - p
            if a == 0.0:
                found.append(q0)
                continue
            if a * b >= 0:
                continue
            try:
                def g(s):
                    return arc.point(qa, pa, ta, s, tol=1e-9).p - p

                # near enough for the pressure-controlled Newton that follows to converge to this crossing and
                # no other: the piece is monotone in p and ends at most at a fold
                s_star = brentq(g, s0, s1, xtol=1e-6 * (s1 - s0), maxiter=100)
                q_star = arc.point(qa, pa, ta, s_star, tol=1e-9).q
            except STEP_FAILURES:
                # the arclength corrector failed inside the piece: Newton from the piece's linear interpolation
                w = a / (a - b)
                q_star = (1 - w) * q0 + w * q1
            found.append(q_star)
        if j == len(pts.rows) - 2 and pb == p:
            found.append(qb)
    return found


def search_equilibria(material: Material, grid: Grid, phi: float, p: float, p_max: float = 2.5,
                      V_max: float = np.inf) -> EquilibriumSearch:
    """Every equilibrium at (p, phi) under pressure control: the crossings of the traced p-V curve with p, each
    located by Brent on the curve's arclength and solved by Newton (README, Folds and all equilibria), with what could not be decided.
    The curve is traced from min(p/2, 5e-7) (its low end) to V_max, once per (material, grid, phi, p_max,
    V_max) in a process (a few curves are kept: a scan over p traces once); each state has V, p, phi, pole_stretch, convex,
    morse_index, stable, slack and the shape x, z."""
    traced = _search_curve(material, grid, phi, max(p_max, p + 0.5), V_max, min(0.5 * p, 5e-7))
    mem, pts = traced.membrane, traced.points
    prob = EquilibriumProblem(mem, Pressure(p), phi)
    out = []
    for guess in _crossings(mem, phi, pts, p):
        try:
            q = newton(prob, guess)
        except (NoConvergence, InadmissibleState):
            continue
        st = equilibrium_state(prob, q)
        if any(abs(st["V"] - o["V"]) < 1e-9 * max(1.0, st["V"]) for o in out):
            continue
        out.append({"V": st["V"], "p": p, "phi": phi, "pole_stretch": st["pole_stretch"], "convex": st["convex"],
                    "morse_index": st["morse_index"], "stable": st["morse_index"] == 0, "slack": st["slack"],
                    "x": mem.grid.split(q)[0].tolist(), "z": mem.grid.split(q)[1].tolist()})
    out.sort(key=lambda r: r["V"])
    return EquilibriumSearch(out, _undecided(pts, p, p_max, V_max))


def equilibria_at(material: Material, grid: Grid, phi: float, p: float, p_max: float = 2.5,
                  V_max: float = np.inf) -> list[dict]:
    """The states of :func:`search_equilibria` (sorted by V), without its note on what it could not decide."""
    return search_equilibria(material, grid, phi, p, p_max, V_max).states

"""A snap-through verified: the landing is the next stable state on the equilibrium curve past the fold.

The curve. At the fold's frozen dashpots and voltage, the equilibria under a pressure load lambda added to the
run's gas (docs/model.md; paper 2.5-2.6 with the gas law 2.19 shifted by lambda),

    grad F(q) - (p_gas(V(q)) + lambda) u(q) = 0,        u = dV/dq,

traced through the fold in lambda. Why lambda and not the voltage phi:

* Its Jacobian in q is the Hessian of the total potential G itself, K + gamma u u^T (gamma = -dp_gas/dV), so
  along the curve the Hessian turns singular exactly where lambda has an extremum (where the soft mode v changes
  the volume, u.v != 0, as every snap's does: the landing lies at another volume). The fold is a turning point
  of lambda with tangent (v, 0); the Morse index of G changes by one at each turning point and nowhere else;
  the states at lambda = 0 are the run's own equilibria at those dashpots, stable exactly when their Morse
  index is 0.
* It is regular at every snap the project meets. phi is not: G depends on phi through phi^2 (the ideal
  dielectric, docs/model.md), so d(grad G)/dphi = 0 at phi = 0, where the relaxations of fig. 7 snap.
* In (q, p) with p = p_gas(V) + lambda the curve is the pressure-controlled p-V curve at those dashpots and
  phi, which :func:`dedae.static.continuation.trace_pressure` traces with exact folds and a step control that
  resolves fold pairs; lambda is read off each point.

The check (docs/numerics.md, how a snap is verified): trace the curve from the fold in the landing's direction
(the soft mode, downhill) until lambda returns to 0 with Morse index 0, the first stable state past the fold;
continue that state to the landing's own dashpots and voltage (a transient lands a hair, rtol t, past the fold)
by Newton; the landing is verified when it is that state to ``V_tol`` in V and lowers G. Where the traced curve
ends without such a state (a limit of V or p, p below 0, the Gent lock, a slack state), the descent from the
fold is repeated with the potential of every iterate recorded: the landing is verified when that descent ends
at it, on a stable state, and G never rises along it (to 1e-12 of G, the descent's own acceptance of a step at
roundoff).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dedae.model.loading import Pressure
from dedae.static.continuation import STEP_FAILURES, PressureArc, SnapThrough, trace_pressure
from dedae.static.descent import land, landing_direction
from dedae.static.newton import bordered_newton, newton, volume_constraint
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import indicator_exact

#: a step of the recorded descent may raise G by this fraction of |G| (its acceptance at roundoff level)
G_ROUNDOFF = 1e-12


def landing_tolerance(rtol: float) -> float:
    """The relative agreement in V asked of a verified landing: 10 rtol. A transient's fold time is located to
    about rtol t and its landing taken that far past it (docs/numerics.md); the curve's state, continued to the
    landing's dashpots, agrees far better (a Newton tolerance), so 10 rtol separates a landing from any other
    state (another branch is O(1) away in V)."""
    return 10.0 * rtol


@dataclass(frozen=True)
class SnapCheck:
    """The verdict on one snap-through. ``method``: "curve" (the landing compared with the first stable state
    on the lambda-curve past the fold) or "descent" (the curve had no such state: the descent from the fold
    repeated with its potential recorded). ``fold_V``, ``landing_V``: the snap's volumes; ``curve_V``: the
    first stable state past the fold at the fold's own dashpots and voltage (None for "descent"); ``landing_dV``:
    |V - landing_V| of that state continued to the landing's dashpots (or of the descent's end);
    ``potential_drop``: G(fold state) - G(landing) at the landing's dashpots (> 0 for a real snap);
    ``curve_points``: points traced; ``seconds``: the check's wall time; ``detail``: one line saying why."""

    verified: bool
    method: str
    fold_V: float
    landing_V: float
    curve_V: float | None
    landing_dV: float
    potential_drop: float
    curve_points: int
    seconds: float
    detail: str

    def as_row(self) -> dict:
        """The check as a snap_through event's data (docs/archive.md): keys ``verified`` and ``verify_*``."""
        return {"verified": bool(self.verified), "verify_method": self.method,
                "verify_curve_V": None if self.curve_V is None else float(self.curve_V),
                "verify_landing_dV": float(self.landing_dV), "verify_potential_drop": float(self.potential_drop),
                "verify_curve_points": int(self.curve_points), "verify_seconds": float(self.seconds),
                "verify_detail": self.detail}


class _FirstStableCrossing:
    """``until`` of the trace: lambda = p - p_gas(V) at each point; at a sign change (once past the fold) the
    run's equilibrium there by Newton, kept when its Morse index is 0 (the trace then stops). ``armed``: the
    start is past the fold already (unstable); a start a hair before it (stable, the fold located to a
    tolerance) is armed once lambda has turned, so that the branch's own state next to the fold is not taken."""

    def __init__(self, fold: EquilibriumProblem, armed: bool):
        self.fold, self.armed = fold, armed
        self.lam: list[float] = []
        self.q: np.ndarray | None = None

    def __call__(self, points) -> bool:
        gas, mem = self.fold.gas, self.fold.membrane
        while len(self.lam) < len(points.rows):
            row = points.rows[len(self.lam)]
            self.lam.append(float(row["p"] - gas.pressure(row["V"])))
        lam = self.lam
        if len(lam) < 2:
            return False
        if not self.armed and len(lam) >= 3 and (lam[-1] - lam[-2]) * (lam[-2] - lam[-3]) < 0:
            self.armed = True
        a, b = lam[-2], lam[-1]
        if not self.armed or a * b > 0 or a == b:
            return False
        w = a / (a - b)
        guess = (1.0 - w) * points.states[-2] + w * points.states[-1]
        try:
            q = newton(self.fold, guess)
            stable = indicator_exact(mem, self.fold.terms(q)) > 0
        except STEP_FAILURES:
            return False
        if stable:
            self.q = q
        return stable


def verify_snap(fold: EquilibriumProblem, q_fold, landed: EquilibriumProblem, q_landing, direction=None,
                V_tol: float = 1e-5, V_max: float = 1e3, max_points: int = 4000,
                past: EquilibriumProblem | None = None) -> SnapCheck:
    """Verify one snap (module docstring): ``fold`` the problem at the fold's dashpots and voltage, ``q_fold``
    the fold state; ``landed`` the problem of the landing (its dashpots and voltage), ``q_landing`` the
    landing; ``direction`` the fold's null vector oriented past it (None: the soft mode downhill in
    ``landed``). ``V_tol``: relative agreement in V (:func:`landing_tolerance`). ``past``: where the fallback
    descent runs when ``landed`` is the fold's own problem (at the fold the old state is still a marginal
    equilibrium, where a descent stalls): a problem just past the fold, the descent's end continued back to
    ``landed`` by Newton."""
    t0 = time.perf_counter()
    mem = fold.membrane
    V_f, V_l = float(mem.volume(q_fold)), float(mem.volume(q_landing))
    drop = float(landed.potential(q_fold) - landed.potential(q_landing))
    d = landing_direction(landed, q_fold) if direction is None else np.asarray(direction, dtype=float)
    toward = 1.0 if float(mem.volume_gradient(q_fold) @ d) >= 0 else -1.0
    crossing, points, why = _trace_past_fold(fold, q_fold, toward, V_max, max_points)
    tol = V_tol * max(1.0, abs(V_l))
    if crossing is not None:
        V_c = float(mem.volume(crossing))
        try:
            q_c = newton(landed, crossing)
            dV = abs(float(mem.volume(q_c)) - V_l)
            stable = indicator_exact(mem, landed.terms(q_c)) > 0
            why = "" if stable else ", not stable at the landing's dashpots"
        except STEP_FAILURES as exc:
            dV, stable, why = np.inf, False, f", not continued to the landing's dashpots ({exc})"
        ok = bool(stable and dV <= tol and drop > 0)
        detail = (f"first stable state past the fold on the curve: V = {V_c:.9g} (landing {V_l:.9g}, "
                  f"|dV| = {dV:.2e} after continuation, tolerance {tol:.1e}){why}"
                  + ("" if drop > 0 else f"; G does not fall ({drop:.3g})"))
        return SnapCheck(ok, "curve", V_f, V_l, V_c, dV, drop, points, time.perf_counter() - t0, detail)
    record: list = []
    try:
        q_end = land(landed if past is None else past, q_fold, V_max=V_max, direction=d, record=record)
        if past is not None:
            q_end = newton(landed, q_end)
        dV = abs(float(mem.volume(q_end)) - V_l)
        stable = indicator_exact(mem, landed.terms(q_landing)) > 0
    except STEP_FAILURES as exc:
        return SnapCheck(False, "descent", V_f, V_l, None, np.inf, drop, points, time.perf_counter() - t0,
                         f"{why}; the descent from the fold failed ({exc})")
    G = np.array([g for g, _ in record])
    rise = float(np.max(np.diff(G) / np.maximum(1.0, np.abs(G[:-1])))) if len(G) > 1 else 0.0
    ok = bool(rise <= G_ROUNDOFF and dV <= tol and stable and drop > 0)
    detail = (f"{why}; descent from the fold: {len(G)} iterates, G {G[0]:.12g} -> {G[-1]:.12g}, largest rise "
              f"{max(rise, 0.0):.1e} of G, ends |dV| = {dV:.2e} from the landing (tolerance {tol:.1e})"
              + ("" if stable else ", the landing is not stable"))
    return SnapCheck(ok, "descent", V_f, V_l, None, dV, drop, points, time.perf_counter() - t0, detail)


def _trace_past_fold(fold: EquilibriumProblem, q_fold, toward: float, V_max: float, max_points: int):
    """(first stable state past the fold at lambda = 0 or None, points traced, why none): the p-V curve at the
    fold's dashpots and phi from the fold state (solved at its own volume, where the curve is regular also at
    a pressure-controlled fold), in the direction whose volume moves as ``toward``."""
    mem, gas = fold.membrane, fold.gas
    V_f = float(mem.volume(q_fold))
    p_f = float(gas.pressure(V_f))
    try:
        q0, p0 = _curve_point_at(fold.at(gas=Pressure(p_f)), q_fold, V_f, p_f)
        arc = PressureArc(mem, fold.phi, p0, fold.zeta1, fold.zeta2)
        e_p = np.zeros(mem.n + 1)
        e_p[-1] = 1.0
        t0 = arc.tangent(q0, p0, e_p)
        past = not indicator_exact(mem, fold.terms(q0)) > 0
    except STEP_FAILURES as exc:
        return None, 0, f"no curve through the fold state ({exc})"
    direction = 1 if toward * float(mem.volume_gradient(q0) @ t0[: mem.n]) > 0 else -1
    until = _FirstStableCrossing(fold, armed=past)
    try:
        pts = trace_pressure(mem, q0, p0, fold.phi, direction=direction, p_max=max(3.0, 2.0 * abs(p0)),
                             V_max=V_max, max_points=max_points, zeta1=fold.zeta1, zeta2=fold.zeta2,
                             until=until)
    except STEP_FAILURES as exc:
        return None, 0, f"the curve could not be traced ({exc})"
    if until.q is not None:
        return until.q, len(pts.rows), ""
    return None, len(pts.rows), f"no stable state past the fold on the curve ({pts.stop_reason})"


def _curve_point_at(problem: EquilibriumProblem, q_fold, V_f: float, p_f: float):
    """The p-V curve's point at the fold state: at its volume (regular also at a pressure-controlled fold, where
    p(V) has its extremum); where that Newton fails (next to a slack state the volume-controlled system is
    badly conditioned) at its pressure."""
    try:
        start = bordered_newton(problem, q_fold, volume_constraint(V_f), p_f)
        return start.q, float(start.p)
    except STEP_FAILURES:
        return newton(problem, q_fold), p_f


def verify_voltage_snap(problem: EquilibriumProblem, snap: SnapThrough, V_tol: float = 1e-5,
                        V_max: float = 1e3) -> SnapCheck:
    """:func:`verify_snap` for a jump of a voltage path (:func:`dedae.static.continuation.follow_voltage`):
    ``problem`` the path's (any phi: its dashpots and gas), the fold at ``snap.phi``, the landing at the voltage
    just past it where it was found."""
    return verify_snap(problem.at(phi=snap.phi), snap.before, problem.at(phi=snap.state_after["phi"]), snap.after,
                       V_tol=V_tol, V_max=V_max)

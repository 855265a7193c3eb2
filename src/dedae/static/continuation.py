"""Continuation of equilibria at frozen dashpots: pseudo-arclength p-V curves, and load paths in phi.

* ``trace_pressure``: the p-V equilibrium curve at fixed phi under pressure control (through folds), with the
  Morse index (negative eigenvalues of K), convexity, stability and slackness at every point.
* ``follow_voltage``: a monotone voltage path at fixed air (or fixed p), following the stable branch and
  jumping at folds by descent of G (the landing), as the quasi-static ramp and the switch-on at t = 0+.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from dedae.discrete.bordered import solve_bordered
from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState
from dedae.static.descent import land
from dedae.static.errors import NoConvergence
from dedae.static.extrema import refine
from dedae.static.newton import arclength_constraint, bordered_newton, newton
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import IndicatorWarmStart, equilibrium_state


@dataclass(frozen=True)
class CurveFold:
    """A pressure fold of a traced p-V curve: where the p-component of the arclength tangent changes sign
    (dp/ds = 0), located by root finding on the arclength to ~1e-12 of the step. ``maximum`` is True for a
    pressure maximum; ``morse_before``/``morse_after`` are the Morse indices of K just before and after it
    along the direction of tracing; ``q`` its shape."""

    V: float
    p: float
    phi: float
    pole_stretch: float
    maximum: bool
    morse_before: int
    morse_after: int
    q: np.ndarray

    def as_row(self) -> dict:
        """The fold as event data (no shape)."""
        return {"V": self.V, "p": self.p, "pole_stretch": self.pole_stretch,
                "extremum": "maximum" if self.maximum else "minimum",
                "morse_index_before": int(self.morse_before), "morse_index_after": int(self.morse_after)}


@dataclass
class CurvePoints:
    """Points of a traced curve, in tracing order: ``rows`` (state dicts), ``states`` (shape unknowns),
    ``tangents`` (unit arclength tangents in (q, p), weighted norm), ``s`` (arclength of each point from the
    first), the pressure ``folds`` between them (``fold_after[k]``: index of the point before fold k,
    ``fold_s[k]``: its arclength)."""

    rows: list = field(default_factory=list)
    states: list = field(default_factory=list)
    tangents: list = field(default_factory=list)
    s: list = field(default_factory=list)
    folds: list = field(default_factory=list)
    fold_after: list = field(default_factory=list)
    fold_s: list = field(default_factory=list)
    stop_reason: str = ""

    def column(self, key):
        return np.array([r[key] for r in self.rows])


class PressureArc:
    """The pseudo-arclength machinery of one curve at fixed phi: tangents and the corrector (Keller)."""

    def __init__(self, membrane: Membrane, phi: float, p0: float, zeta1=None, zeta2=None):
        self.n = membrane.n
        self.wq = 1.0 / membrane.n  # RMS over the shape unknowns plus p
        self.prob = EquilibriumProblem(membrane, Pressure(p0), phi, zeta1, zeta2)
        self.warm = IndicatorWarmStart()  # consecutive points are close: warm-start their indicator

    def terms(self, q, p):
        self.prob.gas = Pressure(p)
        return self.prob.terms(q)

    def norm(self, dq, dp):
        return np.sqrt(self.wq * dq @ dq + dp ** 2)

    def tangent(self, q, p, t_prev):
        """The unit tangent at (q, p), oriented along t_prev: [[K, -u], [w t_prev_q^T, t_prev_p]] t = e_n."""
        n = self.n
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        T = self.terms(q, p)
        t = self.prob.solve_bordered(T, rhs, last_row=self.wq * t_prev[:n], corner=t_prev[n])
        return t / self.norm(t[:n], t[n])

    def point(self, q, p, t, ds, tol=1e-8, max_iter=12, final_factor=None):
        """The curve point at pseudo-arclength ds from (q, p) along t: tangent predictor, Newton corrector
        (``max_iter`` 12: a step that needs more is halved by the step control; ``final_factor``: see
        :func:`bordered_newton`)."""
        n = self.n
        return bordered_newton(self.prob, q + ds * t[:n], arclength_constraint(q, p, t, ds, self.wq),
                               p + ds * t[n], tol=tol, max_iter=max_iter, step_tol=1e-11, step_norm=self.norm,
                               check_first=False, halve=False, final_factor=final_factor)

    def state(self, q, p):
        self.prob.gas = Pressure(p)
        return equilibrium_state(self.prob, q, self.warm)


STEP_FAILURES = (NoConvergence, InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError)


def _locate_on_step(arc: PressureArc, q, p, t, ds, g, g0, g1, xtol):
    """The root s* in (0, ds) of g(point(s)) (g0, g1 its values at the ends, of opposite signs) by Brent on
    the arclength; returns (s*, q, p) of the point there. Inside an accepted step the corrector may take up to
    40 iterations and then accepts a balance to 100 times its tolerance 1e-10 (the step's own tolerance is
    1e-8): on pole cells below 1e-3 of X the force balance's roundoff is 1.2e-9-2e-9 of the stress level at
    converged states (Newton steps of 1e-16; measured at 400 cells, numerics.grading 3)."""
    cache = {}

    def f(s):
        if s <= 0.0:
            return g0
        if s >= ds:
            return g1
        sol = arc.point(q, p, t, s, tol=1e-10, max_iter=40, final_factor=100.0)
        cache[s] = sol
        return g(sol, s)

    s_star = brentq(f, 0.0, ds, xtol=xtol, rtol=4 * np.finfo(float).eps, maxiter=100)
    sol = cache.get(s_star) or arc.point(q, p, t, s_star, tol=1e-10, max_iter=40,
                                                  final_factor=100.0)
    return s_star, sol.q, sol.p


def _low_end(arc: PressureArc, out: CurvePoints, q, p, t, s_total, p_min: float, stop_on_slack: bool) -> None:
    """Continue the curve from (q, p) down to exactly p_min in geometric pressure steps (natural
    continuation): towards the flat state the arclength corrector meets the singular flat membrane, while
    the pressure-controlled Newton from the Foeppl-Hencky scaling of the previous state (pole height ~ p^(1/3),
    README, Folds and all equilibria) converges. Appends the points and sets the stop reason."""
    n = arc.n
    grid = arc.prob.membrane.grid
    while p > p_min:
        p_next = max(p_min, 0.5 * p)
        r = (p_next / p) ** (1.0 / 3.0)
        x, z = grid.split(q)
        # the small-deflection shape scales with p^(1/3) in height and p^(2/3) in radial displacement
        guess = grid.join(grid.nodes + (x - grid.nodes) * r * r, z * r)
        try:
            q_next = newton(arc.prob.at(gas=Pressure(p_next)), guess)
        except STEP_FAILURES:
            out.stop_reason = f"low end: no equilibrium found at p = {p_next:.3g}"
            return
        t = arc.tangent(q_next, p_next, t)
        s_total += float(arc.norm(q_next - q, p_next - p))
        q, p = q_next, p_next
        st = arc.state(q, p)
        out.rows.append(st)
        out.states.append(q.copy())
        out.tangents.append(t.copy())
        out.s.append(s_total)
        if stop_on_slack and st["slack"]:
            out.stop_reason = "slack (sigma1 <= 0)"
            return
    out.stop_reason = f"p = {p_min:g} reached"


def trace_pressure(membrane: Membrane, q0, p0: float, phi: float, direction: int = 1, ds: float = 0.05,
                   ds_max: float = 0.25, p_max: float = 3.0, V_max: float = 150.0, V_min: float = 0.0,
                   lock_max: float = 0.97, max_points: int = 20000, zeta1=None, zeta2=None,
                   stop_on_slack: bool = True, p_min: float = 0.0, turn_max: float = 0.1,
                   p_defect: float = 1e-5, until=None) -> CurvePoints:
    """Pseudo-arclength continuation of grad F(q) - p grad V(q) = 0 in (q, p) at fixed phi (Keller), with its
    pressure folds located exactly.

    Norm: RMS over the shape unknowns plus p. A step is accepted only if (a) the unit tangent turns by at most
    ``turn_max`` radians over it and (b) the trapezoidal defect of p, |dp - ds (t_p0 + t_p1) / 2|, is at most
    ``p_defect`` (p is the integral of t_p along the arc, so the defect is the part of p's variation that the end
    tangents do not explain: a fold pair hidden inside the step shows there as a defect of the size of the
    pair's pressure excursion, and is then resolved by smaller steps; README, Folds and all equilibria). A fold is where t_p
    changes sign between two accepted points; it is located by Brent's method on the arclength of that step.
    Stops at V_max, p_max, V_min, p_min (the last point then lies exactly at p_min), the lock fraction, a slack
    state (sigma1 <= 0), after max_points, or when ``until(points)`` (called after every accepted point) is
    true (stop reason "until")."""
    arc = PressureArc(membrane, phi, p0, zeta1, zeta2)
    n = arc.n
    out = CurvePoints()
    q = newton(arc.prob.at(gas=Pressure(p0)), q0)
    p = p0
    t = arc.tangent(q, p, np.concatenate([np.zeros(n), [float(direction)]]))
    if t[n] * direction < 0:
        t = -t
    st = arc.state(q, p)
    s_total = 0.0

    def append(q, p, t, st, s):
        out.rows.append(st)
        out.states.append(q.copy())
        out.tangents.append(t.copy())
        out.s.append(s)

    append(q, p, t, st, 0.0)
    ds_min = 1e-9
    while len(out.rows) < max_points:
        accepted = None
        while ds >= ds_min:
            try:
                sol = arc.point(q, p, t, ds)
                t_new = arc.tangent(sol.q, sol.p, t)
            except STEP_FAILURES:
                ds *= 0.5
                continue
            turn = float(np.arccos(np.clip(arc.wq * t[:n] @ t_new[:n] + t[n] * t_new[n], -1.0, 1.0)))
            defect = abs((sol.p - p) - 0.5 * ds * (t[n] + t_new[n]))
            if turn > turn_max or defect > p_defect:
                # the turn grows like ds (curvature x ds), the defect like ds^3: shrink to meet both
                ratio = max(turn / turn_max, (defect / p_defect) ** (1.0 / 3.0))
                ds *= max(0.1, min(0.5, 0.8 / ratio))
                continue
            accepted = (sol, t_new, turn, defect)
            break
        if accepted is None:
            if p_min > 0 and direction < 0 and p < 0.01:
                _low_end(arc, out, q, p, t, s_total, p_min, stop_on_slack)
                return out
            out.stop_reason = "continuation step too small"
            return out
        sol, t_new, turn, defect = accepted
        q_new, p_new = sol.q, sol.p
        st_new = arc.state(q_new, p_new)
        if t[n] * t_new[n] < 0:
            # a pressure fold inside the step: dp/ds = 0 on it, to ~1e-12 of the step
            xtol = 1e-12 * max(ds, 1e-3)
            s_f, q_f, p_f = _locate_on_step(arc, q, p, t, ds, lambda sol_, s_: arc.tangent(sol_.q, sol_.p, t)[n],
                                            t[n], t_new[n], xtol)
            st_f = arc.state(q_f, p_f)
            out.folds.append(CurveFold(V=st_f["V"], p=float(p_f), phi=phi, pole_stretch=st_f["pole_stretch"],
                                       maximum=bool(t[n] > 0),  # p rose into it along the trace
                                       morse_before=int(st["morse_index"]), morse_after=int(st_new["morse_index"]),
                                       q=q_f.copy()))
            out.fold_after.append(len(out.rows) - 1)
            out.fold_s.append(s_total + s_f)
        if p_min > 0 and p_new < p_min:
            _low_end(arc, out, q, p, t, s_total, p_min, stop_on_slack)
            return out
        s_total += ds
        q, p, t, st = q_new, p_new, t_new, st_new
        append(q, p, t, st, s_total)
        if until is not None and until(out):
            out.stop_reason = "until"
            return out
        it = sol.iterations
        ds = min(ds_max, ds * (1.6 if it < 3 else (1.0 if it < 6 else 0.6)))
        if st["V"] > V_max:
            out.stop_reason = f"V > {V_max}"
            return out
        if st["V"] < V_min:
            out.stop_reason = f"V < {V_min}"
            return out
        if p > p_max or p < 0:
            out.stop_reason = f"p outside [0, {p_max}]"
            return out
        if st["lock"] > lock_max:
            out.stop_reason = "approaching the Gent lock"
            return out
        if stop_on_slack and st["slack"]:
            out.stop_reason = "slack (sigma1 <= 0)"
            return out
    out.stop_reason = "max_points"
    return out


@dataclass(frozen=True)
class VoltageFold(CurveFold):
    """A voltage fold of a path at frozen dashpots and fixed gas: the extremum of phi along the equilibrium
    branch (``maximum``: phi is largest there, the end of a rising path's stable branch), where the Hessian
    of G turns singular. ``morse_before``/``morse_after``: negative eigenvalues of the Hessian of G (with the
    gas term) on the path's side and on the far side; ``q`` its shape. The fields are a pressure fold's."""

    def as_row(self) -> dict:
        """The fold as event data (no shape), marked as a fold in phi."""
        return {**super().as_row(), "parameter": "phi"}


def potential_morse_index(problem: EquilibriumProblem, q) -> int:
    """Negative eigenvalues of the Hessian of G, K + gamma u u^T (gamma = -dp/dV >= 0 of the gas), from K's
    inertia and one solve (Haynsworth: In([[K, u], [u^T, -1/gamma]]) = In(K) + In(-1/gamma - u^T K^-1 u)
    = In(K + gamma u u^T) + In(-1/gamma))."""
    from dedae.static.stability import morse_index

    T = problem.terms(q)
    mem = problem.membrane
    neg = morse_index(mem, T)
    gamma = T.gas_stiffness
    if gamma <= 0.0:
        return neg
    x = spla.spsolve(mem.sparse(T.stiffness).tocsc(), T.volume_gradient)
    s = 1.0 / gamma + float(T.volume_gradient @ x)
    return neg + (1 if s > 0 else 0) - 1


def phi_at_volume(problem: EquilibriumProblem, q0, phi0: float, V_target: float, tol: float = 1e-10,
                   max_iter: int = 30):
    """The equilibrium at prescribed volume with the voltage free: Newton on (grad G(q; phi), V(q) - V*) in
    (q, phi). On V = V* the gas pressure is fixed, so the Jacobian is [[K, dgradF/dphi], [u^T, 0]] with the
    gas term gamma u (u^T dq) = gamma u (V* - V) moved to the right-hand side. phi(V) is smooth through a
    voltage fold (where dV/ds != 0), so the fold is its extremum."""
    mem = problem.membrane
    q, phi = np.array(q0, dtype=float), float(phi0)
    n = len(q)
    for _ in range(max_iter):
        prob = problem.at(phi=phi)
        T = prob.terms(q)
        c = V_target - T.volume
        if prob.balanced(T.gradient, T.cells, tol) and abs(c) < 1e-12 * max(1.0, V_target):
            return q, phi
        rhs = np.concatenate([-T.gradient - T.gas_stiffness * c * T.volume_gradient, [c]])
        d = solve_bordered(mem.bordered_band(T.stiffness, mem.electric_gradient(q, phi), T.volume_gradient, 0.0), rhs)
        if not np.all(np.isfinite(d)):
            raise NoConvergence("singular volume-controlled voltage Newton")
        t = 1.0
        while not np.isfinite(problem.at(phi=phi + t * d[n]).potential(q + t * d[:n])):
            t *= 0.5
            if t < 1e-6:
                raise NoConvergence("no admissible step")
        q, phi = q + t * d[:n], phi + t * d[n]
    raise NoConvergence("volume-controlled voltage Newton did not converge")


def locate_voltage_fold(problem: EquilibriumProblem, q, sign: float, dq_dphi=None) -> VoltageFold | None:
    """The voltage fold next to a stable state q at problem.phi on a path in the direction ``sign``: the
    extremum of phi(V) (:func:`phi_at_volume`), bracketed by steps in V growing 4x from the state (towards
    the side where the path's V moves), then Brent's bounded search. None if no extremum is bracketed."""
    mem = problem.membrane
    V_c = mem.volume(q)
    if dq_dphi is None:
        rphi = mem.electric_gradient(q, problem.phi)
        dq_dphi = problem.solve_bordered(problem.terms(q), np.concatenate([-rphi, [0.0]]))[: len(q)]
    dV = float(mem.volume_gradient(q) @ dq_dphi)
    sV = 1.0 if sign * dV >= 0 else -1.0
    state = {"q": q, "phi": problem.phi}

    def phi_of(V):
        qq, ph = phi_at_volume(problem, state["q"], state["phi"], V)
        state.update(q=qq, phi=ph)
        return ph

    try:
        h = 1e-6 * max(1.0, V_c)
        Vs, fs = [V_c], [sign * problem.phi]
        for _ in range(25):
            Vs.append(V_c + sV * h)
            fs.append(sign * phi_of(Vs[-1]))
            if len(fs) >= 3 and fs[-1] < fs[-2]:
                break
            h *= 4.0
        else:
            return None
        if len(fs) < 3:
            return None
        lo, hi = sorted((Vs[-3], Vs[-1]))
        state.update(q=q, phi=problem.phi)
        best = refine(lambda V: sign * phi_of(V), lo, hi, maximum=True, xatol=1e-10 * max(1.0, V_c))
        q_f, phi_f = phi_at_volume(problem, state["q"], state["phi"], best.x)
        far = phi_at_volume(problem, q_f, phi_f, best.x + (best.x - V_c))
    except (NoConvergence, InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
        return None
    prob_f = problem.at(phi=phi_f)
    T = prob_f.terms(q_f, hessian=False)
    return VoltageFold(phi=float(phi_f), V=float(T.volume), p=float(T.pressure), pole_stretch=mem.pole_stretch(q_f),
                       maximum=bool(sign > 0), morse_before=potential_morse_index(problem, q),
                       morse_after=potential_morse_index(problem.at(phi=far[1]), far[0]), q=q_f)


@dataclass(frozen=True)
class SnapThrough:
    """A snap-through at frozen dashpots: where the stable branch ended and where descent landed; ``fold``
    the voltage fold solved for (None where it could not be, then phi is the square-root extrapolation)."""

    phi: float
    before: np.ndarray
    after: np.ndarray
    state_before: dict
    state_after: dict
    fold: VoltageFold | None = None


def fold_by_extrapolation(params, indicators) -> float:
    """The fold parameter from the indicator's square-root law: indicator^2 is linear in the parameter."""
    (a, la), (b, lb) = (params[-2], indicators[-2]), (params[-1], indicators[-1])
    la2, lb2 = la * la, lb * lb
    if la2 <= lb2:
        return b
    return b + lb2 * (b - a) / (la2 - lb2)


@dataclass(frozen=True)
class VoltagePath:
    """The end of a followed voltage path: its state and problem, the snap-throughs met and the points
    passed, each (phi, state dict, q). ``slack`` is True when the path stopped early (at ``problem.phi``) on a
    state that has lost its meridional tension: beyond it the model (no tension field) has no equilibrium to
    follow."""

    q: np.ndarray
    snaps: list
    points: list
    problem: EquilibriumProblem
    slack: bool = False


def follow_voltage(problem: EquilibriumProblem, q0, phi_to: float, dphi: float = 0.01, dphi_min: float = 1e-7,
                   on_point=None, jump_tol: float = 1e-3, V_max: float = 1e3,
                   stop_at_slack: bool = False) -> VoltagePath:
    """Follow the stable equilibrium from (q0, problem.phi) to phi_to at frozen dashpots and fixed gas.

    Natural continuation with a tangent predictor and Newton; a step is accepted only if the state stays
    stable and close to the predictor. When steps shrink below dphi_min the fold is located from the
    indicator's square-root law and the state lands by descent (a :class:`SnapThrough`). With
    ``stop_at_slack`` the path ends at the first slack state it meets (``VoltagePath.slack``): a slack state is
    not stable in this model, so the steps would otherwise crawl on at dphi_min."""
    q = np.array(q0, dtype=float)
    phi = problem.phi
    sign = 1.0 if phi_to >= phi else -1.0
    snaps: list[SnapThrough] = []
    points = []
    st = equilibrium_state(problem, q)
    hist_phi, hist_ind = [phi], [st["stability"]]
    points.append((phi, st, q.copy()))
    h = dphi
    while sign * (phi_to - phi) > 1e-14:
        if stop_at_slack and st["slack"]:
            return VoltagePath(q, snaps, points, problem, slack=True)
        h = min(h, abs(phi_to - phi))
        phi_new = phi + sign * h
        trial = problem.at(phi=phi_new)
        accepted = False
        try:
            # tangent predictor dq/dphi = -(K + gamma u u^T)^-1 dR/dphi
            rphi = problem.membrane.electric_gradient(q, problem.phi)
            dq = problem.solve_bordered(problem.terms(q), np.concatenate([-rphi, [0.0]]))[: len(q)]
            pred = q + sign * h * dq
            qn = newton(trial, pred)
            stn = equilibrium_state(trial, qn)
            near = np.abs(stn["V"] - trial.membrane.volume(pred)) <= 0.05 * max(1.0, abs(stn["V"] - st["V"])) + 1e-2
            if stn["stability"] > 0 and near:
                accepted = True
        except (NoConvergence, InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
            accepted = False
        if accepted:
            q, phi, st = qn, phi_new, stn
            problem = trial
            hist_phi.append(phi)
            hist_ind.append(st["stability"])
            points.append((phi, st, q.copy()))
            if on_point is not None:
                on_point(phi, st, q)
            h = min(dphi, h * 1.5)
            continue
        h *= 0.5
        if h >= dphi_min:
            continue
        # fold: solved for as the extremum of phi along the branch parametrised by V; the square-root
        # extrapolation of the indicator only where that fails
        fold = locate_voltage_fold(problem, q, sign)
        if fold is not None and sign * (fold.phi - phi) >= 0:
            phi_fold, q_start = fold.phi, fold.q
        else:
            fold = None
            phi_fold = fold_by_extrapolation(hist_phi, hist_ind) if len(hist_phi) > 1 else phi
            phi_fold = phi + sign * max(sign * (phi_fold - phi), 0.0)
            q_start = q
        phi_past = phi_fold + sign * max(2 * dphi_min, 1e-9)
        past = problem.at(phi=phi_past)
        q_after = land(past, q_start, V_max=V_max)
        st_after = equilibrium_state(past, q_after)
        if abs(st_after["V"] - st["V"]) < jump_tol * max(1.0, st["V"]):
            # no real fold (a narrow miss or a convergence hiccup): take the descended state and go on
            q, phi, st, problem = q_after, phi_past, st_after, past
            h = dphi_min * 4
            continue
        st_before = equilibrium_state(problem.at(phi=phi_fold), q_start) if fold is not None else st
        snaps.append(SnapThrough(phi_fold, q_start.copy(), q_after.copy(), st_before, st_after, fold))
        q, phi, st, problem = q_after, phi_past, st_after, past
        hist_phi, hist_ind = [phi], [st["stability"]]
        points.append((phi, st, q.copy()))
        if on_point is not None:
            on_point(phi, st, q)
        h = dphi
    return VoltagePath(q, snaps, points, problem)

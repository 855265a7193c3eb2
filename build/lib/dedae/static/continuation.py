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

from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState
from dedae.static.descent import land
from dedae.static.errors import NoConvergence
from dedae.static.newton import arclength_constraint, bordered_newton, newton
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import equilibrium_state


@dataclass
class CurvePoints:
    """Points of a traced curve; ``states`` keeps each point's shape unknowns."""

    rows: list = field(default_factory=list)
    states: list = field(default_factory=list)
    stop_reason: str = ""

    def column(self, key):
        return np.array([r[key] for r in self.rows])


def trace_pressure(membrane: Membrane, q0, p0: float, phi: float, direction: int = 1, ds: float = 0.05,
                   ds_max: float = 0.25, p_max: float = 3.0, V_max: float = 150.0, V_min: float = 0.05,
                   lock_max: float = 0.97, max_points: int = 2000, zeta1=None, zeta2=None,
                   stop_on_slack: bool = True) -> CurvePoints:
    """Pseudo-arclength continuation of grad F(q) - p grad V(q) = 0 in (q, p) at fixed phi (Keller).

    Norm: RMS over the shape unknowns plus p. Steps adapt to Newton's iteration count. Stops at V_max,
    p_max, V_min, the lock fraction, a slack state (sigma1 <= 0) or after max_points."""
    n = membrane.n
    wq = 1.0 / n
    out = CurvePoints()
    prob = EquilibriumProblem(membrane, Pressure(p0), phi, zeta1, zeta2)
    q = newton(prob, q0)
    p = p0

    def terms(q, p):
        prob.gas = Pressure(p)
        return prob.terms(q)

    def tangent(T, t_prev):
        """The unit tangent of the curve at a point: [[K, -u], [w t_prev_q^T, t_prev_p]] t = e_n, normalised."""
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        t = spla.spsolve(prob.bordered(T, last_row=wq * t_prev[:n], corner=t_prev[n]), rhs)
        return t / np.sqrt(wq * t[:n] @ t[:n] + t[n] ** 2)

    def record(q, p):
        prob.gas = Pressure(p)
        st = equilibrium_state(prob, q)
        out.rows.append(st)
        out.states.append(q.copy())
        return st

    def arc_norm(dq, dp):
        return np.sqrt(wq * dq @ dq + dp ** 2)

    st = record(q, p)
    t = tangent(terms(q, p), np.concatenate([np.zeros(n), [float(direction)]]))
    if t[n] * direction < 0:
        t = -t
    while len(out.rows) < max_points:
        ok = False
        for _ in range(25):
            try:
                # corrector: Newton on (force balance, arclength condition) from the tangent predictor
                sol = bordered_newton(prob, q + ds * t[:n], arclength_constraint(q, p, t, ds, wq), p + ds * t[n],
                                      tol=1e-8, max_iter=12, step_tol=1e-11, step_norm=arc_norm,
                                      check_first=False, halve=False, final_factor=None)
                ok = True
                break
            except (NoConvergence, InadmissibleState, RuntimeError, ValueError):
                ds *= 0.5
                if ds < 1e-7:
                    break
        if not ok:
            out.stop_reason = "continuation step too small"
            return out
        q, p, it = sol.q, sol.p, sol.iterations
        t = tangent(terms(q, p), t)
        st = record(q, p)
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
class SnapThrough:
    """A snap-through at frozen dashpots: where the stable branch ended and where descent landed."""

    phi: float
    before: np.ndarray
    after: np.ndarray
    state_before: dict
    state_after: dict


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
    passed, each (phi, state dict, q)."""

    q: np.ndarray
    snaps: list
    points: list
    problem: EquilibriumProblem


def follow_voltage(problem: EquilibriumProblem, q0, phi_to: float, dphi: float = 0.01, dphi_min: float = 1e-7,
                   on_point=None, jump_tol: float = 1e-3, V_max: float = 1e3) -> VoltagePath:
    """Follow the stable equilibrium from (q0, problem.phi) to phi_to at frozen dashpots and fixed gas.

    Natural continuation with a tangent predictor and Newton; a step is accepted only if the state stays
    stable and close to the predictor. When steps shrink below dphi_min the fold is located from the
    indicator's square-root law and the state lands by descent (a :class:`SnapThrough`)."""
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
        h = min(h, abs(phi_to - phi))
        phi_new = phi + sign * h
        trial = problem.at(phi=phi_new)
        accepted = False
        try:
            # tangent predictor dq/dphi = -(K + gamma u u^T)^-1 dR/dphi
            rphi = problem.membrane.electric_gradient(q, problem.phi)
            A = problem.bordered(problem.terms(q))
            dq = spla.spsolve(A, np.concatenate([-rphi, [0.0]]))[: len(q)]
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
        # fold: extrapolate its position, step just past it and descend
        phi_fold = fold_by_extrapolation(hist_phi, hist_ind) if len(hist_phi) > 1 else phi
        phi_fold = phi + sign * max(sign * (phi_fold - phi), 0.0)
        phi_past = phi_fold + sign * max(2 * dphi_min, 1e-9)
        past = problem.at(phi=phi_past)
        q_after = land(past, q, V_max=V_max)
        st_after = equilibrium_state(past, q_after)
        if abs(st_after["V"] - st["V"]) < jump_tol * max(1.0, st["V"]):
            # no real fold (a narrow miss or a convergence hiccup): take the descended state and go on
            q, phi, st, problem = q_after, phi_past, st_after, past
            h = dphi_min * 4
            continue
        snaps.append(SnapThrough(phi_fold, q.copy(), q_after.copy(), st, st_after))
        q, phi, st, problem = q_after, phi_past, st_after, past
        hist_phi, hist_ind = [phi], [st["stability"]]
        points.append((phi, st, q.copy()))
        if on_point is not None:
            on_point(phi, st, q)
        h = dphi
    return VoltagePath(q, snaps, points, problem)

"""Descent of the potential at frozen dashpots: minima, landings after a fold, the pumped inflation.

A modified Newton / Levenberg-Marquardt descent on G never increases it, so where it ends is a minimum reachable
from the start without crossing a barrier: the physical landing of a snap-through (docs/numerics.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg as sla

from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState
from dedae.static.errors import NoConvergence, Runaway
from dedae.static.newton import newton
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import indicator_exact, soft_mode


@dataclass(frozen=True)
class Descent:
    """Where a descent ended and how many iterations it took."""

    q: np.ndarray
    iterations: int


def descend(problem: EquilibriumProblem, q0, push=None, tol=1e-10, max_iter=2000, V_max=np.inf,
            record: list | None = None) -> Descent:
    """Minimise G from q0 (a modified Newton / Levenberg-Marquardt descent, G never increases).

    ``push`` (a direction) is tried first, with backtracking, to leave a marginal state along its soft
    mode. Returns the minimum and the iterations it took. Raises NoConvergence if no minimum is found below the
    Gent lock, Runaway if the volume passes V_max. ``record`` (a list) receives (G, V) of every iterate, the
    start first: the potential along the descent path (docs/numerics.md, how a snap is verified)."""
    mem = problem.membrane
    q = np.array(q0, dtype=float)
    G = problem.potential(q)
    if not np.isfinite(G):
        raise InadmissibleState("descent started from an inadmissible state")
    keep = (lambda q_, G_: record.append((float(G_), float(mem.volume(q_))))) if record is not None else \
        (lambda q_, G_: None)
    keep(q, G)
    if push is not None:
        t = 1.0
        while t > 1e-6:
            trial = q + t * push
            Gt = problem.potential(trial)
            if Gt < G:
                q, G = trial, Gt
                keep(q, G)
                break
            t *= 0.5
    tau = 0.0
    polished = False
    best_res, best_it = np.inf, 0
    for it in range(max_iter):
        T = problem.terms(q)
        g, gamma, V, ct = T.gradient, T.gas_stiffness, T.volume, T.cells
        if V > V_max:
            raise Runaway(f"runaway: V = {V:.4g} passed {V_max:.4g}")
        res = problem.scaled_residual(g)
        if res < tol:
            return Descent(q, it)
        if res < 0.5 * best_res:
            best_res, best_it = res, it
        elif it - best_it > 50 and res < 1e3 * tol:
            return Descent(q, it)  # balanced to the residual's roundoff floor, no progress for 50 iterations
        if not polished and gamma > 0 and res < 1e-4 * max(1.0, float(np.max(np.abs(ct.resp.S)))):
            # near a minimum held by the gas (K indefinite, K + gamma u u^T not) the damped steps
            # below converge only linearly and can stall at G's roundoff (S1 at N = 400): finish by
            # Newton, kept when it lands on a stable state without raising G
            polished = True
            try:
                qn = newton(problem, q, tol=tol)
                Tn = problem.terms(qn)
                Gn = problem.potential_of(Tn.cells)
                if Gn <= G + 1e-12 * max(1.0, abs(G)) and indicator_exact(mem, Tn) > 0:
                    keep(qn, Gn)
                    return Descent(qn, it)
            except (NoConvergence, InadmissibleState):
                pass
        outcome, q, G, tau = _damped_step(problem, q, G, T, tau, res)
        if outcome == ACCEPTED:
            keep(q, G)
        if outcome == FLOOR:
            return Descent(q, it)
        if outcome == REFUSED:
            # no decrease possible at machine precision: accept if nearly balanced
            if res < 1e3 * tol:
                return Descent(q, it)
            raise NoConvergence(f"descent stalled (residual {res:.2e})")
    raise NoConvergence("descent: too many iterations")


FLOOR, ACCEPTED, REFUSED = "floor", "accepted", "refused"


def _damped_step(problem: EquilibriumProblem, q, G: float, T, tau: float, res: float):
    """One accepted step of the damped (Levenberg-Marquardt) Newton on the banded Hessian K + tau M, the gas's
    rank-one term by Sherman-Morrison: (outcome, q, G, tau). The damping grows until G decreases enough
    (ACCEPTED), or until 60 tries fail (REFUSED); FLOOR when the undamped step is at roundoff level."""
    mem = problem.membrane
    g, u, gamma, m = T.gradient, T.volume_gradient, T.gas_stiffness, mem.mass
    ab = mem.banded_upper(T.stiffness)
    for _ in range(60):
        abt = ab.copy()
        abt[3] += tau * m
        try:
            cb = sla.cholesky_banded(abt, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            tau = max(4.0 * tau, 1e-4)
            continue
        y = sla.cho_solve_banded((cb, False), -g, check_finite=False)
        if gamma > 0:
            w = sla.cho_solve_banded((cb, False), u, check_finite=False)
            y = y - w * (gamma * (u @ y) / (1.0 + gamma * (u @ w)))
        if tau == 0.0 and (np.max(np.abs(y)) < 1e-12 * max(1.0, np.max(np.abs(q)))
                           or abs(float(g @ y)) < 1e-20 * max(1.0, abs(G))):
            # a Newton step on a positive-definite Hessian at roundoff level, or one whose predicted
            # decrease of G is 1e-4 of G's own rounding: the residual's floor on a fine grid (N = 613:
            # 6e-10) is above tol, and the steps after this one only random-walk on G's roundoff
            return FLOOR, q, G, tau
        trial = q + y
        Gt = problem.potential(trial)
        # near convergence G's change drowns in roundoff: then judge by the residual instead
        tiny = abs(float(g @ y)) < 1e-13 * max(1.0, abs(G))
        if np.isfinite(Gt) and (Gt <= G + 1e-4 * float(g @ y) or
                                (tiny and problem.scaled_residual(problem.terms(trial, hessian=False).gradient) < res)):
            return ACCEPTED, trial, Gt, (tau / 8.0 if tau > 1e-10 else 0.0)
        tau = max(4.0 * tau, 1e-4)
    return REFUSED, q, G, tau



def landing_direction(problem: EquilibriumProblem, q_fold) -> np.ndarray:
    """The soft mode at a state at/just past a fold, oriented downhill.

    Past a saddle-node the gradient along the soft mode has one sign on the whole vanished branch, so
    descent leaves along -sign(g . mode): towards larger volume under a rising voltage or relaxation, towards
    smaller volume when the voltage falls (snap-back). Without a clear gradient: towards larger volume."""
    T = problem.terms(q_fold)
    g, u = T.gradient, T.volume_gradient
    mode = soft_mode(problem.membrane, T)
    # downhill along -g; on a balanced state (no clear gradient) towards larger volume (+u)
    uphill = (mode @ g > 0) if not problem.balanced(g, T.cells, 1e-9) else (mode @ u < 0)
    return -mode if uphill else mode


def land(problem: EquilibriumProblem, q_fold, V_max: float = 1e3, max_iter: int = 10000,
         direction=None, record: list | None = None) -> np.ndarray:
    """Descent of G from a state at/just past a fold, leaving along the soft mode downhill
    (:func:`landing_direction`); ``direction`` (the null vector at a located fold, oriented along the path past
    it) replaces that choice. ``record``: as for :func:`descend`."""
    mode = landing_direction(problem, q_fold) if direction is None else np.asarray(direction, dtype=float)
    scale = 0.02 * max(1.0, np.sqrt(np.mean(q_fold ** 2))) / max(1e-300, np.sqrt(np.mean(mode ** 2)))
    return descend(problem, q_fold, push=scale * mode, V_max=V_max, max_iter=max_iter, record=record).q


@dataclass(frozen=True)
class Inflation:
    """The pumped inflation's end state and whether the volume jumped on the way."""

    q: np.ndarray
    jumped: bool


def inflate(membrane: Membrane, p0: float, phi: float = 0.0, zeta1=None, zeta2=None, steps: int = 24,
            V_max: float = np.inf, on_jump: Callable | None = None) -> Inflation:
    """Inflate the flat membrane to pressure p0 (pump, pressure control) through stable states.

    Continuation in p from a spherical cap sized by the Foeppl-Hencky law (pole height ~ 0.66 (p/E)^(1/3),
    E = 3); each step is a descent from the previous state, so a snap during inflation is followed.
    ``on_jump(p_prev, q_prev, p, q)`` is called at each jump of the volume. A volume above V_max raises
    Runaway."""
    p_start = min(0.02, 0.5 * p0)
    q = membrane.grid.cap(0.66 * (p_start / 3.0) ** (1.0 / 3.0))
    pressures = np.geomspace(p_start, p0, steps)
    jumped = False
    V_prev = p_prev = None
    for p in pressures:
        prob = EquilibriumProblem(membrane, Pressure(float(p)), phi, zeta1, zeta2)
        q_prev = q
        q = descend(prob, q, V_max=V_max, max_iter=10000).q  # a snap here is a long descent, as a landing
        V = membrane.volume(q)
        if V_prev is not None and V > 3.0 * V_prev + 1.0:
            jumped = True
            if on_jump is not None:
                on_jump(float(p_prev), q_prev, float(p), q)
        V_prev, p_prev = V, p
    return Inflation(q, jumped)

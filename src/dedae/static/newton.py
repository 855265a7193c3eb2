"""One bordered Newton for every equilibrium solve: the force balance with one extra row.

The unknowns are the shape q and one scalar. Under the problem's own gas the scalar is the pressure increment
and the last row is the linearised gas law, [[K, -u], [gamma u^T, 1]]: nonsingular exactly when the Hessian of G,
K + gamma u u^T, is. With a :class:`Constraint` the pressure is a free unknown held by a scalar condition
c(q, p) = 0 instead (prescribed volume, pole stretch, or the arclength condition of a continuation), and the
last row is (dc/dq, dc/dp). Every caller (the equilibrium Newton, the output polish of a transient, the
continuation's corrector, the benches' volume and pole control) goes through :func:`newton_step` and
:func:`bordered_newton`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from dedae.model.loading import Pressure
from dedae.static.errors import NoConvergence
from dedae.static.problem import EquilibriumProblem, Terms


@dataclass(frozen=True)
class Constraint:
    """A scalar condition c(q, p) = 0 that frees the pressure: its value and its gradient (dc/dq, dc/dp)."""

    value: Callable[[np.ndarray, float, Terms], float]
    gradient: Callable[[np.ndarray, float, Terms], tuple]
    tol: float = 1e-12  # |c| accepted as satisfied


def volume_constraint(V_target: float) -> Constraint:
    """V(q) = V_target: p(V) is smooth through the pressure folds of a p-V curve."""
    return Constraint(lambda q, p, T: T.volume - V_target, lambda q, p, T: (T.volume_gradient, 0.0),
                      tol=1e-12 * max(1.0, V_target))


def unknown_constraint(index: int, value: float, n: int) -> Constraint:
    """q[index] = value (e.g. x_1 = lam X_1: a prescribed pole stretch)."""
    e = np.zeros(n)
    e[index] = 1.0
    return Constraint(lambda q, p, T: q[index] - value, lambda q, p, T: (e, 0.0), tol=1e-13)


def arclength_constraint(q_ref, p_ref: float, tangent, ds: float, weight: float) -> Constraint:
    """Keller's pseudo-arclength condition w t_q.(q - q_ref) + t_p (p - p_ref) = ds."""
    n = len(q_ref)
    row = weight * tangent[:n]
    return Constraint(lambda q, p, T: row @ (q - q_ref) + tangent[n] * (p - p_ref) - ds,
                      lambda q, p, T: (row, tangent[n]), tol=0.0)


@dataclass(frozen=True)
class NewtonStep:
    """The bordered Newton step at a state: the shape change and the scalar's (pressure or its increment)."""

    dq: np.ndarray
    dp: float
    terms: Terms
    constraint_value: float


def _free(problem: EquilibriumProblem, p: float | None) -> EquilibriumProblem:
    return problem if p is None else problem.at(gas=Pressure(p))


def newton_step(problem: EquilibriumProblem, q, constraint: Constraint | None = None, p: float | None = None,
                terms: Terms | None = None) -> NewtonStep:
    """One solve of the bordered system at q (and p, the free pressure, when ``constraint`` is given).
    Raises NoConvergence when the matrix is singular."""
    prob = _free(problem, p)
    T = prob.terms(q) if terms is None else terms
    if constraint is None:
        c = 0.0
        row, corner = None, 1.0
    else:
        c = float(constraint.value(q, p, T))
        row, corner = constraint.gradient(q, p, T)
    try:
        d = prob.solve_bordered(T, -np.concatenate([T.gradient, [c]]), last_row=row, corner=corner)
    except Exception as exc:  # singular matrix
        raise NoConvergence(str(exc)) from exc
    if not np.all(np.isfinite(d)):
        raise NoConvergence("singular Newton matrix")
    n = len(q)
    return NewtonStep(d[:n], float(d[n]), T, c)


@dataclass(frozen=True)
class NewtonResult:
    q: np.ndarray
    p: float | None  # the free pressure (None under the problem's own gas)
    iterations: int


def _small(dq, q, tol: float) -> bool:
    return bool(np.max(np.abs(dq)) < tol * max(1.0, np.max(np.abs(q))))


def bordered_newton(problem: EquilibriumProblem, q0, constraint: Constraint | None = None, p0: float | None = None,
                    tol: float = 1e-10, max_iter: int = 40, step_tol: float = 1e-12,
                    step_norm: Callable | None = None, check_first: bool = True, halve: bool = True,
                    final_factor: float | None = 100.0) -> NewtonResult:
    """Newton on grad G = 0 (with ``constraint``: on (grad G, c) = 0 with the pressure free).

    Each iteration: balanced to ``tol`` (relative to the stress level) and the constraint met ends it
    (``check_first``); otherwise a step, which ends it when it is below ``step_tol`` (``step_norm(dq, dp)``
    absolute, or max|dq| relative to max|q|; with ``check_first`` off the state must also be balanced to
    ``tol``). A step into the inadmissible set (past a Gent lock, a non-positive stretch) is halved
    (``halve``) or ends the solve. After ``max_iter`` steps the state is accepted when balanced to
    ``final_factor * tol``; otherwise NoConvergence."""
    q = np.array(q0, dtype=float)
    p = None if constraint is None else float(p0)
    for it in range(max_iter):
        prob = _free(problem, p)
        T = prob.terms(q)
        if check_first and prob.balanced(T.gradient, T.cells, tol) and (
                constraint is None or abs(constraint.value(q, p, T)) < constraint.tol):
            return NewtonResult(q, p, it)
        s = newton_step(problem, q, constraint, p, terms=T)
        dp = s.dp if constraint is not None else 0.0
        if step_norm is None:
            small = _small(s.dq, q, step_tol) and (constraint is None or abs(dp) < step_tol * max(1.0, abs(p)))
        else:
            small = step_norm(s.dq, dp) < step_tol and (check_first or prob.balanced(T.gradient, T.cells, tol))
        if small:
            return NewtonResult(q + s.dq, None if p is None else p + dp, it)
        t = 1.0
        for _ in range(30):
            if np.isfinite(prob.potential(q + t * s.dq)):
                break
            if not halve:
                raise NoConvergence("inadmissible Newton step")
            t *= 0.5
        else:
            raise NoConvergence("no admissible Newton step")
        q = q + t * s.dq
        if p is not None:
            p = p + t * dp
    if final_factor is not None:
        prob = _free(problem, p)
        T = prob.terms(q, hessian=False)
        if prob.balanced(T.gradient, T.cells, final_factor * tol):
            return NewtonResult(q, p, max_iter)
        raise NoConvergence(f"Newton did not converge (residual {prob.scaled_residual(T.gradient):.2e})")
    raise NoConvergence("Newton did not converge")


def newton(problem: EquilibriumProblem, q0, tol: float = 1e-10, max_iter: int = 40) -> np.ndarray:
    """Any equilibrium (stable or not) of the problem's own gas near q0."""
    return bordered_newton(problem, q0, tol=tol, max_iter=max_iter).q


def polish(problem: EquilibriumProblem, q) -> np.ndarray:
    """One Newton step from a state within a tolerance of equilibrium (e.g. interpolated between solver
    steps): the error squares, at a third of a converged Newton's cost. Returns q unchanged when the step fails
    or leaves the admissible set."""
    from dedae.model.material import InadmissibleState

    try:
        trial = q + newton_step(problem, q).dq
    except (InadmissibleState, NoConvergence, RuntimeError, ValueError, np.linalg.LinAlgError):
        return q
    # admissible: finite, positive stretches and below the Gent lock (the potential is finite exactly then)
    return trial if np.all(np.isfinite(trial)) and np.isfinite(problem.potential(trial)) else q

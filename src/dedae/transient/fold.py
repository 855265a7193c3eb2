"""The fold of a transient run located exactly: a pseudo-arclength leg of the DAE through it.

Near a fold of the frozen-dashpot equilibrium (the stable state ceases to exist: the Hessian of G, K + gamma u u^T,
turns singular, docs/numerics.md) the DAE's shape varies like sqrt(t_f - t): q'(t) is unbounded and IDA, in t,
can only approach the fold. In its arclength s the same trajectory is smooth through the fold. With the DAE's
algebraic rows E(q, p, zeta, t) = 0 (force balance, paper 2.5-2.6, and the gas law 2.19) and its dashpots
zeta' = r(q, zeta) (paper 2.12-2.14) the leg integrates the ODE

    E_a a_s + (E_zeta r + E_t) t_s = 0,     zeta_s = r t_s,     t_s^2 + |q_s|_M^2 = 1,

a = (q, p) the algebraic unknowns and |.|_M the reference-area weighted mean square. (a_s, t_s) is the null vector
of the rectangular Jacobian [E_a, E_zeta r + E_t], which has full rank at a fold (E_a is singular there, the
dashpots' push is not in its range), so the tangent is regular. The fold is the zero of t_s (falling), found by
root finding on the integrator's dense output, i.e. to the integration tolerance. The leg stays on E = 0: a
Newton correction term in the right-hand side (its rate ``RELAX`` per unit arclength) pulls a drift back within
a step, and each step's end is projected onto E = 0 (:func:`project_onto_equilibrium`: Newton in the hyperplane
normal to the tangent, regular at the fold), so that the error of the integrator does not accumulate along a
soft mode. Without the projection, next to slack (docs/numerics.md, snap counts under refinement) the leg drifted
up to 6e-3 in the node positions off E = 0 along the soft mode (the indicator there 0.04), found E_a singular at
that off-equilibrium state and recorded a fold that the equilibrium does not have.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from dedae.discrete.bordered import BorderedBand, solve_bordered
from dedae.model.material import InadmissibleState
from dedae.transient.dae import BalloonDAE

#: the Newton correction's rate per unit arclength: drift off E = 0 decays like exp(-RELAX s / leg length)
RELAX = 20.0
#: where the snap-through indicator turns from falling to rising inside a step of the leg, the step may change
#: it by at most this fraction of its size (and by INDICATOR_FLOOR x the recovery level near zero). A fold pair
#: closer than one step (an S of the trajectory: ramp K = 0.1, Vc = 275, V 5.209 -> 5.225 at 40 cells) has the
#: same sign of dt/ds at both ends of the step and was stepped over; under the bound the steps around the
#: indicator's minimum are short enough to see dt/ds change sign. Measured on that ramp: a bound of 0.5, or a
#: floor of 1/16, still let the S pass at rtol 1e-6; 0.25 and 1e-3 find it at rtol 1e-5, 1e-6 and 1e-7 (test).
#: A monotone fall (the approach to slack) is not held back.
INDICATOR_CHANGE = 0.25
INDICATOR_FLOOR = 1e-3
#: a step's end is projected onto E = 0 until the Newton correction is this fraction of the integrator's error
#: weight (atol + rtol |Y|, RMS); PROJECTION_ITERATIONS at most (a correction that does not shrink is dropped)
PROJECTION_TOL = 1e-2
PROJECTION_ITERATIONS = 4


@dataclass(frozen=True)
class LegEnd:
    """Where an arclength leg ended: ``reason`` ("fold": dt/ds fell through zero; "recovered": the indicator rose
    back, no fold; "event": a state event's value changed sign; "stop": the end time or a breakpoint of the
    voltage program; "failed": the integrator failed, ``message`` says why), the DAE state ``y`` at time ``t``,
    the unit tangent (``tangent_y``, ``tangent_t``) there, the last point before it on the leg (``y_before``,
    ``t_before``: the stable branch just before a fold) and the leg's dense output (``path``: s -> [y, t])."""

    reason: str
    t: float
    y: np.ndarray
    tangent_y: np.ndarray
    tangent_t: float
    t_before: float
    y_before: np.ndarray
    path: object
    s_end: float
    evaluations: int
    message: str = ""


class _LegFailed(RuntimeError):
    """The leg's right-hand side could not be evaluated (an inadmissible state, a singular system)."""


class ArclengthLeg:
    """The DAE of a run as an ODE in arclength (module docstring): tangent, correction, events."""

    def __init__(self, dae: BalloonDAE):
        self.dae = dae
        L = dae.layout
        self.alg = L.algebraic
        self.dif = np.r_[np.arange(L.zeta1.start, L.zeta1.stop), np.arange(L.zeta2.start, L.zeta2.stop)]
        mass = dae.membrane.mass
        self.w = mass / np.sum(mass)  # |q_s|_M^2 = sum w q_s^2: the area-weighted mean square
        self.orient = None  # the last tangent: borders the system (any row not orthogonal to the tangent works)
        self.evaluations = 0
        self._cache = (None, None)

    def tangent(self, Y):
        """(unit tangent dY/ds, the Newton correction) at Y = [y, t]."""
        key = Y.tobytes()
        if self._cache[0] == key:
            return self._cache[1]
        dae, alg, dif = self.dae, self.alg, self.dif
        L = dae.layout
        y, t = Y[:-1], float(Y[-1])
        n_s = L.n_shape
        res = np.zeros(L.size)
        dae.residual(t, y, np.zeros(L.size), res)
        if not np.all(np.isfinite(res)):
            raise InadmissibleState("Gent lock or non-positive stretch on the arclength leg")
        E = res[alg]
        d = dae.dashpot_push(t, y, banded=True)
        r, b = d.rates, d.push
        na = len(alg)
        if self.orient is None:
            row = np.zeros(na + 1)
            row[-1] = 1.0
        else:
            row = self.orient
        rhs = np.zeros((na + 1, 2))
        rhs[-1, 0] = 1.0
        rhs[:na, 1] = -E
        sol = solve_bordered(with_border(d.stiffness, b, row), rhs)
        if not np.all(np.isfinite(sol)):
            raise np.linalg.LinAlgError("singular arclength system")
        ta, corr = sol[:, 0].copy(), sol[:, 1].copy()
        norm = np.sqrt(ta[-1] ** 2 + float(self.w @ ta[:n_s] ** 2))
        ta /= norm
        self.orient = ta
        dY = np.zeros(L.size + 1)
        dY[alg] = ta[:-1]
        dY[dif] = r * ta[-1]
        dY[-1] = ta[-1]
        cY = np.zeros(L.size + 1)
        cY[alg] = corr[:-1]
        cY[dif] = r * corr[-1]  # the correction's time moves the dashpots with it, as the system it solved
        cY[-1] = corr[-1]
        self.evaluations += 1
        self._cache = (key, (dY, cY))
        return dY, cY


def with_border(stiffness: BorderedBand, column: np.ndarray, row: np.ndarray) -> BorderedBand:
    """E_a (its shape block banded, the pressure its border) bordered once more by the leg's ``column`` (the
    dashpots' push) and tangent ``row``: [[E_a, column], [row]]."""
    n = stiffness.n
    m = stiffness.D.shape[0]
    B = np.column_stack([stiffness.B, column[:n]])
    C = np.vstack([stiffness.C, row[None, :n]])
    D = np.empty((m + 1, m + 1))
    D[:m, :m] = stiffness.D
    D[:m, m] = column[n:]
    D[m] = row[n:]
    return BorderedBand(stiffness.band, B, C, D)


class _IndicatorWatch:
    """The snap-through indicator along a leg (each point evaluated once: the recovery event and the step guard
    both ask, and a step's start is the last one's end) and the guard of the leg's steps against fold pairs."""

    def __init__(self, leg: ArclengthLeg, indicator_of, recovered_at: float):
        self.leg, self.indicator_of = leg, indicator_of
        self.floor = INDICATOR_FLOOR * recovered_at
        self.n_s = leg.dae.layout.n_shape
        self.memo: dict = {}
        # whether the indicator was falling along the leg at the start of the step: at the leg's start it is
        # (the leg begins where it fell to its threshold), so that a first step over a fold pair is caught too
        self.falling = True

    def __call__(self, Y) -> float:
        key = Y.tobytes()
        if key not in self.memo:
            if len(self.memo) > 8:
                self.memo.clear()
            self.memo[key] = self.indicator_of(float(Y[-1]), Y[:-1])
        return self.memo[key]

    def slope(self, Y, h_ref: float) -> float:
        """d(indicator)/ds at Y by a forward difference along the tangent, a thousandth of ``h_ref``."""
        h = 1e-3 * h_ref
        return (self(Y + h * self.leg.tangent(Y)[0]) - self(Y)) / h

    def accept(self, Y_a, Y_b) -> bool:
        """Whether a step from Y_a to Y_b may stand. A step across a fold pair (an S of the curve, its unstable
        middle between the ends) leaves dt/ds and the orientation the same at both ends: what shows is the
        indicator falling at the step's start and rising at its end, a minimum inside that may lie below zero.
        Such a step must be short enough that the indicator changes little over it (INDICATOR_CHANGE); a
        monotone fall (the approach to slack) or rise is not held back."""
        lam_a, lam_b = self(Y_a), self(Y_b)
        if not (np.isfinite(lam_a) and np.isfinite(lam_b)):
            return True
        d = Y_b - Y_a
        length = float(np.sqrt(d[-1] ** 2 + self.leg.w @ d[:self.n_s] ** 2))
        rising = self.slope(Y_b, length) > 0.0
        if self.falling and rising and abs(lam_b - lam_a) > INDICATOR_CHANGE * max(abs(lam_a), abs(lam_b),
                                                                                   self.floor):
            return False
        self.falling = not rising
        return True


def arclength_leg(dae: BalloonDAE, t0: float, y0, rtol: float, atol: float, t_stop: float, indicator_of,
                  recovered_at: float, state_values, s_max: float = 1.0) -> LegEnd:
    """Integrate the run's DAE in arclength from the consistent state (t0, y0) until the fold (dt/ds falls
    through zero), the indicator's recovery to ``recovered_at`` (no fold here), a sign change of one of the
    ``state_values(t, y)`` (the state events), ``t_stop`` or the arclength ``s_max``.

    ``indicator_of(t, y)`` is the snap-through indicator. The tolerances are the run's (the fold time's error is
    the integrator's, of the order of rtol). The correction term's rate is scaled by the leg length s_max."""
    leg = ArclengthLeg(dae)
    Y0 = np.concatenate([np.asarray(y0, dtype=float), [t0]])
    kappa = RELAX / s_max

    def rhs(s, Y):
        try:
            dY, cY = leg.tangent(Y)
        except (InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            raise _LegFailed(str(exc)) from exc  # a NaN would make the integrator shrink its step for ever
        return dY + kappa * cY

    v0 = np.sign(state_values(t0, y0))
    fold = _safe(lambda s, Y: leg.tangent(Y)[0][-1])
    watch = _IndicatorWatch(leg, indicator_of, recovered_at)
    recovered = _safe(lambda s, Y: watch(Y) - recovered_at)
    stop = _safe(lambda s, Y: Y[-1] - t_stop)
    # positive while every state-event value keeps its sign from the leg's start
    crossed = _safe(lambda s, Y: float(np.min(np.where(v0 != 0, state_values(float(Y[-1]), Y[:-1]) * v0, 1.0))))
    events = ((fold, -1, "fold"), (recovered, 1, "recovered"), (stop, 1, "stop"), (crossed, -1, "event"))
    guard = _safe(watch.accept, fallback=True)
    reason, s_end, message, path = _integrate(rhs, Y0, s_max, rtol, atol, events, guard,
                                              lambda Y: project_onto_equilibrium(leg, Y, rtol, atol))
    if not path.pieces:
        return LegEnd("failed", t0, np.asarray(y0, dtype=float), np.zeros(len(Y0) - 1), 0.0, t0,
                      np.asarray(y0, dtype=float), None, 0.0, leg.evaluations, message)
    Y = path(s_end)
    try:
        dY = leg.tangent(Y)[0]
    except (InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
        dY = np.zeros_like(Y)
    # a point shortly before the end on the leg, on the branch the run was on (a fold's stable side)
    Yb = path(0.95 * s_end)
    return LegEnd(reason, float(Y[-1]), np.array(Y[:-1]), dY[:-1], float(dY[-1]), float(Yb[-1]), np.array(Yb[:-1]),
                  path, s_end, leg.evaluations, message)



def project_onto_equilibrium(leg: ArclengthLeg, Y, rtol: float, atol: float) -> np.ndarray:
    """Y moved onto the DAE's algebraic rows E = 0 by Newton's corrections in the hyperplane normal to the leg's
    tangent (the correction of :meth:`ArclengthLeg.tangent`, bordered by the tangent row, so regular at a fold;
    it moves t and the dashpots with the shape, as that system does), until the correction's RMS, weighted by
    the integrator's atol + rtol |Y|, is below PROJECTION_TOL. Y unchanged where a correction cannot be
    evaluated or does not shrink (the integrator's own state then stands)."""
    Y_p, size = np.array(Y, dtype=float), np.inf
    for _ in range(PROJECTION_ITERATIONS):
        try:
            correction = leg.tangent(Y_p)[1]
        except (InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
            return np.array(Y, dtype=float)
        new_size = float(np.sqrt(np.mean((correction / (atol + rtol * np.abs(Y_p))) ** 2)))
        if not new_size < size:
            return np.array(Y, dtype=float)
        Y_p, size = Y_p + correction, new_size
        if size <= PROJECTION_TOL:
            break
    return Y_p


def bracketed_root(f, a: float, b: float) -> float:
    """Brent's root of f on [a, b] to roundoff; where f's values at the ends (re-evaluated on a dense output,
    or with a warm-started eigensolver) no longer differ in sign, the end nearer to zero."""
    fa, fb = f(a), f(b)
    if not (np.isfinite(fa) and np.isfinite(fb)) or fa * fb > 0:
        return a if np.isfinite(fa) and (not np.isfinite(fb) or abs(fa) <= abs(fb)) else b
    if fa == 0 or fb == 0:
        return a if fa == 0 else b
    return brentq(f, a, b, xtol=1e-15 * max(1.0, abs(b)), rtol=4 * np.finfo(float).eps)


def _safe(fn, fallback=np.nan):
    """``fn`` returning ``fallback`` where the state cannot be evaluated: an event function then reads no
    crossing (NaN), a step guard accepts (True, the events decide)."""
    def value(*args):
        try:
            return fn(*args)
        except (InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
            return fallback
    return value


def _integrate(rhs, Y0, s_max, rtol, atol, events, accept=None, project=None):
    """RK45 in s from 0, step by step, to the first root of ``events`` ((function, direction, name), located by
    Brent on the step's dense output) or s_max: (reason, s_end, message, path). ``accept(Y_old, Y_new)``: a
    step it refuses is taken again with a quarter of its length. ``project(Y)``: each accepted step's end
    without a root is replaced by it and the integrator restarted there (with its proposed next step)."""
    path = _Path()
    solver = _rk(rhs, 0.0, Y0, s_max, rtol, atol, None)
    g_prev = [fn(0.0, Y0) for fn, _, _ in events]
    reason, s_end, message = "stop", s_max, ""
    while True:
        s_old, Y_old = solver.t, solver.y.copy()
        try:
            solver.step()
        except _LegFailed as exc:
            # a trial stage left the admissible set: the same point again with a quarter of the step
            h = 0.25 * float(getattr(solver, "h_abs", 0.0) or 0.0)
            if not h > 1e-14 * max(1.0, s_old):
                reason, s_end, message = "failed", s_old, str(exc)
                break
            solver = _rk(rhs, s_old, Y_old, s_max, rtol, atol, h)
            continue
        if solver.status == "failed":
            reason, s_end, message = "failed", s_old, "the arclength integrator failed"
            break
        if accept is not None and not accept(Y_old, solver.y):
            h = 0.25 * (solver.t - s_old)
            if h > 1e-14 * max(1.0, s_old):
                solver = _rk(rhs, s_old, Y_old, s_max, rtol, atol, h)
                continue
        dense = solver.dense_output()
        path.add(s_old, solver.t, dense)
        g_new = [fn(solver.t, solver.y) for fn, _, _ in events]
        first = None
        for k, (fn, direction, name) in enumerate(events):
            a, b = g_prev[k], g_new[k]
            if not (np.isfinite(a) and np.isfinite(b)):
                continue
            if (direction < 0 and a > 0 >= b) or (direction > 0 and a < 0 <= b):
                root = bracketed_root(lambda x: fn(x, dense(x)), s_old, solver.t) if a != 0 else s_old
                if first is None or root < first[0]:
                    first = (root, name)
        if first is not None:
            s_end, reason = first
            break
        if solver.status == "finished":
            s_end = solver.t
            break
        if project is not None:
            Y_p = project(solver.y)
            if not np.array_equal(Y_p, solver.y):
                h = min(float(getattr(solver, "h_abs", 0.0) or 0.0), s_max - solver.t) or None
                solver = _rk(rhs, solver.t, Y_p, s_max, rtol, atol, h)
                g_new = [fn(solver.t, Y_p) for fn, _, _ in events]
        g_prev = g_new
    return reason, s_end, message, path

def _rk(rhs, s0, Y0, s_max, rtol, atol, first_step):
    from scipy.integrate import RK45

    kw = {} if first_step is None else {"first_step": first_step}
    return RK45(rhs, s0, Y0, s_max, rtol=rtol, atol=atol, **kw)


class _Path:
    """The leg's dense output, piece by piece (one per accepted step): s -> [y, t]."""

    def __init__(self):
        self.pieces = []

    def add(self, s0, s1, dense) -> None:
        self.pieces.append((s0, s1, dense))

    def __call__(self, s: float) -> np.ndarray:
        ends = [p[1] for p in self.pieces]
        k = min(int(np.searchsorted(ends, s)), len(self.pieces) - 1)
        return self.pieces[k][2](s)

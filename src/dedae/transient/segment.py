"""One IDA segment: the DAE integrated from a consistent state, one step at a time, with its event functions.

A run is a chain of segments (as thevenin runs one IDA per experiment step): each starts at a consistent state
(the inflated balloon, or a landed one after a snap-through) and ends at an event, the end time or a failure.
Between two returned steps an output is the cubic Hermite interpolant of the two points (IDA's own interpolation
would evaluate every event function at each output), re-solved onto the equilibrium by one Newton step.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from dedae.model.material import InadmissibleState
from dedae.static.continuation import fold_by_extrapolation
from dedae.transient.dae import BalloonDAE
from dedae.transient.events import DIRECTIONS, N_EVENTS, EventSettings, event_values
from dedae.transient.ida_messages import route_messages_to_log
from dedae.transient.step_growth import apply_step_growth


def hermite(a, b, t):
    """Cubic Hermite interpolation at t between (t_a, y_a, y'_a) and (t_b, y_b, y'_b): fourth-order local
    accuracy from the two points IDA returned around t."""
    ta, ya, pa = a
    tb, yb, pb = b
    h = tb - ta
    s = (t - ta) / h
    return ((1 + 2 * s) * (1 - s) ** 2 * ya + s * (1 - s) ** 2 * h * pa
            + s * s * (3 - 2 * s) * yb + s * s * (s - 1) * h * pb)


#: A step is kept to this fraction of the time left to a fold as the last two steps' fold indicators predict it.
#: Near a fold the indicator falls as the square root of the time left (a saddle-node: its square is linear in t),
#: so a step bounded this way ends before the fold and the fold event's threshold is met at a step's end: an IDA
#: step, like a step of the arclength leg (transient/fold.py), could otherwise carry the state across a fold pair
#: narrower than the step, the indicator dipping through zero and back inside it. The bound also sets the fold
#: time's accuracy: the state's derivatives grow like (t_f - t)^(1/2 - k) on the approach, where IDA's local error
#: estimate, from past steps, lags behind, and the fold time is most sensitive to the error made there. On fig. 7b
#: (a slow relaxation into its fold) a step of half the time left, from a fall to 4 thresholds, put the fold at
#: t = 4.410959 at rtol 1e-5 (80 cells; 4.411117 converged) and Richardson 40/80 at 4.410647 (references 4.41082);
#: a quarter of the time left, from the segment's start, 4.411104 and 4.410837, with about as many steps (fig. 7b
#: 430 against 425, the fig. 12 ramps K = 0.5 and 1 1,147 and 1,061 against 1,421 and 1,087, S1 348 against 346;
#: a tenth cost 20-30% more steps for no better fold time).
FOLD_APPROACH = 0.25
#: ... once the indicator is below this multiple of the fold event's threshold: 20 thresholds are the indicator's
#: value at the segment's start (the threshold is FOLD_FRACTION of it), so the bound holds wherever the indicator
#: has fallen; far from a fold the predicted time left is long and IDA's own error control is the bound
FOLD_NEAR = 20.0


def time_to_fold(t_a: float, lam_a: float, t_b: float, lam_b: float) -> float:
    """The time from ``t_b`` at which lambda^2, linear in t through (t_a, lam_a) and (t_b, lam_b), reaches zero;
    inf where the indicator does not fall (or is not positive)."""
    if not (t_b > t_a and lam_b > 0.0 and lam_a > lam_b):
        return np.inf
    return fold_by_extrapolation((t_a, t_b), (lam_a, lam_b)) - t_b


class EventFunction:
    """IDA's event function of a segment: the five event values at each state IDA asks about, and the
    history of the fold indicator (time, value), from which the segment reads the indicator at its steps'
    ends (FOLD_APPROACH)."""

    def __init__(self, dae: BalloonDAE, settings: EventSettings):
        self.dae = dae
        self.settings = settings
        self.history: list[tuple[float, float]] = []
        self._buf = np.empty(N_EVENTS)
        self.terminal = [False] * N_EVENTS
        self.direction = list(DIRECTIONS)

    def __call__(self, t, y, yp, out):
        dae = self.dae
        q, z1, z2 = dae.split(y)
        try:
            vals, ind, _ = event_values(dae.membrane, dae.gas, q, z1, z2, dae.voltage(t), self.settings, self._buf)
            out[:] = vals
            self.history.append((float(t), ind))
            if len(self.history) > 64:
                del self.history[:32]
        except (InadmissibleState, ValueError, np.linalg.LinAlgError):
            out[:] = np.nan


@dataclass(frozen=True)
class Step:
    """What one IDA step returned: the point (t, y, y'), IDA's status (0 a step, 2 an event, 1 tstop,
    < 0 a failure, with its message), the events that fired and the segment's evaluation counts so far."""

    t: float
    y: np.ndarray
    yp: np.ndarray
    status: int
    message: str
    fired: np.ndarray
    nfev: int
    njev: int
    repeat: bool = False  # IDA returned its current point again (after an event return): no step

    @property
    def failed(self) -> bool:
        return self.status < 0

    @property
    def at_event(self) -> bool:
        return self.status == 2


def linear_solver_for(choice: str, dae: BalloonDAE) -> str:
    """The linear solver a segment uses: ``choice``, or for ``auto`` dense up to DENSE_MAX_STATES states."""
    if choice != "auto":
        return choice
    return "dense" if dae.small else "sparse"


def make_ida(dae: BalloonDAE, eventsfn, rtol: float, atol: float, linear_solver: str):
    """The IDA solver of a segment, with the DAE's analytic Jacobian for ``linear_solver`` (sparse, dense or band:
    ``auto`` is resolved by :func:`linear_solver_for` first)."""
    import sksundae as sun

    common = dict(algebraic_idx=dae.layout.algebraic, rtol=rtol, atol=dae.absolute_tolerances(rtol, atol), eventsfn=eventsfn,
                  num_events=N_EVENTS, max_num_steps=100000)
    if linear_solver == "sparse":
        def jacfn(tt, yy, yyp, res, cj, JJ):
            dae.jacobian_csc(tt, yy, cj, JJ)

        with warnings.catch_warnings():  # sksundae notes that our analytic jacfn replaces its own approximation
            warnings.simplefilter("ignore", UserWarning)
            return sun.ida.IDA(dae.residual, linsolver="sparse", sparsity=dae.sparsity, jacfn=jacfn, **common)

    def dense_jac(tt, yy, yyp, res, cj, JJ):
        dae.jacobian_dense(tt, yy, cj, JJ)

    if linear_solver == "band":
        return sun.ida.IDA(dae.residual, linsolver="band", lband=dae.lband, uband=dae.uband, jacfn=dense_jac, **common)
    return sun.ida.IDA(dae.residual, linsolver="dense", jacfn=dense_jac, **common)


class Segment:
    """One IDA solve from a consistent state (t0, y0, y0'), advanced by :meth:`advance`; IDA stops at each of the
    voltage program's breakpoints (where dphi/dt jumps) rather than stepping across. Its step grows by the
    rule of :mod:`dedae.transient.step_growth` (``step_growth``: whether that rule is set, else IDA's own)."""

    def __init__(self, dae: BalloonDAE, events: EventFunction, rtol: float, atol: float, linear_solver: str,
                 t0: float, y0, yp0, t_end: float, breakpoints=()):
        self.dae = dae
        self.events = events
        self.t_end = t_end
        self.breakpoints = sorted(b for b in breakpoints if 0 < b < t_end)
        self.linear_solver = linear_solver_for(linear_solver, dae)
        self.solver = make_ida(dae, events, rtol, atol, self.linear_solver)
        self.solver.init_step(t0, y0, yp0)
        route_messages_to_log(self.solver)  # SUNDIALS' messages to the debug log, not the user's stdout
        self.step_growth = apply_step_growth(self.solver)
        self.t = t0
        self.last = (t0, y0, yp0)  # the last point returned: outputs between it and the next are interpolated
        self.indicator_at: tuple[float, float] | None = None  # (t, indicator) at the last accepted step
        self.fold_bound = np.inf  # no step beyond this time (FOLD_APPROACH)

    def advance(self) -> Step:
        """One IDA step."""
        t_next = self.t_end
        for b in self.breakpoints:
            if self.t < b < t_next:
                t_next = b
                break
        if self.t < self.fold_bound < t_next:
            t_next = self.fold_bound
        r = self.solver.step(self.t_end, method="onestep", tstop=t_next)
        fired = np.asarray(r.i_events)[-1] if r.i_events is not None else np.zeros(N_EVENTS)
        t = float(r.t)
        return Step(t, np.array(r.y, dtype=float), np.array(r.yp, dtype=float), int(r.status), str(r.message),
                    fired, int(r.nfev), int(r.njev), repeat=int(r.status) == 0 and t <= self.t)

    def accept(self, step: Step) -> None:
        """The step's point becomes the segment's current one (after its outputs were taken)."""
        self.t = step.t
        self.last = (step.t, step.y, step.yp)
        lam = self._indicator_at(step.t)
        if lam is None:
            return
        near = lam < FOLD_NEAR * self.events.settings.fold_threshold
        if self.indicator_at is not None and near:
            left = time_to_fold(*self.indicator_at, step.t, lam)
            self.fold_bound = step.t + FOLD_APPROACH * left if np.isfinite(left) else np.inf
        else:
            self.fold_bound = np.inf
        self.indicator_at = (step.t, lam)

    def _indicator_at(self, t: float) -> float | None:
        """The indicator IDA's event function computed at ``t`` (it evaluates every step's end), if finite."""
        for tt, lam in reversed(self.events.history):
            if tt == t:
                return lam if np.isfinite(lam) else None
        return None

    def interpolate(self, step: Step, t: float) -> np.ndarray:
        """The state at t between the segment's last point and ``step`` (cubic Hermite)."""
        return hermite(self.last, (step.t, step.y, step.yp), t)

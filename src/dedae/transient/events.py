"""The events of a transient run, as a table of specs: what each watches, which way, and what it does.

Each event is a continuous function of the state whose zero IDA locates (docs/numerics.md):

    snap_through      indicator - threshold      falling (smallest eigenvalue of the Hessian of G)
    hoop_compression  min over cells of sigma2   both ways (wrinkling onset; rising: hoop_release)
    breakdown         max true field - E_b       rising
    gent_lock         max I/J - lock fraction    rising
    slack             min over cells of sigma1   falling (meridional tension lost)

The fold is handled by the run (a landing and a restart); the others are *state events*: recorded, and ending
the run when their action is ``stop``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from dedae.model.material import PointResponse
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import IndicatorWarmStart, indicator

FOLD, HOOP, BREAKDOWN, LOCK, SLACK = range(5)
N_EVENTS = 5


@dataclass
class EventSettings:
    fold_threshold: float = 0.0  # absolute, in indicator units; reset at each (re)start
    breakdown_field: float | None = None
    lock_fraction: float = 0.98
    #: the trajectory's last eigenpair: consecutive event evaluations warm-start the indicator
    warm: IndicatorWarmStart = field(default_factory=IndicatorWarmStart)


@dataclass(frozen=True)
class EventSpec:
    """One event: its index in IDA's event vector, the kind recorded (``rising_name`` for an upward crossing
    of a two-way event), the crossing direction IDA watches, where it happened (reference X of the cell that
    triggered it, from the response and the cell kinematics) and its action (``record``, ``stop`` or, for the
    fold, ``jump``) with the status a stop gives."""

    index: int
    name: str
    direction: int
    locate: Callable | None
    action: str
    stop_status: str = ""
    rising_name: str = ""

    def kind(self, crossing: float) -> str:
        return self.rising_name if crossing > 0 and self.rising_name else self.name

    def ends_run(self, crossing: float) -> bool:
        return self.action == "stop" and self.kind(crossing) == self.name


def _argmin_s2(kin, resp: PointResponse, X_mid) -> float:
    return float(X_mid[np.argmin(resp.S[1])])


def _argmin_s1(kin, resp: PointResponse, X_mid) -> float:
    return float(X_mid[np.argmin(resp.S[0])])


def _argmax_lock(kin, resp: PointResponse, X_mid) -> float:
    return float(X_mid[np.argmax(resp.lock)])


def _argmax_field(kin, resp: PointResponse, X_mid) -> float:
    return float(X_mid[np.argmax(kin.l1 * kin.l2)])


def event_table(snap: str = "jump", hoop: str = "record", gent_lock: str = "stop") -> tuple[EventSpec, ...]:
    """The events of a run with the scene's actions, in IDA's order (index = position)."""
    return (
        EventSpec(FOLD, "snap_through", -1, None, snap),
        EventSpec(HOOP, "hoop_compression", 0, _argmin_s2, hoop, "stopped: hoop_compression", "hoop_release"),
        EventSpec(BREAKDOWN, "breakdown", 1, _argmax_field, "stop", "stopped: breakdown"),
        EventSpec(LOCK, "gent_lock", 1, _argmax_lock, gent_lock, "stopped: gent_lock"),
        # meridional tension lost: without a tension-field model the equations are ill-posed beyond
        EventSpec(SLACK, "slack", -1, _argmin_s1, "stop",
                  "stopped: slack (meridional tension lost; no tension-field model)"),
    )


#: the order in which the state events of one step are handled (the first that stops ends the run)
HANDLING_ORDER = (HOOP, SLACK, BREAKDOWN, LOCK)
DIRECTIONS = tuple(s.direction for s in event_table())


def event_values(membrane, gas, q, z1, z2, phi, settings: EventSettings, out=None, with_indicator=True):
    """The five event function values at one state, the indicator and the cell terms."""
    if out is None:
        out = np.empty(N_EVENTS)
    prob = EquilibriumProblem(membrane, gas, phi, z1, z2)
    T = prob.terms(q, hessian=with_indicator)
    ct = T.cells
    s1, s2 = ct.resp.S
    lam = indicator(membrane, T, settings.warm) if with_indicator else np.nan
    out[FOLD] = lam - settings.fold_threshold
    out[HOOP] = np.min(s2)
    E = phi * ct.kin.l1 * ct.kin.l2
    out[BREAKDOWN] = (np.max(E) - settings.breakdown_field) if settings.breakdown_field else -1.0
    out[LOCK] = np.max(ct.resp.lock) - settings.lock_fraction
    out[SLACK] = np.min(s1)
    return out, lam, ct


STATE_EVENTS = (HOOP, BREAKDOWN, LOCK, SLACK)
#: a state-event value this close to zero keeps the side it was on: a restart at (or a hair from) the root IDA
#: just reported is no new crossing
SIDE_TOL = 1e-10


class CrossingSides:
    """Which side of zero each state event's value is on, as far as the run has recorded it: a crossing is
    recorded once, and a new one only after a real sign change back (docs/numerics.md, events).

    The side starts on the "not yet past" side of each event (a state past it at the run's start counts as a
    crossing); it follows IDA's reported roots and the values at each restart (after a jump or an arclength
    leg), and :meth:`update` returns the crossings that are new as IDA's i_events would (-1 falling, +1 rising),
    only those of the event's watched direction."""

    def __init__(self):
        self.side = np.array([1.0 if d <= 0 else -1.0 for d in DIRECTIONS])

    def update(self, values) -> np.ndarray:
        """The new crossings from the state-event values at a state (a restart, a leg's end)."""
        fired = np.zeros(N_EVENTS)
        values = np.asarray(values, dtype=float)
        for k in STATE_EVENTS:
            v = values[k]
            if not np.isfinite(v) or abs(v) <= SIDE_TOL:
                continue
            self._move(k, 1.0 if v > 0 else -1.0, fired)
        return fired

    def accept(self, fired_by_ida) -> np.ndarray:
        """IDA's reported roots, without those that repeat the side already recorded."""
        fired = np.zeros(N_EVENTS)
        for k in STATE_EVENTS:
            c = fired_by_ida[k]
            if c != 0:
                self._move(k, 1.0 if c > 0 else -1.0, fired)
        return fired

    def _move(self, k: int, new: float, fired) -> None:
        if new == self.side[k]:
            return
        self.side[k] = new
        if (new < 0 and DIRECTIONS[k] <= 0) or (new > 0 and DIRECTIONS[k] >= 0):
            fired[k] = new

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


def crossed(before, after) -> np.ndarray:
    """The state events (hoop, breakdown, lock, slack) crossed between two states, as IDA's i_events
    would report them (-1 falling, +1 rising). ``before`` None means the run's start: an event counts
    when the state is already past it. The fold is never reported here: its indicator restarts."""
    fired = np.zeros(N_EVENTS)
    after = np.asarray(after)
    prev = np.full(N_EVENTS, np.nan) if before is None else np.asarray(before)
    for k in (HOOP, BREAKDOWN, LOCK, SLACK):
        if not np.isfinite(after[k]):
            continue
        start = prev[k] if np.isfinite(prev[k]) else (1.0 if DIRECTIONS[k] <= 0 else -1.0)
        if start > 0 >= after[k] and DIRECTIONS[k] <= 0:
            fired[k] = -1
        elif start <= 0 < after[k] and DIRECTIONS[k] >= 0:
            fired[k] = 1
    return fired

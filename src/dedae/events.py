"""Event functions of a run (SPEC.md section 2): snap-through indicator, hoop compression, breakdown,
Gent lock, slackness. Each is a continuous function of the state whose zero IDA locates.

    0  fold:       indicator - threshold          (smallest eigenvalue of the Hessian of G, falling)
    1  hoop:       min over cells of sigma2        (sign change: wrinkling onset / release)
    2  breakdown:  max true field - breakdown_field
    3  gent_lock:  max I/J - lock_fraction
    4  slack:      min over cells of sigma1        (meridional tension lost)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dedae.equilibrium import Frozen, IndicatorWarmStart

FOLD, HOOP, BREAKDOWN, LOCK, SLACK = range(5)
NAMES = ("snap_through", "hoop_compression", "breakdown", "gent_lock", "slack")
N_EVENTS = 5


@dataclass
class EventSettings:
    fold_threshold: float = 0.0  # absolute, in indicator units; reset at each (re)start
    breakdown_field: float | None = None
    lock_fraction: float = 0.98
    #: the trajectory's last eigenpair: consecutive event evaluations warm-start the indicator
    warm: IndicatorWarmStart = field(default_factory=IndicatorWarmStart)


def event_values(membrane, gas, q, z1, z2, phi, settings: EventSettings, out=None, with_indicator=True):
    """The five event function values at one state, the indicator and the cell terms."""
    if out is None:
        out = np.empty(N_EVENTS)
    prob = Frozen(membrane, gas, phi, z1, z2)
    g, K, u, gamma, _, V, ct = prob.terms(q, hessian=with_indicator)
    s1, s2 = ct.resp.S
    indicator = prob.indicator(K, u, gamma, settings.warm) if with_indicator else np.nan
    out[FOLD] = indicator - settings.fold_threshold
    out[HOOP] = np.min(s2)
    E = phi * ct.kin.l1 * ct.kin.l2
    out[BREAKDOWN] = (np.max(E) - settings.breakdown_field) if settings.breakdown_field else -1.0
    out[LOCK] = np.max(ct.resp.lock) - settings.lock_fraction
    out[SLACK] = np.min(s1)
    return out, indicator, ct


DIRECTIONS = (-1, 0, 1, 1, -1)  # the crossings each event watches (IDA's eventsfn.direction)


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


def where(ct, kind: int, X_mid) -> float:
    """Reference position X of the cell that triggered an event."""
    if kind == HOOP:
        return float(X_mid[np.argmin(ct.resp.S[1])])
    if kind == SLACK:
        return float(X_mid[np.argmin(ct.resp.S[0])])
    if kind == LOCK:
        return float(X_mid[np.argmax(ct.resp.lock)])
    return float(X_mid[np.argmax(ct.kin.l1 * ct.kin.l2)])

"""``numerics.extrapolation: richardson``: a run in time on N and on 2N cells, combined to fourth order in X.

The graded grid is a smooth map of uniform cells (discrete/grid.py) and the discrete energy is second order, so
what a run reports has the error expansion c2 h^2 + c4 h^4 + ... in h = 1/N (docs/numerics.md, Richardson).
Two runs on N and 2N cells of the same map cancel the h^2 term:

    f = f_2N + (f_2N - f_N) / 3,

leaving O(h^4) and the time integration's error (about rtol, amplified by at most 5/3). The combined
:class:`~dedae.analyses.result.Result` is the fine run's, with these replaced by their extrapolated values:

* the scalars V, p, phi, pole_stretch and potential at every stored instant both runs have (the output times,
  and the event instants where both runs met the same events in the same order);
* the events' instants (t, phi) and their V, p, pole stretch and potential before and after;
* the critical voltage when it is a snap-through in both runs (a steepest-growth voltage is read off the
  solver's steps, which differ between the runs: it stays the fine run's).

Fields (shapes, stretches, stresses, dashpot stretches) and the stability indicator are the fine run's. Where
the two runs met different events (a fold on one grid only), nothing from the first difference on is
extrapolated and ``info["extrapolation"]`` says so; it also holds the error estimate: the largest
|f - f_2N| / |f| of each scalar over the output times (the fine run's own error, an upper estimate of the
extrapolated one's, docs/numerics.md), |t - t_2N| of each event, and both runs' solver statistics.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.result import Event, Result, SolverStats

#: the grid ratio of the two runs and the order of the term it cancels
REFINEMENT = 2
ORDER = 2
#: how many times a pair whose runs met different events moves one level finer
FINER_LEVELS = 1
#: scalars of a run whose error is smooth in h (fields and the stability indicator are kept as the fine run's)
SCALARS = ("V", "p", "phi", "pole_stretch", "potential")
#: event data with an error smooth in h (an event's X is a cell's midpoint: not extrapolated)
EVENT_KEYS = ("V_before", "V_after", "p_before", "p_after", "pole_stretch_before", "pole_stretch_after",
              "G_before", "G_after", "V", "p")
#: stored instants of the two runs closer than this (relative) are the same output time
SAME_INSTANT = 1e-12


def extrapolate(coarse, fine):
    """Richardson's combination of a value on N cells (``coarse``) and on 2N (``fine``): fourth order."""
    r = float(REFINEMENT ** ORDER)
    return fine + (fine - coarse) / (r - 1.0)


@dataclass(frozen=True)
class Extrapolation:
    """How a run's numbers were extrapolated (``info["extrapolation"]``)."""

    method: str
    cells: tuple  # (N, 2N)
    order: int  # the order of the extrapolated numbers in 1/N
    events_matched: bool  # both runs met the same events in the same order
    extrapolated_until: float | None  # instants before this are extrapolated (None: all)
    note: str
    error_estimate: dict  # per quantity: max |extrapolated - fine| (relative for the scalars)
    coarse_status: str
    coarse_solver: dict
    fine_solver: dict

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["cells"] = list(self.cells)
        return out


class _CoarseObserver(Observer):
    """The coarse run's observer: progress and stop requests go to the run's own observer; checkpoints too
    (what was computed is kept if the run is killed in its first part)."""

    def __init__(self, outer: Observer):
        self.outer = outer

    def step(self, t, t_end, n_events):
        self.outer.step(t, t_end, n_events)

    def checkpoint(self, partial):
        self.outer.checkpoint(partial)

    def should_stop(self):
        return self.outer.should_stop()


def run_extrapolated(scene, run, observer: Observer = SILENT) -> Result:
    """Run ``scene`` with ``run`` (a driver: scene, observer -> Result) on its grid and on the grid of twice the
    cells, and combine the two (module docstring). Where the two runs meet different events (a fold the coarse
    grid resolves differently), the pair moves one level finer, (2N, 4N), once. A run that was interrupted is
    returned as it is."""
    coarse = run(scene, _CoarseObserver(observer))
    if coarse.status == "interrupted":
        return not_extrapolated(coarse, "interrupted in the run on the coarse grid: nothing extrapolated")
    for level in range(1 + FINER_LEVELS):
        fine = run(dataclasses.replace(scene, grid=scene.grid.refined(REFINEMENT ** (level + 1))), observer)
        if fine.status == "interrupted":
            return not_extrapolated(fine, "interrupted in the run on the fine grid: nothing extrapolated")
        if _agreement(coarse, fine).matched or level == FINER_LEVELS:
            break
        skipped = coarse
        coarse = fine
    result = combine(coarse, fine)
    if level:
        note = (f"the runs on {len(skipped.X) - 1} and {len(coarse.X) - 1} cells met different events: "
                f"extrapolated from {len(coarse.X) - 1} and {len(fine.X) - 1} cells")
        record = result.info["extrapolation"]
        record["note"] = "; ".join(n for n in (note, record["note"]) if n)
        result = dataclasses.replace(result, solver=_summed(skipped.solver, result.solver))
    return result


def _summed(a: SolverStats, b: SolverStats) -> SolverStats:
    """The cost of two runs: their counts and wall times added (the linear solver and details of ``b``)."""
    return SolverStats(steps=a.steps + b.steps, residual_evals=a.residual_evals + b.residual_evals,
                       jacobian_evals=a.jacobian_evals + b.jacobian_evals, wall_s=a.wall_s + b.wall_s,
                       linear_solver=b.linear_solver, extra=dict(b.extra))


def not_extrapolated(result: Result, note: str) -> Result:
    """``result`` as it is, its info saying why nothing was extrapolated."""
    return dataclasses.replace(result, info={**result.info, "extrapolation": {"method": "richardson",
                                                                              "note": note}})


def _matching_entries(coarse: Result, fine: Result, outputs_only: bool):
    """Index pairs (into fine.t, into coarse.t) of the same stored instant: the k-th occurrence of an output time
    in one run with the k-th in the other (t = 0 is stored twice, before and after the switch-on), and, unless
    ``outputs_only``, the k-th event instant with the k-th (a jump stores two states at its instant); and which
    pairs are output times (an instant both runs stored)."""
    tf, tc = np.asarray(fine.t, float), np.asarray(coarse.t, float)
    scale = max(1.0, float(np.max(np.abs(tf))) if len(tf) else 1.0)
    key_f = np.round(tf / (SAME_INSTANT * scale)).astype(np.int64)
    key_c = np.round(tc / (SAME_INSTANT * scale)).astype(np.int64)
    common = np.intersect1d(key_f, key_c)
    on_f, on_c = np.isin(key_f, common), np.isin(key_c, common)
    pairs_f, pairs_c, output = [], [], []
    for k in common:  # occurrences in order
        i_f, i_c = np.flatnonzero(key_f == k), np.flatnonzero(key_c == k)
        n = min(len(i_f), len(i_c))
        pairs_f += list(i_f[:n])
        pairs_c += list(i_c[:n])
        output += [True] * n
    if not outputs_only:
        rest_f, rest_c = np.flatnonzero(~on_f), np.flatnonzero(~on_c)
        if len(rest_f) == len(rest_c):
            pairs_f += list(rest_f)
            pairs_c += list(rest_c)
            output += [False] * len(rest_f)
    order = np.argsort(pairs_f, kind="stable")
    return (np.asarray(pairs_f, int)[order], np.asarray(pairs_c, int)[order],
            np.asarray(output, bool)[order])


def _first_difference(coarse: Result, fine: Result) -> int:
    """Index of the first event where the two runs differ in kind (len when they agree throughout)."""
    kc, kf = [e.kind for e in coarse.events], [e.kind for e in fine.events]
    n = min(len(kc), len(kf))
    for i in range(n):
        if kc[i] != kf[i]:
            return i
    return n


def _extrapolated_event(c: Event, f: Event) -> Event:
    data = dict(f.data)
    for key in EVENT_KEYS:
        a, b = c.data.get(key), f.data.get(key)
        if _is_number(a) and _is_number(b):
            data[key] = float(extrapolate(float(a), float(b)))
    t = float(extrapolate(c.t, f.t)) if math.isfinite(c.t) and math.isfinite(f.t) else f.t
    return Event(f.kind, t, float(extrapolate(c.phi, f.phi)), data)


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class _Agreement:
    """Where two runs agree: their events up to ``first_difference`` (an index), instants before ``until``."""

    first_difference: int
    matched: bool
    until: float
    note: str


def _agreement(coarse: Result, fine: Result) -> _Agreement:
    first = _first_difference(coarse, fine)
    matched = (first == len(coarse.events) == len(fine.events)) and coarse.status == fine.status
    if first < len(coarse.events) or first < len(fine.events):
        differing = coarse.events[first:first + 1] + fine.events[first:first + 1]
        until = float(min(e.t for e in differing))
        which = differing[0]
        return _Agreement(first, matched, until,
                          f"the runs on {len(coarse.X) - 1} and {len(fine.X) - 1} cells differ from event {first + 1} "
                          f"on ({which.kind} at t = {which.t:.6g} on one grid only): nothing from t = {until:.6g} "
                          "on is extrapolated")
    note = "" if coarse.status == fine.status else \
        f"the runs ended differently ({coarse.status!r} on the coarse grid, {fine.status!r} on the fine)"
    return _Agreement(first, matched, math.inf, note)


def _combined_series(coarse: Result, fine: Result, agree: _Agreement):
    """(t, scalars, error estimate) of the fine run with the paired instants extrapolated."""
    i_f, i_c, at_output = _matching_entries(coarse, fine, outputs_only=not agree.matched)
    tf, tc = np.asarray(fine.t, float), np.asarray(coarse.t, float)
    keep = (tf[i_f] < agree.until) & (tc[i_c] < agree.until)
    i_f, i_c, at_output = i_f[keep], i_c[keep], at_output[keep]
    t = tf.copy()
    t[i_f] = extrapolate(tc[i_c], tf[i_f])
    if np.any(np.diff(t) < 0):  # an extrapolated event instant would pass an output: keep the fine run's
        t = tf.copy()
    scalars, estimate = dict(fine.scalars), {}
    for name in (n for n in SCALARS if n in fine.scalars and n in coarse.scalars):
        f_val, c_val = np.asarray(fine.scalars[name], float), np.asarray(coarse.scalars[name], float)
        new = f_val.copy()
        new[i_f] = extrapolate(c_val[i_c], f_val[i_f])
        scalars[name] = new
        if np.any(at_output):  # at the output times: the same instant in both runs
            j = i_f[at_output]
            rel = np.abs(new[j] - f_val[j]) / np.maximum(np.abs(new[j]), 1e-300)
            estimate[name] = float(np.nanmax(rel)) if np.any(np.isfinite(rel)) else float("nan")
    return t, scalars, estimate


def _combined_events(coarse: Result, fine: Result, agree: _Agreement, estimate: dict) -> tuple:
    events = list(fine.events)
    for i in range(min(agree.first_difference, len(coarse.events), len(fine.events))):
        c_ev, f_ev = coarse.events[i], fine.events[i]
        if not (c_ev.t < agree.until and f_ev.t < agree.until):
            break
        events[i] = _extrapolated_event(c_ev, f_ev)
        if math.isfinite(f_ev.t):
            estimate[f"t_{i + 1}_{f_ev.kind}"] = abs(events[i].t - f_ev.t)
    return tuple(events)


def _combined_critical(coarse: Result, fine: Result, agree: _Agreement):
    c, f = coarse.critical, fine.critical
    if not (c and f and c.get("kind") == f.get("kind") == "snap_through"
            and max(c.get("t", math.inf), f.get("t", math.inf)) < agree.until):
        return f
    out = dict(f)
    for key in ("t", "phi", "V"):
        if _is_number(f.get(key)) and _is_number(c.get(key)):
            out[key] = float(extrapolate(c[key], f[key]))
    return out


def combine(coarse: Result, fine: Result) -> Result:
    """The fine run with its scalars, events and snap-through critical voltage extrapolated (module docstring)."""
    agree = _agreement(coarse, fine)
    t, scalars, estimate = _combined_series(coarse, fine, agree)
    events = _combined_events(coarse, fine, agree, estimate)
    record = Extrapolation(
        method="richardson", cells=(len(coarse.X) - 1, len(fine.X) - 1), order=2 * ORDER,
        events_matched=bool(agree.matched), extrapolated_until=None if math.isinf(agree.until) else agree.until,
        note=agree.note, error_estimate=estimate, coarse_status=coarse.status,
        coarse_solver=dataclasses.asdict(coarse.solver), fine_solver=dataclasses.asdict(fine.solver))
    return dataclasses.replace(fine, t=t, scalars=scalars, events=events,
                               critical=_combined_critical(coarse, fine, agree),
                               solver=_summed(coarse.solver, fine.solver),
                               info={**fine.info, "extrapolation": record.as_dict()})

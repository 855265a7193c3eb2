"""The critical voltage of a ramp: the first snap-through, or else the steepest voltage-driven growth.

Under a ramp with viscosity a fold can be missed narrowly: the volume then grows very fast but continuously,
with no equilibrium lost and no jump to record. Both kinds are reported, labelled (docs/model.md), so that a
ramp-rate study has one well-defined number per case.
"""

from __future__ import annotations

import numpy as np

from dedae.analyses.recorder import Recorder


def critical_from_history(rec: Recorder) -> dict | None:
    """Ramps: the run's critical voltage (docs/model.md): the earlier of the first snap-through and the first
    voltage-driven growth episode, labelled ``steepest_growth`` (max dV/dphi of that episode).

    Growth episodes are the prominent peaks of dV/dt (prominence >= half the height). An episode is
    voltage-driven when the Maxwell stress at the pole is a fair share of the elastic one,
    phi^2 l_pole^2 >= 0.05, and the voltage rises over it; this sets aside the creep of the inflation,
    which under a slow ramp happens at phi ~ K t_v with dV/dphi = (dV/dt)/K large but nothing to do with
    the voltage (an episode under a falling voltage is not voltage-driven either).
    ``sharpness`` is the episode's dV/dphi over the mean dV/dphi since the start of the run: near 1 the
    "critical voltage" marks a gradual rise (no instability), tens for a near-miss of a fold.
    A fold with no stable landing (runaway) counts as the snap-through. When such a creep episode
    accelerated (its dV/dt peak above both 1 and 1.2 times the first step's: the balloon crept over a pressure
    hump, p0 above the long-time peak) before the critical voltage, the result says so (``after_creep_growth_t``/``_phi``):
    that critical voltage belongs to the state beyond the hump."""
    snap = _first_loss(rec)
    growth, creep = _growth_episodes(rec)
    # growth that culminates in a fold (dV/dt ~ 1/sqrt(t* - t) just before it) belongs to the snap
    crit = snap if snap is not None and (growth is None or growth["phi"] >= snap["phi"] - 2e-3) else growth
    if crit is not None and creep is not None and creep["t"] < crit["t"]:
        # the creep alone carried the balloon past a pressure hump first (p0 above the long-time peak):
        # this critical voltage belongs to the state beyond it
        crit = {**crit, "after_creep_growth_t": creep["t"], "after_creep_growth_phi": creep["phi"]}
    return crit


def _first_loss(rec: Recorder) -> dict | None:
    """The first snap-through of the run after t = 0; a fold with no stable landing (runaway, or a landing
    not found) is still where stability was lost."""
    lost = [e for e in rec.events if e.kind in ("snap_through", "runaway", "landing_failed") and e.t > 0]
    if not lost:
        return None
    e = lost[0]
    snap = {"kind": "snap_through", "t": e.t, "phi": e.phi,
            "V": e.data.get("V_before", float(rec.step_V[-1]) if rec.step_V else float("nan"))}
    if e.kind == "runaway":
        snap["landing"] = "none (runaway)"
    elif e.kind == "landing_failed":
        snap["landing"] = "not found (descent did not converge)"
    return snap


def _growth_episodes(rec: Recorder):
    """(the first voltage-driven growth episode, the first accelerating creep before it) of the step history,
    each a dict or None (see critical_from_history)."""
    from scipy.signal import find_peaks

    t, V, L = np.array(rec.step_t), np.array(rec.step_V), np.array(rec.step_pole)
    # the voltage of each step (a table or a ramp held at phi_end is not rate * t); dV/dphi over the step
    P = np.array(rec.step_phi)
    creep = None
    if len(t) < 3:
        return None, None
    dt = np.diff(t)
    ok = dt > 0
    for e in (e for e in rec.events if e.kind == "snap_through" and e.t > 0):
        eps = 1e-9 * max(1.0, abs(e.t))  # a jump is an event, not growth: drop the step intervals spanning one
        ok &= ~((t[:-1] <= e.t + eps) & (t[1:] >= e.t - eps))
    dV = np.diff(V)[ok]
    slope = dV / dt[ok]
    tmid = 0.5 * (t[1:][ok] + t[:-1][ok])
    lmid = 0.5 * (L[1:][ok] + L[:-1][ok])
    pmid = 0.5 * (P[1:][ok] + P[:-1][ok])
    dphi = np.diff(P)[ok]
    padded = np.concatenate([[0.0], slope])
    peaks, props = find_peaks(padded, prominence=0.0)
    for pk, pr in zip(peaks, props["prominences"]):
        i = pk - 1
        phi_i = pmid[i]
        if not (padded[pk] > 0 and pr >= 0.5 * padded[pk]):
            continue
        if phi_i * phi_i * lmid[i] ** 2 >= 0.05 and dphi[i] > 0:  # while the voltage rises
            growth = {"kind": "steepest_growth", "t": float(tmid[i]), "phi": float(phi_i),
                      "V": float(np.interp(tmid[i], t, V)), "dV_dphi": float(dV[i] / dphi[i])}
            # against the mean growth since the start: ~1 is a gradual rise, not an instability
            mean = (growth["V"] - V[0]) / max(phi_i - P[0], 1e-300)
            growth["sharpness"] = float(growth["dV_dphi"] / mean) if mean > 0 else float("inf")
            return growth, creep
        if creep is None and pk > 1 and padded[pk] > max(1.0, 1.2 * slope[0]):  # creep that accelerates
            creep = {"t": float(tmid[i]), "phi": float(phi_i), "V": float(np.interp(tmid[i], t, V))}
    return None, creep


def settled_critical(rec: Recorder, phi_now: float) -> dict | None:
    """The critical voltage once later data can no longer change it: a snap-through, or a growth episode
    whose dV/dt has already fallen to half its peak (its prominence can only grow) and that is 2e-3 in phi
    behind, so no fold right after it can claim it (see critical_from_history)."""
    crit = critical_from_history(rec)
    if crit is None:
        return None
    if crit["kind"] == "snap_through" or phi_now > crit["phi"] + 2e-3:
        return crit
    return None

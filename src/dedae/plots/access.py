"""Reading results for plots: arrays by name, output times, events and the stored states around each jump.

Works on :class:`dedae.analyses.result.Result` objects and on anything with the same attributes.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

import numpy as np

from dedae.plots.common import SYM_PHI, SYM_T


def no_data(ax, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize="large", color="0.4")


def fmt(v: float) -> str:
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    return f"{v:.4g}"


def array(d: Any, name: str):
    """Array ``name`` from a dict-like or attribute holder, as float/bool numpy array, or None."""
    if d is None:
        return None
    if isinstance(d, dict):
        v = d.get(name)
    else:
        v = getattr(d, name, None)
    if v is None:
        return None
    return np.asarray(v)


def scalar(result, name: str):
    v = (result.scalars or {}).get(name)
    if v is None:
        return None
    v = np.asarray(v, dtype=float).reshape(-1)
    return v


def output_times(result) -> np.ndarray:
    return np.asarray(result.t, dtype=float).reshape(-1)


def n_out(result) -> int:
    return int(len(output_times(result)))


def events_of(result, kind: str | None = None) -> list:
    evs = list(result.events or ())
    if kind is None:
        return evs
    return [e for e in evs if getattr(e, "kind", None) == kind]


def event_data(ev) -> dict:
    return dict(getattr(ev, "data", None) or {})


def valid_index(i, n: int):
    try:
        i = int(i)
    except (TypeError, ValueError):
        return None
    if i < 0:
        i += n
    return i if 0 <= i < n else None


def jump_indices(result, ev) -> tuple[int | None, int | None]:
    """Indices into ``result.t`` of the stored states just before and just after a snap-through.

    Uses ``index_before`` / ``index_after`` when the event carries them; otherwise the stored states at the event
    instant closest in V to ``V_before`` / ``V_after``; otherwise the last state before and first after the event.
    """
    t = output_times(result)
    n = len(t)
    if n == 0:
        return None, None
    d = event_data(ev)
    ib = valid_index(d.get("index_before"), n) if "index_before" in d else None
    ia = valid_index(d.get("index_after"), n) if "index_after" in d else None
    if ib is not None and ia is not None:
        return ib, ia
    V = scalar(result, "V")
    te = float(ev.t)
    scale = max(abs(float(t[-1] - t[0])), abs(te), 1.0)
    near = np.flatnonzero(np.abs(t - te) <= 1e-9 * scale)
    if V is not None and len(near) >= 2 and "V_before" in d and "V_after" in d:
        if ib is None:
            ib = int(near[np.argmin(np.abs(V[near] - float(d["V_before"])))])
        if ia is None:
            ia = int(near[np.argmin(np.abs(V[near] - float(d["V_after"])))])
        if ib != ia:
            return min(ib, ia), max(ib, ia)
    if ib is None:
        ib = int(np.searchsorted(t, te, side="right") - 1)
        if len(near):
            ib = int(near[0])
        ib = min(max(ib, 0), n - 1)
    if ia is None:
        ia = ib + 1
        if ia >= n:
            ia = None
    return ib, ia


def jump_pairs(result) -> list[tuple[Any, int | None, int | None]]:
    return [(ev, *jump_indices(result, ev)) for ev in events_of(result, "snap_through")]


def segments(n: int, breaks: Iterable[tuple[int | None, int | None]]) -> list[np.ndarray]:
    """Index ranges 0..n-1 cut so that no solid line joins a before-state to its after-state."""
    cut_after = set()
    for ib, ia in breaks:
        if ib is None or ia is None or ia <= ib:
            continue
        cut_after.add(ib)
        cut_after.add(ia - 1)
    segs, start = [], 0
    for i in sorted(cut_after):
        if 0 <= i < n - 1:
            segs.append(np.arange(start, i + 1))
            start = i + 1
    segs.append(np.arange(start, n))
    return [s for s in segs if len(s)]


def plot_series(ax, x, y, breaks, color, label=None, lw=1.6):
    """x-y line broken at the jumps; single points drawn as markers."""
    first = True
    for seg in segments(len(x), breaks):
        kw = dict(color=color, lw=lw, label=label if first else None)
        if len(seg) == 1:
            kw.update(marker="o", ms=4, ls="none")
        ax.plot(x[seg], y[seg], **kw)
        first = False


def jump_values(result, ev, ib, ia, xname: str):
    """(x_before, x_after, V_before, V_after) of a jump, x being 't' or 'phi'."""
    d = event_data(ev)
    V = scalar(result, "V")
    xs = output_times(result) if xname == "t" else scalar(result, "phi")
    x_ev = float(ev.t) if xname == "t" else float(ev.phi)
    xb = float(xs[ib]) if (xs is not None and ib is not None) else x_ev
    xa = float(xs[ia]) if (xs is not None and ia is not None) else x_ev
    Vb = float(d["V_before"]) if "V_before" in d else (float(V[ib]) if V is not None and ib is not None else None)
    Va = float(d["V_after"]) if "V_after" in d else (float(V[ia]) if V is not None and ia is not None else None)
    return xb, xa, Vb, Va


def interp_at(t, y, te):
    if len(t) == 0:
        return None
    if len(t) == 1:
        return float(y[0])
    return float(np.interp(te, t, y))


def label_t(result, i: int) -> str:
    t = output_times(result)
    if result.analysis == "quasistatic":
        phi = scalar(result, "phi")
        if phi is not None and i < len(phi):
            return f"{SYM_PHI} = {fmt(phi[i])}"
    return f"{SYM_T} = {fmt(t[i])}"


def mirror(x, z):
    x = np.asarray(x, dtype=float).reshape(-1)
    z = np.asarray(z, dtype=float).reshape(-1)
    return np.concatenate([-x[::-1], x]), np.concatenate([z[::-1], z])

"""Figures of a run (the paper's figs. 4-17), drawn from :class:`dedae.analyses.result.Result` objects.

One function per figure kind; each takes results (not files), draws on the caller's axes (``ax=``) or on a new
figure, writes it when given a ``path`` (format from the suffix: png, pdf, svg; ``dpi`` for rasters) and
returns the :class:`matplotlib.figure.Figure`, so that a panel can be composed into a figure of one's own::

    fig, (a, b) = plt.subplots(1, 2)
    plot_volume_time(result, ax=a)
    plot_shapes(result, ax=b)

:func:`plot_result` picks the figures that fit a result's analysis and writes them, :func:`plot_archive` does
the same for an archive on disk. Figures made here are built on :class:`matplotlib.figure.Figure` with the Agg
canvas: nothing is registered with pyplot, so no window opens and no global backend is switched. Fonts are left
to matplotlib's style (rcParams); matplotlib is imported inside the functions only.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from dedae.plots.access import (array, events_of, fmt, interp_at, jump_values, label_t,
                                jump_pairs, mirror, n_out, no_data, output_times, plot_series, scalar, segments, valid_index)
from dedae.plots.common import (legend, LABEL_CELL, LABEL_P, LABEL_PHI, LABEL_T, LABEL_V, LABEL_X, LABEL_XREF, LABEL_Z,
                                SYM_PHI, finish, on_axes, palette, release, save)

#: at most this many profiles in one shapes / stress figure (start and end always kept)
MAX_PROFILES = 10

__all__ = [
    "plot_volume_time",
    "plot_shapes",
    "plot_pole_and_xi",
    "plot_stress_profiles",
    "plot_volume_voltage",
    "plot_pv_curves",
    "draw_pv_curves",
    "fold_marks",
    "plot_equilibrium_shapes",
    "plot_result",
    "plot_archive",
]


# --------------------------------------------------------------------------------------------------------------
# figure plumbing


def _finish(ax, result, xlabel, ylabel) -> None:
    """The common dressing of a single-panel figure of one result: labels in words, the scene's parameters as
    the title (never a file name)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(_title(result), fontsize="small")
    ax.grid(alpha=0.3)


# --------------------------------------------------------------------------------------------------------------
# data access


def _spread_indices(result, k: int = 5) -> list[int]:
    """About k stored indices spread evenly in V (so the profiles differ visibly), start and end included."""
    n = n_out(result)
    if n == 0:
        return []
    if n <= k:
        return list(range(n))
    V = scalar(result, "V")
    if V is not None and len(V) == n and np.ptp(V) > 1e-12 * max(1.0, abs(V).max()):
        # monotone envelope in sample order: nearest stored V to each target, ordered by index
        targets = np.linspace(V[0], V[-1], k) if abs(V[-1] - V[0]) > 0.2 * np.ptp(V) else np.linspace(V.min(), V.max(), k)
        idx = {0, n - 1}
        for v in targets[1:-1]:
            idx.add(int(np.argmin(np.abs(V - v))))
    else:
        t = output_times(result)
        idx = {0, n - 1}
        for tv in np.linspace(t[0], t[-1], k)[1:-1]:
            idx.add(int(np.argmin(np.abs(t - tv))))
    return sorted(idx)


def _default_selection(result) -> list[tuple[int, str, Any]]:
    """[(index, linestyle, color-group)]: start, before (solid) / after (dashed) each snap, end."""
    n = n_out(result)
    if n == 0:
        return []
    snaps = [(ev, ib, ia) for ev, ib, ia in jump_pairs(result) if ib is not None or ia is not None]
    sel: list[tuple[int, str, Any]] = []
    if not snaps:
        return [(i, "-", i) for i in _spread_indices(result)]
    snaps = snaps[: max(1, (MAX_PROFILES - 2) // 2)]
    used = set()
    for ev, ib, ia in snaps:
        for i, ls in ((ib, "-"), (ia, "--")):
            if i is not None and i not in used:
                sel.append((i, ls, ("snap", id(ev))))
                used.add(i)
    if 0 not in used:
        sel.insert(0, (0, "-", 0))
        used.add(0)
    if n - 1 not in used:
        sel.append((n - 1, "-", n - 1))
    return sel


def _selection_from(result, idx: Sequence[int]) -> list[tuple[int, str, Any]]:
    n = n_out(result)
    after = {ia for _, ib, ia in jump_pairs(result) if ia is not None}
    out, seen = [], set()
    for i in idx:
        j = valid_index(i, n)
        if j is None or j in seen:
            continue
        seen.add(j)
        out.append((j, "--" if j in after else "-", j))
    return out


def _group_colors(sel) -> dict:
    groups = []
    for _, _, g in sel:
        if g not in groups:
            groups.append(g)
    cols = palette(len(groups))
    return {g: cols[k] for k, g in enumerate(groups)}


def _tag(ls: str, group) -> str:
    if ls == "--":
        return " (after)"
    return " (before)" if isinstance(group, tuple) else ""


def _safe_name(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._+-]+", "_", str(name or "result")).strip("._")
    return s or "result"


# --------------------------------------------------------------------------------------------------------------
# figures


def plot_volume_time(result, path=None, *, ax=None, dpi=None):
    """V against t (figs. 7a-b, 9a, 9d): jumps as dashed vertical segments, hoop-compression onset and the other
    events marked. Returns the Figure (``ax``: draw there; ``path``: also write it)."""
    fig, axes, owned = on_axes(ax)
    ax = axes[0, 0]
    t = output_times(result)
    V = scalar(result, "V")
    if len(t) == 0 or V is None or len(V) == 0:
        no_data(ax)
    else:
        snaps = jump_pairs(result)
        plot_series(ax, t, V, [(ib, ia) for _, ib, ia in snaps], color="C0", label=None)
        for k, (ev, ib, ia) in enumerate(snaps):
            tb, ta, Vb, Va = jump_values(result, ev, ib, ia, "t")
            if Vb is None or Va is None:
                continue
            te = float(ev.t)
            ax.plot([te, te], [Vb, Va], ls="--", color="C0", lw=1.2,
                    label="snap-through (before ●, after ○)" if k == 0 else None)
            ax.plot([te], [Vb], marker="o", ms=4, color="C0")
            ax.plot([te], [Va], marker="o", ms=4, mfc="white", color="C0")
        _mark_events(ax, result, t, V, xname="t")
        legend(ax)
    _finish(ax, result, LABEL_T, LABEL_V)
    return finish(fig, owned, path, dpi)


_EVENT_STYLE = {
    "hoop_compression": dict(marker="v", color="C3", label="hoop compression"),
    "breakdown": dict(marker="X", color="k", label="breakdown"),
    "gent_lock": dict(marker="s", color="C4", label="Gent lock"),
    "slack": dict(marker="d", color="C2", label="slack"),
    "runaway": dict(marker="*", color="C1", label="runaway"),
}


def _mark_events(ax, result, xs, V, xname: str) -> None:
    """Markers on the V curve at the instants of the non-jump events (first of each kind labelled)."""
    seen = set()
    for ev in events_of(result):
        st = _EVENT_STYLE.get(ev.kind)
        if st is None:
            continue
        xe = float(ev.t) if xname == "t" else float(ev.phi)
        at = float(ev.t) if getattr(result, "axis", "t") == "t" else float(ev.phi)  # on the stored axis
        ve = interp_at(output_times(result), V, at)
        if ve is None or not math.isfinite(xe):
            continue
        lab = st["label"] if ev.kind not in seen else None
        seen.add(ev.kind)
        ax.plot([xe], [ve], ls="none", marker=st["marker"], color=st["color"], ms=8, mec="k", mew=0.6,
                label=lab, zorder=5)
        if ev.kind == "hoop_compression" and xname == "t":
            ax.axvline(xe, color=st["color"], lw=0.8, ls=":", zorder=1)


#: the scene parameters a title states, from the run's config: (key, symbol, shown when)
_TITLE_KEYS = (("voltage.phi", r"$\Phi$", lambda c: c.get("voltage.program") == "constant"),
               ("voltage.rate", r"ramp rate $K$",  # a rate means something only in time
                lambda c: c.get("voltage.program") == "ramp" and c.get("analysis") == "transient"),
               ("air.chamber_volume", r"$V_c/R^3$", lambda c: c.get("air.control") == "fixed"),
               ("air.p0", r"$p_0R/\mu H$", lambda c: True),
               ("material.k", r"$k$", lambda c: True))


def _title(result) -> str:
    """The run in words and numbers (analysis, voltage, chamber, share k), not its file name; the status when
    the run did not complete."""
    cfg = getattr(result, "config", None)
    bits = []
    if cfg is not None:
        program = cfg.get("voltage.program")
        bits.append({"constant": "constant voltage", "ramp": "voltage ramp", "table": "voltage table"}.get(program, "")
                    if result.analysis == "transient" else
                    {"quasistatic": "quasi-static path", "curve": "equilibrium curve"}.get(result.analysis, ""))
        for key, sym, shown in _TITLE_KEYS:
            if shown(cfg):
                bits.append(f"{sym} = {fmt(cfg.get(key))}")
    else:  # a Result built without its config: what its info says
        info = result.info or {}
        for key, sym in (("phi", r"$\Phi$"), ("Vc", r"$V_c/R^3$"), ("K", r"$K$"), ("k", r"$k$")):
            v = info.get(key)
            if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
                bits.append(f"{sym} = {fmt(v)}")
    status = getattr(result, "status", "")
    if status and status != "complete":
        bits.append(f"[{status}]")
    return ",  ".join(b for b in bits if b)


def plot_shapes(result, path=None, times=None, *, ax=None, dpi=None):
    """Meridian profiles z(x), mirrored to -x, at a few stored times (figs. 7c-d, 9b-c, 9e-f, 13, 16).

    Default: the start, the states just before (solid) and after (dashed, same colour) each snap-through, and the
    end; without snaps a handful of states spread in volume.  ``times``: the stored states nearest these times
    (phi values on a quasi-static path). Returns the Figure.
    """
    fig, axes, owned = on_axes(ax, figsize=(6.4, 4.6))
    ax = axes[0, 0]
    if True:
        n = n_out(result)
        xs = (result.nodes or {}).get("x")
        zs = (result.nodes or {}).get("z")
        if n == 0 or xs is None or zs is None:
            no_data(ax)
        else:
            xs = np.atleast_2d(np.asarray(xs, dtype=float))
            zs = np.atleast_2d(np.asarray(zs, dtype=float))
            if times is None:
                sel = _default_selection(result)
            else:
                t = output_times(result)
                idx = [int(np.argmin(np.abs(t - float(tv)))) for tv in np.atleast_1d(times)]
                sel = _selection_from(result, idx)
            sel = _cap(sel)
            cols = _group_colors(sel)
            for i, ls, g in sel:
                X, Z = mirror(xs[i], zs[i])
                tag = _tag(ls, g)
                ax.plot(X, Z, ls=ls, color=cols[g], lw=1.5, label=label_t(result, i) + tag)
            ax.axhline(0.0, color="0.5", lw=0.8)
            ax.set_aspect("equal", adjustable="datalim")
            legend(ax, fontsize="x-small", ncol=2 if len(sel) > 5 else 1)
        _finish(ax, result, LABEL_X, LABEL_Z)
    return finish(fig, owned, path, dpi)


def _cap(sel):
    if len(sel) <= MAX_PROFILES:
        return sel
    keep = [sel[0]] + sel[1:-1][: MAX_PROFILES - 2] + [sel[-1]]
    return keep


#: where the second pair of dashpot curves is read: xi1 and xi2 are equal at the pole by symmetry
XI_AWAY_X = 0.5


def plot_pole_and_xi(result, path=None, *, ax=None, dpi=None):
    """Stretch at the pole (spring, solid) and the dashpot stretches over time (fig. 10): at the pole, where
    xi1 = xi2 by symmetry (one curve, two only where they differ), and xi1, xi2 at X = 0.5, where they differ.
    Without branches only the pole stretch is drawn. Returns the Figure."""
    fig, axes, owned = on_axes(ax)
    ax = axes[0, 0]
    t = output_times(result)
    lam = scalar(result, "pole_stretch")
    if lam is None and "l1" in (result.cells or {}):
        lam = np.atleast_2d(np.asarray(result.cells["l1"], dtype=float))[:, 0]
    if len(t) == 0 or lam is None or len(lam) == 0:
        no_data(ax)
    else:
        breaks = [(ib, ia) for _, ib, ia in jump_pairs(result)]
        plot_series(ax, t, lam, breaks, color="C0", label=r"stretch $\lambda$ at the pole")
        xi1, xi2 = _dashpots(result, len(t))
        if xi1 is not None:
            Xm = np.asarray(result.X_mid, dtype=float)
            away = int(np.argmin(np.abs(Xm - XI_AWAY_X)))
            nb = xi1.shape[1]
            cols = palette(nb + 1)[1:] if nb > 1 else ["C1"]
            for b in range(nb):
                tag = f", branch {b + 1}" if nb > 1 else ""
                pole1, pole2 = xi1[:, b, 0], xi2[:, b, 0]
                # the pole cell's midpoint is off the pole: equal to within the line width, one curve
                if np.allclose(pole1, pole2, rtol=1e-2, atol=1e-9):
                    _line(ax, t, pole1, breaks, "--", cols[b], r"$\xi_1 = \xi_2$ at the pole" + tag)
                else:
                    _line(ax, t, pole1, breaks, "--", cols[b], r"$\xi_1$ at the pole" + tag)
                    _line(ax, t, pole2, breaks, ":", cols[b], r"$\xi_2$ at the pole" + tag)
                where = f" at $X$ = {fmt(Xm[away])}" + tag
                _line(ax, t, xi1[:, b, away], breaks, "-.", "C2" if nb == 1 else cols[b], r"$\xi_1$" + where)
                _line(ax, t, xi2[:, b, away], breaks, (0, (1, 1)), "C3" if nb == 1 else cols[b], r"$\xi_2$" + where)
        else:
            ax.text(0.02, 0.97, "hyperelastic: no dashpot", transform=ax.transAxes, va="top", fontsize="small",
                    color="0.4")
        for k, (ev, ib, ia) in enumerate(jump_pairs(result)):
            ax.axvline(float(ev.t), color="0.4", ls="--", lw=0.8, label="snap-through" if k == 0 else None)
        legend(ax)
    _finish(ax, result, LABEL_T, r"stretch $\lambda$, dashpot stretch $\xi$")
    return finish(fig, owned, path, dpi)


def _dashpots(result, n: int):
    """(xi1, xi2) as (n, branches, cells) arrays, or (None, None) without dashpots."""
    br = result.branches or {}
    out = []
    for name in ("xi1", "xi2"):
        a = br.get(name)
        if a is None:
            return None, None
        a = np.asarray(a, dtype=float)
        if a.ndim == 2:
            a = a[:, None, :]
        if a.ndim != 3 or a.shape[0] != n or a.shape[2] == 0:
            return None, None
        out.append(a)
    return out[0], out[1]


def _line(ax, t, y, breaks, ls, color, label):
    """One curve over the stored states, broken at the jumps, labelled once."""
    for seg in segments(len(t), breaks):
        ax.plot(t[seg], y[seg], ls=ls, color=color, lw=1.5, marker="o" if len(seg) == 1 else None, label=label)
        label = None


def plot_stress_profiles(result, path=None, indices=None, *, ax=None, dpi=None):
    """l1, l2, sigma1, sigma2 against X in 2x2 panels (figs. 11, 14, 17) at selected stored indices.

    Default: the states just before (solid) and after (dashed) each snap-through, else a few states spread in
    volume, and the state at the hoop-compression instant (dotted, black: where sigma2 first reaches zero).
    A zero line on the stress panels shows where the hoop stress turns compressive. ``ax``: four axes (2 x 2).
    Returns the Figure.
    """
    fig, axes, owned = on_axes(ax, 2, 2, figsize=(8.0, 6.2), sharex=True)
    n = n_out(result)
    cells = result.cells or {}
    Xm = np.asarray(result.X_mid, dtype=float) if len(np.asarray(result.X)) > 1 else np.zeros(0)
    if indices is None:
        snaps = [(ev, ib, ia) for ev, ib, ia in jump_pairs(result) if ib is not None or ia is not None]
        if snaps:
            sel = [s for s in _default_selection(result) if isinstance(s[2], tuple)]
        else:
            sel = _default_selection(result)
        sel = _cap(sel)
        hoop = hoop_index(result)
        if hoop is not None:
            sel = [x for x in sel if x[0] != hoop] + [(hoop, ":", "hoop")]
    else:
        sel = _cap(_selection_from(result, list(np.atleast_1d(indices))))
    cols = _group_colors(sel)
    cols["hoop"] = "k"
    for ax, name in zip(axes.ravel(), ("l1", "l2", "sigma1", "sigma2")):
        a = cells.get(name)
        if n == 0 or a is None or len(Xm) == 0 or not sel:
            no_data(ax)
        else:
            a = np.atleast_2d(np.asarray(a, dtype=float))
            for i, ls, g in sel:
                if i >= a.shape[0]:
                    continue
                y = a[i]
                x = Xm[: len(y)]
                lab = (label_t(result, i) + " (hoop compression)") if g == "hoop" else label_t(result, i) + _tag(ls, g)
                ax.plot(x, y[: len(x)], ls=ls, color=cols[g], lw=1.4, label=lab)
            if name.startswith("sigma"):
                ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_ylabel(LABEL_CELL[name])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(LABEL_XREF)
    if sel and n:
        legend(axes[0, 0], fontsize="x-small")
    if owned:
        fig.suptitle(_title(result), fontsize="small")
    return finish(fig, owned, path, dpi)


def hoop_index(result) -> int | None:
    """The stored state at the first hoop-compression instant (event instants are stored), or None."""
    evs = events_of(result, "hoop_compression")
    t = output_times(result)
    if not evs or len(t) == 0:
        return None
    ev = evs[0]
    if result.axis == "phi" or not math.isfinite(float(ev.t)):  # a quasi-static path: its phi
        phi = scalar(result, "phi")
        return int(np.argmin(np.abs(phi - float(ev.phi)))) if phi is not None and len(phi) else None
    return int(np.argmin(np.abs(t - float(ev.t))))


def plot_volume_voltage(results, path=None, labels=None, *, ax=None, dpi=None):
    """V against phi for voltage ramps or quasi-static paths (figs. 12, 15), one curve per result, jumps dashed,
    each result's critical voltage (``Result.critical``: the first snap-through or the steepest growth) marked
    by a star and a dotted vertical line. ``labels``: one per result (default: the run's ramp rate or
    analysis in words). Returns the Figure."""
    if not isinstance(results, (list, tuple)):
        results = [results]
    if labels is None:
        labels = [_run_label(r) for r in results]
    labels = list(labels) + [_run_label(r) for r in results[len(labels):]]
    fig, axes, owned = on_axes(ax)
    ax = axes[0, 0]
    cols = palette(len(results))
    drawn = 0
    for k, (res, lab) in enumerate(zip(results, labels)):
        V = scalar(res, "V")
        phi = scalar(res, "phi")
        if V is None or phi is None or len(V) == 0 or len(phi) != len(V):
            continue
        snaps = jump_pairs(res)
        plot_series(ax, phi, V, [(ib, ia) for _, ib, ia in snaps], color=cols[k], label=lab)
        for ev, ib, ia in snaps:
            pb, pa, Vb, Va = jump_values(res, ev, ib, ia, "phi")
            if Vb is None or Va is None:
                continue
            ax.plot([pb, pa], [Vb, Va], ls="--", color=cols[k], lw=1.2)
            ax.plot([pb], [Vb], marker="o", ms=4, color=cols[k])
            ax.plot([pa], [Va], marker="o", ms=4, mfc="white", color=cols[k])
        _mark_critical(ax, res, cols[k])
        _mark_events(ax, res, phi, V, xname="phi")
        drawn += 1
    if not drawn:
        no_data(ax)
    else:
        legend(ax)
    ax.set_xlabel(LABEL_PHI)
    ax.set_ylabel(LABEL_V)
    ax.grid(alpha=0.3)
    if len(results) == 1 and drawn:
        ax.set_title(_title(results[0]), fontsize="small")
    return finish(fig, owned, path, dpi)


def fold_marks(result) -> list[dict]:
    """The pressure folds of a curve result (its 'fold' events): V, p and whether each is a maximum."""
    out = []
    for e in getattr(result, "events", ()) or ():
        if e.kind == "fold" and "V" in e.data and "p" in e.data:
            out.append({"V": float(e.data["V"]), "p": float(e.data["p"]),
                        "maximum": e.data.get("extremum") == "maximum"})
    return out


def _run_label(result) -> str:
    """A legend entry for one run in words: its ramp rate, or what kind of path it is."""
    cfg = getattr(result, "config", None)
    if result.analysis == "quasistatic":
        return "quasi-static"
    if cfg is not None and cfg.get("voltage.program") == "ramp":
        return f"ramp rate $K$ = {fmt(cfg.get('voltage.rate'))}"
    return "run"


def _mark_critical(ax, result, color) -> None:
    """The critical voltage of a ramp or path: a star at (phi_c, V_c), a dotted line, its value in the legend."""
    crit = result.critical or {}
    phi_c, V_c = crit.get("phi"), crit.get("V")
    if phi_c is None or V_c is None or not (math.isfinite(float(phi_c)) and math.isfinite(float(V_c))):
        return
    how = "snap-through" if crit.get("kind") == "snap_through" else "steepest growth"
    ax.axvline(float(phi_c), color=color, ls=":", lw=0.9)
    ax.plot([float(phi_c)], [float(V_c)], marker="*", ms=12, color=color, mec="k", mew=0.6, ls="none", zorder=6,
            label=rf"critical voltage {SYM_PHI}$_c$ = {float(phi_c):.4f} ({how})")


def plot_pv_curves(curves, path=None, gas_lines=(), xlim=None, ylim=None, folds=None, *, ax=None, dpi=None):
    """p against V (figs. 4, 6, 8): stable parts solid, unstable dashed (Curve.stable), slack points omitted;
    gas-law lines p = C/(V+Vc) - p_atm dotted.

    ``curves``: list of (Curve or Curve-like dict, label); a bare Curve/dict (with optional 'label') also works.
    ``gas_lines``: dicts with Vc, C, p_atm (and an optional label).  ``xlim``, ``ylim``: fixed axis ranges
    (default: the curves' data range). ``folds``: per curve, its pressure folds (:func:`fold_marks`), marked
    at their solved-for places. Returns the Figure.
    """
    fig, axes, owned = on_axes(ax, figsize=(6.4, 4.8))
    draw_pv_curves(axes[0, 0], curves, gas_lines, xlim=xlim, ylim=ylim, folds=folds)
    return finish(fig, owned, path, dpi)


def draw_pv_curves(ax, curves, gas_lines=(), xlim=None, ylim=None, colors=None, folds=None) -> int:
    """The p-V drawing of :func:`plot_pv_curves` on an existing axes; returns the number of curves drawn.
    ``folds`` (one list per curve, or None): pressure maxima marked ^, minima v, in the curve's colour."""
    items = []
    for c in curves or ():
        if isinstance(c, tuple) and len(c) == 2:
            items.append(c)
        else:
            lab = c.get("label") if isinstance(c, dict) else getattr(c, "label", None)
            items.append((c, lab))
    cols = list(colors) if colors is not None else palette(len(items))
    drawn = 0
    styles = set()  # the line styles drawn: the legend explains only those
    for k, (c, lab) in enumerate(items):
        V = array(c, "V")
        p = array(c, "p")
        if V is None or p is None:
            continue
        V = np.asarray(V, dtype=float).reshape(-1)
        p = np.asarray(p, dtype=float).reshape(-1)
        m = min(len(V), len(p))
        if m == 0:
            continue
        V, p = V[:m], p[:m]
        stable = array(c, "stable")
        stable = np.ones(m, bool) if stable is None or len(stable) < m else np.asarray(stable, bool)[:m]
        slack = array(c, "slack")
        slack = np.zeros(m, bool) if slack is None or len(slack) < m else np.asarray(slack, bool)[:m]
        ok = ~slack & np.isfinite(V) & np.isfinite(p)
        first = True
        # runs of (shown, stable); a stable/unstable boundary shares its point so the curve stays connected
        code = np.where(ok, np.where(stable, 1, 2), 0)
        for i, j, _ in _runs_int(code):
            if code[i] == 0:
                continue
            jj = j + 1 if (j < m and code[j] != 0) else j
            ls = "-" if code[i] == 1 else "--"
            seg = slice(i, jj)
            kw = dict(ls=ls, color=cols[k % len(cols)], lw=1.6)
            if jj - i == 1:
                kw.update(marker="o", ms=3, ls="none")
            ax.plot(V[seg], p[seg], label=(lab if first else None), **kw)
            styles.add(kw["ls"])
            first = False
        if not first:
            drawn += 1
        marks = folds[k] if folds is not None and k < len(folds) else ()
        for j, f in enumerate(marks or ()):
            ax.plot([f["V"]], [f["p"]], ls="none", marker="^" if f["maximum"] else "v", ms=5, mfc="none",
                    color=cols[k % len(cols)])
    if not drawn:
        no_data(ax, "no curve")
    else:
        if xlim is not None:
            ax.set_xlim(xlim)
        if ylim is not None:
            ax.set_ylim(ylim)
        xl, yl = ax.get_xlim(), ax.get_ylim()
        _draw_gas_lines(ax, gas_lines, xl, yl)
        ax.set_xlim(xl)
        ax.set_ylim(yl)
        if "--" in styles:  # style key, only when both kinds are drawn: solid stable, dashed unstable
            ax.plot([], [], color="0.3", ls="-", label="stable")
            ax.plot([], [], color="0.3", ls="--", label="unstable")
        if any(folds or ()):
            ax.plot([], [], color="0.3", ls="none", marker="^", mfc="none", label="pressure max / min (v)")
        legend(ax, fontsize="x-small")
    ax.set_xlabel(LABEL_V)
    ax.set_ylabel(LABEL_P)
    ax.grid(alpha=0.3)
    return drawn


def _runs_int(code: np.ndarray):
    out, n, i = [], len(code), 0
    while i < n:
        j = i + 1
        while j < n and code[j] == code[i]:
            j += 1
        out.append((i, j, code[i]))
        i = j
    return out


def _draw_gas_lines(ax, gas_lines, xlim, ylim) -> None:
    for k, g in enumerate(gas_lines or ()):
        try:
            Vc, C = float(g["Vc"]), float(g["C"])
            patm = float(g.get("p_atm", 0.0))
        except (KeyError, TypeError, ValueError):
            continue
        lo = max(xlim[0], -Vc + 1e-9 * max(abs(Vc), 1.0))
        if lo >= xlim[1]:
            continue
        Vg = np.linspace(lo, xlim[1], 400)
        pg = C / (Vg + Vc) - patm
        lab = g.get("label") or rf"gas law, chamber $V_c/R^3$ = {fmt(Vc)}"
        ax.plot(Vg, pg, ls=(":", "-.", (0, (1, 3)), (0, (5, 2, 1, 2)))[k % 4], color="k", lw=1.2, label=lab)
        # tag the line at its right end if that is inside the frame
        if ylim[0] <= pg[-1] <= ylim[1]:
            ax.annotate(str(k + 1), (Vg[-1], pg[-1]), textcoords="offset points", xytext=(-8, 4), fontsize="small")


def plot_equilibrium_shapes(shapes, path=None, same_scale=True, *, ax=None, dpi=None):
    """The coexisting equilibria at one p and phi (fig. 5): one small panel per shape, mirrored; all at the same
    scale, or (``same_scale=False``) each panel fitted to its own shape.

    ``shapes``: dicts with x, z (node positions), label and convex (bool). ``ax``: one axes per shape
    (in rows of at most four). Returns the Figure."""
    shapes = list(shapes or ())
    n = len(shapes)
    ncols = min(max(n, 1), 4)
    nrows = max(1, math.ceil(n / ncols))
    if ax is not None and np.asarray(ax, dtype=object).size == max(n, 1):
        nrows, ncols = 1, max(n, 1)
    fig, axes, owned = on_axes(ax, nrows, ncols, figsize=(2.4 * ncols + 0.4, 2.5 * nrows + 0.3))
    if True:
        if n == 0:
            no_data(axes[0, 0], "no equilibria")
        xmax, zmax = 1.0, 0.1
        for s in shapes:
            x = np.asarray(s.get("x", ()), dtype=float)
            z = np.asarray(s.get("z", ()), dtype=float)
            if x.size:
                xmax = max(xmax, float(np.nanmax(np.abs(x))))
            if z.size:
                zmax = max(zmax, float(np.nanmax(z)))
        zmin = min([0.0] + [float(np.nanmin(np.asarray(s.get("z", [0.0]), dtype=float)))
                            for s in shapes if np.asarray(s.get("z", ())).size])
        for k, ax in enumerate(axes.ravel()):
            if k >= n:
                ax.set_visible(False)
                continue
            s = shapes[k]
            x = np.asarray(s.get("x", ()), dtype=float)
            z = np.asarray(s.get("z", ()), dtype=float)
            convex = s.get("convex")
            color = "C0" if convex else ("C3" if convex is not None else "0.3")
            if x.size and z.size:
                X, Z = mirror(x, z)
                ax.plot(X, Z, color=color, lw=1.6)
                ax.fill_between(X, Z, 0.0, color=color, alpha=0.12)
            ax.axhline(0.0, color="0.5", lw=0.8)
            if same_scale or not (x.size and z.size):
                ax.set_xlim(-1.05 * xmax, 1.05 * xmax)
                ax.set_ylim(zmin - 0.05 * (zmax - zmin), zmax * 1.08)
            else:
                xm, zt, zb = max(1.0, float(np.nanmax(np.abs(x)))), float(np.nanmax(z)), min(0.0, float(np.nanmin(z)))
                ax.set_xlim(-1.05 * xm, 1.05 * xm)
                ax.set_ylim(zb - 0.05 * (zt - zb), zt * 1.08)
            ax.set_aspect("equal", adjustable="box")
            lab = str(s.get("label", chr(ord("A") + k)))
            kind = "" if convex is None else (" convex" if convex else " non-convex")
            extra = ""
            if "V" in s:
                extra = rf", $V$={fmt(s['V'])}"
            ax.set_title(lab + kind + extra, fontsize="small")
            ax.tick_params(labelsize="x-small")
            if k % ncols == 0:
                ax.set_ylabel(LABEL_Z, fontsize="small")
            if k >= n - ncols:
                ax.set_xlabel(LABEL_X, fontsize="small")
    return finish(fig, owned, path, dpi)


# --------------------------------------------------------------------------------------------------------------
# dispatch


def _has_branches(result) -> bool:
    br = result.branches or {}
    for name in ("xi1", "xi2"):
        a = br.get(name)
        if a is not None and np.asarray(a).size:
            return True
    return False


def _curve_label(result) -> str:
    info = result.info or {}
    if info.get("label"):
        return str(info["label"])
    c = result.curve
    phi = array(c, "phi") if c is not None else None
    if phi is not None and len(phi) and np.allclose(phi, phi.flat[0]):
        return rf"$\Phi$ = {fmt(phi.flat[0])}"
    return "equilibrium curve"


def plot_result(result, outdir, file_format: str = "png", dpi: int | None = None) -> list[str]:
    """The figures that fit ``result.analysis``, written into ``outdir`` as ``<name>_<kind>.<file_format>`` (png,
    pdf or svg; ``dpi`` for png); returns their paths.

    transient: volume_time, shapes, pole_and_xi (with branches), stress_profiles, plus volume_voltage for a ramp
    or table program; quasistatic: volume_voltage, shapes; curve: pv_curves (plus equilibrium_shapes when
    ``info['shapes']`` holds them)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    stem = _safe_name(result.name)
    info = result.info or {}

    def out(kind: str) -> Path:
        return outdir / f"{stem}_{kind}.{file_format}"

    def keep(fig, kind: str) -> str:
        path = save(fig, out(kind), dpi=dpi, layout=False)
        release(fig)
        return path

    written: list[str] = []
    analysis = result.analysis
    if analysis == "transient":
        written.append(keep(plot_volume_time(result), "volume_time"))
        written.append(keep(plot_shapes(result), "shapes"))
        if _has_branches(result):
            written.append(keep(plot_pole_and_xi(result), "pole_and_xi"))
        written.append(keep(plot_stress_profiles(result), "stress_profiles"))
        phi = scalar(result, "phi")
        if info.get("program") in ("ramp", "table") and phi is not None and len(phi) > 1 and np.ptp(phi) > 0:
            written.append(keep(plot_volume_voltage([result]), "volume_voltage"))
    elif analysis == "quasistatic":
        written.append(keep(plot_volume_voltage([result]), "volume_voltage"))
        written.append(keep(plot_shapes(result), "shapes"))
    elif analysis == "curve":
        curves, folds = [], []
        if result.curve is not None:
            curves.append((result.curve, _curve_label(result)))
            folds.append(fold_marks(result))
        for k, c in enumerate(info.get("curves") or ()):
            lab = c.get("label") if isinstance(c, dict) else getattr(c, "label", None)
            curves.append((c, lab if lab is not None else f"curve {k + 2}"))
        if not curves:
            V, p = scalar(result, "V"), scalar(result, "p")
            if V is not None and p is not None:
                curves.append(({"V": V, "p": p}, "equilibrium curve"))
        written.append(keep(plot_pv_curves(curves, gas_lines=info.get("gas_lines") or (),
                                              folds=folds), "pv_curves"))
        if info.get("shapes"):
            written.append(keep(plot_equilibrium_shapes(info["shapes"]), "equilibrium_shapes"))
    else:
        # unknown analysis: the generic picture of whatever time series it holds
        written.append(keep(plot_volume_time(result), "volume_time"))
    return written


def plot_archive(path, outdir=None, file_format: str = "png", dpi: int | None = None) -> list[str]:
    """Load an archive (``dedae.io.archive.load``) and write the figures that fit it (:func:`plot_result`);
    default outdir is ``<archive folder>/<stem>_plots``."""
    from dedae.io.archive import load

    path = Path(path)
    result = load(str(path))
    if outdir is None:
        outdir = path.parent / f"{path.stem}_plots"
    return plot_result(result, outdir, file_format=file_format, dpi=dpi)

"""Figures of a run (the paper's figs. 4-17), drawn from :class:`dedae.analyses.result.Result` objects.

One function per figure kind; each takes results (not files) and an output path and returns the path of the PNG
it wrote.  :func:`plot_result` picks the figures that fit a result's analysis, :func:`plot_archive` does the same
for an archive on disk.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas: nothing is registered with pyplot, so
no window opens, no global backend is switched, and every figure is released when the function returns (also on
error).  matplotlib is imported inside the functions only, so importing this module stays cheap.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from dedae.plots.access import (array, events_of, fmt, interp_at, jump_values, label_t,
                                jump_pairs, mirror, n_out, no_data, output_times, plot_series, scalar, segments, valid_index)
from dedae.plots.common import (LABEL_CELL, LABEL_P, LABEL_PHI, LABEL_T, LABEL_V, LABEL_X, LABEL_XREF, LABEL_Z,
                                new_figure, palette, release, save)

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
    """The common dressing of a single-panel figure of one result."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(_title(result), fontsize=9)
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


def plot_volume_time(result, path) -> str:
    """V against t (figs. 7a-b, 9a, 9d): jumps as dashed vertical segments, hoop-compression onset and the other
    events marked."""
    fig, axes = new_figure()
    ax = axes[0, 0]
    try:
        t = output_times(result)
        V = scalar(result, "V")
        if len(t) == 0 or V is None or len(V) == 0:
            no_data(ax)
        else:
            snaps = jump_pairs(result)
            plot_series(ax, t, V, [(ib, ia) for _, ib, ia in snaps], color="C0", label=result.name)
            for k, (ev, ib, ia) in enumerate(snaps):
                tb, ta, Vb, Va = jump_values(result, ev, ib, ia, "t")
                if Vb is None or Va is None:
                    continue
                te = float(ev.t)
                ax.plot([te, te], [Vb, Va], ls="--", color="C0", lw=1.2,
                        label="snap-through" if k == 0 else None)
                ax.plot([te], [Vb], marker="o", ms=4, color="C0")
                ax.plot([te], [Va], marker="o", ms=4, mfc="white", color="C0")
            _mark_events(ax, result, t, V, xname="t")
            ax.legend(loc="best", fontsize=8)
        _finish(ax, result, LABEL_T, LABEL_V)
        return save(fig, path)
    finally:
        release(fig)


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
        ve = interp_at(output_times(result), V, float(ev.t))
        if ve is None or not math.isfinite(xe):
            continue
        lab = st["label"] if ev.kind not in seen else None
        seen.add(ev.kind)
        ax.plot([xe], [ve], ls="none", marker=st["marker"], color=st["color"], ms=8, mec="k", mew=0.6,
                label=lab, zorder=5)
        if ev.kind == "hoop_compression" and xname == "t":
            ax.axvline(xe, color=st["color"], lw=0.8, ls=":", zorder=1)


def _title(result) -> str:
    info = result.info or {}
    bits = [str(result.name)]
    for key, sym in (("phi", r"$\Phi$"), ("Vc", r"$V_c$"), ("K", r"$K$"), ("k", r"$k$")):
        v = info.get(key)
        if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
            bits.append(f"{sym} = {fmt(v)}")
    status = getattr(result, "status", "")
    if status and status != "complete":
        bits.append(f"[{status}]")
    return ",  ".join(bits)


def plot_shapes(result, path, times=None) -> str:
    """Meridian profiles z(x), mirrored to -x, at a few stored times (figs. 7c-d, 9b-c, 9e-f, 13, 16).

    Default: the start, the states just before (solid) and after (dashed, same colour) each snap-through, and the
    end; without snaps a handful of states spread in volume.  ``times``: the stored states nearest these times.
    """
    fig, axes = new_figure(figsize=(6.4, 4.6))
    ax = axes[0, 0]
    try:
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
            ax.legend(loc="best", fontsize=7, ncol=2 if len(sel) > 5 else 1)
        _finish(ax, result, LABEL_X, LABEL_Z)
        return save(fig, path)
    finally:
        release(fig)


def _cap(sel):
    if len(sel) <= MAX_PROFILES:
        return sel
    keep = [sel[0]] + sel[1:-1][: MAX_PROFILES - 2] + [sel[-1]]
    return keep


def plot_pole_and_xi(result, path) -> str:
    """Stretch at the pole (spring, solid) and the dashpot stretches xi1, xi2 of the pole cell (dashed) over time
    (fig. 10).  Without branches only the pole stretch is drawn."""
    fig, axes = new_figure()
    ax = axes[0, 0]
    try:
        t = output_times(result)
        lam = scalar(result, "pole_stretch")
        if lam is None and "l1" in (result.cells or {}):
            lam = np.atleast_2d(np.asarray(result.cells["l1"], dtype=float))[:, 0]
        if len(t) == 0 or lam is None or len(lam) == 0:
            no_data(ax)
        else:
            breaks = [(ib, ia) for _, ib, ia in jump_pairs(result)]
            plot_series(ax, t, lam, breaks, color="C0", label=r"$\lambda$ (pole)")
            br = result.branches or {}
            styles = {"xi1": ("--", r"$\xi_1$"), "xi2": (":", r"$\xi_2$")}
            nb = 0
            for name in ("xi1", "xi2"):
                a = br.get(name)
                if a is None:
                    continue
                a = np.asarray(a, dtype=float)
                if a.ndim == 2:
                    a = a[:, None, :]
                if a.ndim != 3 or a.shape[0] != len(t) or a.shape[2] == 0:
                    continue
                nb = max(nb, a.shape[1])
                cols = (palette(a.shape[1] + 1)[1:] if a.shape[1] > 1
                        else ["C1" if name == "xi1" else "C2"])
                for b in range(a.shape[1]):
                    ls, sym = styles[name]
                    lab = sym + (f" (branch {b + 1})" if a.shape[1] > 1 else "") + " (pole)"
                    for seg in segments(len(t), breaks):
                        ax.plot(t[seg], a[seg, b, 0], ls=ls, color=cols[b], lw=1.5,
                                marker="o" if len(seg) == 1 else None, label=lab)
                        lab = None
            for k, (ev, ib, ia) in enumerate(jump_pairs(result)):
                ax.axvline(float(ev.t), color="0.4", ls="--", lw=0.8,
                           label="snap-through" if k == 0 else None)
            if not nb:
                ax.text(0.02, 0.97, "hyperelastic: no dashpot", transform=ax.transAxes, va="top", fontsize=8,
                        color="0.4")
            ax.legend(loc="best", fontsize=8)
        _finish(ax, result, LABEL_T, r"stretch at the pole: $\lambda$, $\xi$")
        return save(fig, path)
    finally:
        release(fig)


def plot_stress_profiles(result, path, indices=None) -> str:
    """l1, l2, sigma1, sigma2 against X in 2x2 panels (figs. 11, 14, 17) at selected stored indices.

    Default: the states just before (solid) and after (dashed) each snap-through, else a few states spread in
    volume.  A zero line on the stress panels shows where the hoop stress turns compressive.
    """
    fig, axes = new_figure(2, 2, figsize=(8.0, 6.2), sharex=True)
    try:
        n = n_out(result)
        cells = result.cells or {}
        Xm = np.asarray(result.X_mid, dtype=float) if len(np.asarray(result.X)) > 1 else np.zeros(0)
        if indices is None:
            snaps = [(ev, ib, ia) for ev, ib, ia in jump_pairs(result) if ib is not None or ia is not None]
            if snaps:
                sel = [s for s in _default_selection(result) if isinstance(s[2], tuple)]
            else:
                sel = _default_selection(result)
        else:
            sel = _selection_from(result, list(np.atleast_1d(indices)))
        sel = _cap(sel)
        cols = _group_colors(sel)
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
                    tag = _tag(ls, g)
                    ax.plot(x, y[: len(x)], ls=ls, color=cols[g], lw=1.4, label=label_t(result, i) + tag)
                if name.startswith("sigma"):
                    ax.axhline(0.0, color="0.5", lw=0.8)
            ax.set_ylabel(LABEL_CELL[name])
            ax.grid(alpha=0.3)
        for ax in axes[1]:
            ax.set_xlabel(LABEL_XREF)
        if sel and n:
            axes[0, 0].legend(loc="best", fontsize=7)
        fig.suptitle(_title(result), fontsize=9)
        return save(fig, path)
    finally:
        release(fig)


def plot_volume_voltage(results, path, labels=None) -> str:
    """V against phi for voltage ramps or quasi-static paths (figs. 12, 15), one curve per result, jumps dashed."""
    if not isinstance(results, (list, tuple)):
        results = [results]
    if labels is None:
        labels = [getattr(r, "name", f"run {k + 1}") for k, r in enumerate(results)]
    labels = list(labels) + [getattr(r, "name", "") for r in results[len(labels):]]
    fig, axes = new_figure()
    ax = axes[0, 0]
    try:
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
            _mark_events(ax, res, phi, V, xname="phi")
            drawn += 1
        if not drawn:
            no_data(ax)
        else:
            ax.legend(loc="best", fontsize=8)
        ax.set_xlabel(LABEL_PHI)
        ax.set_ylabel(LABEL_V)
        ax.grid(alpha=0.3)
        return save(fig, path)
    finally:
        release(fig)


def fold_marks(result) -> list[dict]:
    """The pressure folds of a curve result (its 'fold' events): V, p and whether each is a maximum."""
    out = []
    for e in getattr(result, "events", ()) or ():
        if e.kind == "fold" and "V" in e.data and "p" in e.data:
            out.append({"V": float(e.data["V"]), "p": float(e.data["p"]),
                        "maximum": e.data.get("extremum") == "maximum"})
    return out


def plot_pv_curves(curves, path, gas_lines=(), xlim=None, ylim=None, folds=None) -> str:
    """p against V (figs. 4, 6, 8): stable parts solid, unstable dashed (Curve.stable), slack points omitted;
    gas-law lines p = C/(V+Vc) - p_atm dotted.

    ``curves``: list of (Curve or Curve-like dict, label); a bare Curve/dict (with optional 'label') also works.
    ``gas_lines``: dicts with Vc, C, p_atm (and an optional label).  ``xlim``, ``ylim``: fixed axis ranges
    (default: the curves' data range). ``folds``: per curve, its pressure folds (:func:`fold_marks`), marked
    at their solved-for places.
    """
    fig, axes = new_figure(figsize=(6.4, 4.8))
    try:
        draw_pv_curves(axes[0, 0], curves, gas_lines, xlim=xlim, ylim=ylim, folds=folds)
        return save(fig, path)
    finally:
        release(fig)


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
        # style key: solid stable, dashed unstable
        ax.plot([], [], color="0.3", ls="-", label="stable")
        ax.plot([], [], color="0.3", ls="--", label="unstable")
        if any(folds or ()):
            ax.plot([], [], color="0.3", ls="none", marker="^", mfc="none", label="pressure max / min (v)")
        ax.legend(loc="best", fontsize=7)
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
        lab = g.get("label") or rf"gas, $V_c/R^3$ = {fmt(Vc)}"
        ax.plot(Vg, pg, ls=(":", "-.", (0, (1, 3)), (0, (5, 2, 1, 2)))[k % 4], color="k", lw=1.2, label=lab)
        # tag the line at its right end if that is inside the frame
        if ylim[0] <= pg[-1] <= ylim[1]:
            ax.annotate(str(k + 1), (Vg[-1], pg[-1]), textcoords="offset points", xytext=(-8, 4), fontsize=8)


def plot_equilibrium_shapes(shapes, path, same_scale=True) -> str:
    """The coexisting equilibria at one p and phi (fig. 5): one small panel per shape, mirrored; all at the same
    scale, or (``same_scale=False``) each panel fitted to its own shape.

    ``shapes``: dicts with x, z (node positions), label and convex (bool)."""
    shapes = list(shapes or ())
    n = len(shapes)
    ncols = min(max(n, 1), 4)
    nrows = max(1, math.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, figsize=(2.4 * ncols + 0.4, 2.5 * nrows + 0.3))
    try:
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
            ax.set_title(lab + kind + extra, fontsize=8)
            ax.tick_params(labelsize=7)
            if k % ncols == 0:
                ax.set_ylabel(LABEL_Z, fontsize=8)
            if k >= n - ncols:
                ax.set_xlabel(LABEL_X, fontsize=8)
        return save(fig, path)
    finally:
        release(fig)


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
    return str(result.name)


def plot_result(result, outdir) -> list[str]:
    """The figures that fit ``result.analysis``, written into ``outdir`` as ``<name>_<kind>.png``.

    transient: volume_time, shapes, pole_and_xi (with branches), stress_profiles, plus volume_voltage for a ramp
    or table program; quasistatic: volume_voltage, shapes; curve: pv_curves (plus equilibrium_shapes when
    ``info['shapes']`` holds them)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    stem = _safe_name(result.name)
    info = result.info or {}

    def out(kind: str) -> Path:
        return outdir / f"{stem}_{kind}.png"

    written: list[str] = []
    analysis = result.analysis
    if analysis == "transient":
        written.append(plot_volume_time(result, out("volume_time")))
        written.append(plot_shapes(result, out("shapes")))
        if _has_branches(result):
            written.append(plot_pole_and_xi(result, out("pole_and_xi")))
        written.append(plot_stress_profiles(result, out("stress_profiles")))
        phi = scalar(result, "phi")
        if info.get("program") in ("ramp", "table") and phi is not None and len(phi) > 1 and np.ptp(phi) > 0:
            written.append(plot_volume_voltage([result], out("volume_voltage"), [result.name]))
    elif analysis == "quasistatic":
        written.append(plot_volume_voltage([result], out("volume_voltage"), [result.name]))
        written.append(plot_shapes(result, out("shapes")))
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
                curves.append(({"V": V, "p": p}, str(result.name)))
        written.append(plot_pv_curves(curves, out("pv_curves"), gas_lines=info.get("gas_lines") or (), folds=folds))
        if info.get("shapes"):
            written.append(plot_equilibrium_shapes(info["shapes"], out("equilibrium_shapes")))
    else:
        # unknown analysis: the generic picture of whatever time series it holds
        written.append(plot_volume_time(result, out("volume_time")))
    return written


def plot_archive(path, outdir=None) -> list[str]:
    """Load an archive (``dedae.archive.load``) and write the figures that fit it; default outdir is
    ``<archive folder>/<stem>_plots``."""
    from dedae.io.archive import load

    path = Path(path)
    result = load(str(path))
    if outdir is None:
        outdir = path.parent / f"{path.stem}_plots"
    return plot_result(result, outdir)

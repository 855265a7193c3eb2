"""The paper's multi-run figures (figs. 4-17) drawn from the Results of the shipped scenes.

Each figure has a builder (``fig04`` ... ``fig11``, ``ramp_volume_voltage``, ``ramp_shapes``, ``ramp_stresses``)
that draws into the caller's axes (``ax=``, in the shape its docstring gives) or into a new figure, and returns the
Figure, so that a panel can go into a figure of one's own; ``runs`` maps a scene name to
``{"result": Result, "config": Config, ...}`` (what :func:`dedae.studies.figures.run_all` returns), and a missing
scene leaves its curves out. :func:`draw_all` writes every figure of :data:`PAPER_FIGURES` (png, pdf or svg);
``notes`` collects what the figures' summary reports beside them.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from dedae.plots import access as A
from dedae.plots import common as C
from dedae.plots import results as P

#: fig. 5 (paper): seven equilibria at this (phi, p), hyperelastic
FIG5_PHI, FIG5_P = 0.17, 1.47
#: gas lines of figs. 4 and 8 (Vc, p0) and of fig. 6 (Vc, p0)
GAS_FIG4 = ((525.0, 1.9), (275.0, 1.9))
GAS_FIG6 = ((500.0, 1.2), (5000.0, 1.2))


def _save(fig, path, dpi=None) -> str:
    try:
        return C.save(fig, path, dpi=dpi)
    finally:
        C.release(fig)


def result_of(runs, name):
    d = runs.get(name)
    return None if d is None else d.get("result")


def _gas_line(V0, Vc, p0, p_atm=100.0, label=None):
    g = {"Vc": float(Vc), "C": (float(p0) + p_atm) * (float(V0) + float(Vc)), "p_atm": p_atm}
    if label:
        g["label"] = label
    return g


def _v0(res, p0):
    """V0 of the instantaneous inflation to p0 at phi = 0, xi = 1 (stored by run_curve / the transient runs)."""
    if res is not None and (res.info or {}).get("V0") is not None:
        return float(res.info["V0"])
    return float("nan")


def _curve_of(res):
    return None if res is None else res.curve


def _long_curve(res, cfg, log=print):
    """The long-time curve of a 'curve' run; if the run traced no first branch (it starts its continuation at
    p = 1, which is above the long-time peak k * 1.906 for k = 0.5, and lands beyond V_max), re-trace it from a
    pressure below that peak with the same solver and say so."""
    c = _curve_of(res)
    if c is not None and len(c.V) >= 10 and float(np.min(c.V)) < 1.0:
        return c, None
    from dedae.analyses.curve import curve_from
    from dedae.analyses.scene import grid_from, material_from
    from dedae.static.equilibria import equilibrium_curve

    mat = material_from(cfg.data).long_time()
    phi = float(cfg.get("voltage.phi") or 0.0)
    pts = equilibrium_curve(mat, grid_from(cfg.data), phi, float(cfg.get("curve.p_max")),
                            float(cfg.get("curve.V_max")), int(cfg.get("curve.points")), p_start=0.3 * mat.k).points
    n = 0 if c is None else len(c.V)
    vr = "" if c is None or not n else f", V in [{float(np.min(c.V)):.0f}, {float(np.max(c.V)):.0f}]"
    note = (f"{cfg.name}: the run's long-time curve has {n} points{vr} (continuation started at p = 1 above the "
            f"long-time peak); re-traced here from p = {0.3 * mat.k:.2f}")
    log("[figures] note: " + note)
    return curve_from(pts.rows), note


def _vt(ax, items, marks=None):
    """V-t curves of several results on one axes, jumps as dashed verticals, hoop compression marked.
    ``marks``: {label: [indices]} of stored states whose shapes are drawn elsewhere (numbered markers)."""
    cols = C.palette(len(items))
    for k, (res, lab) in enumerate(items):
        if res is None or len(res.t) == 0:
            continue
        t, V = A.output_times(res), A.scalar(res, "V")
        snaps = A.jump_pairs(res)
        A.plot_series(ax, t, V, [(ib, ia) for _, ib, ia in snaps], color=cols[k], label=lab)
        for ev, ib, ia in snaps:
            _, _, Vb, Va = A.jump_values(res, ev, ib, ia, "t")
            if Vb is not None and Va is not None:
                ax.plot([ev.t, ev.t], [Vb, Va], ls="--", color=cols[k], lw=1.1)
        for ev in A.events_of(res, "hoop_compression")[:1]:
            ax.plot([ev.t], [A.interp_at(t, V, ev.t)], "v", color=cols[k], mec="k", ms=7, zorder=5)
        if marks and lab in marks:
            for j, i in enumerate(marks[lab]):
                ax.plot([t[i]], [V[i]], "o", mfc="white", mec=cols[k], ms=5, zorder=6)
                ax.annotate(str(j + 1), (t[i], V[i]), textcoords="offset points", xytext=(3, -9), fontsize="x-small",
                            color=cols[k])
    ax.plot([], [], "v", color="0.5", mec="k", label="hoop stress turns compressive")
    ax.set_xlabel(C.LABEL_T)
    ax.set_ylabel(C.LABEL_V)
    ax.grid(alpha=0.3)
    C.legend(ax, fontsize="x-small", loc="best")


def _profiles(ax, res, idx, styles=None, cmap_offset=0, label_fn=None):
    """Mirrored meridian profiles of stored states ``idx`` (numbered like the markers on the V-t plot)."""
    if res is None or len(res.t) == 0:
        A.no_data(ax)
        return
    xs, zs = np.asarray(res.nodes["x"]), np.asarray(res.nodes["z"])
    cols = C.palette(len(idx))
    for j, i in enumerate(idx):
        X, Z = A.mirror(xs[i], zs[i])
        ls = styles[j] if styles else "-"
        lab = label_fn(j, i) if label_fn else f"{j + 1}: " + A.label_t(res, i) + f", V = {A.scalar(res, 'V')[i]:.3g}"
        ax.plot(X, Z, ls=ls, color=cols[j], lw=1.3, label=lab)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(C.LABEL_X)
    ax.set_ylabel(C.LABEL_Z)
    ax.grid(alpha=0.3)
    C.legend(ax, fontsize="x-small", loc="upper right", ncol=1)


def _shape_times(res, k=6) -> list[int]:
    """States to draw for a relaxation: start, a few spread in time, the states around each jump, the end."""
    if res is None or len(res.t) == 0:
        return []
    t = A.output_times(res)
    idx = {0, len(t) - 1}
    for ev, ib, ia in A.jump_pairs(res):
        for i in (ib, ia):
            if i is not None:
                idx.add(int(i))
    # states spread evenly in V (a relaxation does most of its growth early: even times would miss it)
    V = A.scalar(res, "V")
    for v in np.linspace(V[0], V[-1], k)[1:-1]:
        idx.add(int(np.argmin(np.abs(V - v))))
    idx = sorted(idx)
    return idx[: P.MAX_PROFILES]


def _before_after(res):
    """(ib, ia, kind) of the critical event of a ramp: the first snap-through (stored states before and after the
    jump), else around the steepest growth (last state before it, first state after V grew through it)."""
    if res is None or len(res.t) == 0:
        return None, None, None
    snaps = [(ev, ib, ia) for ev, ib, ia in A.jump_pairs(res) if ev.after_start and ib is not None and ia is not None]
    if snaps:
        _, ib, ia = snaps[0]
        return ib, ia, "snap"
    crit = res.critical or {}
    if crit.get("kind") == "steepest_growth":
        t, V = A.output_times(res), A.scalar(res, "V")
        tc, Vc = float(crit["t"]), float(crit["V"])
        before = np.flatnonzero(t < tc)
        ib = int(before[-1]) if len(before) else 0
        grow = V[ib] + 2.0 * max(Vc - V[ib], 0.05 * V[ib])
        after = np.flatnonzero((t > tc) & (V >= grow))
        ia = int(after[0]) if len(after) else len(t) - 1
        return ib, ia, "steepest growth"
    return None, None, None


def _series(ax, x, y, breaks, color, label, ls="-", lw=1.4):
    first = True
    for seg in A.segments(len(x), breaks):
        ax.plot(x[seg], y[seg], ls=ls, color=color, lw=lw, label=label if first else None)
        first = False


def _field_panels(axes, items, names=("l1", "l2", "sigma1", "sigma2")):
    """Per-cell fields against X for (res, [(idx, ls, label)]) items, one colour per result."""
    cols = C.palette(len(items))
    for ax, name in zip(np.ravel(axes), names):
        for k, (res, sel) in enumerate(items):
            if res is None or not sel:
                continue
            a = np.asarray(res.cells[name])
            Xm = res.X_mid
            for i, ls, lab in sel:
                ax.plot(Xm, a[i], ls=ls, color=cols[k], lw=1.3, label=lab)
        if name.startswith("sigma"):
            ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_ylabel(C.LABEL_CELL.get(name, name))
        ax.set_xlabel(C.LABEL_XREF)
        ax.grid(alpha=0.3)
    C.legend(np.ravel(axes)[0], fontsize="x-small", loc="best")


# ============================================================================================ figures
# Each builder draws one figure of the paper into ``ax`` (the caller's axes, in the shape its docstring gives) or,
# without ``ax``, into a new figure, and returns the Figure; :func:`draw_all` writes them.


def fig04(runs, notes=None, ax=None):
    """Fig. 4: the hyperelastic p-V curves of the fig04 scenes and the gas lines; ``ax``: 2 axes (whole, zoom)."""
    names = [n for n in sorted(runs) if n.startswith("fig04_")]
    curves, folds, V0 = [], [], float("nan")
    for n in sorted(names, key=lambda n: float(runs[n]["config"].get("voltage.phi"))):
        r = result_of(runs, n)
        if r is None:
            continue
        curves.append((r.curve, rf"$\Phi$ = {runs[n]['config'].get('voltage.phi'):g}"))
        folds.append(P.fold_marks(r))
        V0 = _v0(r, 1.9) if not math.isfinite(V0) else V0
    gas = [_gas_line(V0, vc, p0, label=rf"{k + 1}: gas, $V_c$ = {vc:g}, $p_0$ = {p0:g}")
           for k, (vc, p0) in enumerate(GAS_FIG4)] if math.isfinite(V0) else []
    fig, axes, owned = C.on_axes(ax, 1, 2, figsize=(11.5, 4.6))
    P.draw_pv_curves(axes[0, 0], curves, gas, xlim=(0, 150), ylim=(0, 2.6), folds=folds)
    P.draw_pv_curves(axes[0, 1], curves, gas, xlim=(0, 20), ylim=(0, 2.1), folds=folds)
    axes[0, 0].set_title("fig. 4: hyperelastic (k = 1) p-V curves", fontsize="small")
    axes[0, 1].set_title("zoom V < 20", fontsize="small")
    return C.finish(fig, owned)


def fig05(runs, notes=None, cache_dir=None, ax=None):
    """Fig. 5: the coexisting equilibria at phi = 0.17, p = 1.47 (material and grid of the fig04 phi = 0.17
    scene), solved here (cached as JSON in ``cache_dir``); ``ax``: one axes per equilibrium. The equilibria
    go into ``notes["fig05"]``."""
    from dedae.analyses.scene import grid_from, material_from
    from dedae.static.equilibria import equilibria_at

    src = runs.get("fig04_pv_hyperelastic_phi017")
    cfg = src["config"] if src else None
    cells = int(cfg.get("numerics.cells")) if cfg else 80
    cache = Path(cache_dir) / "fig05_equilibria.json" if cache_dir is not None else None
    key = {"phi": FIG5_PHI, "p": FIG5_P, "cfg": cfg.yaml if cfg else None}
    rows = None
    if cache is not None and cache.exists():
        try:
            d = json.loads(cache.read_text())
            rows = d["rows"] if d.get("key") == key else None
        except (ValueError, KeyError):
            rows = None
    if rows is None:
        if cfg is not None:
            mat, grid = material_from(cfg.data).short_time(), grid_from(cfg.data)
        else:
            from dedae.discrete.grid import STATIC_GRADING, Grid
            from dedae.model.material import Material
            mat, grid = Material.paper(1.0, 270.0), Grid.graded(cells, STATIC_GRADING)
        rows = equilibria_at(mat, grid, FIG5_PHI, FIG5_P)
        rows = [{k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in r.items()} for r in rows]
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps({"key": key, "rows": rows}, default=float))
    shapes = []
    for k, r in enumerate(rows):
        shapes.append({"x": r["x"], "z": r["z"], "convex": bool(r["convex"]), "V": r["V"],
                       "label": f"{chr(ord('A') + k)} (index {int(r['morse_index'])})"})
    if notes is not None:
        notes["fig05"] = rows
    return P.plot_equilibrium_shapes(shapes, same_scale=False, ax=ax)


def fig06(runs, notes=None, ax=None):
    """Fig. 6: k = 0.5 short- and long-time p-V curves, the gas lines and the held pressures of fig. 7a;
    ``ax``: 2 axes (whole, zoom)."""
    s, l = result_of(runs, "fig06_pv_short"), result_of(runs, "fig06_pv_long")
    curves = []
    if s is not None:
        curves.append((s.curve, "short-time limit (xi = 1)"))
    if l is not None:
        c, note = _long_curve(l, runs["fig06_pv_long"]["config"])
        curves.append((c, "long-time limit (xi = l)" + (" [re-traced]" if note else "")))
        if note and notes is not None:
            notes.setdefault("curve_notes", []).append(note)
    V0 = _v0(s, 1.2)
    gas = [_gas_line(V0, vc, p0, label=rf"{k + 1}: gas, $V_c$ = {vc:g}, $p_0$ = {p0:g}")
           for k, (vc, p0) in enumerate(GAS_FIG6)] if math.isfinite(V0) else []
    fig, axes, owned = C.on_axes(ax, 1, 2, figsize=(11.5, 4.6))
    for a, xl, yl in ((axes[0, 0], (0, 150), (0, 2.1)), (axes[0, 1], (0, 30), (0, 2.1))):
        P.draw_pv_curves(a, curves, gas, xlim=xl, ylim=yl)
        for n in sorted(runs):
            if n.startswith("fig07_relax_pressure"):
                ph = runs[n]["config"].get("air.pressure")
                a.axhline(float(ph), color="C3", ls="--", lw=0.8)
                a.annotate(f"p = {float(ph):g} held (fig. 7a)", (xl[1], float(ph)), xytext=(-110, 3),
                           textcoords="offset points", fontsize="x-small", color="C3")
    axes[0, 0].set_title("fig. 6: k = 0.5, phi = 0, short- and long-time limits", fontsize="small")
    axes[0, 1].set_title("zoom V < 30", fontsize="small")
    return C.finish(fig, owned)


def fig07(runs, notes=None, ax=None):
    """Fig. 7: relaxation at phi = 0, (a) at held pressure, (b) in fixed air, (c, d) shapes at Vc = 500 and
    5000; ``ax``: 2 x 2 axes."""
    press = [n for n in sorted(runs) if n.startswith("fig07_relax_pressure")]
    fixed = sorted([n for n in runs if n.startswith("fig07_relax_fixed_vc")],
                   key=lambda n: float(runs[n]["config"].get("air.chamber_volume")))
    fig, axes, owned = C.on_axes(ax, 2, 2, figsize=(11.5, 9.0))
    _vt(axes[0, 0], [(result_of(runs, n), f"p = {float(runs[n]['config'].get('air.pressure')):g} (held)")
                     for n in sorted(press, key=lambda n: float(runs[n]["config"].get("air.pressure")))])
    axes[0, 0].set_title("(a) constant pressure, phi = 0", fontsize="small")
    axes[0, 0].set_yscale("log")
    lab = {n: rf"$V_c$ = {float(runs[n]['config'].get('air.chamber_volume')):g}" for n in fixed}
    sel = {}
    for n in ("fig07_relax_fixed_vc500", "fig07_relax_fixed_vc5000"):
        r = result_of(runs, n)
        if r is not None:
            sel[n] = _shape_times(r)
    _vt(axes[0, 1], [(result_of(runs, n), lab[n]) for n in fixed], marks={lab[n]: sel[n] for n in sel})
    axes[0, 1].set_title("(b) fixed air, p0 = 1.2, phi = 0", fontsize="small")
    axes[0, 1].set_yscale("log")
    for a, n, tag in ((axes[1, 0], "fig07_relax_fixed_vc500", "(c)"), (axes[1, 1], "fig07_relax_fixed_vc5000", "(d)")):
        r = result_of(runs, n)
        _profiles(a, r, sel.get(n, []), styles=_after_styles(r, sel.get(n, [])))
        a.set_title(f"{tag} shapes, {lab.get(n, n)}", fontsize="small")
    return C.finish(fig, owned)


def _after_styles(res, idx):
    if res is None:
        return None
    after = {ia for _, _, ia in A.jump_pairs(res) if ia is not None}
    return ["--" if i in after else "-" for i in idx]


def fig08(runs, notes=None, ax=None):
    """Fig. 8: k = 0.5 short- and long-time p-V curves at phi = 0.11 and 0.12; ``ax``: 2 axes (whole, zoom)."""
    curves, folds = [], []
    V0 = float("nan")
    cols = []
    for phi, tag, col in ((0.11, "011", "C0"), (0.12, "012", "C3")):
        for lim, name in (("short", "short"), ("long", "long")):
            n = f"fig08_pv_{lim}_phi{tag}"
            r = result_of(runs, n)
            if r is None:
                continue
            if lim == "long":
                c, note = _long_curve(r, runs[n]["config"])
                if note and notes is not None:
                    notes.setdefault("curve_notes", []).append(note)
                fl = [] if note else P.fold_marks(r)  # a re-traced curve: its folds are not the run's
            else:
                c = r.curve
                V0 = _v0(r, 1.9) if not math.isfinite(V0) else V0
                fl = P.fold_marks(r)
            curves.append((c, rf"$\Phi$ = {phi:g}, {name}-time"))
            folds.append(fl)
            cols.append(col if lim == "short" else ("C9" if col == "C0" else "C1"))
    gas = [_gas_line(V0, vc, p0, label=rf"{k + 1}: gas, $V_c$ = {vc:g}, $p_0$ = {p0:g}")
           for k, (vc, p0) in enumerate(GAS_FIG4)] if math.isfinite(V0) else []
    fig, axes, owned = C.on_axes(ax, 1, 2, figsize=(11.5, 4.6))
    P.draw_pv_curves(axes[0, 0], curves, gas, xlim=(0, 150), ylim=(0, 2.1), colors=cols, folds=folds)
    P.draw_pv_curves(axes[0, 1], curves, gas, xlim=(0, 20), ylim=(0, 2.1), colors=cols, folds=folds)
    axes[0, 0].set_title("fig. 8: k = 0.5, short/long-time limits with voltage", fontsize="small")
    axes[0, 1].set_title("zoom V < 20", fontsize="small")
    return C.finish(fig, owned)


def _fig9_names(vc):
    return [(f"fig09_constant_phi{tag}_vc{vc}", phi) for phi, tag in ((0.11, "011"), (0.12, "012"))]


def fig09(runs, notes=None, ax=None):
    """Fig. 9: V-t and shapes at constant voltage, (a-c) Vc = 525, (d-f) Vc = 275; ``ax``: 2 x 3 axes."""
    fig, axes, owned = C.on_axes(ax, 2, 3, figsize=(15.0, 8.6))
    for row, vc in enumerate((525, 275)):
        items, marks = [], {}
        for n, phi in _fig9_names(vc):
            r = result_of(runs, n)
            lab = rf"$\Phi$ = {phi:g}"
            items.append((r, lab))
            marks[lab] = _shape_times(r)
        _vt(axes[row, 0], items, marks)
        axes[row, 0].set_title(f"({'ad'[row]}) V-t, Vc = {vc}, p0 = 1.9, k = 0.5", fontsize="small")
        for col, (n, phi) in enumerate(_fig9_names(vc)):
            r = result_of(runs, n)
            idx = _shape_times(r)
            _profiles(axes[row, col + 1], r, idx, styles=_after_styles(r, idx))
            axes[row, col + 1].set_title(f"({'bcef'[2 * row + col]}) shapes, phi = {phi:g}, Vc = {vc}",
                                         fontsize="small")
    return C.finish(fig, owned)


def fig10(runs, notes=None, ax=None):
    """Fig. 10: pole stretch and dashpot stretches against t, (a) Vc = 525, (b) Vc = 275; ``ax``: 2 axes."""
    fig, axes, owned = C.on_axes(ax, 1, 2, figsize=(11.5, 4.6))
    for a, vc, tag in ((axes[0, 0], 525, "(a)"), (axes[0, 1], 275, "(b)")):
        for k, (n, phi) in enumerate(_fig9_names(vc)):
            r = result_of(runs, n)
            if r is None:
                continue
            t = A.output_times(r)
            breaks = [(ib, ia) for _, ib, ia in A.jump_pairs(r)]
            col = f"C{k}"
            A.plot_series(a, t, A.scalar(r, "pole_stretch"), breaks, color=col,
                          label=rf"$\lambda$ pole, $\Phi$ = {phi:g}")
            if r.branches:  # at the pole xi1 = xi2 by symmetry: one curve there, the pair where they differ
                away = int(np.argmin(np.abs(np.asarray(r.X_mid) - P.XI_AWAY_X)))
                xi1 = np.asarray(r.branches["xi1"])[:, 0, :]
                xi2 = np.asarray(r.branches["xi2"])[:, 0, :]
                _series(a, t, xi1[:, 0], breaks, col, rf"$\xi_1 = \xi_2$ pole, $\Phi$ = {phi:g}", "--", 1.2)
                _series(a, t, xi1[:, away], breaks, col, rf"$\xi_1$ at $X$ = {P.XI_AWAY_X:g}, $\Phi$ = {phi:g}",
                        "-.", 1.0)
                _series(a, t, xi2[:, away], breaks, col, rf"$\xi_2$ at $X$ = {P.XI_AWAY_X:g}, $\Phi$ = {phi:g}",
                        ":", 1.0)
        a.set_xlabel(C.LABEL_T)
        a.set_ylabel(r"stretch $\lambda$, dashpot stretch $\xi$")
        a.set_title(f"{tag} fig. 10: Vc = {vc}", fontsize="small")
        a.grid(alpha=0.3)
        C.legend(a, fontsize="x-small")
    return C.finish(fig, owned)


def fig11(runs, notes=None, ax=None):
    """Fig. 11: meridional and hoop stresses at Vc = 275 at the states marked in fig. 9 (rows phi = 0.11,
    0.12); ``ax``: 2 x 2 axes."""
    fig, axes, owned = C.on_axes(ax, 2, 2, figsize=(11.0, 8.0))
    for row, (n, phi) in enumerate(_fig9_names(275)):
        r = result_of(runs, n)
        if r is None:
            continue
        idx = _shape_times(r)
        sty = _after_styles(r, idx)
        cols = C.palette(len(idx))
        for col, name in enumerate(("sigma1", "sigma2")):
            a = axes[row, col]
            field = np.asarray(r.cells[name])
            for j, i in enumerate(idx):
                a.plot(r.X_mid, field[i], ls=sty[j], color=cols[j], lw=1.3, label=f"{j + 1}: " + A.label_t(r, i))
            a.axhline(0.0, color="0.5", lw=0.8)
            a.set_ylabel(C.LABEL_CELL[name])
            a.set_xlabel(C.LABEL_XREF)
            a.grid(alpha=0.3)
            a.set_title(f"({'abcd'[2 * row + col]}) phi = {phi:g}, Vc = 275", fontsize="small")
        C.legend(axes[row, 0], fontsize="x-small")
    return C.finish(fig, owned)


def _ramp_items(runs, vc, fig_no):
    names = [(f"fig{fig_no}_ramp_K1_vc{vc}", "K = 1"), (f"fig{fig_no}_ramp_K05_vc{vc}", "K = 0.5"),
             (f"fig{fig_no}_quasistatic_vc{vc}", "hyperelastic (quasi-static)")]
    return [(result_of(runs, n), lab) for n, lab in names]


def ramp_volume_voltage(runs, vc, fig_no, ax=None):
    """Figs. 12 and 15: V against phi for the two ramp rates and the quasi-static path at chamber volume ``vc``
    (scenes ``fig{fig_no}_*_vc{vc}``), snaps dashed, the critical voltages marked; ``ax``: one axes."""
    items = _ramp_items(runs, vc, fig_no)
    fig, axes, owned = C.on_axes(ax, 1, 1, figsize=(6.8, 5.0))
    a = axes[0, 0]
    cols = C.palette(len(items))
    for k, (r, lab) in enumerate(items):
        if r is None or len(r.t) == 0:
            continue
        phi, V = A.scalar(r, "phi"), A.scalar(r, "V")
        snaps = A.jump_pairs(r)
        crit = r.critical or {}
        clab = ""
        if crit:
            clab = f" (critical {'snap' if crit['kind'] == 'snap_through' else 'max dV/dphi'} at phi = {crit['phi']:.4f})"
        A.plot_series(a, phi, V, [(ib, ia) for _, ib, ia in snaps], color=cols[k], label=lab + clab)
        for ev, ib, ia in snaps:
            pb, pa, Vb, Va = A.jump_values(r, ev, ib, ia, "phi")
            if Vb is not None and Va is not None:
                a.plot([pb, pa], [Vb, Va], ls="--", color=cols[k], lw=1.1)
                a.plot([pb], [Vb], "o", color=cols[k], ms=4)
        if crit and crit.get("kind") == "steepest_growth":
            a.plot([crit["phi"]], [crit["V"]], "*", color=cols[k], ms=10, mec="k")
        if r.status != "complete":
            a.plot([phi[-1]], [V[-1]], "x", color=cols[k], ms=8,
                   label=f"end of {lab}: {r.status.split('(')[0].split(' at t')[0][:48]}")
    a.set_xlabel(C.LABEL_PHI)
    a.set_ylabel(C.LABEL_V)
    a.grid(alpha=0.3)
    a.plot([], [], "*", color="0.5", mec="k", ms=9, label="steepest growth max dV/dphi (run's critical)")
    C.legend(a, fontsize="x-small", loc="upper left")
    a.set_title(f"fig. {fig_no}: voltage ramps, Vc = {vc}, p0 = 1.9", fontsize="small")
    return C.finish(fig, owned)


def _ramp_before_after(runs, vc, fig_no):
    """[(result, label, (ib, ia, kind))] of the ramps of figs. 12/15: the states around each critical event."""
    return [(r, lab, _before_after(r)) for r, lab in _ramp_items(runs, vc, fig_no)]


def ramp_shapes(runs, vc, fig_no, ax=None):
    """Figs. 13 and 16: shapes before and after the critical event of each ramp (``fig_no`` of its V-phi
    figure: 12 or 15); ``ax``: 3 axes."""
    fig, axes, owned = C.on_axes(ax, 1, 3, figsize=(14.0, 4.6))
    for k, (r, lab, (ib, ia, kind)) in enumerate(_ramp_before_after(runs, vc, fig_no)):
        a = axes[0, k]
        if ib is None:
            A.no_data(a, "no snap-through / growth")
            a.set_title(lab, fontsize="small")
            continue
        phis = A.scalar(r, "phi")
        lbl = lambda j, i, kind=kind, phis=phis, r=r: (f"{'before' if j == 0 else 'after'} ({kind}), "
                                                       f"phi = {phis[i]:.4f}, V = {A.scalar(r, 'V')[i]:.3g}")
        _profiles(a, r, [ib, ia], styles=["-", "--"], label_fn=lbl)
        a.set_title(f"({'abc'[k]}) {lab}, Vc = {vc}", fontsize="small")
    return C.finish(fig, owned)


def ramp_stresses(runs, vc, fig_no, ax=None):
    """Figs. 14 and 17: stretches and stresses before (solid) and after (dashed) the critical event of each ramp
    (``fig_no``: 12 or 15); ``ax``: 2 x 2 axes."""
    items = []
    for r, lab, (ib, ia, _) in _ramp_before_after(runs, vc, fig_no):
        items.append((None, []) if ib is None else (r, [(ib, "-", f"{lab}: before"), (ia, "--", f"{lab}: after")]))
    fig, axes, owned = C.on_axes(ax, 2, 2, figsize=(11.0, 8.0))
    _field_panels(axes, items)
    if owned:  # a caller's figure keeps its own title
        fig.suptitle(f"fig. {fig_no + 2}: before (solid) / after (dashed) the snap-through, Vc = {vc}",
                     fontsize="small")
    return C.finish(fig, owned)


# ============================================================================================ summary

@dataclass(frozen=True)
class PaperFigure:
    """One figure of the paper: the file stem it is written to and how it is built from the runs."""

    stem: str
    build: Callable  # (runs, notes, outdir) -> Figure


#: every figure :func:`draw_all` writes, in the paper's order
PAPER_FIGURES = (
    PaperFigure("fig04_pv_hyperelastic", lambda runs, notes, out: fig04(runs, notes)),
    PaperFigure("fig05_equilibria_phi017_p147", lambda runs, notes, out: fig05(runs, notes, out / "archives")),
    PaperFigure("fig06_pv_short_long", lambda runs, notes, out: fig06(runs, notes)),
    PaperFigure("fig07_relaxation_phi0", lambda runs, notes, out: fig07(runs, notes)),
    PaperFigure("fig08_pv_voltage", lambda runs, notes, out: fig08(runs, notes)),
    PaperFigure("fig09_constant_voltage", lambda runs, notes, out: fig09(runs, notes)),
    PaperFigure("fig10_pole_stretch_xi", lambda runs, notes, out: fig10(runs, notes)),
    PaperFigure("fig11_stresses_vc275", lambda runs, notes, out: fig11(runs, notes)),
    PaperFigure("fig12_volume_voltage_vc525", lambda runs, notes, out: ramp_volume_voltage(runs, 525, 12)),
    PaperFigure("fig13_shapes_vc525", lambda runs, notes, out: ramp_shapes(runs, 525, 12)),
    PaperFigure("fig14_stresses_vc525", lambda runs, notes, out: ramp_stresses(runs, 525, 12)),
    PaperFigure("fig15_volume_voltage_vc275", lambda runs, notes, out: ramp_volume_voltage(runs, 275, 15)),
    PaperFigure("fig16_shapes_vc275", lambda runs, notes, out: ramp_shapes(runs, 275, 15)),
    PaperFigure("fig17_stresses_vc275", lambda runs, notes, out: ramp_stresses(runs, 275, 15)),
)


def draw_all(runs, outdir, log=print, fmt: str = "png", dpi=None, only=None):
    """Draw every paper figure (or those whose stem starts with one of ``only``) into ``outdir`` as ``fmt``
    files; returns (paths written, notes for the summary). One broken figure does not hide the others."""
    out = Path(outdir)
    notes: dict = {}
    written = []
    for spec in PAPER_FIGURES:
        if only and not any(spec.stem.startswith(o) for o in only):
            continue
        t0 = time.perf_counter()
        try:
            fig = spec.build(runs, notes, out)
            path = _save(fig, out / f"{spec.stem}.{fmt}", dpi=dpi)
        except Exception as exc:
            import traceback

            log(f"[figures] {spec.stem}: FAILED {type(exc).__name__}: {exc}")
            traceback.print_exc()
            continue
        written.append(path)
        log(f"[figures] {spec.stem}: {Path(path).name} ({time.perf_counter() - t0:.1f} s)")
    return written, notes

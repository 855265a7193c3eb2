"""Figures of a parameter study, drawn from its case table (``dedae.studies.sweep.read_table`` rows).

Each function draws on the caller's axes (``ax=``) or a new figure, writes it when given a ``path`` (format from
the suffix) and returns the Figure.

* :func:`plot_critical_vs_rate`: critical voltage against ramp rate K, one curve per combination of the other
  varied keys (e.g. per chamber volume), with that combination's short- and long-time quasi-static critical
  voltages as horizontal lines (the two limits a ramp must approach);
* :func:`plot_critical_map`: the critical voltage over two varied keys.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dedae.plots.common import LABEL_PHI, finish, legend, on_axes, palette, release, save

RATE = "voltage.rate"
GRADUAL = 3.0  # steepest growth at most this many times the mean dV/dphi: a gradual rise, not an instability
#: varied keys in words (with their scale); a key not listed is shown as its last part in words
LABEL_KEY = {RATE: r"ramp rate $K$ (voltage per $t_v$)", "air.chamber_volume": r"chamber volume $V_c/R^3$",
             "air.p0": r"inflation pressure $p_0R/\mu H$", "material.k": r"equilibrium share $k$",
             "material.jlim": r"Gent limit $J_{lim}$", "air.p_atm": r"atmospheric pressure $p_{atm}R/\mu H$",
             "voltage.phi": r"voltage $\Phi$", "numerics.cells": "cells $N$"}
SHORT_KEY = {RATE: "$K$", "air.chamber_volume": "$V_c/R^3$", "air.p0": "$p_0$", "material.k": "$k$",
             "material.jlim": "$J_{lim}$", "voltage.phi": r"$\Phi$", "numerics.cells": "$N$"}


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def key_label(key: str) -> str:
    """An axis label for a varied config key, in words."""
    return LABEL_KEY.get(key, key.rsplit(".", 1)[-1].replace("_", " "))


def _group_label(key_vals) -> str:
    """A legend entry for one combination of varied values, e.g. "$V_c/R^3$ = 275"."""
    def name(k):
        return SHORT_KEY.get(k, k.rsplit(".", 1)[-1].replace("_", " "))
    return ", ".join(f"{name(k)} = {v:g}" if isinstance(v, (int, float)) else f"{name(k)} = {v}" for k, v in key_vals)


def plot_critical_vs_rate(rows: list[dict], varied: list[str], path=None, *, ax=None, dpi=None):
    """Critical voltage against K (log axis), one curve per combination of the other varied keys; the legend
    lists the marker kinds only where some are drawn. Returns the Figure."""
    fig, axes, owned = on_axes(ax, figsize=(8.6, 4.6))
    ax = axes[0, 0]
    runs = [r for r in rows if r["role"] == "run"]
    others = [k for k in varied if k != RATE]  # one curve per combination of these
    groups: dict[tuple, list] = {}
    for r in runs:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    colors = palette(max(1, len(groups)))
    drawn = {"snap": False, "growth": False, "gradual": False, "creep": False, "short": False, "long": False}

    def order_of(item):
        return [(0, _num(x), "") if math.isfinite(_num(x)) else (1, 0.0, str(x)) for x in item[0]]

    for (gkey, members), color in zip(sorted(groups.items(), key=order_of), colors):
        K = np.array([_num(r[RATE]) for r in members])
        phi = np.array([_num(r["critical_phi"]) for r in members])
        order = np.argsort(K)
        K, phi = K[order], phi[order]
        kinds = [members[i]["critical_kind"] for i in order]
        label = _group_label(list(zip(others, gkey))) or None
        ax.plot(K, phi, "-", color=color, lw=1.4, label=label)
        snap = np.array([k == "snap_through" for k in kinds]) & np.isfinite(phi)
        growth = ~snap & np.isfinite(phi)
        gradual = np.array([_num(members[i].get("critical_sharpness")) < GRADUAL for i in order])
        creep = np.array([math.isfinite(_num(members[i].get("creep_growth_phi"))) for i in order])
        ax.plot(K[snap], phi[snap], "o", color=color, ms=5)
        ax.plot(K[growth], phi[growth], "^", color=color, ms=5, mfc="none")
        ax.plot(K[gradual], phi[gradual], "s", color=color, ms=9, mfc="none", alpha=0.6)
        ax.plot(K[creep], phi[creep], "x", color="0.25", ms=8)
        drawn.update(snap=drawn["snap"] or bool(snap.any()), growth=drawn["growth"] or bool(growth.any()),
                     gradual=drawn["gradual"] or bool(gradual.any()), creep=drawn["creep"] or bool(creep.any()))
        for col, ls, which in (("short_limit_phi", "--", "short"), ("long_limit_phi", ":", "long")):
            vals = [_num(r[col]) for r in members if math.isfinite(_num(r[col]))]
            if vals:
                ax.axhline(float(np.median(vals)), color=color, ls=ls, lw=1.0)
                drawn[which] = True
    if np.all(np.array([_num(r[RATE]) for r in runs]) > 0):
        ax.set_xscale("log")
    ax.set_xlabel(key_label(RATE))
    ax.set_ylabel("critical " + LABEL_PHI)
    keys = (("short", dict(fmt="k--", lw=1.0), r"short-time limit ($\xi = 1$)"),
            ("long", dict(fmt="k:", lw=1.0), r"long-time limit ($\xi = \lambda$)"),
            ("snap", dict(fmt="ko", ms=5), "snap-through"),
            ("growth", dict(fmt="k^", ms=5, mfc="none"), "steepest growth (no fold)"),
            ("creep", dict(fmt="x", color="0.25", ms=8), "after a creep-driven growth at low voltage"),
            ("gradual", dict(fmt="ks", ms=9, mfc="none", alpha=0.6), f"gradual rise (sharpness < {GRADUAL:g})"))
    for which, style, text in keys:
        if drawn[which]:
            style = dict(style)
            ax.plot([], [], style.pop("fmt"), label=text, **style)
    legend(ax, fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.grid(alpha=0.3, which="both")
    ax.set_title("critical voltage against ramp rate", fontsize="medium")
    return finish(fig, owned, path, dpi)


def plot_critical_map(rows: list[dict], xkey: str, ykey: str, path=None, *, ax=None, dpi=None):
    """The critical voltage over two varied keys (cases with other keys varied too: the first of each); a key
    whose values are log-spaced (or the ramp rate) gets a log axis, however few its values. Returns the Figure."""
    fig, axes, owned = on_axes(ax, figsize=(6.4, 4.8))
    ax = axes[0, 0]
    if True:
        runs = [r for r in rows if r["role"] == "run"]
        xs = sorted({_num(r[xkey]) for r in runs})
        ys = sorted({_num(r[ykey]) for r in runs})
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in runs:
            i, j = ys.index(_num(r[ykey])), xs.index(_num(r[xkey]))
            if math.isnan(grid[i, j]):
                grid[i, j] = _num(r["critical_phi"])
        xlog, ylog = _logish(xs, xkey), _logish(ys, ykey)
        xe, ye = _edges(np.array(xs), xlog), _edges(np.array(ys), ylog)
        m = ax.pcolormesh(xe, ye, np.ma.masked_invalid(grid), shading="flat", cmap="viridis")
        fig.colorbar(m, ax=ax, label="critical " + LABEL_PHI)
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                if math.isfinite(grid[i, j]):
                    ax.text(math.sqrt(xe[j] * xe[j + 1]) if xlog else 0.5 * (xe[j] + xe[j + 1]),
                            math.sqrt(ye[i] * ye[i + 1]) if ylog else 0.5 * (ye[i] + ye[i + 1]),
                            f"{grid[i, j]:.3f}", ha="center", va="center", fontsize="x-small", color="w")
        if xlog:
            ax.set_xscale("log")
        if ylog:
            ax.set_yscale("log")
        ax.set_xticks(xs, [f"{v:g}" for v in xs])  # the varied values themselves
        ax.set_yticks(ys, [f"{v:g}" for v in ys])
        ax.minorticks_off()
        ax.set_xlabel(key_label(xkey))
        ax.set_ylabel(key_label(ykey))
        ax.set_title("critical voltage", fontsize="medium")
    return finish(fig, owned, path, dpi)


def _logish(v, key: str = "") -> bool:
    """Log-spaced values: positive, and (three or more) closer to a geometric than to an arithmetic sequence,
    or (two) a ratio of 4 or more; the ramp rate always, when positive."""
    v = np.sort(np.asarray(v, dtype=float))
    if len(v) < 2 or not np.all(v > 0):
        return False
    if key == RATE:
        return True
    if len(v) == 2:
        return bool(v[1] / v[0] >= 4.0)
    lin = np.std(np.diff(v)) / np.mean(np.diff(v)) if np.mean(np.diff(v)) > 0 else np.inf
    geo = np.std(np.diff(np.log(v))) / np.mean(np.diff(np.log(v))) if np.mean(np.diff(np.log(v))) > 0 else np.inf
    return bool(geo < lin)


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around the values, halfway between neighbours (in log where the axis is)."""
    if len(v) == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if v[0] > 0 else np.array([v[0] - 0.5, v[0] + 0.5])
    if log:
        lv = np.log(v)
        mid = 0.5 * (lv[1:] + lv[:-1])
        return np.exp(np.concatenate([[2 * lv[0] - mid[0]], mid, [2 * lv[-1] - mid[-1]]]))
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def plot_study(rows: list[dict], varied: list[str], folder, file_format: str = "png", dpi=None) -> list[str]:
    """The figures that fit a study, written into ``folder`` (returns their paths): the rate curve when K is
    varied, a map when two numeric keys are."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    runs = [r for r in rows if r["role"] == "run" and math.isfinite(_num(r.get("critical_phi")))]
    if not runs:
        return out
    if RATE in varied:
        out.append(_write(plot_critical_vs_rate(rows, varied), folder / f"critical_vs_rate.{file_format}", dpi))
    numeric = [k for k in varied if all(math.isfinite(_num(r[k])) for r in runs)
               and len({_num(r[k]) for r in runs}) > 1]
    if len(numeric) >= 2:
        out.append(_write(plot_critical_map(rows, numeric[0], numeric[1]), folder / f"critical_map.{file_format}", dpi))
    return out


def _write(fig, path, dpi) -> str:
    out = save(fig, path, dpi=dpi, layout=False)
    release(fig)
    return out

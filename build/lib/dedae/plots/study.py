"""Figures of a parameter study, drawn from its case table (``dedae.studies.sweep.read_table`` rows).

* :func:`plot_critical_vs_rate`: critical voltage against ramp rate K, one curve per combination of the other
  varied keys (e.g. per chamber volume), with that combination's short- and long-time quasi-static critical
  voltages as horizontal lines (the two limits a ramp must approach);
* :func:`plot_critical_map`: the critical voltage over two varied keys.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dedae.plots.common import LABEL_PHI, new_figure, palette, release, save

RATE = "voltage.rate"
GRADUAL = 3.0  # steepest growth at most this many times the mean dV/dphi: a gradual rise, not an instability
LABEL_KEY = {RATE: r"ramp rate $K$", "air.chamber_volume": r"$V_c/R^3$", "air.p0": r"$p_0R/\mu H$",
             "material.k": r"$k$ (equilibrium share)"}


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _group_label(key_vals) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]} = {v:g}" if isinstance(v, (int, float)) else f"{k.rsplit('.', 1)[-1]} = {v}"
                     for k, v in key_vals)


def plot_critical_vs_rate(rows: list[dict], varied: list[str], path) -> str:
    """Critical voltage against K (log axis), one curve per combination of the other varied keys."""
    fig, axes = new_figure(figsize=(8.6, 4.6))
    ax = axes[0, 0]
    try:
        runs = [r for r in rows if r["role"] == "run"]
        others = [k for k in varied if k != RATE]  # one curve per combination of these
        groups: dict[tuple, list] = {}
        for r in runs:
            groups.setdefault(tuple(r[k] for k in others), []).append(r)
        colors = palette(max(1, len(groups)))
        def order_of(item):
            return [(0, _num(x), "") if math.isfinite(_num(x)) else (1, 0.0, str(x)) for x in item[0]]

        for (gkey, members), color in zip(sorted(groups.items(), key=order_of), colors):
            K = np.array([_num(r[RATE]) for r in members])
            phi = np.array([_num(r["critical_phi"]) for r in members])
            order = np.argsort(K)
            K, phi = K[order], phi[order]
            kinds = [members[i]["critical_kind"] for i in order]
            label = _group_label(list(zip(others, gkey))) or "cases"
            ax.plot(K, phi, "-", color=color, lw=1.4, label=label)
            snap = np.array([k == "snap_through" for k in kinds])
            ax.plot(K[snap], phi[snap], "o", color=color, ms=5)
            ax.plot(K[~snap], phi[~snap], "^", color=color, ms=5, mfc="none")
            gradual = np.array([_num(members[i].get("critical_sharpness")) < GRADUAL for i in order])
            ax.plot(K[gradual], phi[gradual], "s", color=color, ms=9, mfc="none", alpha=0.6)
            creep = np.array([math.isfinite(_num(members[i].get("creep_growth_phi"))) for i in order])
            ax.plot(K[creep], phi[creep], "x", color="0.25", ms=8)
            for col, ls in (("short_limit_phi", "--"), ("long_limit_phi", ":")):
                vals = [_num(r[col]) for r in members if math.isfinite(_num(r[col]))]
                if vals:
                    ax.axhline(float(np.median(vals)), color=color, ls=ls, lw=1.0)
        ax.set_xscale("log")
        ax.set_xlabel(LABEL_KEY[RATE])
        ax.set_ylabel("critical " + LABEL_PHI)
        ax.plot([], [], "k--", lw=1.0, label=r"short-time limit ($\xi = 1$)")
        ax.plot([], [], "k:", lw=1.0, label=r"long-time limit ($\xi = \lambda$)")
        ax.plot([], [], "ko", ms=5, label="snap-through")
        ax.plot([], [], "k^", ms=5, mfc="none", label="steepest growth (no fold)")
        ax.plot([], [], "x", color="0.25", ms=8, label="after a creep-driven growth at low voltage")
        ax.plot([], [], "ks", ms=9, mfc="none", alpha=0.6, label=f"gradual rise (sharpness < {GRADUAL:g})")
        ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
        ax.grid(alpha=0.3, which="both")
        ax.set_title("critical voltage against ramp rate", fontsize=10)
        return save(fig, path)
    finally:
        release(fig)


def plot_critical_map(rows: list[dict], xkey: str, ykey: str, path) -> str:
    """The critical voltage over two varied keys (cases with other keys varied too: the first of each)."""
    fig, axes = new_figure(figsize=(6.4, 4.8))
    ax = axes[0, 0]
    try:
        runs = [r for r in rows if r["role"] == "run"]
        xs = sorted({_num(r[xkey]) for r in runs})
        ys = sorted({_num(r[ykey]) for r in runs})
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in runs:
            i, j = ys.index(_num(r[ykey])), xs.index(_num(r[xkey]))
            if math.isnan(grid[i, j]):
                grid[i, j] = _num(r["critical_phi"])
        xe, ye = _edges(np.array(xs)), _edges(np.array(ys))
        m = ax.pcolormesh(xe, ye, np.ma.masked_invalid(grid), shading="flat", cmap="viridis")
        fig.colorbar(m, ax=ax, label="critical " + LABEL_PHI)
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                if math.isfinite(grid[i, j]):
                    ax.text(math.sqrt(xe[j] * xe[j + 1]) if _logish(xs) else 0.5 * (xe[j] + xe[j + 1]),
                            math.sqrt(ye[i] * ye[i + 1]) if _logish(ys) else 0.5 * (ye[i] + ye[i + 1]),
                            f"{grid[i, j]:.3f}", ha="center", va="center", fontsize=6, color="w")
        if _logish(xs):
            ax.set_xscale("log")
        if _logish(ys):
            ax.set_yscale("log")
        ax.set_xlabel(LABEL_KEY.get(xkey, xkey))
        ax.set_ylabel(LABEL_KEY.get(ykey, ykey))
        ax.set_title("critical voltage", fontsize=10)
        return save(fig, path)
    finally:
        release(fig)


def _logish(v) -> bool:
    v = np.asarray(v, dtype=float)
    return len(v) > 2 and bool(np.all(v > 0)) and v.max() / v.min() > 20


def _edges(v: np.ndarray) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if v[0] > 0 else np.array([v[0] - 0.5, v[0] + 0.5])
    if _logish(v):
        lv = np.log(v)
        mid = 0.5 * (lv[1:] + lv[:-1])
        return np.exp(np.concatenate([[2 * lv[0] - mid[0]], mid, [2 * lv[-1] - mid[-1]]]))
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def plot_study(rows: list[dict], varied: list[str], folder) -> list[str]:
    """The figures that fit a study: the rate curve when K is varied, a map when two numeric keys are."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    runs = [r for r in rows if r["role"] == "run" and math.isfinite(_num(r.get("critical_phi")))]
    if not runs:
        return out
    if RATE in varied:
        out.append(plot_critical_vs_rate(rows, varied, folder / "critical_vs_rate.png"))
    numeric = [k for k in varied if all(math.isfinite(_num(r[k])) for r in runs)
               and len({_num(r[k]) for r in runs}) > 1]
    if len(numeric) >= 2:
        out.append(plot_critical_map(rows, numeric[0], numeric[1], folder / "critical_map.png"))
    return out

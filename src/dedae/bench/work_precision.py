"""``dedae bench``: speed against error on three scenes, measured side by side in one process.

* S1 (paper fig. 9): constant phi = 0.12 at t = 0+, fixed air Vc = 275, p0 = 1.9, k = 0.5, t in [0, 10];
  snaps through at t ~ 0.312.
* S2 (paper fig. 12): ramp phi = 0.5 t, Vc = 525, to shortly after its critical voltage (steepest growth,
  the fold is narrowly missed), t in [0, 0.25].
* S3 (paper fig. 4): hyperelastic p-V curve at phi = 0.17 (continuation, no time).

Parts (each writes into the output folder; nothing is asserted about a time):
1. references: Richardson extrapolation in N (second order) from three grids at a tolerance far
   below the ladder's, with an error estimate and provenance (settings, git commit, date), cached in
   ``reference_<scene>.json``;
2. work-precision: errors in what users read (V(t), pole stretch, snap time / critical voltage, jump size;
   S3: first fold pressure, V at fixed p) over N x rtol and the linear solvers; ``work_precision.csv``,
   ``work_precision_<scene>.png``; on S3's grid also fig. 5's seven volumes against N, with their observed order
   and error constant (``fig5_convergence.json``);
3. scaling: cost per IDA step and per callback against N, IDA statistics, a cProfile split of the wall time;
4. accuracy: ``numerics.accuracy`` asked against the error delivered (S1, S2 and S4, which calibrated its error
   model, and S5, which did not), and the error-model constants;
5. Richardson in N: S1 and S2 with ``numerics.extrapolation: richardson`` over N x rtol, their error constant
   err N^4 and the time at equal error against the plain runs.
``summary.md`` collects the tables.
"""

from __future__ import annotations

import cProfile
import csv
import datetime as _dt
import json
import platform
import pstats
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from dedae.analyses.inflation import inflate_scene
from dedae.analyses.recorder import zero_dashpots
from dedae.analyses.scene import scene_from
from dedae.analyses.transient import run_transient
from dedae.bench.scenes import CONFIGS, errors, measure, richardson, scene
from dedae.discrete.membrane import Membrane
from dedae.io import accuracy as _accuracy
from dedae.io.config import load_config
from dedae.model.loading import Pressure
from dedae.static.equilibria import equilibrium_curve, search_equilibria
from dedae.static.extrema import refine
from dedae.static.newton import bordered_newton, newton, volume_constraint
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import indicator_exact
from dedae.transient.dae import DENSE_MAX_STATES


# ============================================================================ S3: the curve's numbers
def _volume_controlled(mem: Membrane, phi: float, V_target: float, q0, p0: float, tol: float = 1e-10):
    """Equilibrium at prescribed volume (p the multiplier): Newton on [grad F - p dV, V - V*] = 0.
    p(V) is smooth through the pressure folds, so the fold pressure is its maximum."""
    sol = bordered_newton(EquilibriumProblem(mem, Pressure(p0), phi), q0, volume_constraint(V_target), p0,
                          tol=tol, step_tol=1e-14, final_factor=None)
    return sol.q, sol.p


def curve_numbers(cells: int) -> dict:
    """S3 on N cells: the traced curve's wall time and its first fold pressure as read from the curve points
    (max p before the first fall), and the discrete-exact values: the first fold pressure (max of p(V) at
    prescribed V) and V on the first branch at p = P_FIX."""
    cfg = load_config(CONFIGS["S3"], [("numerics.cells", int(cells))])
    sc = scene_from(cfg)
    mat = sc.material.short_time()
    t0 = time.perf_counter()
    traced = equilibrium_curve(mat, sc.grid, sc.voltage.phi, sc.curve_p_max, sc.curve_V_max, sc.curve_points)
    wall = time.perf_counter() - t0
    mem, pts = traced.membrane, traced.points
    ps, Vs = pts.column("p"), pts.column("V")
    i = int(np.argmax(np.diff(ps) < 0))  # first point after which p falls: the first fold
    lo, hi = Vs[max(i - 1, 0)], Vs[min(i + 1, len(Vs) - 1)]
    state = {"q": pts.states[i], "p": ps[i]}

    def p_of(V):
        q, p = _volume_controlled(mem, sc.voltage.phi, V, state["q"], state["p"])
        state.update(q=q, p=p)
        return p

    fold = refine(p_of, lo, hi, maximum=True, xatol=1e-9 * hi)
    # V at fixed p on the first branch (pressure control, Newton from the nearest curve point below the fold)
    p_fix = P_FIX
    j = int(np.argmin(np.abs(ps[: i + 1] - p_fix)))
    q = newton(EquilibriumProblem(mem, Pressure(p_fix), sc.voltage.phi), pts.states[j])
    V_fix = mem.volume(q)
    return {"wall_s": wall, "points": len(ps), "p_fold_curve": float(ps[i]), "p_fold": fold.value,
            "V_fold": fold.x, "V_at_p": V_fix, "V_fold_curve": float(Vs[i])}


P_FIX = 1.2  # S3: V read at this pressure on the first (rising) branch
FIG5_P = 1.47  # S3: fig. 5's seven coexisting equilibria at this pressure (phi = 0.17)


def fig5_convergence(ns, log=print) -> dict:
    """Fig. 5's seven volumes (S3's material and voltage, p = FIG5_P) on S3's grid (the curves' grid,
    docs/numerics.md) at N = ns (each twice the last): per state the observed order from the three finest
    grids, the Richardson value from the two finest, and per N the largest relative error against it and
    that error times N^2 (the error constant). A grid with fewer than seven states gives NaN errors."""
    vols = {}
    for n in ns:
        sc = scene_from(load_config(CONFIGS["S3"], [("numerics.cells", int(n))]))
        found = search_equilibria(sc.material.short_time(), sc.grid, sc.voltage.phi, FIG5_P)
        vols[n] = [st["V"] for st in found.states]
        log(f"  fig. 5 volumes N={n}: {len(vols[n])} states")
    fine = [n for n in ns if len(vols[n]) == 7]
    out = {"cells": list(ns), "grading": float(load_config(CONFIGS["S3"])["numerics.grading"]),
           "counts": [len(vols[n]) for n in ns], "volumes": [vols[n] for n in ns]}
    if len(fine) < 3:
        return {**out, "order": None, "converged": None, "max_error": [np.nan] * len(ns),
                "constant": [np.nan] * len(ns)}
    a, b, c = (np.array(vols[n]) for n in fine[-3:])
    order = np.log2(np.abs(b - a) / np.abs(c - b))
    conv = richardson(b, c)
    err = [float(np.max(np.abs(np.array(vols[n]) / conv - 1.0))) if len(vols[n]) == 7 else np.nan for n in ns]
    return {**out, "order": order.tolist(), "converged": conv.tolist(), "max_error": err,
            "constant": [e * n * n for e, n in zip(err, ns)]}


def fig5_accuracy(asks, converged, log=print) -> list[dict]:
    """S3 asked ``numerics.accuracy`` (the curves' error model, C_CURVE): fig. 5's seven volumes against the
    converged ones of :func:`fig5_convergence`."""
    rows = []
    for acc in asks:
        sc = scene_from(load_config(CONFIGS["S3"], [("numerics.accuracy", float(acc))]))
        found = search_equilibria(sc.material.short_time(), sc.grid, sc.voltage.phi, FIG5_P)
        V = np.array([st["V"] for st in found.states])
        err = float(np.max(np.abs(V / np.asarray(converged) - 1.0))) if len(V) == 7 else np.nan
        rows.append({"asked": acc, "cells": sc.grid.cells, "states": len(V), "err_V": err})
        log(f"  accuracy S3 (fig. 5 volumes) {acc:g}: N={sc.grid.cells} -> {len(V)} states, err_V {err:.2e}")
    return rows


# ============================================================================ references
def _provenance() -> dict:
    here = Path(__file__).resolve().parent
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=here, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return "unknown"
    from dedae.version import __version__
    return {"git_commit": git("rev-parse", "HEAD"), "git_dirty": bool(git("status", "--porcelain", "--", ".")),
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "dedae_version": __version__, "python": platform.python_version(), "machine": platform.machine()}


def reference(name: str, ns=(200, 400, 800), rtol: float = 1e-9, outdir: Path | None = None,
              refresh: bool = False, log=print) -> dict:
    """Richardson reference for a scene from grids ns (each twice the last) at rtol; its error estimate is the
    change between the extrapolations from (ns[0], ns[1]) and (ns[1], ns[2]). Cached in outdir when the
    settings match (the commit is recorded, not required to match: the reference is of the model)."""
    settings = {"scene": name, "cells": list(ns), "rtol": rtol, "config": CONFIGS[name]}
    path = None if outdir is None else Path(outdir) / f"reference_{name}.json"
    if path is not None and path.exists() and not refresh:
        stored = json.loads(path.read_text())
        if stored.get("settings") == json.loads(json.dumps(settings)):
            log(f"reference {name}: cached ({path})")
            return stored
    t0 = time.perf_counter()
    if name == "S3":
        runs = [curve_numbers(n) for n in ns]
        keys = ("p_fold", "V_at_p")
        vals = {k: [r[k] for r in runs] for k in keys}
        ref = {k: richardson(v[1], v[2]) for k, v in vals.items()}
        est = {k: abs(richardson(v[1], v[2]) - richardson(v[0], v[1])) for k, v in vals.items()}
        data = {"values": ref, "error_estimate": est, "raw": vals}
    else:
        runs = [measure(scene(name, n, rtol)) for n in ns]
        for r in runs:
            if not r["status"].startswith("complete"):
                raise RuntimeError(f"reference run {name} failed: {r['status']}")
        t_out = runs[-1]["t"]
        series = {"V": [r["V"] for r in runs], "pole": [r["pole"] for r in runs]}
        scalars = {"snap_t": [r["snap_t"] for r in runs], "jump": [r["jump"] for r in runs],
                   "crit_phi": [r["crit_phi"] for r in runs], "crit_t": [r["crit_t"] for r in runs]}
        ref = {k: richardson(v[1], v[2]) for k, v in {**series, **scalars}.items()}
        est = {k: richardson(v[1], v[2]) - richardson(v[0], v[1]) for k, v in {**series, **scalars}.items()}
        rel = {k: float(np.nanmax(np.abs(est[k]) / np.abs(ref[k]))) if np.any(np.isfinite(ref[k])) else None
               for k in series}
        data = {"t": t_out.tolist(), "values": {k: np.asarray(v).tolist() for k, v in ref.items()},
                "error_estimate": {**{k: rel[k] for k in series},
                                   **{k: (None if not np.isfinite(est[k]) else float(abs(est[k]))) for k in scalars}},
                "raw_fine": {k: (float(v[-1]) if np.isscalar(v[-1]) else None) for k, v in scalars.items()},
                "walls_s": [r["wall_s"] for r in runs]}
    out = {"settings": settings, "provenance": _provenance(), "wall_s": time.perf_counter() - t0, **data}
    out = json.loads(json.dumps(out, default=float).replace("NaN", "null"))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1))
    log(f"reference {name}: {out['wall_s']:.1f} s")
    return out


# ============================================================================ parts
def work_precision(name, ref, ladder, rtols, log=print) -> list[dict]:
    rows = []
    if name == "S3":
        for n in ladder:
            m = curve_numbers(n)
            rows.append({"scene": name, "cells": n, "rtol": np.nan, "solver": "-", "wall_s": m["wall_s"],
                         "steps": m["points"], "nfev": 0, "njev": 0, "nevents": 0, **errors(name, m, ref)})
            log(f"  {name} N={n}: {m['wall_s']:.2f} s, err_fold {rows[-1]['err_event']:.2e}")
        return rows
    for n in ladder:
        for rtol in rtols:
            m = measure(scene(name, n, rtol))
            rows.append(_row(name, n, rtol, m["linear_solver"], m, ref))
            log(f"  {name} N={n} rtol={rtol:g}: {m['wall_s']:.2f} s, {m['steps']} steps, "
                f"err_V {rows[-1]['err_V']:.2e}")
    return rows


def _row(name, cells, rtol, solver, m, ref) -> dict:
    """One work-precision row: the run's settings, its costs and its errors against ``ref``."""
    return {"scene": name, "cells": cells, "rtol": rtol, "solver": solver, "wall_s": m["wall_s"], "cpu_s": m["cpu_s"],
            "steps": m["steps"], "nfev": m["nfev"], "njev": m["njev"], "nevents": m["nevents"], **errors(name, m, ref),
            "status": m["status"]}


def richardson_work_precision(name, ref, ladder, rtols, log=print) -> list[dict]:
    """The scene with ``numerics.extrapolation: richardson`` (runs on N and 2N cells, fourth order in 1/N):
    rows like :func:`work_precision`'s, ``cells`` the coarse grid, ``solver`` "richardson"."""
    rows = []
    for n in ladder:
        for rtol in rtols:
            m = measure(scene(name, n, rtol, extrapolation="richardson"))
            rows.append(_row(name, n, rtol, "richardson", m, ref))
            log(f"  {name} richardson N={n}/{2 * n} rtol={rtol:g}: {m['wall_s']:.2f} s, {m['steps']} steps, "
                f"err_V {rows[-1]['err_V']:.2e}")
    return rows


def time_at_error_level(rows, level: float) -> dict | None:
    """The cheapest row whose error in V is at most ``level`` (None: no row reaches it)."""
    ok = [r for r in rows if np.isfinite(r["err_V"]) and r["err_V"] <= level]
    return min(ok, key=lambda r: r["wall_s"]) if ok else None


def _richardson_lines(rows, rich_rows, levels=(1e-3, 1e-4, 1e-5, 1e-6, 1e-7)) -> list[str]:
    """The summary's comparison of the plain and the extrapolated runs: error constants and time at equal error."""
    L = ["", "## Richardson in N (numerics.extrapolation: richardson)", "",
         "Extrapolated V(t) error against the coarse grid N (runs on N and 2N), at each N's tightest rtol; "
         f"C = err_V N^4 (model C_RICHARDSON = {_accuracy.C_RICHARDSON}).", "",
         "| scene | N / 2N | rtol | err V | err V N^4 | err event | wall s |", "|---|---|---|---|---|---|---|"]
    for sc in sorted({r["scene"] for r in rich_rows}):
        for n in sorted({r["cells"] for r in rich_rows if r["scene"] == sc}):
            r = min((r for r in rich_rows if r["scene"] == sc and r["cells"] == n), key=lambda r: r["rtol"])
            L.append(f"| {sc} | {n} / {2 * n} | {r['rtol']:g} | {_fmt(r['err_V'])} | {r['err_V'] * n ** 4:.2f} | "
                     f"{_fmt(r['err_event'])} | {r['wall_s']:.2f} |")
    L += ["", "Time at equal error in V (the cheapest run of each ladder within the level; ratio = plain / "
          "extrapolated):", "", "| scene | error level | plain: N, rtol, wall s | richardson: N/2N, rtol, wall s | "
          "ratio |", "|---|---|---|---|---|"]
    for sc in sorted({r["scene"] for r in rich_rows}):
        for level in levels:
            a = time_at_error_level([r for r in rows if r["scene"] == sc], level)
            b = time_at_error_level([r for r in rich_rows if r["scene"] == sc], level)
            if a is None and b is None:
                continue
            fa = f"{a['cells']}, {a['rtol']:g}, {a['wall_s']:.2f}" if a else "not reached"
            fb = f"{b['cells']}/{2 * b['cells']}, {b['rtol']:g}, {b['wall_s']:.2f}" if b else "not reached"
            ratio = f"{a['wall_s'] / b['wall_s']:.1f}x" if a and b else "-"
            L.append(f"| {sc} | {level:g} | {fa} | {fb} | {ratio} |")
    return L


def solver_work_precision(ref, ns, rtols, log=print) -> list[dict]:
    """S1's work-precision for each linear solver named (the main ladder runs ``auto``: dense up to
    DENSE_MAX_STATES states, sparse above). scikit-sundae 1.2 takes the band and dense Jacobians as N x N arrays,
    and the gas-law row and column make the band full: O(N^2) memory and O(N^3) factorisations, hence the shorter
    ladder."""
    rows = []
    for solver in ("sparse", "band", "dense"):
        for n in ns:
            for rtol in rtols:
                m = measure(scene("S1", n, rtol, linear_solver=solver))
                rows.append(_row("S1", n, rtol, solver, m, ref))
                log(f"  S1 {solver} N={n} rtol={rtol:g}: {m['wall_s']:.2f} s, err_V {rows[-1]['err_V']:.2e}")
    return rows


def _callback_costs(n: int, repeat: int = 20) -> dict:
    """ms per residual, Jacobian and event evaluation at the S1 switch-on state (N cells), timed in turn."""
    from dedae.transient import events as ev
    from dedae.transient.dae import BalloonDAE

    sc = scene("S1", n, 1e-6)
    mem = Membrane(sc.grid, sc.material)
    inflated = inflate_scene(sc, mem)
    q, gas = inflated.q, inflated.gas
    z1, z2 = zero_dashpots(mem)
    dae = BalloonDAE(mem, gas, sc.voltage)
    y = dae.pack(q, z1, z2)
    yp = np.zeros_like(y)
    res = np.empty_like(y)
    J = np.empty(dae.nnz)
    settings = ev.EventSettings()
    ev.event_values(mem, gas, q, z1, z2, 0.0, settings)  # seeds the warm start

    def exact_event():  # the same work with the banded eigensolver's indicator
        return indicator_exact(mem, EquilibriumProblem(mem, gas, 0.0, z1, z2).terms(q))

    def clock(f):
        f()
        t0 = time.perf_counter()
        for _ in range(repeat):
            f()
        return 1e3 * (time.perf_counter() - t0) / repeat

    return {"residual_ms": clock(lambda: dae.residual(0.0, y, yp, res)),
            "jacobian_ms": clock(lambda: dae.jacobian_csc(0.0, y, 1.0, J)),
            "event_ms": clock(lambda: ev.event_values(mem, gas, q, z1, z2, 0.0, settings)),
            "event_exact_ms": clock(exact_event)}


def scaling(ns, log=print) -> list[dict]:
    """Cost per IDA step on S1 before the snap (t in [0, 0.25], rtol 1e-6) and per callback, against N.
    ``step_ms`` is the time inside IDA's steps (Segment.advance: SUNDIALS and every callback) per step;
    ``ms_per_step`` the whole run's wall time (inflation and switch-on included) per step."""
    from dedae.transient.segment import Segment

    rows = []
    for n in ns:
        sc = replace(scene("S1", n, 1e-6), t_end=0.25, outputs=(0.0, 0.25))
        inside = [0.0]
        advance = Segment.advance

        def timed_advance(self, _advance=advance):
            t0 = time.perf_counter()
            try:
                return _advance(self)
            finally:
                inside[0] += time.perf_counter() - t0

        Segment.advance = timed_advance
        try:
            t0 = time.perf_counter()
            r = run_transient(sc)
            w = time.perf_counter() - t0
        finally:
            Segment.advance = advance
        cb = _callback_costs(n, repeat=max(3, 2000 // n))
        steps = max(1, r.solver.steps)
        rows.append({"cells": n, "steps": r.solver.steps, "nfev": r.solver.residual_evals,
                     "njev": r.solver.jacobian_evals, "nevents": r.solver.extra.get("event_evals", 0),
                     "wall_s": w, "ms_per_step": 1e3 * w / steps, "step_ms": 1e3 * inside[0] / steps, **cb})
        log(f"  scaling N={n}: {rows[-1]['step_ms']:.2f} ms per IDA step ({rows[-1]['ms_per_step']:.2f} ms/step "
            "with the set-up)")
    return rows


#: paper fig. 12's ramp K = 0.5, Vc = 525 to phi = 0.2 at its shipped numerics (configs/fig12_ramp_K05_vc525.yaml):
#: the approach to slack
SLACK_RAMP = {"name": "fig12_ramp_K05_vc525", "analysis": "transient", "material": {"k": 0.5, "jlim": 270},
              "air": {"control": "fixed", "p0": 1.9, "chamber_volume": 525},
              "voltage": {"program": "ramp", "rate": 0.5, "phi_end": 0.2}, "time": {"t_end": 0.4, "outputs": 101},
              "numerics": {"cells": 80}}


def slack_approach(log=print) -> dict:
    """The fig. 12 ramp K = 0.5, Vc = 525 at its shipped numerics: IDA steps, Jacobians and wall time to its end
    (slack), where it ends and its critical voltage (the reference's steepest growth: phi = 0.10859)."""
    sc = scene_from(load_config(SLACK_RAMP))
    t0 = time.perf_counter()
    r = run_transient(sc)
    wall = time.perf_counter() - t0
    last = r.events[-1] if r.events else None
    out = {"status": r.status, "steps": r.solver.steps, "njev": r.solver.jacobian_evals, "wall_s": wall,
           "end_phi": float(last.phi) if last is not None else float("nan"),
           "end_kind": last.kind if last is not None else "-",
           "crit_phi": float((r.critical or {}).get("phi", float("nan")))}
    log(f"  slack approach: {out['steps']} steps, {out['njev']} Jacobians, {wall:.1f} s, {out['end_kind']} at "
        f"phi = {out['end_phi']:.6f}")
    return out


#: a first use of the compiled kernels (the response, the cell terms, the DAE's residual and Jacobian, the
#: indicator's factorisation and the Morse index) on a small S1 state, then a short S1 run (20 cells, t to 0.5:
#: the snap's landing and the outputs use kernels the callbacks do not), timed in a fresh interpreter
_START_PROBE = """
import time
t0 = time.perf_counter()
from dedae.bench.work_precision import _callback_costs
t1 = time.perf_counter()
_callback_costs(20, repeat=1)
from dedae.static.stability import morse_index
t2 = time.perf_counter()
from dedae.bench.scenes import scene
from dedae.analyses.transient import run_transient
from dataclasses import replace
run_transient(replace(scene("S1", 20, 1e-6), t_end=0.5, outputs=(0.0, 0.25, 0.5)))
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def start_costs(log=print) -> dict:
    """Cold and warm start of the compiled kernels (numba, cache=True), each in a fresh interpreter: cold with an
    empty kernel cache (the first run after an install compiles every kernel), warm with the cache that run
    left (later runs load the machine code). Import and first-use seconds of each."""
    import os
    import sys
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for kind in ("cold", "warm"):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", _START_PROBE], env=env, capture_output=True, text=True,
                               timeout=1800)
            wall = time.perf_counter() - t0
            imp, first, run = ((float(v) for v in r.stdout.split()[-3:]) if r.returncode == 0
                               else (np.nan, np.nan, np.nan))
            out[kind] = {"import_s": imp, "first_use_s": first, "first_run_s": run, "process_s": wall}
            log(f"  start {kind}: import {imp:.2f} s, first use of the kernels {first:.2f} s, a short S1 run "
                f"{run:.2f} s, process {wall:.2f} s")
    return out


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def blas_threads(n: int = 331, repeats: int = 1000, log=print) -> dict:
    """ms per dense solve of n unknowns (two right-hand sides: a run's LAPACK calls are this small) on OpenBLAS's
    own thread count and on one thread (analyses/blas.py), quiet and with one busy process beside this one."""
    import multiprocessing

    from threadpoolctl import threadpool_limits

    from dedae.analyses.blas import one_blas_thread

    rng = np.random.default_rng(0)
    A, b = rng.random((n, n)) + n * np.eye(n), rng.random((n, 2))

    def per_solve():
        for _ in range(20):
            np.linalg.solve(A, b)
        t0 = time.perf_counter()
        for _ in range(repeats):
            np.linalg.solve(A, b)
        return (time.perf_counter() - t0) / repeats * 1e3

    out = {}
    for load in ("quiet", "one busy process"):
        busy = None
        if load != "quiet":
            busy = multiprocessing.get_context("spawn").Process(target=_spin, args=(60.0,), daemon=True)
            busy.start()
            time.sleep(0.5)
        try:
            with threadpool_limits(limits=None):
                default = per_solve()
            with one_blas_thread():
                one = per_solve()
        finally:
            if busy is not None:
                busy.terminate()
                busy.join()
        out[load] = {"default_ms": default, "one_thread_ms": one}
        log(f"  BLAS {load}: {default:.2f} ms per solve on OpenBLAS's threads, {one:.2f} ms on one")
    return out


def profile(n: int, rtol: float) -> dict:
    """cProfile of one S1 run: shares of wall time in the Python callbacks, in IDA (and its wrapper), and the
    fixed costs apart: the inflation, the switch-on of the voltage, the stored outputs; the rest is the run loop
    (landing, step bookkeeping, segment set-up)."""
    sc = scene("S1", n, rtol)
    pr = cProfile.Profile()
    pr.enable()
    run_transient(sc)
    pr.disable()
    st = pstats.Stats(pr).stats
    cum = {}
    for (fname, _, func), (_, _, tt, ct, _) in st.items():
        key = (Path(fname).name, func)
        cum[key] = cum.get(key, 0.0) + ct
    total = cum.get(("transient.py", "run_transient"), sum(v[2] for v in st.values()))

    def c(file, func):
        return cum.get((file, func), 0.0)

    step = c("_solver.py", "step")
    res, jac, evs = c("dae.py", "residual"), c("segment.py", "jacfn"), c("segment.py", "__call__")
    store = c("recorder.py", "store")
    # the switch-on stores the first outputs: that time is the outputs' share, not the switch-on's
    stored_at_switch_on = sum(ct for (fname, _, func), (_, _, _, _, callers) in st.items()
                              if (Path(fname).name, func) == ("recorder.py", "store")
                              for (cf, _, cfunc), (_, _, _, ct) in callers.items()
                              if (Path(cf).name, cfunc) == ("transient.py", "switch_on"))
    shares = {"residual": res, "jacobian": jac, "events": evs,
              "IDA (inside SUNDIALS + wrapper)": step - res - jac - evs, "outputs (store)": store,
              "inflation": c("inflation.py", "inflate_scene"),
              "switch-on": c("transient.py", "switch_on") - stored_at_switch_on}
    shares["run loop and the rest"] = total - sum(shares.values())
    return {"total_s": total, "shares": {k: v / total for k, v in shares.items()}}


def accuracy_check(name, ref, asks, log=print) -> list[dict]:
    rows = []
    for acc in asks:
        sc = scene(name, accuracy=acc)
        m = measure(sc)
        e = errors(name, m, ref)
        rows.append({"scene": name, "asked": acc, "cells": sc.grid.cells, "rtol": sc.rtol, "wall_s": m["wall_s"],
                     "extrapolation": sc.extrapolation, **e})
        log(f"  accuracy {name} {acc:g}: N={sc.grid.cells} ({sc.extrapolation}) rtol={sc.rtol:g} -> "
            f"err_V {e['err_V']:.2e}")
    return rows


# ============================================================================ main
def main(outdir: str = "outputs/bench", quick: bool = False, scenes=("S1", "S2", "S3"), refresh: bool = False,
         log=None, ladder=None, rtols=None, scale_ns=None, baseline: bool = True) -> str:
    """Run the bench (``quick``: coarse ladder, references on 50/100/200, < 2 minutes on an idle machine).
    ``ladder``, ``rtols``, ``scale_ns`` replace the full run's lists (a partial study)."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    log = log or (lambda s: None)
    t_start = time.perf_counter()
    if quick:
        ref_ns, ref_rtol = {"S1": (50, 100, 200), "S2": (50, 100, 200), "S3": (50, 100, 200)}, 1e-8
        ladder_, rtols_, s3_ladder = [25, 50, 100], [1e-4, 1e-6], [25, 50]
        solver_ns, solver_rtols, scale_ns_, asks, prof = [25], [1e-4], [100, 200, 400], [], (50, 1e-5)
        fig5_ns = (60, 120, 240)
        rich_ladder, rich_rtols, acc_scenes = [20, 40], [1e-4, 1e-6], ()
    else:
        ref_ns, ref_rtol = {"S1": (200, 400, 800), "S2": (200, 400, 800), "S3": (100, 200, 400)}, 1e-9
        ladder_, rtols_, s3_ladder = [25, 50, 100, 160, 200, 400, 800], [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9], \
            [25, 50, 100, 200]
        solver_ns, solver_rtols = [25, 50, 100, 200, 400], [1e-3, 1e-6]
        scale_ns_, asks, prof = [100, 200, 400, 800, 1600], [1e-3, 1e-4, 1e-5, 1e-6], (155, 1e-5)
        fig5_ns = (100, 200, 400, 800)
        rich_ladder, rich_rtols, acc_scenes = [20, 40, 80, 160], [1e-4, 1e-5, 1e-6, 1e-7, 1e-8], ("S4", "S5")
    ladder = list(ladder) if ladder else ladder_
    rtols = list(rtols) if rtols else rtols_
    scale_ns = list(scale_ns) if scale_ns else scale_ns_
    refs = {s: reference(s, ref_ns[s], ref_rtol, out if not quick else out / "quick", refresh, log) for s in scenes}
    rows, rich_rows = [], []
    for s in scenes:
        rows += work_precision(s, refs[s], s3_ladder if s == "S3" else ladder, rtols, log)
        if s in ("S1", "S2"):
            rich_rows += richardson_work_precision(s, refs[s], rich_ladder, rich_rtols, log)
    fig5 = fig5_convergence(fig5_ns, log) if "S3" in scenes else None
    if fig5 is not None:
        if asks and fig5["converged"] is not None:
            fig5["accuracy"] = fig5_accuracy(asks, fig5["converged"], log)
        (out / "fig5_convergence.json").write_text(json.dumps(fig5, indent=1, default=float).replace("NaN", "null"))
    solver_rows = solver_work_precision(refs["S1"], solver_ns, solver_rtols, log) if "S1" in scenes else []
    scale_rows = scaling(scale_ns, log)
    start = start_costs(log)
    blas = blas_threads(log=log)
    slack = None if quick else slack_approach(log)
    prof_row = profile(*prof)
    acc_rows = []
    for s in ("S1", "S2"):
        if s in scenes and asks:
            acc_rows += accuracy_check(s, refs[s], asks, log)
    for s in acc_scenes:  # a scene the error model was not calibrated on
        if asks:
            acc_rows += accuracy_check(s, reference(s, ref_ns["S1"], ref_rtol, out, refresh, log), asks, log)
    base_lines = []
    if baseline and ("S1" in scenes or "S3" in scenes):
        from dedae.bench import baseline as bench_baseline  # the paper's shooting method beside the DAE

        log("baseline: shooting against the DAE on S1 and S3")
        s1_rows = [r for r in rows if r["scene"] == "S1"]  # the main ladder (numerics.linear_solver: auto)
        base_lines = bench_baseline.run(out, quick=quick,
                                        s1_whole=(refs["S1"], s1_rows) if "S1" in scenes else None)
    total = time.perf_counter() - t_start

    fields = ["scene", "cells", "rtol", "solver", "wall_s", "cpu_s", "steps", "nfev", "njev", "nevents", "err_V", "err_pole",
              "err_event", "err_jump", "err_event_read", "status"]
    with open(out / "work_precision.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows + rich_rows + solver_rows)
    text = _summary(refs, rows, solver_rows, scale_rows, prof, prof_row, acc_rows, total, quick, start, slack, fig5)
    if rich_rows:
        text = text.rstrip("\n") + "\n" + "\n".join(_richardson_lines(rows, rich_rows)) + "\n"
    text = text.rstrip("\n") + "\n" + "\n".join(_blas_lines(blas)) + "\n"
    if base_lines:
        text = text.rstrip("\n") + "\n\n" + "\n".join(base_lines) + "\n"
    (out / "summary.md").write_text(text)
    _plots(out, rows, scenes)
    return text


def _blas_lines(blas: dict) -> list[str]:
    L = ["", "## BLAS threads (a run computes on one: analyses/blas.py)", "",
         "ms per dense solve of 331 unknowns, two right-hand sides (a run's LAPACK calls are this small or smaller):", "",
         "| load | OpenBLAS's threads | one thread |", "|---|---|---|"]
    return L + [f"| {k} | {v['default_ms']:.2f} | {v['one_thread_ms']:.2f} |" for k, v in blas.items()]


def _fmt(x, spec=".2e"):
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, spec)


def _summary(refs, rows, solver_rows, scale_rows, prof, prof_row, acc_rows, total, quick, start=None,
             slack=None, fig5=None) -> str:
    L = [f"# dedae bench ({'quick' if quick else 'full'})", ""]
    L += ["## References (Richardson in N, provenance in reference_<scene>.json)", "",
          "| scene | grids | rtol | quantity | value | est. error |", "|---|---|---|---|---|---|"]
    for s, r in refs.items():
        st = r["settings"]
        g = "/".join(str(n) for n in st["cells"])
        est = r["error_estimate"]
        for k, v in r["values"].items():
            if isinstance(v, list):
                L.append(f"| {s} | {g} | {st['rtol']:g} | {k}(t) (max rel.) | {len(v)} samples | {_fmt(est.get(k))} |")
            elif v is not None:
                L.append(f"| {s} | {g} | {st['rtol']:g} | {k} | {v:.8g} | {_fmt(est.get(k))} |")
        L.append(f"| {s} | | | commit | {r['provenance']['git_commit'][:10]} | {r['provenance']['date']} |")
    for s in refs:
        sel = [r for r in rows if r["scene"] == s]
        if not sel:
            continue
        L += ["", f"## Work-precision {s}", ""]
        if s == "S3":
            L += ["| N | wall s | points | rel. err V(p=%g) | rel. err fold p (exact) | rel. err fold p (read from curve) |" % P_FIX,
                  "|---|---|---|---|---|---|"]
            L += [f"| {r['cells']} | {r['wall_s']:.2f} | {r['steps']} | {_fmt(r['err_V'])} | {_fmt(r['err_event'])} | "
                  f"{_fmt(r['err_event_read'])} |" for r in sel]
        else:
            ev = "snap t" if s == "S1" else "crit. phi"
            L += [f"| N | rtol | wall s | steps | res. | Jac. | events | err V | err pole | rel. err {ev} | rel. err jump |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
            L += [f"| {r['cells']} | {r['rtol']:g} | {r['wall_s']:.2f} | {r['steps']} | {r['nfev']} | {r['njev']} | "
                  f"{r['nevents']} | {_fmt(r['err_V'])} | {_fmt(r['err_pole'])} | {_fmt(r['err_event'])} | "
                  f"{_fmt(r['err_jump'])} |" for r in sel]
            tight = [r for r in sel if r["rtol"] == min(x["rtol"] for x in sel) and np.isfinite(r["err_V"])]
            consts = [r["err_V"] * r["cells"] ** 2 for r in tight if r["cells"] >= 50]
            if consts:
                L += ["", "Space error constant err_V N^2 at the tightest rtol (N >= 50): "
                      + ", ".join(f"{c:.2f}" for c in consts) + f" (model C_SPACE = {_accuracy.C_SPACE})"]
            best = [r for r in sel if np.isfinite(r["err_V"]) and r["err_V"] <= 1e-4]
            if best:
                b = min(best, key=lambda r: r["wall_s"])
                L.append(f"Fastest run with err_V <= 1e-4: N = {b['cells']}, rtol = {b['rtol']:g}: {b['wall_s']:.2f} s "
                         f"(err_V {b['err_V']:.2e}).")
    if fig5 is not None:
        L += _fig5_lines(fig5)
    if solver_rows:
        sparse = {(r["cells"], r["rtol"]): r for r in solver_rows if r["solver"] == "sparse"}
        L += ["", "## Work-precision S1 by linear solver", "",
              "band and dense take the Jacobian as an N x N array in scikit-sundae 1.2 (the gas row makes the band "
              f"full); the default, auto, is dense up to {DENSE_MAX_STATES} states and sparse above.", "",
              "| N | rtol | sparse s | band s | dense s | band/sparse | dense/sparse | err V sparse | err V band | "
              "err V dense |", "|---|---|---|---|---|---|---|---|---|---|"]
        for n, rtol in sorted({(r["cells"], r["rtol"]) for r in solver_rows}):
            b = next(r for r in solver_rows if r["solver"] == "band" and (r["cells"], r["rtol"]) == (n, rtol))
            d = next(r for r in solver_rows if r["solver"] == "dense" and (r["cells"], r["rtol"]) == (n, rtol))
            sp_ = sparse.get((n, rtol))
            ws = sp_["wall_s"] if sp_ else float("nan")
            L.append(f"| {n} | {rtol:g} | {_fmt(ws, '.2f')} | {b['wall_s']:.2f} | {d['wall_s']:.2f} | "
                     f"{_fmt(b['wall_s'] / ws, '.2f')} | {_fmt(d['wall_s'] / ws, '.2f')} | "
                     f"{_fmt(sp_['err_V'] if sp_ else None)} | {_fmt(b['err_V'])} | {_fmt(d['err_V'])} |")
    L += ["", "## Cost of one IDA step (S1, t in [0, 0.25], rtol 1e-6; compiled kernels)", "",
          "ms/IDA step: time inside IDA's steps (SUNDIALS and every callback) per step; 'in callbacks' is "
          "(res. x residual + Jac. x Jacobian + events x event) / steps, from the callbacks timed alone at the "
          "switch-on state; 'outside' the rest of a step (SUNDIALS, the linear solves, the callbacks' Python "
          "wrappers); ms/step with set-up divides the run's whole wall time (inflation and switch-on included).", "",
          "| N | steps | res. | Jac. | events | ms/IDA step | ratio to linear | residual ms | Jacobian ms | event ms | "
          "event ms (exact eig.) | in callbacks ms/step | outside ms/step | ms/step with set-up |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    b = scale_rows[0]
    for r in scale_rows:
        lin = r["step_ms"] / (b["step_ms"] * r["cells"] / b["cells"])
        inside = (r["nfev"] * r["residual_ms"] + r["njev"] * r["jacobian_ms"]
                  + r["nevents"] * r["event_ms"]) / max(1, r["steps"])
        L.append(f"| {r['cells']} | {r['steps']} | {r['nfev']} | {r['njev']} | {r['nevents']} | {r['step_ms']:.2f} | "
                 f"{lin:.2f} | {r['residual_ms']:.3f} | {r['jacobian_ms']:.3f} | {r['event_ms']:.3f} | "
                 f"{r['event_exact_ms']:.3f} | {inside:.2f} | {r['step_ms'] - inside:.2f} | {r['ms_per_step']:.2f} |")
    if start:
        L += ["", "## Start-up of the compiled kernels (numba, cache=True; fresh interpreter each)", "",
              "| start | import s | first use of the kernels s | then a short S1 run s (20 cells, t to 0.5) | "
              "whole process s |", "|---|---|---|---|---|"]
        L += [f"| {k} ({'empty kernel cache: compiles' if k == 'cold' else 'cache loaded'}) | "
              f"{_fmt(v['import_s'], '.2f')} | {_fmt(v['first_use_s'], '.2f')} | {_fmt(v.get('first_run_s'), '.2f')} | "
              f"{_fmt(v['process_s'], '.2f')} |" for k, v in start.items()]
    if slack:
        L += ["", "## The approach to slack (fig. 12 ramp K = 0.5, Vc = 525, to phi = 0.2, 80 cells, rtol 1e-6)", "",
              "| IDA steps | Jacobians | wall s | status | ends at phi | critical phi (reference 0.10859) |",
              "|---|---|---|---|---|---|",
              f"| {slack['steps']} | {slack['njev']} | {slack['wall_s']:.1f} | {slack['status'].split(' (')[0]} | "
              f"{slack['end_phi']:.6f} | {slack['crit_phi']:.6f} |"]
    L += ["", f"## Profile (S1, N = {prof[0]}, rtol {prof[1]:g}; cProfile total {prof_row['total_s']:.2f} s)", "",
          "| part | share of wall time |", "|---|---|"]
    L += [f"| {k} | {100 * v:.1f} % |" for k, v in prof_row["shares"].items()]
    if acc_rows:
        L += ["", "## numerics.accuracy: asked against delivered", "",
              "S1, S2 and S4 (fig. 7b, Vc = 5000) calibrated the error model; S5 (fig. 12, K = 1) was not used.", "",
              "| scene | asked | N | extrapolation | rtol | wall s | err V | err pole | rel. err event | rel. err jump |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        L += [f"| {r['scene']} | {r['asked']:g} | {r['cells']} | {r.get('extrapolation', 'none')} | {r['rtol']:g} | "
              f"{r['wall_s']:.2f} | {_fmt(r['err_V'])} | "
              f"{_fmt(r['err_pole'])} | {_fmt(r['err_event'])} | {_fmt(r['err_jump'])} |" for r in acc_rows]
    L += ["", f"Total bench wall time: {total:.1f} s ({'quick' if quick else 'full'}); the machine's load shows in "
          "every wall time, the ratios within one run are the comparable numbers."]
    return "\n".join(L) + "\n"


def _fig5_lines(fig5: dict) -> list[str]:
    """The summary's table of fig. 5's volumes against N on the curves' grid: order and error constant."""
    L = ["", f"## Fig. 5's seven volumes on S3's grid (graded, g = {fig5['grading']:g}; phi = 0.17, p = {FIG5_P:g})", ""]
    if fig5["order"] is None:
        return L + ["Fewer than seven states on three grids " + str(dict(zip(fig5["cells"], fig5["counts"])))
                    + ": no observed order."]
    L += ["Converged (Richardson from the two finest grids): "
          + ", ".join(f"{v:.7g}" for v in fig5["converged"]) + "; observed order per state from the three finest: "
          + ", ".join(f"{o:.2f}" for o in fig5["order"]) + ".", "",
          "| N | states | largest rel. error of the seven V | error x N^2 |", "|---|---|---|---|"]
    L += [f"| {n} | {c} | {_fmt(e)} | {_fmt(k, '.2f')} |"
          for n, c, e, k in zip(fig5["cells"], fig5["counts"], fig5["max_error"], fig5["constant"])]
    L += ["", f"Error model of numerics.accuracy for curves: C_CURVE / N^2, C_CURVE = {_accuracy.C_CURVE}."]
    if fig5.get("accuracy"):
        L += ["", "| asked | N | states | largest rel. error of the seven V |", "|---|---|---|---|"]
        L += [f"| {r['asked']:g} | {r['cells']} | {r['states']} | {_fmt(r['err_V'])} |" for r in fig5["accuracy"]]
    return L


def _plots(out: Path, rows, scenes) -> None:
    try:
        from dedae.plots.common import new_figure, release, save

        for s in scenes:
            sel = [r for r in rows if r["scene"] == s and np.isfinite(r["err_V"])]
            if not sel:
                continue
            fig, axes = new_figure(figsize=(6, 4.5))
            ax = axes[0, 0]
            if s == "S3":
                ax.loglog([r["wall_s"] for r in sel], [r["err_event"] for r in sel], "o-", label="fold pressure")
                ax.loglog([r["wall_s"] for r in sel], [r["err_V"] for r in sel], "s-", label=f"V at p = {P_FIX:g}")
                for r in sel:
                    ax.annotate(str(r["cells"]), (r["wall_s"], r["err_event"]), fontsize="x-small")
                ax.set_ylabel("relative error")
            else:
                for rtol in sorted({r["rtol"] for r in sel}, reverse=True):
                    sub = [r for r in sel if r["rtol"] == rtol]
                    ax.loglog([r["wall_s"] for r in sub], [r["err_V"] for r in sub], "o-", label=f"rtol {rtol:g}")
                    for r in sub:
                        ax.annotate(str(r["cells"]), (r["wall_s"], r["err_V"]), fontsize="x-small")
                ax.set_ylabel("max relative error in V(t)")
            ax.set_xlabel("wall time [s]")
            ax.set_title(f"{s} work-precision (labels: N)")
            ax.legend(fontsize="x-small")
            save(fig, out / f"work_precision_{s}.png")
            release(fig)
    except Exception:  # a plot failure must not lose the numbers
        pass


if __name__ == "__main__":  # python -m dedae.bench [--quick] [--scenes S1,S2] [--refresh] [-o DIR]
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m dedae.bench")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", default="S1,S2,S3")
    ap.add_argument("--refresh", action="store_true", help="recompute cached references")
    ap.add_argument("-o", "--output", default="outputs/bench")
    ap.add_argument("--ladder", help="comma-separated N (default: the full or quick ladder)")
    ap.add_argument("--rtols", help="comma-separated rtol values")
    ap.add_argument("--scaling", help="comma-separated N for the scaling part")
    a = ap.parse_args()
    ints = (lambda x: [int(v) for v in x.split(",")] if x else None)  # noqa: E731
    print(main(a.output, a.quick, tuple(a.scenes.split(",")), a.refresh,
               log=lambda s: print(s, file=sys.stderr, flush=True), ladder=ints(a.ladder),
               rtols=[float(v) for v in a.rtols.split(",")] if a.rtols else None, scale_ns=ints(a.scaling)))

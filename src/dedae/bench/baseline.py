"""Baseline bench: the paper's method (shooting from the pole, dedae.shooting) against the FD membrane + IDA DAE.

Both methods run side by side in one process over a ladder of settings; each point is (error, wall time),
and the two work-precision curves are compared at equal error (log-log interpolation on each method's Pareto
front). The bench reports; it asserts nothing.

* S1 (paper fig. 9: k = 0.5, phi = 0.12 at t = 0+, fixed air Vc = 275, p0 = 1.9), the pre-snap window
  t in [0, T] (T = 0.3, the snap-through is at t = 0.3118; quick: T = 0.15). Error: max relative error of V
  at the output times. Reference: the DAE's Richardson extrapolation in N (two finest grids, tight rtol);
  the tightest shooting point is reported against it as a cross-check of the reference itself.
  Work includes the inflation to p0 and the voltage switch-on for both methods.
* S1 whole (t in [0, 10], the bench's reference and its outputs, through the snap-through): the shooting
  against the DAE rows of the bench's work-precision study, with the bench's own error measure (bench.errors).
* S1 at six times (t = 0.1, 0.2, 1, 2, 5, 10; ``s1_work_precision``): the compiled shooting over dashpot nodes
  M = 13 ... 80, each with the shape tolerance that reaches its error fastest, against dedae over
  ``numerics.accuracy`` 1e-3 ... 1e-6 (the user's path). The methods are ``Method`` entries (a name, settings and
  a callable), so a variant is one more entry; each setting runs 3 times after a warm-up, the fastest kept.
  Error: the largest relative error of V at the six times against the bench's S1 reference.
* Each S1 comparison runs the shooting in two forms: with the paper's own time scheme (``stepper="euler"``: a
  fixed time increment, xi advanced explicitly, the paper after its eq. 2.18) and with an adaptive
  Dormand-Prince step (``stepper="dopri"``, an improvement on the paper's method).
* S3 (fig. 4: hyperelastic k = 1, phi = 0.17, the p-V curve under pressure control). The task: the pressures
  of the curve's first two pressure folds (the first peak and the first valley of p), found by both methods
  with the same algorithm: equilibria at prescribed pole stretch lam along a scan, then Brent's bounded
  optimisation of p(lam) around each extremum (a fold value does not depend on the parametrisation). The FD
  membrane's pole stretch is x_1 / X_1 (Newton on grad F - p grad V = 0 with x_1 = lam X_1, bordered).
  Error: max relative error of the two fold pressures. Reference: the shooting at rtol 1e-11 (no grid:
  its only error is the integration's); the FD Richardson value is reported against it.

``run(outdir, quick)`` returns Markdown lines and writes baseline.csv; ``python -m dedae.bench.baseline OUTDIR
[--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from dedae.analyses.transient import run_transient
from dedae.bench import scenes as bench
from dedae.bench import shooting as sh
from dedae.bench.scenes import timed as _timed
from dedae.discrete.grid import Grid
from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState, Material
from dedae.static.errors import NoConvergence
from dedae.static.extrema import scan_extrema
from dedae.static.newton import bordered_newton, unknown_constraint
from dedae.static.problem import EquilibriumProblem

_S1 = bench.CONFIGS["S1"]
S1_PHI, S1_VC, S1_P0 = _S1["voltage"]["phi"], _S1["air"]["chamber_volume"], _S1["air"]["p0"]
S1_MATERIAL = Material.paper(_S1["material"]["k"], _S1["material"]["jlim"])
S3_PHI = 0.17
S3_SCAN = np.linspace(1.1, 5.7, 13)  # pole stretches: the first peak (lam ~ 2.1) and valley (lam ~ 4.9) inside


# ====================================================================== S1
def s1_dae(cells: int, rtol: float, t_out):
    sc = replace(bench.scene("S1", cells, rtol), t_end=float(t_out[-1]), outputs=tuple(t_out))
    res, wall, cpu = _timed(lambda: run_transient(sc))
    keep = np.isin(np.round(res.t, 12), np.round(t_out, 12))
    t = res.t[keep][::-1]
    # t = 0 is stored twice: before and after the voltage switch-on; the state after it is the one compared
    _, last = np.unique(t, return_index=True)
    V = res.scalars["V"][keep][::-1][last]
    if len(V) != len(t_out) or res.status != "complete":
        raise RuntimeError(f"DAE S1 run N = {cells}: {res.status}")
    return V, wall, cpu, res.solver.steps


def _shoot_s1(M: int, rtol: float, t_out, stepper: str, dt: float | None):
    res, wall, cpu = _timed(lambda: sh.run_transient(S1_MATERIAL, S1_P0, S1_VC, S1_PHI, t_out, M=M, rtol=rtol,
                                                     stepper=stepper, dt=dt))
    if res.status != "complete" or len(res.V) != len(t_out):
        raise RuntimeError(f"shooting S1 run M = {M} ({stepper}): {res.status}")
    return res, wall, cpu


def s1_shoot(M: int, rtol: float, t_out, stepper: str = "dopri", dt: float | None = None):
    """The shooting transient on S1: V after the switch-on at the output times, wall and cpu seconds, shots."""
    res, wall, cpu = _shoot_s1(M, rtol, t_out, stepper, dt)
    return res.V, wall, cpu, res.shots


def s1_whole_shoot(M: int, rtol: float, ref: dict, stepper: str = "dopri", dt: float | None = None):
    """The shooting on the whole S1 (t in [0, 10], the outputs of the bench's reference, through the snap):
    the bench's V(t) error (outputs within AWAY of the snap left out), wall s, cpu s, shots.
    t = 0 compares the state before the switch-on, as the DAE's first stored output does."""
    res, wall, cpu = _shoot_s1(M, rtol, np.asarray(ref["t"], dtype=float), stepper, dt)
    V = res.V.copy()
    V[0] = res.V0
    snap = res.snaps[0] if res.snaps else None
    m = {"V": V, "pole": np.full_like(V, np.nan), "snap_t": snap.t if snap else np.nan,
         "jump": (snap.V_after - snap.V_before) if snap else np.nan}
    return bench.errors("S1", m, ref)["err_V"], wall, cpu, res.shots


# ====================================================================== S1: work-precision at the six times
#: the times at which S1's V is compared (0.1, 0.2 before the snap-through at t ~ 0.312; 1, 2, 5, 10 after it)
S1_TIMES = (0.1, 0.2, 1.0, 2.0, 5.0, 10.0)
#: the compiled shooting's ladder: dashpot nodes M and, per M, the shape tolerance rtol that reaches the error
#: of that M in the least time (picked from a scan of rtol 1e-4 ... 1e-9 on this machine; README, "Cross-check and
#: baseline"); the time steps' tolerance is 10 rtol (run_transient's default)
SHOOTING_LADDER = ((13, 1e-5), (20, 1e-5), (27, 1e-6), (40, 1e-6), (60, 1e-7), (80, 1e-8))
#: the project's ladder: ``numerics.accuracy`` (N and rtol picked by the error model, docs/numerics.md)
DAE_ACCURACIES = (1e-3, 1e-4, 1e-5, 1e-6)
#: the project's settings tuned as the shooting's are: (cells, rtol, numerics.extrapolation) reaching each error in
#: the least time on S1 (from a scan of N = 20 ... 200 and rtol 1e-4 ... 1e-8; the accuracy model's picks are
#: safe for every scene, so on S1 they are slower than needed)
DAE_TUNED = ((60, 1e-5, "none"), (20, 1e-5, "richardson"), (40, 1e-5, "richardson"), (60, 1e-7, "richardson"),
             (80, 1e-8, "richardson"))


@dataclass(frozen=True)
class Method:
    """One entry of the S1 comparison: ``run(setting)`` -> (resolution, rtol, V at S1_TIMES, solver wall s),
    for each of ``settings`` (another variant of a method is one more Method)."""

    name: str
    settings: tuple
    run: Callable


@dataclass(frozen=True)
class WorkPrecisionPoint:
    """One run of a method on S1: relative errors of V at S1_TIMES against the bench's reference, the largest,
    and the fastest solver wall time of the repeats (the kernels compiled and warm)."""

    method: str
    resolution: int
    rtol: float
    errors: tuple
    err_V: float
    wall_s: float
    repeats: int


def shooting_method(ladder=SHOOTING_LADDER, name: str = "shooting (compiled)") -> Method:
    """The paper's method (dedae.bench.shooting, adaptive Dormand-Prince 5(4) in t) over (M, rtol) settings."""
    def run(setting):
        M, rtol = setting
        res = sh.run_transient(S1_MATERIAL, S1_P0, S1_VC, S1_PHI, np.array((0.0,) + S1_TIMES), M=M, rtol=rtol)
        if res.status != "complete" or len(res.V) != len(S1_TIMES) + 1:
            raise RuntimeError(f"shooting S1 run M = {M}, rtol {rtol:g}: {res.status}")
        return M, rtol, res.V[1:], res.wall_s

    return Method(name, tuple(ladder), run)


def _dedae_s1(sc, label: str):
    """A Method's run of the project on S1: (coarse cells, rtol, V at S1_TIMES, solver wall s)."""
    m = bench.measure(sc)
    if m["status"] != "complete" or len(m["V"]) != len(S1_TIMES) + 1:
        raise RuntimeError(f"dedae S1 run {label}: {m['status']}")
    return sc.grid.cells, sc.rtol, m["V"][1:], m["wall_s"]


def dae_method(accuracies=DAE_ACCURACIES, name: str = "dedae (numerics.accuracy)") -> Method:
    """The project on S1 through the user's path: ``numerics.accuracy`` picks N, rtol and whether to extrapolate
    (bench.scene, measure); ``resolution`` is the coarse grid of an extrapolated pair."""
    def run(accuracy):
        return _dedae_s1(bench.scene("S1", accuracy=accuracy, outputs=[0.0, *S1_TIMES]), f"accuracy {accuracy:g}")

    return Method(name, tuple(accuracies), run)


def dae_tuned_method(settings=DAE_TUNED, name: str = "dedae (tuned)") -> Method:
    """The project on S1 at explicit (cells, rtol, extrapolation): its settings picked per error as the shooting's
    ladder is; ``resolution`` is the coarse grid of an extrapolated pair."""
    def run(setting):
        cells, rtol, extrapolation = setting
        return _dedae_s1(bench.scene("S1", cells, rtol, extrapolation=extrapolation, outputs=[0.0, *S1_TIMES]),
                         str(setting))

    return Method(name, tuple(settings), run)


def reference_at(ref: dict, times=S1_TIMES) -> np.ndarray:
    """The reference's V at ``times`` (each must be one of its output times)."""
    t = np.asarray(ref["t"], dtype=float)
    idx = [int(np.argmin(np.abs(t - x))) for x in times]
    if not np.allclose(t[idx], times, rtol=0.0, atol=1e-12):
        raise ValueError("the reference has no output at some of the compared times")
    return np.asarray(ref["values"]["V"], dtype=float)[idx]


def s1_work_precision(methods, ref: dict, repeats: int = 3, log=lambda s: None) -> list[WorkPrecisionPoint]:
    """Each method over its settings in this process: one warm-up run first (kernels compiled or loaded), then
    ``repeats`` runs of each setting, the fastest kept (timings under load are noisy upwards)."""
    V_ref = reference_at(ref)
    points = []
    for method in methods:
        method.run(method.settings[0])
        for setting in method.settings:
            walls = []
            for _ in range(repeats):
                res, rtol, V, wall = method.run(setting)
                walls.append(wall)
            errs = np.abs(np.asarray(V) - V_ref) / np.abs(V_ref)
            points.append(WorkPrecisionPoint(method.name, int(res), float(rtol), tuple(float(e) for e in errs),
                                             float(np.max(errs)), float(min(walls)), repeats))
            log(f"  S1 {method.name} {res} rtol {rtol:g}: err_V {points[-1].err_V:.2e}, {min(walls):.3f} s")
    return points


_COMPILE_PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
from dedae.bench import shooting as sh
from dedae.model.material import Material
t1 = time.perf_counter()
args = (Material.paper(0.5), 1.9, 275.0, 0.12, np.array([0.0, 0.01]))
walls = []
for _ in range(2):
    w0 = time.perf_counter()
    sh.run_transient(*args, M=5, rtol=1e-5)
    walls.append(time.perf_counter() - w0)
print(t1 - t0, walls[0], walls[1])
"""


def shooting_compile_costs() -> dict:
    """The compiled shooting's start-up in fresh interpreters: ``cold`` with an empty kernel cache (the first run
    compiles), ``warm`` with the cache it left. Import s, first and second short run s (t in [0, 0.01], M = 5)."""
    import os
    import subprocess
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for kind in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True, text=True,
                               timeout=1800)
            vals = [float(v) for v in r.stdout.split()[-3:]] if r.returncode == 0 else [np.nan] * 3
            out[kind] = dict(zip(("import_s", "first_run_s", "second_run_s"), vals))
    return out


def s1_work_precision_lines(points, compile_costs: dict | None = None) -> list[str]:
    """The S1 table (each point's errors at S1_TIMES) and the time ratios at equal error against the shooting."""
    load = os.getloadavg()
    lines = ["", f"## S1 work-precision at t = {', '.join(f'{t:g}' for t in S1_TIMES)} (t in [0, 10], through "
             "the snap-through)", "",
             "Error: the largest relative error of V at these times against the bench's S1 reference; wall: the "
             f"solver's seconds, fastest of {points[0].repeats if points else 0} runs after a warm-up (compiled "
             f"kernels loaded). Load average during the bench: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}.", "",
             "| method | N or M | rtol | " + " | ".join(f"err t={t:g}" for t in S1_TIMES) + " | max err | wall s |",
             "|---|---|---|" + "---|" * len(S1_TIMES) + "---|---|"]
    for pt in points:
        lines.append(f"| {pt.method} | {pt.resolution} | {pt.rtol:g} | " + " | ".join(f"{e:.1e}" for e in pt.errors)
                     + f" | {pt.err_V:.2e} | {pt.wall_s:.3f} |")
    names = list(dict.fromkeys(pt.method for pt in points))
    shoot = [n for n in names if n.startswith("shooting")]
    if shoot:
        base = [(pt.err_V, pt.wall_s) for pt in points if pt.method == shoot[0]]
        lines += ["", f"Time at equal error: ratio = method's s / {shoot[0]}'s s (< 1: the method is faster); "
                  "log-log interpolation on each Pareto front, outside a front's range its last segment "
                  "extrapolated (how).", "",
                  "| method | rel. error | method s | shooting s | ratio | how |", "|---|---|---|---|---|---|"]
        for name in names:
            if name == shoot[0]:
                continue
            other = [(pt.err_V, pt.wall_s) for pt in points if pt.method == name]
            rat = equal_error_ratios(other, base, n_levels=4)
            if not rat:
                lines.append(f"| {name} | too few points | | | | |")
            for err, ta, tb, q, how in rat:
                lines.append(f"| {name} | {err:.1e} | {ta:.3f} | {tb:.3f} | {q:.2f} | {how} |")
    if compile_costs:
        c, w = compile_costs.get("cold", {}), compile_costs.get("warm", {})
        lines += ["", "Start-up of the compiled shooting (fresh interpreter; a run to t = 0.01 at M = 5): cold "
                  f"(empty kernel cache) import {c.get('import_s', np.nan):.2f} s, first run "
                  f"{c.get('first_run_s', np.nan):.1f} s (compilation), second {c.get('second_run_s', np.nan):.3f} s; "
                  f"warm (cached) import {w.get('import_s', np.nan):.2f} s, first run "
                  f"{w.get('first_run_s', np.nan):.2f} s, second {w.get('second_run_s', np.nan):.3f} s."]
    return lines


# ====================================================================== S3
def fold_pressures(p_at, scan, n_folds: int = 2, xatol: float = 1e-5):
    """The first ``n_folds`` local extrema of p(lam): a scan, then Brent on +-p in each bracketing interval.
    ``p_at(lam)`` returns the pressure of the equilibrium with pole stretch lam (it warm-starts itself)."""
    out = [e.value for e in scan_extrema(p_at, scan, n_folds, xatol)]
    if len(out) < n_folds:
        raise RuntimeError(f"found {len(out)} of {n_folds} pressure folds in the scan")
    return np.array(out)


def s3_shoot(rtol: float):
    shooter = sh.Shooter(Material.paper(1.0), S3_PHI, rtol=rtol)
    known: dict[float, float] = {}

    def p_at(lam):
        if known:
            ks = np.array(sorted(known))
            vs = np.array([known[k] for k in ks])
            guess = float(np.interp(lam, ks, vs)) if len(ks) < 2 or ks[0] <= lam <= ks[-1] else \
                float(np.polyval(np.polyfit(ks[-2:] if lam > ks[-1] else ks[:2],
                                            vs[-2:] if lam > ks[-1] else vs[:2], 1), lam))
        else:
            guess = 0.3
        eq = sh.pressure_at_stretch(shooter, lam, guess)
        known[lam] = eq.p
        return eq.p

    folds, wall, cpu = _timed(lambda: fold_pressures(p_at, S3_SCAN))
    return folds, wall, cpu, shooter.shots


class FDPoleControl:
    """The FD membrane at prescribed pole stretch: grad F - p grad V = 0 and x_1 = lam X_1, unknowns (q, p).

    Newton on the bordered matrix [[K, -u], [e_x1^T, 0]] (the bordered Newton with the constraint as last row),
    warm-started from the stored state of the nearest pole stretch, linearly extrapolated in lam."""

    def __init__(self, cells: int, phi: float, material: Material):
        self.mem = Membrane(Grid.graded(cells), material)
        self.phi = phi
        self.X1 = float(self.mem.grid.nodes[1])
        # a first shape: the spherical cap of the pole stretch 1.1 (the descent of ``inflate`` is slow on fine
        # grids); the first pole-control Newton corrects it
        grid = self.mem.grid
        h = float(np.sqrt(1.1 ** 2 - 1.0) * 0.9)
        q = grid.cap(h)
        self.states = {self.mem.pole_stretch(q): (q, 0.4)}
        self.newton_iterations = 0

    def solve(self, lam, q, p, tol=1e-10, max_iter=30):
        sol = bordered_newton(EquilibriumProblem(self.mem, Pressure(p), self.phi), q,
                              unknown_constraint(1, lam * self.X1, self.mem.n), p, tol=tol, max_iter=max_iter,
                              final_factor=None)  # q[1] = x_1 = lam X_1
        self.newton_iterations += sol.iterations
        return sol.q, sol.p

    def p_at(self, lam, depth: int = 0):
        keys = np.array(sorted(self.states))
        j = int(np.argmin(np.abs(keys - lam)))
        q, p = self.states[keys[j]]
        if len(keys) > 1:  # secant predictor from the nearest two stored states
            k = j - 1 if j > 0 and (lam < keys[j] or j == len(keys) - 1) else j + 1
            (qa, pa), (qb, pb) = self.states[keys[k]], self.states[keys[j]]
            w = (lam - keys[j]) / (keys[j] - keys[k])
            if abs(w) <= 1.5:
                q, p = qb + w * (qb - qa), pb + w * (pb - pa)
        step = lam - keys[j]
        for _ in range(8):  # substeps if a long jump fails
            try:
                qn, pn = self.solve(lam, q, p)
                break
            except (NoConvergence, InadmissibleState, RuntimeError, ValueError):
                if depth > 6:
                    raise
                mid = keys[j] + 0.5 * step
                self.p_at(float(mid), depth + 1)
                keys = np.array(sorted(self.states))
                j = int(np.argmin(np.abs(keys - lam)))
                q, p = self.states[keys[j]]
                step = lam - keys[j]
        else:
            raise NoConvergence(f"no FD equilibrium at pole stretch {lam}")
        self.states[lam] = (qn, pn)
        return pn


def s3_fd(cells: int):
    def work():
        fd = FDPoleControl(cells, S3_PHI, Material.paper(1.0))
        return fold_pressures(fd.p_at, S3_SCAN), fd

    (folds, fd), wall, cpu = _timed(work)
    return folds, wall, cpu, fd.newton_iterations


def snap_table(t_end: float = 0.33) -> list[str]:
    """S1 through the snap-through: fold time, V before/after the jump and V(t_end) for both methods."""
    rows = []
    for n in (100, 200, 400):
        sc = replace(bench.scene("S1", n, 1e-8), t_end=t_end, outputs=(0.0, t_end))
        res, wall, cpu = _timed(lambda: run_transient(sc))
        e = [e for e in res.events if e.kind == "snap_through"]
        if not e:
            continue
        rows.append((f"DAE N = {n}", e[0].t, e[0].data["V_before"], e[0].data["V_after"], res.scalars["V"][-1], wall))
    for m in (9, 13):
        res, wall, cpu = _timed(lambda: sh.run_transient(S1_MATERIAL, S1_P0, S1_VC, S1_PHI,
                                                         np.array([0.0, t_end]), M=m, rtol=1e-7))
        if not res.snaps or res.status != "complete":
            rows.append((f"shooting M = {m}: {res.status}", np.nan, np.nan, np.nan, np.nan, wall))
            continue
        s0 = res.snaps[0]
        rows.append((f"shooting M = {m}, rtol 1e-7", s0.t, s0.V_before, s0.V_after, res.V[-1], wall))
    lines = ["", f"## S1 through the snap-through (t in [0, {t_end}])", "",
             "The DAE leaves IDA near the fold for a pseudo-arclength leg and locates the fold where dt/ds falls "
             "through zero; the shooting rejects steps without an equilibrium until they are shorter than 1e-6: "
             "its V before the jump depends on how close to the fold it stops (V ~ sqrt(t* - t)); V after and "
             "V(t_end) do not.", "",
             "| method | fold t | V before | V after | V(t_end) | wall s |", "|---|---|---|---|---|---|"]
    lines += [f"| {a} | {b:.6f} | {c:.5f} | {d:.5f} | {e:.5f} | {w:.2f} |" for a, b, c, d, e, w in rows]
    return lines


# ====================================================================== comparison at equal error
def pareto(points):
    """(err, time) points -> the front: increasing time, strictly decreasing error."""
    pts = sorted((t, e) for e, t in points if np.isfinite(e) and e > 0)
    front, best = [], np.inf
    for t, e in pts:
        if e < best:
            front.append((e, t))
            best = e
    return front


def time_at_error(front, err):
    """log-log interpolation of time against error on a Pareto front; None outside its range."""
    es = np.log([e for e, _ in front])[::-1]
    ts = np.log([t for _, t in front])[::-1]
    le = np.log(err)
    if len(es) < 2 or le < es[0] - 1e-12 or le > es[-1] + 1e-12:
        return None
    return float(np.exp(np.interp(le, es, ts)))


def extrapolated_time(front, err):
    """Time at ``err`` from the log-log line through the front's two most accurate points (beyond its range)."""
    (e1, t1), (e2, t2) = front[-2], front[-1]
    slope = np.log(t2 / t1) / np.log(e2 / e1)
    return float(t2 * (err / e2) ** slope)


def equal_error_ratios(dae_pts, shoot_pts, n_levels: int = 3):
    """[(err, t_dae, t_shoot, t_dae / t_shoot, how)] at error levels inside both fronts' ranges
    (how = "interpolated"); when the ranges do not overlap, at the more accurate front's least accurate point,
    with the other front extrapolated along its last segment (how = "extrapolated")."""
    fa, fb = pareto(dae_pts), pareto(shoot_pts)
    if len(fa) >= 2 and len(fb) == 1:  # one shooting run: the DAE front read at its error
        err, tb = fb[0]
        ta = time_at_error(fa, err)
        how = "interpolated" if ta is not None else "extrapolated"
        if ta is None:
            ta = extrapolated_time(fa if err < fa[-1][0] else fa[:2], err)
        return [(float(err), ta, tb, ta / tb, how)]
    if len(fa) < 2 or len(fb) < 2:
        return []
    lo = max(min(e for e, _ in fa), min(e for e, _ in fb))
    hi = min(max(e for e, _ in fa), max(e for e, _ in fb))
    out = []
    if lo < hi:
        for err in np.geomspace(lo, hi, n_levels):
            ta, tb = time_at_error(fa, err), time_at_error(fb, err)
            if ta is not None and tb is not None:
                out.append((float(err), ta, tb, ta / tb, "interpolated"))
        return out
    if min(e for e, _ in fb) < min(e for e, _ in fa):  # shooting more accurate: extrapolate the DAE/FD
        err = fb[0][0]
        ta, tb = extrapolated_time(fa, err), fb[0][1]
    else:
        err = fa[0][0]
        ta, tb = fa[0][1], extrapolated_time(fb, err)
    return [(float(err), ta, tb, ta / tb, "extrapolated")]


# ====================================================================== the bench
def run(outdir: Path, quick: bool = False, s1_whole: tuple | None = None) -> list[str]:
    """The side-by-side runs. ``s1_whole = (reference, dae_rows)``: the bench's S1 reference (t in [0, 10]) and
    its DAE work-precision rows (err_V, wall_s, cpu_s, cells, rtol); with it the shooting also runs the whole S1,
    through the snap-through, and is compared with those rows."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    rows = []
    if quick:
        T, n_out = 0.15, 4
        dae_ref = (200, 400, 1e-9)
        dae_ladder = [(25, 1e-4), (25, 1e-6), (50, 1e-4), (50, 1e-6), (100, 1e-5), (100, 1e-7), (200, 1e-8)]
        shoot_ladder = [(5, 1e-4), (7, 1e-5), (9, 1e-6)]
        euler_ladder = [(9, 1e-7, 1e-2), (9, 1e-7, 3e-3)]
        whole_ladder = [(9, 1e-5, "dopri", None)]
        s3_rtols, s3_cells, s3_ref_rtol = [1e-3, 1e-4, 1e-6], [25, 50, 100, 200, 400], 1e-9
    else:
        T, n_out = 0.3, 7
        dae_ref = (400, 800, 1e-10)
        dae_ladder = [(25, 1e-4), (25, 1e-6), (50, 1e-4), (50, 1e-6), (100, 1e-5), (100, 1e-7), (200, 1e-6),
                      (200, 1e-8), (400, 1e-9), (800, 1e-9)]
        shoot_ladder = [(5, 1e-4), (7, 1e-5), (9, 1e-6), (13, 1e-7), (17, 1e-8), (25, 1e-9)]
        euler_ladder = [(9, 1e-7, 1e-2), (9, 1e-7, 3e-3), (9, 1e-8, 1e-3), (9, 1e-8, 3e-4)]
        whole_ladder = [(9, 1e-5, "dopri", None), (13, 1e-6, "dopri", None), (17, 1e-7, "dopri", None),
                        (25, 1e-8, "dopri", None), (17, 1e-7, "euler", 1e-2), (17, 1e-7, "euler", 3e-3)]
        s3_rtols, s3_cells, s3_ref_rtol = [1e-3, 1e-4, 1e-5, 1e-6, 1e-8], [25, 50, 100, 200, 400, 800, 1600, 3200], 1e-11
    t_out = np.linspace(0.0, T, n_out)
    # load the shooting's compiled kernels before any timed run (the DAE's are loaded by its reference runs)
    sh.run_transient(S1_MATERIAL, S1_P0, S1_VC, S1_PHI, np.array([0.0, 0.01]), M=5, rtol=1e-4)

    # ---------------- S1
    n_half, n_fine, rtol_ref = dae_ref
    Vh = s1_dae(n_half, rtol_ref, t_out)[0]
    Vf = s1_dae(n_fine, rtol_ref, t_out)[0]
    V_ref = bench.richardson(Vh, Vf)  # second order in N (tests/test_shooting.py checks the order)

    def err_s1(V):
        return float(np.max(np.abs(V - V_ref) / np.abs(V_ref)))

    s1 = {"dae": [], "shooting": [], "euler": []}
    for n, rtol in dae_ladder:
        V, wall, cpu, work = s1_dae(n, rtol, t_out)
        rows.append({"scene": "S1", "method": "dae", "resolution": n, "rtol": rtol, "wall_s": wall, "cpu_s": cpu,
                     "work": work, "err": err_s1(V)})
        s1["dae"].append(rows[-1])
    for m, rtol in shoot_ladder:
        V, wall, cpu, work = s1_shoot(m, rtol, t_out)
        rows.append({"scene": "S1", "method": "shooting", "resolution": m, "rtol": rtol, "wall_s": wall,
                     "cpu_s": cpu, "work": work, "err": err_s1(V)})
        s1["shooting"].append(rows[-1])
    for m, rtol, dt in euler_ladder:
        V, wall, cpu, work = s1_shoot(m, rtol, t_out, stepper="euler", dt=dt)
        rows.append({"scene": "S1", "method": "euler", "resolution": m, "rtol": rtol, "dt": dt, "wall_s": wall,
                     "cpu_s": cpu, "work": work, "err": err_s1(V)})
        s1["euler"].append(rows[-1])

    # ---------------- S1 whole (t in [0, 10], through the snap-through)
    whole = {"dae": [], "shooting": [], "euler": []}
    if s1_whole is not None:
        ref_whole, dae_rows = s1_whole
        for r in dae_rows:
            if np.isfinite(r["err_V"]):
                rows.append({"scene": "S1 whole", "method": "dae", "resolution": r["cells"], "rtol": r["rtol"],
                             "wall_s": r["wall_s"], "cpu_s": r.get("cpu_s", np.nan), "work": r["steps"],
                             "err": r["err_V"]})
                whole["dae"].append(rows[-1])
        for m, rtol, stepper, dt in whole_ladder:
            err, wall, cpu, work = s1_whole_shoot(m, rtol, ref_whole, stepper, dt)
            method = "euler" if stepper == "euler" else "shooting"
            rows.append({"scene": "S1 whole", "method": method, "resolution": m, "rtol": rtol,
                         "dt": dt if dt else np.nan, "wall_s": wall, "cpu_s": cpu, "work": work, "err": err})
            whole[method].append(rows[-1])

    # ---------------- S1 at the six times: the compiled shooting against dedae's numerics.accuracy ladder
    six_lines = []
    if s1_whole is not None:
        if quick:
            methods = [shooting_method(SHOOTING_LADDER[:1] + SHOOTING_LADDER[2:3]), dae_method(DAE_ACCURACIES[:2])]
        else:
            methods = [shooting_method(), dae_method(), dae_tuned_method()]
        points = s1_work_precision(methods, s1_whole[0], repeats=1 if quick else 3)
        with open(out / "baseline_s1_times.csv", "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["method", "resolution", "rtol"] + [f"err_t{t:g}" for t in S1_TIMES] + ["err_V", "wall_s"])
            for pt in points:
                wr.writerow([pt.method, pt.resolution, pt.rtol, *pt.errors, pt.err_V, pt.wall_s])
        six_lines = s1_work_precision_lines(points, None if quick else shooting_compile_costs())

    # ---------------- S3
    ref_folds = s3_shoot(s3_ref_rtol)[0]

    def err_s3(f):
        return float(np.max(np.abs(f - ref_folds) / np.abs(ref_folds)))

    s3 = {"dae": [], "shooting": []}
    fd_folds = {}
    for n in s3_cells:
        f, wall, cpu, work = s3_fd(n)
        fd_folds[n] = f
        rows.append({"scene": "S3", "method": "fd", "resolution": n, "rtol": np.nan, "wall_s": wall, "cpu_s": cpu,
                     "work": work, "err": err_s3(f)})
        s3["dae"].append(rows[-1])
    for rtol in s3_rtols:
        f, wall, cpu, work = s3_shoot(rtol)
        rows.append({"scene": "S3", "method": "shooting", "resolution": 0, "rtol": rtol, "wall_s": wall,
                     "cpu_s": cpu, "work": work, "err": err_s3(f)})
        s3["shooting"].append(rows[-1])
    nf, nh = s3_cells[-1], s3_cells[-2]
    fd_rich = bench.richardson(fd_folds[nh], fd_folds[nf])

    fields = ["scene", "method", "resolution", "rtol", "dt", "wall_s", "cpu_s", "work", "err"]
    with open(out / "baseline.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=fields, restval="")
        wr.writeheader()
        wr.writerows(rows)

    # ---------------- report
    lines = [f"# Baseline: shooting from the pole (the paper's method) vs FD + IDA ({'quick' if quick else 'full'})", "",
             "Methods: `dae` = the FD membrane + IDA (the project); `shooting` = shooting from the pole with the "
             "dashpots on M nodes advanced by an adaptive Dormand-Prince 5(4) step (an improved paper's method); "
             "`euler` = the same shooting with the paper's own time scheme (after eq. 2.18: a fixed time increment "
             "dt, xi(t + dt) explicitly from the dashpot equations, then shape and gas-law pressure); "
             "`fd` = the FD membrane's equilibria (S3 has no time).",
             f"S1 (fig. 9, pre-snap window t in [0, {T:g}], {n_out} outputs): error = max relative error of V(t); "
             f"reference = DAE Richardson from N = {n_half}, {n_fine} at rtol {rtol_ref:g}.",
             f"S1 whole (t in [0, {_S1['time']['t_end']:g}], the bench's {_S1['time']['outputs']} outputs, through the "
             f"snap-through): error = the bench's err_V (outputs within {bench.AWAY['S1']:g} of the snap left out) "
             "against the bench's S1 reference; the DAE rows are the "
             "bench's work-precision runs.",
             f"S3 (fig. 4, k = 1, phi = {S3_PHI}): error = max relative error of the first two pressure folds; "
             f"reference = shooting at rtol {s3_ref_rtol:g}: p_peak = {ref_folds[0]:.8f}, "
             f"p_valley = {ref_folds[1]:.8f}; FD Richardson (N = {nh}, {nf}) differs by "
             f"{np.max(np.abs(fd_rich - ref_folds) / ref_folds):.1e} (relative).", "",
             "| scene | method | N or M | rtol | dt | wall s | cpu s | work | rel. error |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        res = {"dae": f"N = {r['resolution']}", "fd": f"N = {r['resolution']}", "euler": f"M = {r['resolution']}",
               "shooting": f"M = {r['resolution']}" if r["resolution"] else "-"}[r["method"]]
        rt = "-" if not np.isfinite(r["rtol"]) else f"{r['rtol']:g}"
        dt = f"{r['dt']:g}" if np.isfinite(r.get("dt", np.nan)) else "-"
        cpu = f"{r['cpu_s']:.2f}" if np.isfinite(r["cpu_s"]) else "-"
        lines.append(f"| {r['scene']} | {r['method']} | {res} | {rt} | {dt} | {r['wall_s']:.2f} | {cpu} | "
                     f"{r['work']} | {r['err']:.2e} |")
    lines += ["", "work: IDA steps (dae), Newton iterations (fd), shots = trajectory integrations (shooting, euler).",
              "", "## Time ratio at equal error", "",
              "ratio = FD or DAE time / shooting time (> 1: the shooting is faster); DAE speed-up = its inverse. "
              "Fronts are interpolated log-log; outside a front's range its last segment is extrapolated (how).", "",
              "| scene | against | clock | rel. error | FD/DAE s | shooting s | ratio | DAE speed-up | how |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, d in (("S1", s1), ("S1 whole", whole), ("S3", s3)):
        for other in ("shooting", "euler"):
            if not d.get(other):
                continue
            for clock in ("wall_s", "cpu_s"):
                if not all(np.isfinite(r[clock]) for r in d["dae"]):
                    continue
                rat = equal_error_ratios([(r["err"], r[clock]) for r in d["dae"]],
                                         [(r["err"], r[clock]) for r in d[other]])
                if not rat:
                    lines.append(f"| {name} | {other} | {clock[:-2]} | too few points | | | | | |")
                for err, ta, tb, q, how in rat:
                    lines.append(f"| {name} | {other} | {clock[:-2]} | {err:.1e} | {ta:.2f} | {tb:.2f} | {q:.3f} | "
                                 f"{1 / q:.1f} | {how} |")
    lines += six_lines
    if not quick:
        lines += snap_table()
    lines += ["", f"Total wall time {time.perf_counter() - t_start:.1f} s."]
    (out / "baseline.md").write_text("\n".join(lines) + "\n")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dedae.bench.baseline", description=__doc__.splitlines()[0])
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    print("\n".join(run(a.outdir, a.quick)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The bench's scenes and how a run is measured against a reference (shared by the work-precision study and
the shooting baseline).

* S1 (paper fig. 9): constant phi = 0.12 at t = 0+, fixed air Vc = 275, p0 = 1.9, k = 0.5, t in [0, 10];
  snaps through at t ~ 0.312.
* S2 (paper fig. 12): ramp phi = 0.5 t, Vc = 525, to shortly after its critical voltage (steepest growth: the
  fold is narrowly missed), t in [0, 0.25].
* S3 (paper fig. 4): hyperelastic p-V curve at phi = 0.17 (continuation, no time).
* S4 (paper fig. 7b): relaxation at phi = 0 with fixed air, Vc = 5000, p0 = 1.2, t in [0, 6]; snaps through at
  t ~ 4.4108 (its space and time constants are the largest of S1, S2, S4: ``numerics.accuracy`` uses them).
* S5 (paper fig. 12): ramp phi = t, Vc = 525, through its snap-through at phi ~ 0.1246, t in [0, 0.16]. Not used
  to calibrate ``numerics.accuracy``: the scene its error model is verified on.
"""

from __future__ import annotations

import time

import numpy as np

from dedae.analyses.scene import Scene, scene_from
from dedae.analyses.run import run_scene
from dedae.io.config import load_config

S2_T_END = 0.25  # phi = 0.125: past the critical voltage phi ~ 0.109, before the slow slack ending

CONFIGS = {
    "S1": {"name": "S1", "analysis": "transient", "material": {"k": 0.5, "jlim": 270},
           "air": {"control": "fixed", "p0": 1.9, "chamber_volume": 275},
           "voltage": {"program": "constant", "phi": 0.12}, "time": {"t_end": 10.0, "outputs": 101}},
    "S2": {"name": "S2", "analysis": "transient", "material": {"k": 0.5, "jlim": 270},
           "air": {"control": "fixed", "p0": 1.9, "chamber_volume": 525},
           "voltage": {"program": "ramp", "rate": 0.5}, "time": {"t_end": S2_T_END, "outputs": 101}},
    "S3": {"name": "S3", "analysis": "curve", "material": {"k": 1.0, "jlim": 270},
           "voltage": {"program": "constant", "phi": 0.17},
           "curve": {"limit": "short", "p_max": 2.5, "V_max": 150, "points": 400}},
    "S4": {"name": "S4", "analysis": "transient", "material": {"k": 0.5, "jlim": 270},
           "air": {"control": "fixed", "p0": 1.2, "chamber_volume": 5000},
           "voltage": {"program": "constant", "phi": 0.0}, "time": {"t_end": 6.0, "outputs": 61}},
    "S5": {"name": "S5", "analysis": "transient", "material": {"k": 0.5, "jlim": 270},
           "air": {"control": "fixed", "p0": 1.9, "chamber_volume": 525},
           "voltage": {"program": "ramp", "rate": 1.0}, "time": {"t_end": 0.16, "outputs": 81}},
}
#: outputs closer than this to a jump or the critical instant are left out of the V(t) error (V jumps there)
AWAY = {"S1": 0.05, "S2": 0.01, "S4": 0.05, "S5": 0.005}


def scene(name: str, cells: int | None = None, rtol: float | None = None, accuracy: float | None = None,
          linear_solver: str | None = None, extrapolation: str | None = None, **time_kw) -> Scene:
    """A bench scene through the user's path (config -> scene_from); atol = 1e-2 rtol unless accuracy picks."""
    sets = [] if extrapolation is None else [("numerics.extrapolation", extrapolation)]
    if cells is not None:
        sets.append(("numerics.cells", int(cells)))
    if rtol is not None:
        sets += [("numerics.rtol", float(rtol)), ("numerics.atol", 1e-2 * float(rtol))]
    if accuracy is not None:
        sets.append(("numerics.accuracy", float(accuracy)))
    if linear_solver is not None:
        sets.append(("numerics.linear_solver", linear_solver))
    for k, v in time_kw.items():
        sets.append((f"time.{k}", v))
    return scene_from(load_config(CONFIGS[name], sets))


def timed(fn):
    """fn() with its wall and cpu seconds: (value, wall_s, cpu_s)."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def measure(sc: Scene) -> dict:
    """Run a transient scene and extract what users read: V and pole stretch at the output times, the first
    snap-through (time, phi, jump in V) and, for ramps, the critical voltage; IDA statistics."""
    res, wall, cpu = timed(lambda: run_scene(sc))
    out_t = np.asarray(sc.outputs, dtype=float)
    keep = np.isin(np.round(res.t, 12), np.round(out_t, 12))
    t = res.t[keep]
    _, first = np.unique(t, return_index=True)  # a jump pair sits at the fold time in addition
    t = t[first]
    V = res.scalars["V"][keep][first]
    pole = res.scalars["pole_stretch"][keep][first]
    snaps = [e for e in res.events if e.kind == "snap_through"]
    crit = res.critical or {}
    m = {"wall_s": wall, "cpu_s": cpu, "steps": res.solver.steps, "nfev": res.solver.residual_evals,
         "njev": res.solver.jacobian_evals, "nevents": res.solver.extra.get("event_evals", 0),
         "linear_solver": res.solver.linear_solver, "t": t, "V": V, "pole": pole, "status": res.status,
         "snap_t": snaps[0].t if snaps else np.nan,
         "jump": (snaps[0].data["V_after"] - snaps[0].data["V_before"]) if snaps else np.nan,
         "crit_phi": float(crit.get("phi", np.nan)), "crit_t": float(crit.get("t", np.nan))}
    return m


def richardson(a, b):
    """Second-order extrapolation from N/2 (a) and N (b)."""
    return b + (b - a) / 3.0


def _arr(x):
    return np.array([np.nan if v is None else v for v in x], dtype=float) if isinstance(x, list) else \
        (np.nan if x is None else float(x))


def errors(name: str, m: dict, ref: dict) -> dict:
    """Errors of one run against the reference in the quantities users read."""
    if name == "S3":
        v = ref["values"]
        return {"err_V": abs(m["V_at_p"] - v["V_at_p"]) / abs(v["V_at_p"]),
                "err_event": abs(m["p_fold"] - v["p_fold"]) / abs(v["p_fold"]),
                "err_event_read": abs(m["p_fold_curve"] - v["p_fold"]) / abs(v["p_fold"]),
                "err_pole": np.nan, "err_jump": np.nan}
    v = {k: _arr(x) for k, x in ref["values"].items()}
    t = np.asarray(ref["t"])
    instant = v["snap_t"] if np.isfinite(v["snap_t"]) else v["crit_t"]
    away = np.abs(t - instant) > AWAY[name] if np.isfinite(instant) else np.ones(len(t), bool)
    if len(m["V"]) != len(t):
        return {"err_V": np.nan, "err_pole": np.nan, "err_event": np.nan, "err_jump": np.nan}
    eV = float(np.max(np.abs(m["V"][away] - v["V"][away]) / np.abs(v["V"][away])))
    eP = float(np.max(np.abs(m["pole"][away] - v["pole"][away]) / np.abs(v["pole"][away])))
    if np.isfinite(v["snap_t"]):
        e_ev = abs(m["snap_t"] - v["snap_t"]) / v["snap_t"]
        e_j = abs(m["jump"] - v["jump"]) / abs(v["jump"])
    else:
        e_ev = abs(m["crit_phi"] - v["crit_phi"]) / v["crit_phi"]
        e_j = np.nan
    return {"err_V": eV, "err_pole": eP, "err_event": float(e_ev), "err_jump": float(e_j)}

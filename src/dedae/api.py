"""The Python API behind the CLI: a validated config in, a Result out.

``run(config)`` builds the scene (only the states it needs) and dispatches to the solver its analysis asks
for; ``equilibria(...)`` lists every equilibrium at a pressure and voltage.
"""

from __future__ import annotations

import numpy as np

from dedae.grid import Grid
from dedae.loading import VoltageProgram
from dedae.material import Branch, Material
from dedae.simulate import Scene, equilibria_at, run_curve, run_quasistatic, run_transient


def material_from(cfg: dict) -> Material:
    m = cfg["material"]
    k, jlim = float(m["k"]), float(m["jlim"])
    if m.get("branches"):
        branches = tuple(Branch(float(b["share"]), float(b.get("jlim", jlim)), float(b.get("tau", 1.0)))
                         for b in m["branches"])
        return Material(k=k, jlim=jlim, branches=branches)
    return Material.paper(k, jlim)


def grid_from(cfg: dict) -> Grid:
    num = cfg["numerics"]
    n = int(num["cells"])
    if num.get("grid", "graded") == "uniform":
        return Grid.uniform(n)
    return Grid.graded(n, float(num.get("grading", 1.5)))


def scene_from(config) -> Scene:
    """Map a dedae.config.Config (or its resolved dict) onto the physics-level Scene."""
    cfg = config.data if hasattr(config, "data") else config
    v = cfg["voltage"]
    table = tuple((float(a), float(b)) for a, b in (v.get("table") or ()))
    voltage = VoltageProgram(v["program"], float(v.get("phi") or 0.0), float(v.get("rate") or 1.0), table,
                             None if v.get("phi_end") is None else float(v["phi_end"]))
    t_end = float(cfg["time"]["t_end"])
    outs = cfg["time"]["outputs"]
    outputs = tuple(np.linspace(0.0, t_end, int(outs))) if np.isscalar(outs) else tuple(float(x) for x in outs)
    air = cfg["air"]
    ev = cfg["events"]
    cur = cfg.get("curve", {})
    num = cfg["numerics"]
    # numerics.accuracy is already resolved into cells/rtol/atol by the config layer (dedae.config)
    rtol, atol = num["rtol"], num["atol"]
    return Scene(
        name=str(cfg.get("name") or "run"), analysis=cfg["analysis"], material=material_from(cfg),
        grid=grid_from(cfg), air_control=air["control"], p0=float(air["p0"]),
        chamber_volume=float(air["chamber_volume"]), p_atm=float(air["p_atm"]),
        kappa=float(air.get("adiabatic_exponent", 1.0)),
        pressure_hold=None if air.get("pressure") is None else float(air["pressure"]),
        voltage=voltage, t_end=t_end, outputs=outputs, rtol=float(rtol), atol=float(atol),
        linear_solver=num.get("linear_solver", "sparse"), max_steps=int(num.get("max_steps", 200000)),
        snap=ev["snap_through"], hoop=ev["hoop_compression"],
        breakdown_field=None if ev.get("breakdown_field") is None else float(ev["breakdown_field"]),
        gent_lock=ev.get("gent_lock", "stop"), lock_fraction=float(ev.get("gent_lock_fraction", 0.98)),
        runaway_V=float(ev.get("runaway_V", 1000.0)), stop_at_critical=ev.get("critical", "record") == "stop", curve_limit=cur.get("limit", "short"),
        curve_p_max=float(cur.get("p_max", 2.5)), curve_V_max=float(cur.get("V_max", 150.0)),
        curve_points=int(cur.get("points", 400)), flush_seconds=float(cfg["output"].get("flush_seconds", 5.0)),
    )


def run(config, progress=None, checkpoint=None, should_stop=None):
    """Run a validated config (dedae.config.Config) and return a dedae.result.Result."""
    scene = scene_from(config)
    kw = dict(progress=progress, checkpoint=checkpoint, should_stop=should_stop)
    if scene.analysis == "curve":
        res = run_curve(scene, **kw)
    elif scene.analysis == "quasistatic":
        res = run_quasistatic(scene, **kw)
    else:
        res = run_transient(scene, **kw)
    return res


def equilibria(phi: float, p: float, k: float = 1.0, jlim: float = 270.0, limit: str = "short",
               cells: int = 100) -> list[dict]:
    """Every equilibrium at pressure p and voltage phi (pressure control), sorted by V (INTERFACE.md)."""
    mat = Material.paper(k, jlim)
    mat = mat.short_time() if limit == "short" else mat.long_time()
    rows = equilibria_at(mat, Grid.graded(int(cells)), float(phi), float(p))
    keys = ("V", "p", "phi", "pole_stretch", "convex", "morse_index", "stable")
    return [{k_: (bool(r[k_]) if k_ in ("convex", "stable") else (int(r[k_]) if k_ == "morse_index" else float(r[k_])))
             for k_ in keys} for r in rows]

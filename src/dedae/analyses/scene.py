"""A scene: everything one run needs, in physics terms, built from a resolved config mapping.

The config layer (:mod:`dedae.io.config`) holds every key's default and validates; :func:`scene_from` reads a
resolved mapping (every key present) without defaults of its own, so the defaults live in one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from dedae.discrete.grid import Grid
from dedae.model.loading import VoltageProgram
from dedae.model.material import Branch, Material


@dataclass(frozen=True)
class Scene:
    """Everything a run needs, in physics terms (one field per config key it uses)."""

    name: str
    analysis: str  # transient | quasistatic | curve
    material: Material
    grid: Grid
    air_control: str  # fixed | pressure
    p0: float
    chamber_volume: float
    p_atm: float
    kappa: float  # adiabatic exponent of the gas law (1: isothermal)
    pressure_hold: float | None  # pressure control: the held pressure (None: p0)
    voltage: VoltageProgram
    t_end: float
    outputs: tuple
    rtol: float
    atol: float
    linear_solver: str
    max_steps: int
    snap: str  # jump | stop
    hoop: str  # record | stop
    breakdown_field: float | None
    gent_lock: str  # stop | record
    lock_fraction: float
    runaway_V: float
    stop_at_critical: bool  # non-constant programs: end the run once its critical voltage is settled
    verify_snaps: bool  # every snap-through checked against the equilibrium curve through its fold
    curve_limit: str  # short | long
    curve_p_max: float
    curve_V_max: float
    curve_points: int
    extrapolation: str = "none"  # none | richardson (numerics.extrapolation, analyses/extrapolation.py)


def material_from(cfg: Mapping[str, Any]) -> Material:
    """The material of a resolved config mapping: the paper's one-branch model, or explicit branches."""
    m = cfg["material"]
    k, jlim = float(m["k"]), float(m["jlim"])
    if m["branches"]:
        branches = tuple(Branch(float(b["share"]), float(b["jlim"]), float(b["tau"])) for b in m["branches"])
        return Material(k=k, jlim=jlim, branches=branches)
    return Material.paper(k, jlim)


def grid_from(cfg: Mapping[str, Any]) -> Grid:
    num = cfg["numerics"]
    n = int(num["cells"])
    if num["grid"] == "uniform":
        return Grid.uniform(n)
    return Grid.graded(n, float(num["grading"]))


def scene_from(config) -> Scene:
    """The Scene of a resolved config (a :class:`dedae.io.config.Config` or its ``data`` mapping)."""
    cfg = config.data if hasattr(config, "data") else config
    v = cfg["voltage"]
    table = tuple((float(a), float(b)) for a, b in (v["table"] or ()))
    voltage = VoltageProgram(v["program"], float(v["phi"]), float(v["rate"]), table,
                             None if v["phi_end"] is None else float(v["phi_end"]))
    t_end = float(cfg["time"]["t_end"])
    outs = cfg["time"]["outputs"]
    outputs = tuple(np.linspace(0.0, t_end, int(outs))) if np.isscalar(outs) else tuple(float(x) for x in outs)
    air, ev, cur, num = cfg["air"], cfg["events"], cfg["curve"], cfg["numerics"]
    # numerics.accuracy is already resolved into cells/rtol/atol by the config layer
    return Scene(
        name=str(cfg["name"]), analysis=cfg["analysis"], material=material_from(cfg), grid=grid_from(cfg),
        air_control=air["control"], p0=float(air["p0"]), chamber_volume=float(air["chamber_volume"]),
        p_atm=float(air["p_atm"]), kappa=float(air["adiabatic_exponent"]),
        pressure_hold=None if air["pressure"] is None else float(air["pressure"]),
        voltage=voltage, t_end=t_end, outputs=outputs, rtol=float(num["rtol"]), atol=float(num["atol"]),
        linear_solver=num["linear_solver"], max_steps=int(num["max_steps"]),
        snap=ev["snap_through"], hoop=ev["hoop_compression"],
        breakdown_field=None if ev["breakdown_field"] is None else float(ev["breakdown_field"]),
        gent_lock=ev["gent_lock"], lock_fraction=float(ev["gent_lock_fraction"]),
        runaway_V=float(ev["runaway_V"]), stop_at_critical=ev["critical"] == "stop",
        verify_snaps=bool(ev["verify_snaps"]),
        curve_limit=cur["limit"], curve_p_max=float(cur["p_max"]), curve_V_max=float(cur["V_max"]),
        curve_points=int(cur["points"]),
        extrapolation=num["extrapolation"],
    )

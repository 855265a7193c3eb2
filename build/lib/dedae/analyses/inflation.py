"""The instantaneous inflation to p0 (xi = 1, phi = 0) that starts every scene, and the honest endings when
no stable state is found (a runaway past ``events.runaway_V`` or into the Gent lock)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dedae.analyses.recorder import Recorder, zero_dashpots
from dedae.analyses.result import Event, Result
from dedae.discrete.membrane import Membrane
from dedae.model.loading import FixedAir, Pressure
from dedae.model.material import InadmissibleState
from dedae.static.descent import descend, inflate, land
from dedae.static.errors import NoConvergence, Runaway
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import equilibrium_state


class InflationFailed(RuntimeError):
    """The instantaneous inflation to p0 found no stable state (runaway past runaway_V or the Gent lock)."""


@dataclass(frozen=True)
class Inflated:
    """The inflated balloon: its shape, volume V0, the gas of the run, and the snaps of the inflation."""

    q: np.ndarray
    V0: float
    gas: object
    snaps: tuple


def inflation_snap(mem: Membrane, p_lo, q_lo, p_hi, V_max, q_beyond=None) -> Event:
    """The snap of the pumped inflation over the first pressure peak: bisect the peak pressure between the
    last state on the first branch (p_lo) and the first beyond the jump (p_hi), then land at the peak.
    Right at the peak the descent's valley is flat and long (N = 100: V 1.2 -> 237); if it runs out of
    iterations, the landing is the minimum at the peak pressure next to the inflation's own state beyond the
    jump (``q_beyond``), on the same stiffened branch."""
    V_lo = mem.volume(q_lo)
    for _ in range(40):
        if p_hi - p_lo <= 1e-7 * p_hi:
            break
        pm = 0.5 * (p_lo + p_hi)
        try:
            qm = descend(EquilibriumProblem(mem, Pressure(pm)), q_lo, V_max=V_max).q
        except (NoConvergence, InadmissibleState):
            p_hi = pm
            continue
        if mem.volume(qm) > 3.0 * V_lo + 1.0:
            p_hi = pm
        else:
            p_lo, q_lo, V_lo = pm, qm, mem.volume(qm)
    prob = EquilibriumProblem(mem, Pressure(p_hi))
    try:
        q_land = land(prob, q_lo, V_max=V_max)
    except NoConvergence:
        if q_beyond is None:
            raise
        q_land = descend(prob, q_beyond, V_max=V_max, max_iter=10000).q
    st_b, st_a = equilibrium_state(prob, q_lo), equilibrium_state(prob, q_land)
    return Event("snap_through", 0.0, 0.0, {
        "stage": "inflation", "V_before": st_b["V"], "V_after": st_a["V"], "p_before": p_hi, "p_after": p_hi,
        "pole_stretch_before": st_b["pole_stretch"], "pole_stretch_after": st_a["pole_stretch"],
        "G_before": st_b["potential"], "G_after": st_a["potential"]})


def inflate_scene(scene, mem: Membrane) -> Inflated:
    """Instantaneous inflation at xi = 1, phi = 0 to p0 and the gas of the run (fixed air through (V0, p0), or
    the held pressure). Raises InflationFailed when no stable state exists below runaway_V and the Gent lock."""
    z1, z2 = zero_dashpots(mem)
    snaps = []

    def on_jump(p_lo, q_lo, p_hi, q_hi):
        snaps.append(inflation_snap(mem, p_lo, q_lo, p_hi, scene.runaway_V, q_hi))

    try:
        q0 = inflate(mem, scene.p0, 0.0, z1, z2, V_max=scene.runaway_V, on_jump=on_jump).q
    except (NoConvergence, InadmissibleState) as exc:
        raise InflationFailed(f"no stable inflated state at p0 = {scene.p0:g} ({exc})") from None
    V0 = mem.volume(q0)
    if scene.air_control == "fixed":
        gas = FixedAir.through(scene.p0, V0, scene.chamber_volume, scene.p_atm, scene.kappa)
    else:
        hold = scene.p0 if scene.pressure_hold is None else scene.pressure_hold
        gas = Pressure(hold)
        if hold != scene.p0:
            q0 = descend(EquilibriumProblem(mem, gas, 0.0, z1, z2), q0).q
    return Inflated(q0, V0, gas, tuple(snaps))


def no_landing(exc, scene, when: str = "") -> tuple[str, str]:
    """(event kind, status) for a snap-through whose landing was not found: a runaway (past runaway_V or
    into the Gent lock) is a stop, a descent that did not converge a failure; the reason says which."""
    where = f" {when}" if when else ""
    if isinstance(exc, InadmissibleState):
        return "runaway", f"stopped: runaway{where} (no stable landing below the Gent lock)"
    if isinstance(exc, Runaway):
        return "runaway", f"stopped: runaway{where} (no stable landing below V = {scene.runaway_V:g})"
    return "landing_failed", f"failed: no landing found after the snap-through{where} ({exc})"


def inflation_failed(scene, mem: Membrane, exc) -> Result:
    """The Result of a scene whose inflation found no stable state."""
    rec = Recorder(scene, mem, Pressure)
    rec.events.append(Event("runaway", 0.0, 0.0, {"stage": "inflation", "reason": str(exc)}))
    return rec.result(f"stopped: runaway during the inflation ({exc})")


def note_inflation(rec: Recorder, snaps) -> None:
    """Record the inflation's snaps (p0 above the first pressure peak) and say so in the run's info."""
    if snaps:
        rec.events.extend(snaps)
        rec.info["inflation"] = (f"snapped during inflation (p0 above the first pressure peak, "
                                 f"p = {snaps[0].data['p_before']:.6g})")

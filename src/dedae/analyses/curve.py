"""analysis: curve: the p-V equilibrium curve at fixed voltage, short-time (xi = 1) or long-time (xi = l)."""

from __future__ import annotations

import numpy as np

from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.recorder import Recorder
from dedae.analyses.result import Curve, Event, Result
from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import InadmissibleState
from dedae.static.descent import inflate
from dedae.static.equilibria import equilibrium_curve, sample_curve
from dedae.static.errors import NoConvergence


def curve_from(rows) -> Curve:
    """The Curve of traced points' state rows."""
    col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    return Curve(V=col("V"), p=col("p"), phi=col("phi"), pole_stretch=col("pole_stretch"),
                 morse_index=col("morse_index").astype(int), convex=col("convex").astype(bool),
                 stable=col("stability") > 0, slack=col("slack").astype(bool))


def fold_events(folds) -> list[Event]:
    """The pressure folds of a traced curve as events (kind 'fold', t = 0): V, p, pole_stretch, extremum
    (maximum or minimum of p), the Morse index before and after along the curve (low end to high end)."""
    return [Event("fold", 0.0, f.phi, f.as_row()) for f in folds]


def run_curve(scene, observer: Observer = SILENT) -> Result:
    """The p-V curve at voltage.phi, with the gas line through p0 on the same curve family (figs. 4, 6, 8)."""
    mat = scene.material.short_time() if scene.curve_limit == "short" else scene.material.long_time()
    if mat.k <= 0:
        raise ValueError("the long-time limit of a membrane with no equilibrium spring (k = 0) is a fluid: no curve")
    phi = scene.voltage.phi
    traced = equilibrium_curve(mat, scene.grid, phi, scene.curve_p_max, scene.curve_V_max)
    mem = traced.membrane
    # curve.points states equally spaced in arclength, plus the folds at their exact places
    pts = sample_curve(traced, phi, scene.curve_points)
    rec = Recorder(scene, mem, Pressure)
    curve = curve_from(pts.rows)
    rec.events.extend(fold_events(traced.points.folds))
    try:
        q0 = inflate(Membrane(scene.grid, scene.material.short_time()), scene.p0).q
        V0 = mem.volume(q0)
        rec.info["gas_lines"] = [{"Vc": scene.chamber_volume, "C": (scene.p0 + scene.p_atm) * (V0 + scene.chamber_volume),
                                  "p_atm": scene.p_atm}]
        rec.info["V0"] = V0
    except (NoConvergence, InadmissibleState):
        pass
    rec.info["stop_reason"] = pts.stop_reason
    rec.info["limit"] = scene.curve_limit
    rec.steps = len(traced.points.rows)  # continuation steps; the stored curve is resampled
    return rec.result("complete", curve=curve)

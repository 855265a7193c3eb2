"""analysis: quasistatic: a hyperelastic (or frozen) balloon under a voltage program, without time.

Continuation in phi along the stable branch at fixed air, jumping at folds by descent (docs/numerics.md); the
program's time only labels the states.
"""

from __future__ import annotations

from dedae.analyses.critical import critical_from_history
from dedae.analyses.curve import curve_from
from dedae.analyses.inflation import InflationFailed, inflate_scene, inflation_failed, no_landing, note_inflation
from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.recorder import Recorder, gas_info, zero_dashpots
from dedae.analyses.result import Event, Result
from dedae.discrete.membrane import Membrane
from dedae.model.material import InadmissibleState
from dedae.static.continuation import follow_voltage
from dedae.static.descent import descend
from dedae.static.errors import NoConvergence
from dedae.static.problem import EquilibriumProblem
from dedae.static.snapcheck import SnapCheck, landing_tolerance, verify_voltage_snap
from dedae.transient.events import SLACK, event_table


def path_snap_check(scene, problem: EquilibriumProblem, snap) -> SnapCheck | None:
    """events.verify_snaps: the verdict on a jump of a voltage path (:mod:`dedae.static.snapcheck`), else None."""
    if not scene.verify_snaps:
        return None
    return verify_voltage_snap(problem, snap, V_tol=landing_tolerance(scene.rtol), V_max=scene.runaway_V)


def voltage_path(scene) -> list[tuple[float, float]]:
    """The program as (t, phi) nodes from (0, 0); time only labels the states of a quasi-static run."""
    vp = scene.voltage
    if vp.kind == "constant":
        return [(0.0, 0.0), (0.0, vp.phi)]
    if vp.kind == "ramp":
        phi_end = vp.phi_end if vp.phi_end is not None else vp.rate * scene.t_end
        return [(0.0, 0.0), (phi_end / vp.rate, phi_end)]
    return [(0.0, 0.0)] + [(float(a), float(b)) for a, b in vp.table]


def _time_of(phi: float, seg) -> float:
    """The program's time at phi on one of its linear segments ((ta, pa), (tb, pb))."""
    (ta, pa), (tb, pb) = seg
    if pb == pa:
        return tb
    return ta + (phi - pa) * (tb - ta) / (pb - pa)


def _long_time_start(scene, mem, gas, q, rec):
    """The long-time path starts from the inflated balloon fully relaxed at phi = 0 (xi = l): its shape, or
    the Result of a run that ends there."""
    try:
        return descend(EquilibriumProblem(mem, gas, 0.0), q, V_max=scene.runaway_V).q
    except (NoConvergence, InadmissibleState) as exc:
        kind, status = no_landing(exc, scene, "in the long-time relaxation at phi = 0")
        rec.events.append(Event(kind, 0.0, 0.0, {"reason": str(exc)}))
        return rec.result(status)


def run_quasistatic(scene, observer: Observer = SILENT) -> Result:
    """A hyperelastic (or frozen) balloon under a voltage program: continuation in phi with jumps.

    The inflation is instantaneous (xi = 1); the path follows the short-time (xi = 1) or, for a viscoelastic
    membrane, optionally the long-time (xi = l) equilibria with the same amount of air. Under ``analysis:
    quasistatic`` the Result is over phi, its independent variable (:meth:`Result.on_phi_axis`: no time
    exists); a hyperelastic membrane under ``analysis: transient`` keeps the program's time, which is real
    there (the membrane follows the voltage instantly)."""
    result = _run_path(scene, observer)
    return result.on_phi_axis() if scene.analysis == "quasistatic" else result


def _run_path(scene, observer: Observer) -> Result:
    """The continuation of :func:`run_quasistatic`, its states labelled by the program's time."""
    short = scene.material.short_time()
    if short.n_branches:
        raise ValueError("quasistatic analysis needs a hyperelastic membrane (material.k = 1) or equal Jlim")
    try:
        inflated = inflate_scene(scene, Membrane(scene.grid, short))
    except InflationFailed as exc:
        return inflation_failed(scene, Membrane(scene.grid, short), exc)
    mat = short if scene.curve_limit == "short" else scene.material.long_time()
    if mat.k <= 0:
        raise ValueError("the long-time limit of a membrane with no equilibrium spring (k = 0) is a fluid")
    mem, gas, q = Membrane(scene.grid, mat), inflated.gas, inflated.q
    rec = Recorder(scene, mem, lambda p: gas)
    rec.info.update(gas_info(scene.p0, inflated.V0, gas))
    rec.info["program"] = scene.voltage.kind
    note_inflation(rec, inflated.snaps)
    if mat is not short:
        q = _long_time_start(scene, mem, gas, q, rec)
        if isinstance(q, Result):
            return q
    z1, z2 = zero_dashpots(mem)
    rec.store(0.0, q, z1, z2, float(gas.pressure(mem.volume(q))), 0.0)
    if scene.snap == "stop" and inflated.snaps:
        return rec.result("stopped: snap_through (during the inflation)")
    rows = []
    status = _follow_path(scene, EquilibriumProblem(mem, gas, 0.0, z1, z2), q, rec, rows, observer)
    # stored states are in path order except the jump pairs appended after their segment: sort by time, stably
    rec.sort_by_time()
    curve = curve_from(rows) if rows else None
    crit = critical_from_history(rec) if scene.voltage.kind != "constant" else None
    return rec.result(status, curve=curve, critical=crit)


def _follow_path(scene, prob: EquilibriumProblem, q, rec: Recorder, rows: list, observer: Observer) -> str:
    """Follow the voltage path segment by segment, storing every point and snap; returns the run's status."""
    path = voltage_path(scene)
    z1, z2 = prob.zeta1, prob.zeta2
    for seg in zip(path[:-1], path[1:]):
        if observer.should_stop():
            return "interrupted"
        target = seg[1][1]
        if target == prob.phi:
            continue

        def on_point(phi, st, qq, seg=seg):
            rec.steps += 1
            t = _time_of(phi, seg)
            rec.store(t, qq, z1, z2, st["p"], phi)
            rec.record_step(t, st["V"], st["pole_stretch"], phi)
            rows.append(st)
            observer.step(t, path[-1][0], len(rec.events))

        try:
            followed = follow_voltage(prob, q, target, dphi=0.004, on_point=on_point, V_max=scene.runaway_V,
                                      stop_at_slack=True)
        except (NoConvergence, InadmissibleState) as exc:
            kind, status = no_landing(exc, scene)
            rec.events.append(Event(kind, rec.t[-1], prob.phi, {"reason": str(exc)}))
            return status
        q, prob = followed.q, followed.problem
        for snap in followed.snaps:
            rec.record_snap(_time_of(snap.phi, seg), snap.phi, snap.before, snap.after, z1, z2,
                            snap.state_before, snap.state_after, path_snap_check(scene, prob, snap))
            if snap.fold is not None:  # the voltage fold the snap starts from, solved for
                rec.events.append(Event("fold", _time_of(snap.fold.phi, seg), snap.fold.phi, snap.fold.as_row()))
        if scene.snap == "stop" and followed.snaps:
            return "stopped: snap_through"
        if followed.slack:
            return _slack(prob, q, rec, _time_of(prob.phi, seg))
    return "complete"


def _slack(prob: EquilibriumProblem, q, rec: Recorder, t: float) -> str:
    """The path met a state without meridional tension: the slack event there, and the run's status (the model
    has no tension field, so the path cannot go on)."""
    spec = event_table()[SLACK]
    rec.record_state_event(spec, -1, t, prob.phi, prob.terms(q, hessian=False).cells)
    if not (rec.t and rec.t[-1] == t):
        rec.store(t, q, prob.zeta1, prob.zeta2, float(prob.gas.pressure(prob.membrane.volume(q))), prob.phi)
    return spec.stop_status

"""analysis: transient: the viscoelastic balloon in time, a short driver over named steps.

inflate -> switch the voltage on (at frozen dashpots, with its jumps) -> segments of IDA
(:class:`dedae.transient.segment.Segment`) until the end time. Each segment ends for a reason, and the reason
has a handler: a state event (record, or stop), a fold (land on the next stable state and restart), a solver
failure (at the edge of slack it is the slack event), or the end. Progress, checkpoints and stop requests go
through the run's :class:`~dedae.analyses.observer.Observer`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dedae.analyses.critical import critical_from_history, settled_critical
from dedae.analyses.inflation import Inflated, InflationFailed, inflate_scene, inflation_failed, no_landing, \
    note_inflation
from dedae.analyses.observer import SILENT, Observer
from dedae.analyses.quasistatic import path_snap_check, run_quasistatic
from dedae.analyses.recorder import Recorder, gas_info, zero_dashpots
from dedae.analyses.result import Event, Result
from dedae.discrete.membrane import Membrane
from dedae.model.material import InadmissibleState, dashpot_rates
from dedae.static.continuation import follow_voltage
from dedae.static.descent import descend, land
from dedae.static.errors import NoConvergence
from dedae.static.newton import newton, polish
from dedae.static.problem import EquilibriumProblem
from dedae.static.snapcheck import landing_tolerance, verify_snap
from dedae.static.stability import equilibrium_state
from dedae.transient import events as ev
from dedae.transient.dae import BalloonDAE
from dedae.transient.fold import arclength_leg, bracketed_root
from dedae.transient.segment import EventFunction, Segment, Step

#: an IDA failure with min sigma1 below this fraction of max sigma1 is the slack event (IDA stalls at its edge)
SLACK_EDGE = 1e-4
#: the fold event fires when the indicator falls to this fraction of its value at the segment's start
FOLD_FRACTION = 0.05


@dataclass
class RunState:
    """What a transient run carries from one segment to the next: the state at t, the next output to store,
    the event values just before the latest jump (None: the run's start) and the fold threshold's fraction."""

    t: float
    q: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    p: float
    next_output: int = 0
    sides: ev.CrossingSides = field(default_factory=ev.CrossingSides)
    fold_fraction: float = FOLD_FRACTION
    rescued_at: float = -np.inf  # the time of the last IDA failure handed to an arclength leg
    past_fold: float = 0.0  # how far past a located fold the landing's dashpots are taken (0: the default)


def run_transient(scene, observer: Observer = SILENT) -> Result:
    """Run a viscoelastic scene in time (a hyperelastic one goes to the quasi-static path)."""
    if scene.material.n_branches == 0:
        return run_quasistatic(scene, observer)
    mem = Membrane(scene.grid, scene.material)
    try:
        inflated = inflate_scene(scene, mem)
    except InflationFailed as exc:
        return inflation_failed(scene, mem, exc)
    return TransientRun(scene, mem, inflated, observer).execute()


class TransientRun:
    """One transient run: its scene, membrane, gas, recorder and state; :meth:`execute` is the driver."""

    def __init__(self, scene, mem: Membrane, inflated: Inflated, observer: Observer):
        self.scene, self.mem, self.gas, self.observer = scene, mem, inflated.gas, observer
        self.voltage = scene.voltage
        self.rec = rec = Recorder(scene, mem, lambda p: inflated.gas)
        rec.info.update(gas_info(scene.p0, inflated.V0, inflated.gas))
        rec.info["program"] = scene.voltage.kind
        note_inflation(rec, inflated.snaps)
        if scene.material.k <= 0:
            rec.info["long_time"] = ("no equilibrium spring (k = 0): the membrane is a fluid at long times and has "
                                     "no long-time equilibrium; it creeps until the gas or the Gent lock stops it")
        z1, z2 = zero_dashpots(mem)
        self.state = RunState(0.0, inflated.q, z1, z2, float(inflated.gas.pressure(mem.volume(inflated.q))))
        self.outputs = (np.asarray(scene.outputs, dtype=float) if len(scene.outputs)
                        else np.linspace(0, scene.t_end, 201))
        self.events = ev.event_table(scene.snap, scene.hoop, scene.gent_lock)
        self.settings = ev.EventSettings(breakdown_field=scene.breakdown_field, lock_fraction=scene.lock_fraction)
        rec.event_warm = self.settings.warm
        self.dae: BalloonDAE | None = None

    # ------------------------------------------------------------------------------------------- driver
    def execute(self) -> Result:
        ended = self.switch_on()
        if ended is not None:
            return ended
        self.dae = BalloonDAE(self.mem, self.gas, self.voltage)
        while self.state.t < self.scene.t_end * (1 - 1e-14):
            ended = self.run_segment()
            if ended is not None:
                return ended
        return self.rec.result("complete", critical=self.critical())

    def critical(self):
        """The critical voltage of a voltage program that changes (analyses/critical.py); a constant voltage has
        none, however the run ends (a snap under it happens at that voltage, its time is the event's)."""
        return critical_from_history(self.rec) if self.voltage.kind != "constant" else None

    def end(self, status: str) -> Result:
        return self.rec.result(status, critical=self.critical())

    def store(self, t=None, phi=None) -> int:
        s = self.state
        t = s.t if t is None else t
        return self.rec.store(t, s.q, s.z1, s.z2, s.p, self.voltage(t) if phi is None else phi)

    def store_equilibrium(self) -> int:
        """Store the state at the current instant re-solved at its dashpot states: at an event root IDA returns
        its interpolant, whose shape and p are off the equilibrium and the gas line (as for the outputs)."""
        s = self.state
        phi = self.voltage(s.t)
        q = polish(EquilibriumProblem(self.mem, self.gas, phi, s.z1, s.z2), s.q)
        return self.rec.store(s.t, q, s.z1, s.z2, float(self.gas.pressure(self.mem.volume(q))), phi)

    # ------------------------------------------------------------------------------------------- steps
    def switch_on(self) -> Result | None:
        """The voltage phi(0+) applied at frozen dashpots (continuation with jumps), and the first output."""
        s, rec, scene = self.state, self.rec, self.scene
        phi0 = self.voltage(0.0)
        if phi0 != 0.0:
            self.store(0.0, 0.0)  # the inflated balloon before the voltage is switched on
            try:
                path = follow_voltage(EquilibriumProblem(self.mem, self.gas, 0.0, s.z1, s.z2), s.q, phi0,
                                      V_max=scene.runaway_V, stop_at_slack=True)
            except (NoConvergence, InadmissibleState) as exc:
                kind, status = no_landing(exc, scene, "at switch-on")
                rec.events.append(Event(kind, 0.0, phi0, {"reason": str(exc)}))
                return rec.result(status)
            s.q = path.q
            for snap in path.snaps:
                rec.record_snap(0.0, snap.phi, snap.before, snap.after, s.z1, s.z2, snap.state_before,
                                snap.state_after, path_snap_check(scene, path.problem, snap))
            s.p = float(self.gas.pressure(self.mem.volume(s.q)))
            if path.slack:  # the tension is lost before phi(0+) is reached: the run ends where it is lost
                return self.slack_at_switch_on(path.problem.phi)
        if scene.snap == "stop" and rec.events:
            self.store(0.0, phi0)
            if all(e.data.get("stage") == "inflation" for e in rec.events):
                return rec.result("stopped: snap_through (during the inflation)")
            return rec.result("stopped: snap_through")
        if self.outputs[0] <= 0.0:
            self.store(0.0, phi0)
            s.next_output = 1
        return None

    def slack_at_switch_on(self, phi: float) -> Result:
        """The slack event at t = 0 at the voltage where the switch-on lost the meridional tension."""
        s, spec = self.state, self.events[ev.SLACK]
        self.rec.record_state_event(spec, -1, 0.0, phi, self.cells_at(0.0, s.q, s.z1, s.z2, phi), stage="switch-on")
        self.store(0.0, phi)
        return self.end(spec.stop_status)

    def run_segment(self) -> Result | None:
        """One IDA segment from the current state to its end; the Result if the run ends, None to go on."""
        s, dae = self.state, self.dae
        y0 = dae.pack(s.q, s.z1, s.z2, s.p)
        yp0 = dae.consistent_yp(s.t, y0)
        vals0, lam0, ct0 = ev.event_values(self.mem, self.gas, s.q, s.z1, s.z2, self.voltage(s.t), self.settings)
        # IDA only sees crossings inside a segment: one made by the switch-on or by a jump is checked here
        ended = self.on_state_events(s.sides.update(vals0), ct0)
        if ended is not None:
            return ended
        self.settings.fold_threshold = s.fold_fraction * max(lam0, 0.0)
        # stop requests are honoured before a solver exists or after it has stepped: a SuperLU_MT solver
        # freed before its first step (no factorisation yet) crashes the interpreter (sksundae 1.2)
        if self.observer.should_stop():
            return self.end("interrupted")
        segment = Segment(dae, EventFunction(dae, self.settings), self.scene.rtol, self.scene.atol,
                          self.scene.linear_solver, s.t, y0, yp0, self.scene.t_end, self.voltage.breakpoints())
        self.rec.linear_solver = segment.linear_solver
        if not segment.step_growth:
            self.rec.info["ida_step_growth"] = "IDA's defaults (the step-growth rule could not be set)"
        try:
            return self.integrate_segment(segment)
        finally:
            self.rec.close_segment()

    def integrate_segment(self, segment: Segment) -> Result | None:
        """Step IDA until the segment ends: the Result if the run ends there, None when it restarts."""
        s, rec, scene = self.state, self.rec, self.scene
        first = True
        while True:
            if not first and self.observer.should_stop():
                return self.end("interrupted")
            if not first and rec.steps >= scene.max_steps:
                return self.end(f"failed: more than {scene.max_steps} steps")
            first = False
            step = segment.advance()
            rec.seg_nfev, rec.seg_njev = step.nfev, step.njev
            if step.failed:
                return self.on_failure(step)
            if step.repeat:
                continue
            ended = self.take_step(step, segment)
            if ended is not None:
                return ended
            if not step.at_event:
                if s.t >= scene.t_end * (1 - 1e-14):
                    return None
                continue
            _, lam, ct = ev.event_values(self.mem, self.gas, s.q, s.z1, s.z2, self.voltage(s.t), self.settings)
            ended = self.on_state_events(s.sides.accept(step.fired), ct)
            if ended is not None:
                return ended
            if step.fired[ev.FOLD] != 0:
                return self.on_fold(step, segment, lam)

    def take_step(self, step: Step, segment: Segment) -> Result | None:
        """Accept an IDA step: the state, the step history, progress and checkpoints, the outputs inside the
        step; the Result when a ramp's critical voltage is settled and the scene stops there."""
        s, rec, mem, voltage = self.state, self.rec, self.mem, self.voltage
        rec.steps += 1
        s.t = step.t
        s.q, s.z1, s.z2 = (np.array(a) for a in self.dae.split(step.y))
        s.p = self.dae.pressure_of(s.t, step.y)
        rec.record_step(s.t, mem.volume(s.q), mem.pole_stretch(s.q), voltage(s.t))
        self.observer.step(s.t, self.scene.t_end, len(rec.events))
        self.observer.checkpoint(lambda: rec.result("interrupted"))
        ended = self.store_outputs(step, segment)
        segment.accept(step)
        return ended

    def store_outputs(self, step: Step, segment: Segment) -> Result | None:
        """Store the output times up to the step's end (interpolated inside the step, then polished)."""
        s, rec, voltage, outputs = self.state, self.rec, self.voltage, self.outputs
        eps_t = 1e-12 * max(1.0, s.t)
        watch_critical = self.scene.stop_at_critical and voltage.kind != "constant"
        while s.next_output < len(outputs) and outputs[s.next_output] <= s.t + eps_t:
            t_out = float(outputs[s.next_output])
            if t_out >= s.t - eps_t:
                rec.store(t_out, s.q, s.z1, s.z2, s.p, voltage(s.t))
            else:
                qi, a1, a2 = (np.array(a) for a in self.dae.split(segment.interpolate(step, t_out)))
                # index 1: the shape and p are functions of the dashpot states; re-solve them at the
                # interpolated xi, so that a stored state is an equilibrium on the gas line (the smooth xi
                # interpolate far better than the shape)
                qi = polish(EquilibriumProblem(self.mem, self.gas, voltage(t_out), a1, a2), qi)
                rec.store(t_out, qi, a1, a2, float(self.gas.pressure(self.mem.volume(qi))), voltage(t_out))
            s.next_output += 1
            if watch_critical:  # at the step's first output: later ones cannot change the answer
                watch_critical = False
                crit = settled_critical(rec, voltage(s.t))
                if crit is not None:
                    return rec.result("stopped: critical voltage reached", critical=crit)
        return None

    # ------------------------------------------------------------------------------------------- handlers
    def on_state_events(self, fired, cells) -> Result | None:
        """Record the stress, field and lock events that fired (in the table's handling order) and store the
        state at their instant (the hoop-compression profile, sigma2 = 0 at X, is then in the archive); the
        Result when one of them ends the run."""
        s, rec = self.state, self.rec
        phi = self.voltage(s.t)
        recorded = False
        for index in ev.HANDLING_ORDER:
            crossing = fired[index]
            if crossing == 0:
                continue
            recorded = True
            spec = self.events[index]
            rec.record_state_event(spec, crossing, s.t, phi, cells)
            if spec.ends_run(crossing):
                self.store()
                return self.end(spec.stop_status)
        if recorded and not (rec.t and rec.t[-1] == s.t):  # once per instant, not twice with an output
            self.store_equilibrium()
        return None

    def on_failure(self, step: Step) -> Result | None:
        """IDA failed. Where the meridional tension vanishes the shape equations degenerate and IDA can fail just
        before the slack event's zero: a failure at the edge of slack is that event. Elsewhere, on a stable state,
        the run goes on once from the last step by an arclength leg (None)."""
        s = self.state
        vals, _, ct = ev.event_values(self.mem, self.gas, s.q, s.z1, s.z2, self.voltage(s.t), self.settings,
                                      with_indicator=False)
        if vals[ev.SLACK] < SLACK_EDGE * max(1.0, float(np.max(ct.resp.S[0]))):
            self.rec.info["slack_at_solver_failure"] = f"IDA: {step.message} at t = {step.t:.6g}"
            fired = np.zeros(ev.N_EVENTS)
            fired[ev.SLACK] = -1
            return self.on_state_events(fired, ct)
        lam = ev.event_values(self.mem, self.gas, s.q, s.z1, s.z2, self.voltage(s.t), self.settings)[1]
        if s.t > s.rescued_at and np.isfinite(lam) and lam > 0:
            # IDA in t fails where q'(t) is large (near a fold, or a near-fold the leg has just passed): the
            # arclength leg does not mind; from the same place twice it is a real failure
            s.rescued_at = s.t
            return self.on_fold(step, None, lam, recover_factor=8.0)
        return self.end(f"failed: IDA: {step.message} at t = {step.t:.6g}")

    def on_fold(self, step: Step, segment: Segment | None, lam: float, recover_factor: float = 2.0) -> Result | None:
        """The indicator fell to its threshold (``lam`` at the step): follow the trajectory in arclength
        (:func:`dedae.transient.fold.arclength_leg`) to the fold, where dt/ds changes sign, or to the end of
        the leg without one; at a fold land at frozen dashpots just past it and restart from the landed state
        (None), or end the run."""
        s, rec, scene, dae = self.state, self.rec, self.scene, self.dae
        t_stop = min([scene.t_end] + [b for b in self.voltage.breakpoints() if b > s.t * (1 + 1e-14)])
        recovered_at = recover_factor * max(lam, self.settings.fold_threshold, 1e-12)
        leg = arclength_leg(dae, s.t, dae.pack(s.q, s.z1, s.z2, s.p), scene.rtol, scene.atol, t_stop,
                            self.leg_indicator, recovered_at, self.leg_state_values)
        if leg.reason == "failed" and not leg.t > s.t:
            self.store()
            return self.end(f"failed: arclength leg at t = {s.t:.6g}: {leg.message}")
        t_leg = leg.t
        self.store_leg_outputs(leg, t_leg)
        if leg.reason != "fold":
            # no fold on this leg: go on in t from where it ended (a state event there is recorded first), the
            # shape re-solved onto the equilibrium so that IDA's first step starts consistent
            self.set_state(t_leg, leg.y)
            try:
                s.q = newton(EquilibriumProblem(self.mem, self.gas, self.voltage(s.t), s.z1, s.z2), s.q)
                s.p = float(self.gas.pressure(self.mem.volume(s.q)))
            except (NoConvergence, InadmissibleState):
                pass
            if leg.reason == "event":
                after = self.leg_values_past(leg)
                ended = self.on_state_events(s.sides.update(after), self.cells_at(s.t, s.q, s.z1, s.z2))
                if ended is not None:
                    return ended
            return None
        return self.land_past_fold(leg)

    def land_past_fold(self, leg) -> Result | None:
        """Land from the fold state (``leg`` ended at dt/ds = 0) just past it, along the leg's tangent (the
        null vector of the Hessian, downhill once the stable state is gone); a landing on the branch the run was
        on (descending from it at the dashpot state just before the fold returns to that branch's state)
        is no snap-through: the run goes on from it."""
        s, rec, scene, dae = self.state, self.rec, self.scene, self.dae
        qf, zf1, zf2 = (np.array(a) for a in dae.split(leg.y))
        t_f = leg.t
        # just past the fold, by a multiple of the fold time's error (~ rtol t); widened if a landing ever
        # returns to the branch (a fold time a hair early)
        s.past_fold = max(s.past_fold, scene.rtol * max(1.0, t_f))
        dt = s.past_fold
        ct = self.mem.cell_terms(qf, zf1, zf2, self.voltage(t_f), hessian=False)
        r1, r2 = dashpot_rates(self.mem.material, ct.resp)
        zj1, zj2 = zf1 + r1 * dt, zf2 + r2 * dt
        tj = t_f + dt
        phij = self.voltage(tj)
        frozen = EquilibriumProblem(self.mem, self.gas, phij, zj1, zj2)
        try:
            q_after = land(frozen, qf, V_max=scene.runaway_V, direction=leg.tangent_y[: self.mem.n])
        except (NoConvergence, InadmissibleState) as exc:
            self.set_state(t_f, leg.y)
            self.store()
            kind, status = no_landing(exc, scene)
            rec.events.append(Event(kind, t_f, self.voltage(t_f), {"reason": str(exc)}))
            return self.end(status)
        if self.on_same_branch(leg, q_after):
            s.past_fold *= 10.0
            self.set_state(tj, dae.pack(q_after, zj1, zj2, float(self.gas.pressure(self.mem.volume(q_after)))))
            return None
        at_fold = EquilibriumProblem(self.mem, self.gas, self.voltage(t_f), zf1, zf2)
        jump = self.other_branch_at_fold(at_fold, q_after)
        if jump is not None:  # the jump at t_f itself, and the run on from there
            (q_after, st_a), t_after, (za1, za2), landed = jump, t_f, (zf1, zf2), at_fold
        else:  # the landed state dt past the fold stands for it
            t_after, (za1, za2), landed = tj, (zj1, zj2), frozen
            st_a = equilibrium_state(landed, q_after)
        st_b = equilibrium_state(landed, qf)
        check = None if not scene.verify_snaps else verify_snap(
            at_fold, qf, landed, q_after, leg.tangent_y[: self.mem.n], V_tol=landing_tolerance(scene.rtol),
            V_max=scene.runaway_V, past=frozen if landed is at_fold else None)
        rec.record_snap(t_f, self.voltage(t_f), qf, q_after, za1, za2, st_b, st_a, check)
        s.past_fold = 0.0
        s.fold_fraction = FOLD_FRACTION
        if scene.snap == "stop":
            self.set_state(t_f, leg.y)
            return self.end("stopped: snap_through")
        s.q, s.z1, s.z2, s.p, s.t = q_after, za1, za2, st_a["p"], t_after
        while s.next_output < len(self.outputs) and self.outputs[s.next_output] < s.t:
            s.next_output += 1  # outputs inside the (tiny) interval past the fold are covered by the jump states
        return None

    def other_branch_at_fold(self, at_fold: EquilibriumProblem, q_landed):
        """The state of the branch landed on at the fold's own dashpots (Newton from the landing, which is made
        a multiple of the fold time's error past the fold so that the old branch is surely gone) and its
        :func:`equilibrium_state`, or None where Newton does not find it there as a stable state within 1e-3 of
        the landing's volume.

        The landing's dashpots have moved on by dt = rtol t_f along the old branch's rates, and just after
        a snap the new branch's volume moves fast with them: on fig. 7b's snap (80 cells) V after the jump came
        out 230 rtol above its value at the fold (9.1061 at rtol 1e-5, 9.1038 with dt a hundred times
        smaller, converged 9.1037)."""
        try:
            q = newton(at_fold, q_landed)
            state = equilibrium_state(at_fold, q)
        except (NoConvergence, InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
            return None
        V_landed = self.mem.volume(q_landed)
        if not (state["stability"] > 0 and abs(state["V"] - V_landed) <= 1e-3 * max(1.0, abs(V_landed))):
            return None
        return q, state

    def on_same_branch(self, leg, q_after) -> bool:
        """Whether the landing is the state of the branch the run was on: descending from it at the dashpot
        state shortly before the fold (where that branch's stable state is the leg's point) ends there.
        Two distinct minima are separated by a barrier; one minimum reached from both is the same branch."""
        qb, zb1, zb2 = (np.array(a) for a in self.dae.split(leg.y_before))
        before = EquilibriumProblem(self.mem, self.gas, self.voltage(leg.t_before), zb1, zb2)
        try:
            q_back = descend(before, q_after, V_max=self.scene.runaway_V, max_iter=10000).q
        except (NoConvergence, InadmissibleState):
            return False
        Vb = self.mem.volume(qb)
        return abs(self.mem.volume(q_back) - Vb) <= 1e-6 * max(1.0, abs(Vb))

    # ------------------------------------------------------------------------------------------- leg helpers
    def set_state(self, t: float, y) -> None:
        s = self.state
        s.t = float(t)
        s.q, s.z1, s.z2 = (np.array(a) for a in self.dae.split(np.asarray(y)))
        s.p = self.dae.pressure_of(s.t, np.asarray(y))

    def leg_indicator(self, t: float, y) -> float:
        q, z1, z2 = self.dae.split(y)
        return ev.event_values(self.mem, self.gas, q, z1, z2, self.voltage(t), self.settings)[1]

    def leg_state_values(self, t: float, y) -> np.ndarray:
        q, z1, z2 = self.dae.split(y)
        vals = ev.event_values(self.mem, self.gas, q, z1, z2, self.voltage(t), self.settings,
                               with_indicator=False)[0]
        return vals[list(ev.STATE_EVENTS)]

    def leg_values_past(self, leg) -> np.ndarray:
        """The state-event values a hair past the leg's end (its end is the root of one of them)."""
        Y = leg.path(leg.s_end * (1 + 1e-6) + 1e-12)
        full = np.full(ev.N_EVENTS, np.nan)
        full[list(ev.STATE_EVENTS)] = self.leg_state_values(float(Y[-1]), Y[:-1])
        return full

    def cells_at(self, t, q, z1, z2, phi=None):
        """The cell terms at (t, q, dashpots), at the program's voltage unless ``phi`` is given."""
        phi = self.voltage(t) if phi is None else phi
        return EquilibriumProblem(self.mem, self.gas, phi, z1, z2).terms(q, hessian=False).cells

    def store_leg_outputs(self, leg, t_leg: float) -> None:
        """The output times inside the leg (t rises along it up to its end): each at the arclength where the
        leg passes it, re-solved onto the equilibrium."""
        s, rec, voltage, outputs = self.state, self.rec, self.voltage, self.outputs
        while s.next_output < len(outputs) and outputs[s.next_output] <= t_leg:
            t_out = float(outputs[s.next_output])
            if t_out > s.t:
                sigma = bracketed_root(lambda x: leg.path(x)[-1] - t_out, 0.0, leg.s_end)
                y = leg.path(sigma)[:-1]
                qi, a1, a2 = (np.array(a) for a in self.dae.split(y))
                qi = polish(EquilibriumProblem(self.mem, self.gas, voltage(t_out), a1, a2), qi)
                rec.store(t_out, qi, a1, a2, float(self.gas.pressure(self.mem.volume(qi))), voltage(t_out))
            s.next_output += 1

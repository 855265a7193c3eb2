"""The run loop: inflation, switch-on, IDA steps with events, snap-through jumps and restarts, sampling.

Also the quasi-static (hyperelastic) path and the p-V curve analysis, which need no time integration.
Physics and solvers only: the scene arrives as a ``Scene`` (built by dedae.api from a config); results
leave as a ``dedae.result.Result``.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from dedae import events as ev
from dedae.continuation import CurvePoints, fold_by_extrapolation, follow_voltage, land, trace_pressure
from dedae.dae import BalloonDAE
from dedae.equilibrium import Frozen, IndicatorWarmStart, NoConvergence, Runaway, inflate
from dedae.grid import Grid
from dedae.loading import FixedAir, Pressure, VoltageProgram
from dedae.material import InadmissibleState, Material
from dedae.membrane import Membrane
from dedae.result import Curve, Event, Result, SolverStats

#: an IDA failure with min sigma1 below this fraction of max sigma1 is the slack event (IDA stalls at its edge)
SLACK_EDGE = 1e-4

@dataclass(frozen=True)
class Scene:
    """Everything a run needs, in physics terms."""

    name: str = "scene"
    analysis: str = "transient"
    material: Material = Material.paper()
    grid: Grid = field(default_factory=lambda: Grid.graded(100))
    air_control: str = "fixed"
    p0: float = 1.9
    chamber_volume: float = 525.0
    p_atm: float = 100.0
    kappa: float = 1.0
    pressure_hold: float | None = None
    voltage: VoltageProgram = VoltageProgram()
    t_end: float = 10.0
    outputs: tuple = ()
    rtol: float = 1e-6
    atol: float = 1e-8
    linear_solver: str = "sparse"
    max_steps: int = 200000
    snap: str = "jump"
    hoop: str = "record"
    breakdown_field: float | None = None
    gent_lock: str = "stop"
    lock_fraction: float = 0.98
    runaway_V: float = 1000.0
    stop_at_critical: bool = False  # non-constant programs: end the run once its critical voltage is settled
    fold_fraction: float = 0.05
    curve_limit: str = "short"
    curve_p_max: float = 2.5
    curve_V_max: float = 150.0
    curve_points: int = 400
    flush_seconds: float = 5.0


class Recorder:
    """Accumulates stored states and builds (partial) Results."""

    def __init__(self, scene: Scene, membrane: Membrane, gas_of):
        self.scene = scene
        self.mem = membrane
        self.gas_of = gas_of
        self.t, self.rows, self.nodes, self.cells, self.br = [], [], [], [], []
        self.events: list[Event] = []
        self.steps = 0
        self.nfev = 0
        self.njev = 0
        self.seg_nfev = 0
        self.seg_njev = 0
        self.t0 = _time.perf_counter()
        self.step_t: list[float] = []
        self.step_V: list[float] = []
        self.step_pole: list[float] = []
        self.step_phi: list[float] = []
        self.info: dict = {}
        self.warm = IndicatorWarmStart()  # stored states follow the trajectory: warm-start their indicator
        self.event_warm: IndicatorWarmStart | None = None  # the event function's, for the statistics

    def store(self, t, q, z1, z2, p, phi):
        mem = self.mem
        prob = Frozen(mem, self.gas_of(p), phi, z1, z2)
        g, K, u, gamma, _, V, ct = prob.terms(q)
        f = mem.fields_of(ct.kin, ct.resp, phi)
        self.t.append(float(t))
        self.rows.append({"V": V, "p": float(p), "phi": float(phi), "pole_stretch": mem.pole_stretch(q),
                          "potential": prob.potential_of(ct), "stability": prob.indicator(K, u, gamma, self.warm)})
        self.nodes.append((f["x"], f["z"]))
        self.cells.append((f["l1"], f["l2"], f["sigma1"], f["sigma2"], f["field"]))
        if z1 is not None and len(z1):
            self.br.append((np.exp(z1), np.exp(z2)))
        return len(self.t) - 1

    def result(self, status, curve=None, critical=None) -> Result:
        sc = self.scene
        n = len(self.t)
        keys = ("V", "p", "phi", "pole_stretch", "potential", "stability")
        scalars = {k: np.array([r[k] for r in self.rows], dtype=float) for k in keys}
        nn, ncell = sc.grid.cells + 1, sc.grid.cells
        nodes = {"x": np.array([a for a, _ in self.nodes]).reshape(n, nn),
                 "z": np.array([b for _, b in self.nodes]).reshape(n, nn)}
        names = ("l1", "l2", "sigma1", "sigma2", "field")
        cells = {k: np.array([c[i] for c in self.cells]).reshape(n, ncell) for i, k in enumerate(names)}
        branches = {}
        if self.br:
            nb = self.br[0][0].shape[0]
            branches = {"xi1": np.array([b[0] for b in self.br]).reshape(n, nb, ncell),
                        "xi2": np.array([b[1] for b in self.br]).reshape(n, nb, ncell)}
        extra = {}
        if self.event_warm is not None:  # event evaluations (each one indicator): warm-started and exact
            extra = {"event_evals": self.event_warm.fast + self.event_warm.exact,
                     "indicator_exact": self.event_warm.exact}
        stats = SolverStats(self.steps, self.nfev + self.seg_nfev, self.njev + self.seg_njev,
                            _time.perf_counter() - self.t0, sc.linear_solver, extra)
        return Result(sc.name, sc.analysis, status, sc.grid.nodes.copy(), np.array(self.t), scalars, nodes, cells,
                      branches, tuple(self.events), curve, critical, stats, dict(self.info))


def _zeros(mem: Membrane):
    nb = mem.material.n_branches
    return np.zeros((nb, mem.grid.cells)), np.zeros((nb, mem.grid.cells))


class InflationFailed(RuntimeError):
    """The instantaneous inflation to p0 found no stable state (runaway past runaway_V or the Gent lock)."""


def _inflation_snap(mem: Membrane, p_lo, q_lo, p_hi, V_max, q_beyond=None) -> Event:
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
            qm, _ = Frozen(mem, Pressure(pm)).descend(q_lo, V_max=V_max)
        except (NoConvergence, InadmissibleState):
            p_hi = pm
            continue
        if mem.volume(qm) > 3.0 * V_lo + 1.0:
            p_hi = pm
        else:
            p_lo, q_lo, V_lo = pm, qm, mem.volume(qm)
    prob = Frozen(mem, Pressure(p_hi))
    try:
        q_land = land(prob, q_lo, V_max=V_max)
    except NoConvergence:
        if q_beyond is None:
            raise
        q_land, _ = prob.descend(q_beyond, V_max=V_max, max_iter=10000)
    st_b, st_a = prob.state(q_lo), prob.state(q_land)
    return Event("snap_through", 0.0, 0.0, {
        "stage": "inflation", "V_before": st_b["V"], "V_after": st_a["V"], "p_before": p_hi, "p_after": p_hi,
        "pole_stretch_before": st_b["pole_stretch"], "pole_stretch_after": st_a["pole_stretch"],
        "G_before": st_b["potential"], "G_after": st_a["potential"]})


def _inflate(scene: Scene, mem: Membrane):
    """Instantaneous inflation at xi = 1, phi = 0 to p0; returns q0, V0, the gas of the run and the snaps
    of the inflation (p0 above the first pressure peak). Raises InflationFailed when no stable state exists
    below runaway_V and the Gent lock."""
    z1, z2 = _zeros(mem)
    snaps = []

    def on_jump(p_lo, q_lo, p_hi, q_hi):
        snaps.append(_inflation_snap(mem, p_lo, q_lo, p_hi, scene.runaway_V, q_hi))

    try:
        q0, _ = inflate(mem, scene.p0, 0.0, z1, z2, V_max=scene.runaway_V, on_jump=on_jump)
    except (NoConvergence, InadmissibleState) as exc:
        raise InflationFailed(f"no stable inflated state at p0 = {scene.p0:g} ({exc})") from None
    V0 = mem.volume(q0)
    if scene.air_control == "fixed":
        gas = FixedAir.through(scene.p0, V0, scene.chamber_volume, scene.p_atm, scene.kappa)
    else:
        hold = scene.p0 if scene.pressure_hold is None else scene.pressure_hold
        gas = Pressure(hold)
        if hold != scene.p0:
            q0, _ = Frozen(mem, gas, 0.0, z1, z2).descend(q0)
    return q0, V0, gas, snaps


def _no_landing(exc, scene: Scene, when: str = ""):
    """(event kind, status) for a snap-through whose landing was not found: a runaway (past runaway_V or
    into the Gent lock) is a stop, a descent that did not converge a failure; the reason says which."""
    where = f" {when}" if when else ""
    if isinstance(exc, InadmissibleState):
        return "runaway", f"stopped: runaway{where} (no stable landing below the Gent lock)"
    if isinstance(exc, Runaway):
        return "runaway", f"stopped: runaway{where} (no stable landing below V = {scene.runaway_V:g})"
    return "landing_failed", f"failed: no landing found after the snap-through{where} ({exc})"


def _inflation_failed(scene: Scene, mem: Membrane, exc) -> Result:
    rec = Recorder(scene, mem, lambda p: Pressure(p))
    rec.events.append(Event("runaway", 0.0, 0.0, {"stage": "inflation", "reason": str(exc)}))
    return rec.result(f"stopped: runaway during the inflation ({exc})")


def _note_inflation(rec: Recorder, snaps) -> None:
    if snaps:
        rec.events.extend(snaps)
        rec.info["inflation"] = (f"snapped during inflation (p0 above the first pressure peak, "
                                 f"p = {snaps[0].data['p_before']:.6g})")


def _jump_event(t, phi, st_before, st_after, i_before, i_after, G_before, G_after) -> Event:
    return Event("snap_through", float(t), float(phi), {
        "V_before": st_before["V"], "V_after": st_after["V"], "p_before": st_before["p"], "p_after": st_after["p"],
        "pole_stretch_before": st_before["pole_stretch"], "pole_stretch_after": st_after["pole_stretch"],
        "G_before": G_before, "G_after": G_after, "index_before": int(i_before), "index_after": int(i_after)})


def _critical_from_history(rec: Recorder):
    """Ramps: the run's critical voltage (SPEC 3 caution): the earlier of the first snap-through and the first
    voltage-driven growth episode, labelled ``steepest_growth`` (max dV/dphi of that episode).

    Growth episodes are the prominent peaks of dV/dt (prominence >= half the height). An episode is
    voltage-driven when the Maxwell stress at the pole is a fair share of the elastic one,
    phi^2 l_pole^2 >= 0.05, and the voltage rises over it; this sets aside the creep of the inflation,
    which under a slow ramp happens at phi ~ K t_v with dV/dphi = (dV/dt)/K large but nothing to do with
    the voltage (an episode under a falling voltage is not voltage-driven either).
    ``sharpness`` is the episode's dV/dphi over the mean dV/dphi since the start of the run: near 1 the
    "critical voltage" marks a gradual rise (no instability), tens for a near-miss of a fold.
    A fold with no stable landing (runaway) counts as the snap-through. When such a creep episode
    accelerated (its dV/dt peak above both 1 and 1.2 times the first step's: the balloon crept over a pressure
    hump, p0 above the long-time peak) before the critical voltage, the result says so (``after_creep_growth_t``/``_phi``):
    that critical voltage belongs to the state beyond the hump."""
    from scipy.signal import find_peaks

    snaps = [e for e in rec.events if e.kind == "snap_through" and e.t > 0]
    snap = None
    lost = [e for e in rec.events if e.kind in ("snap_through", "runaway", "landing_failed") and e.t > 0]
    if lost:  # a fold with no stable landing (runaway) is still where stability was lost
        e = lost[0]
        snap = {"kind": "snap_through", "t": e.t, "phi": e.phi,
                "V": e.data.get("V_before", float(rec.step_V[-1]) if rec.step_V else float("nan"))}
        if e.kind == "runaway":
            snap["landing"] = "none (runaway)"
        elif e.kind == "landing_failed":
            snap["landing"] = "not found (descent did not converge)"
    t = np.array(rec.step_t)
    V = np.array(rec.step_V)
    L = np.array(rec.step_pole)
    # the voltage of each step (a table or a ramp held at phi_end is not rate * t); dV/dphi over the step
    P = np.array(rec.step_phi)
    growth = creep = None
    if len(t) >= 3:
        dt = np.diff(t)
        ok = dt > 0
        for e in snaps:  # a jump is an event, not growth: drop the step intervals that span one
            eps = 1e-9 * max(1.0, abs(e.t))
            ok &= ~((t[:-1] <= e.t + eps) & (t[1:] >= e.t - eps))
        dV = np.diff(V)[ok]
        slope = dV / dt[ok]
        tmid = 0.5 * (t[1:][ok] + t[:-1][ok])
        lmid = 0.5 * (L[1:][ok] + L[:-1][ok])
        pmid = 0.5 * (P[1:][ok] + P[:-1][ok])
        dphi = np.diff(P)[ok]
        padded = np.concatenate([[0.0], slope])
        peaks, props = find_peaks(padded, prominence=0.0)
        for pk, pr in zip(peaks, props["prominences"]):
            i = pk - 1
            phi_i = pmid[i]
            if not (padded[pk] > 0 and pr >= 0.5 * padded[pk]):
                continue
            if phi_i * phi_i * lmid[i] ** 2 >= 0.05 and dphi[i] > 0:  # while the voltage rises
                growth = {"kind": "steepest_growth", "t": float(tmid[i]), "phi": float(phi_i),
                          "V": float(np.interp(tmid[i], t, V)), "dV_dphi": float(dV[i] / dphi[i])}
                # against the mean growth since the start: ~1 is a gradual rise, not an instability
                mean = (growth["V"] - V[0]) / max(phi_i - P[0], 1e-300)
                growth["sharpness"] = float(growth["dV_dphi"] / mean) if mean > 0 else float("inf")
                break
            if creep is None and pk > 1 and padded[pk] > max(1.0, 1.2 * slope[0]):  # creep that accelerates
                creep = {"t": float(tmid[i]), "phi": float(phi_i), "V": float(np.interp(tmid[i], t, V))}
    # growth that culminates in a fold (dV/dt ~ 1/sqrt(t* - t) just before it) belongs to the snap
    crit = snap if snap is not None and (growth is None or growth["phi"] >= snap["phi"] - 2e-3) else growth
    if crit is not None and creep is not None and creep["t"] < crit["t"]:
        # the creep alone carried the balloon past a pressure hump first (p0 above the long-time peak):
        # this critical voltage belongs to the state beyond it
        crit = {**crit, "after_creep_growth_t": creep["t"], "after_creep_growth_phi": creep["phi"]}
    return crit


def _settled_critical(rec: Recorder, phi_now: float):
    """The critical voltage once later data can no longer change it: a snap-through, or a growth episode
    whose dV/dt has already fallen to half its peak (its prominence can only grow) and that is 2e-3 in phi
    behind, so no fold right after it can claim it (see _critical_from_history)."""
    crit = _critical_from_history(rec)
    if crit is None:
        return None
    if crit["kind"] == "snap_through" or phi_now > crit["phi"] + 2e-3:
        return crit
    return None


# ====================================================================== transient
def run_transient(scene: Scene, progress=None, checkpoint=None, should_stop=None) -> Result:
    mat = scene.material
    if mat.n_branches == 0:
        return run_quasistatic(scene, progress, checkpoint, should_stop)
    mem = Membrane(scene.grid, mat)
    try:
        q, V0, gas, inflation_snaps = _inflate(scene, mem)
    except InflationFailed as exc:
        return _inflation_failed(scene, mem, exc)
    rec = Recorder(scene, mem, lambda p: gas)
    rec.info.update(_gas_info(scene, V0, gas))
    rec.info["program"] = scene.voltage.kind
    _note_inflation(rec, inflation_snaps)
    if mat.k <= 0:
        rec.info["long_time"] = ("no equilibrium spring (k = 0): the membrane is a fluid at long times and has no "
                                 "long-time equilibrium; it creeps until the gas or the Gent lock stops it")
    z1, z2 = _zeros(mem)
    X_mid = scene.grid.X_mid
    voltage = scene.voltage
    phi0 = voltage(0.0)
    p = float(gas.pressure(mem.volume(q)))
    outputs = np.asarray(scene.outputs, dtype=float) if len(scene.outputs) else np.linspace(0, scene.t_end, 201)
    if phi0 != 0.0:
        rec.store(0.0, q, z1, z2, p, 0.0)  # the inflated balloon before the voltage is switched on
        prob = Frozen(mem, gas, 0.0, z1, z2)
        try:
            q, jumps, _, _ = follow_voltage(prob, q, phi0, V_max=scene.runaway_V)
        except (NoConvergence, InadmissibleState) as exc:
            kind, status = _no_landing(exc, scene, "at switch-on")
            rec.events.append(Event(kind, 0.0, phi0, {"reason": str(exc)}))
            return rec.result(status)
        for jmp in jumps:
            ib = rec.store(0.0, jmp.before, z1, z2, jmp.state_before["p"], jmp.phi)
            ia = rec.store(0.0, jmp.after, z1, z2, jmp.state_after["p"], jmp.phi)
            rec.events.append(_jump_event(0.0, jmp.phi, jmp.state_before, jmp.state_after, ib, ia,
                                          jmp.state_before["potential"], jmp.state_after["potential"]))
        p = float(gas.pressure(mem.volume(q)))
    t = 0.0
    if scene.snap == "stop" and rec.events:
        rec.store(0.0, q, z1, z2, p, phi0)
        if all(e.data.get("stage") == "inflation" for e in rec.events):
            return rec.result("stopped: snap_through (during the inflation)")
        return rec.result("stopped: snap_through")
    k_out = 0
    if outputs[0] <= 0.0:
        rec.store(0.0, q, z1, z2, p, phi0)
        k_out = 1
    dae = BalloonDAE(mem, gas, voltage)
    settings = ev.EventSettings(breakdown_field=scene.breakdown_field, lock_fraction=scene.lock_fraction)
    rec.event_warm = settings.warm
    breaks = sorted(b for b in voltage.breakpoints() if 0 < b < scene.t_end)
    last_flush = _time.perf_counter()
    fold_fraction = scene.fold_fraction

    def state_events(fired, t, q, z1, z2, p, ct):
        """Record the stress/field/lock events that fired; the Result that ends the run, or None."""
        phi = voltage(t)
        if fired[ev.HOOP] != 0:
            kind = "hoop_compression" if fired[ev.HOOP] < 0 else "hoop_release"
            rec.events.append(Event(kind, t, phi, {"X": ev.where(ct, ev.HOOP, X_mid)}))
            if kind == "hoop_compression" and scene.hoop == "stop":
                rec.store(t, q, z1, z2, p, phi)
                return rec.result("stopped: hoop_compression", critical=_critical_from_history(rec))
        if fired[ev.SLACK] != 0:
            # meridional tension lost: without a tension-field model the equations are ill-posed beyond
            rec.events.append(Event("slack", t, phi, {"X": ev.where(ct, ev.SLACK, X_mid)}))
            rec.store(t, q, z1, z2, p, phi)
            return rec.result("stopped: slack (meridional tension lost; no tension-field model)", critical=_critical_from_history(rec))
        if fired[ev.BREAKDOWN] != 0:
            rec.events.append(Event("breakdown", t, phi, {"X": ev.where(ct, ev.BREAKDOWN, X_mid)}))
            rec.store(t, q, z1, z2, p, phi)
            return rec.result("stopped: breakdown", critical=_critical_from_history(rec))
        if fired[ev.LOCK] != 0:
            rec.events.append(Event("gent_lock", t, phi, {"X": ev.where(ct, ev.LOCK, X_mid)}))
            if scene.gent_lock == "stop":
                rec.store(t, q, z1, z2, p, phi)
                return rec.result("stopped: gent_lock", critical=_critical_from_history(rec))
        return None

    before_start = None  # event values of the state before the latest jump (None: the run's start)
    while t < scene.t_end * (1 - 1e-14):
        y0 = dae.pack(q, z1, z2, p)
        yp0 = dae.consistent_yp(t, y0)
        vals0, lam0, ct0 = ev.event_values(mem, gas, q, z1, z2, voltage(t), settings)
        # IDA only sees crossings inside a segment: one made by the switch-on or by a jump is checked here
        ended = state_events(ev.crossed(before_start, vals0), t, q, z1, z2, p, ct0)
        if ended is not None:
            return ended
        settings.fold_threshold = fold_fraction * max(lam0, 0.0)
        history: list[tuple[float, float]] = []
        buf = np.empty(ev.N_EVENTS)

        def eventsfn(tt, yy, yyp, out):
            qq, a1, a2 = dae.split(yy)
            try:
                vals, ind, _ = ev.event_values(mem, gas, qq, a1, a2, voltage(tt), settings, buf)
                out[:] = vals
                history.append((float(tt), ind))
                if len(history) > 64:
                    del history[:32]
            except (InadmissibleState, ValueError, np.linalg.LinAlgError):
                out[:] = np.nan

        eventsfn.terminal = [False] * ev.N_EVENTS
        eventsfn.direction = list(ev.DIRECTIONS)

        def jacfn(tt, yy, yyp, res, cj, JJ):
            dae.jacobian_csc(tt, yy, cj, JJ)

        # stop requests are honoured before a solver exists or after it has stepped: a SuperLU_MT solver
        # freed before its first step (no factorisation yet) crashes the interpreter (sksundae 1.2)
        if should_stop is not None and should_stop():
            return rec.result("interrupted", critical=_critical_from_history(rec))
        solver = _make_ida(scene, dae, eventsfn, jacfn)
        solver.init_step(t, y0, yp0)
        last = (t, y0, yp0)  # the last point IDA returned: outputs between it and the next are interpolated
        restart = False
        first = True
        while not restart:
            if not first and should_stop is not None and should_stop():
                return rec.result("interrupted", critical=_critical_from_history(rec))
            if not first and rec.steps >= scene.max_steps:
                return rec.result(f"failed: more than {scene.max_steps} steps",
                                  critical=_critical_from_history(rec))
            first = False
            # stop only where the voltage's rate jumps; outputs come from IDA's interpolant (below): a stop
            # at every output time would cap the step size and cost steps and Jacobians (S1: ~2x wall time)
            t_next = scene.t_end
            for b in breaks:
                if t < b < t_next:
                    t_next = b
                    break
            r = solver.step(scene.t_end, method="onestep", tstop=t_next)
            rec.seg_nfev, rec.seg_njev = int(r.nfev), int(r.njev)
            if r.status < 0:
                # where the meridional tension vanishes the shape equations degenerate and IDA can fail just
                # before the slack event's zero: a failure at the edge of slack is that event
                vals, _, ct = ev.event_values(mem, gas, q, z1, z2, voltage(t), settings, with_indicator=False)
                if vals[ev.SLACK] < SLACK_EDGE * max(1.0, float(np.max(ct.resp.S[0]))):
                    rec.info["slack_at_solver_failure"] = f"IDA: {r.message} at t = {float(r.t):.6g}"
                    fired = np.zeros(ev.N_EVENTS)
                    fired[ev.SLACK] = -1
                    return state_events(fired, t, q, z1, z2, p, ct)
                return rec.result(f"failed: IDA: {r.message} at t = {float(r.t):.6g}",
                                  critical=_critical_from_history(rec))
            if r.status == 0 and float(r.t) <= t:
                continue  # IDA returned its current point again (after a root return): no step
            rec.steps += 1
            t = float(r.t)
            y = np.array(r.y, dtype=float)
            yp_now = np.array(r.yp, dtype=float)
            q, z1, z2 = (np.array(a) for a in dae.split(y))
            p = dae.pressure_of(t, y)
            rec.step_t.append(t)
            rec.step_V.append(mem.volume(q))
            rec.step_pole.append(mem.pole_stretch(q))
            rec.step_phi.append(voltage(t))
            if progress is not None:
                progress(t, scene.t_end, len(rec.events))
            if checkpoint is not None and _time.perf_counter() - last_flush > scene.flush_seconds:
                checkpoint(rec.result("interrupted"))
                last_flush = _time.perf_counter()
            eps_t = 1e-12 * max(1.0, t)
            watch_critical = scene.stop_at_critical and voltage.kind != "constant"
            while k_out < len(outputs) and outputs[k_out] <= t + eps_t:
                t_out = float(outputs[k_out])
                if t_out >= t - eps_t:
                    rec.store(t_out, q, z1, z2, p, voltage(t))
                else:  # inside the last step: cubic Hermite from the step's end points, no step taken
                    # (IDA's own interpolation, step(t_out, 'normal'), also evaluates the event functions at
                    # t_out: one indicator per output, 40% of S1's wall time at 101 outputs)
                    qi, a1, a2 = (np.array(a) for a in dae.split(_hermite(last, (t, y, yp_now), t_out)))
                    # index 1: the shape and p are functions of the dashpot states; re-solve them at the
                    # interpolated xi, so that a stored state is an equilibrium on the gas line (the smooth xi
                    # interpolate far better than the shape)
                    qi = _newton_step(Frozen(mem, gas, voltage(t_out), a1, a2), qi)
                    rec.store(t_out, qi, a1, a2, float(gas.pressure(mem.volume(qi))), voltage(t_out))
                k_out += 1
                if watch_critical:  # at the step's first output: later ones cannot change the answer
                    watch_critical = False
                    crit = _settled_critical(rec, voltage(t))
                    if crit is not None:
                        return rec.result("stopped: critical voltage reached", critical=crit)
            last = (t, y, yp_now)
            if r.status != 2:
                if t >= scene.t_end * (1 - 1e-14):
                    break
                continue
            fired = np.asarray(r.i_events)[-1] if r.i_events is not None else np.zeros(ev.N_EVENTS)
            phi = voltage(t)
            _, ind, ct = ev.event_values(mem, gas, q, z1, z2, phi, settings)
            ended = state_events(fired, t, q, z1, z2, p, ct)
            if ended is not None:
                return ended
            if fired[ev.FOLD] != 0:
                # --- snap-through: extrapolate the fold time from the square-root law and land
                past = [(a, b) for a, b in history if a < t - 1e-12 * max(1.0, t) and np.isfinite(b)]
                if past:
                    t_fold = fold_by_extrapolation([past[-1][0], t], [past[-1][1], ind])
                else:
                    t_fold = t
                t_fold = min(max(t_fold, t), scene.t_end)
                rate1 = yp_now[dae.layout.zeta1].reshape(z1.shape)
                rate2 = yp_now[dae.layout.zeta2].reshape(z2.shape)
                dt = (t_fold - t) * 1.02 + 1e-9 * max(1.0, t)
                zf1, zf2 = z1 + rate1 * dt, z2 + rate2 * dt
                tj = t + dt
                phij = voltage(tj)
                frozen = Frozen(mem, gas, phij, zf1, zf2)
                try:
                    q_after = land(frozen, q, V_max=scene.runaway_V)
                except (NoConvergence, InadmissibleState) as exc:
                    rec.store(t, q, z1, z2, p, phi)
                    kind, status = _no_landing(exc, scene)
                    rec.events.append(Event(kind, t_fold, phij, {"reason": str(exc)}))
                    return rec.result(status, critical=_critical_from_history(rec))
                st_b = frozen.state(q)
                st_a = frozen.state(q_after)
                if abs(st_a["V"] - st_b["V"]) < 1e-3 * max(1.0, st_b["V"]) or st_a["potential"] > st_b["potential"]:
                    # not past the fold yet: go on with a tighter threshold from here
                    fold_fraction *= 0.2
                    if fold_fraction < 1e-7:
                        fold_fraction = 0.0
                    restart = True
                    break
                before_start = ev.event_values(mem, gas, q, zf1, zf2, phij, settings)[0]
                ib = rec.store(t_fold, q, zf1, zf2, st_b["p"], phij)
                ia = rec.store(t_fold, q_after, zf1, zf2, st_a["p"], phij)
                rec.events.append(_jump_event(t_fold, phij, st_b, st_a, ib, ia, st_b["potential"], st_a["potential"]))
                fold_fraction = scene.fold_fraction
                if scene.snap == "stop":
                    return rec.result("stopped: snap_through", critical=_critical_from_history(rec))
                q, z1, z2, p, t = q_after, zf1, zf2, st_a["p"], tj
                while k_out < len(outputs) and outputs[k_out] < t:
                    k_out += 1  # outputs inside the (tiny) extrapolated interval are covered by the jump states
                restart = True
                break
        rec.nfev += rec.seg_nfev
        rec.njev += rec.seg_njev
        rec.seg_nfev = rec.seg_njev = 0
    return rec.result("complete", critical=_critical_from_history(rec) if voltage.kind != "constant" else None)


def _hermite(a, b, t):
    """Cubic Hermite interpolation at t between (t_a, y_a, y'_a) and (t_b, y_b, y'_b): fourth-order local
    accuracy from the two points IDA returned around t."""
    ta, ya, pa = a
    tb, yb, pb = b
    h = tb - ta
    s = (t - ta) / h
    return ((1 + 2 * s) * (1 - s) ** 2 * ya + s * (1 - s) ** 2 * h * pa
            + s * s * (3 - 2 * s) * yb + s * s * (s - 1) * h * pb)


def _newton_step(prob: Frozen, q):
    """One Newton step on the force balance with the gas law (bordered matrix) from a state within the
    integration tolerance of it: the error squares (rtol^2), at a third of a converged Newton's cost.
    Returns q unchanged if the step fails or leaves the admissible set."""
    import scipy.sparse.linalg as spla

    try:
        g, K, u, gamma, _, _, _ = prob.terms(q)
        step = spla.spsolve(prob.bordered(K, u, gamma), np.concatenate([-g, [0.0]]))[: len(q)]
    except (InadmissibleState, RuntimeError, ValueError, np.linalg.LinAlgError):
        return q
    trial = q + step
    # admissible: finite, positive stretches and below the Gent lock (the potential is finite exactly then)
    return trial if np.all(np.isfinite(trial)) and np.isfinite(prob.potential(trial)) else q


def _make_ida(scene: Scene, dae: BalloonDAE, eventsfn, jacfn):
    import sksundae as sun

    common = dict(algebraic_idx=dae.layout.algebraic, rtol=scene.rtol, atol=scene.atol, eventsfn=eventsfn,
                  num_events=ev.N_EVENTS, max_num_steps=100000)
    if scene.linear_solver == "sparse":
        import warnings

        with warnings.catch_warnings():  # sksundae notes that our analytic jacfn replaces its own approximation
            warnings.simplefilter("ignore", UserWarning)
            return sun.ida.IDA(dae.residual, linsolver="sparse", sparsity=dae.sparsity, jacfn=jacfn, **common)

    def dense_jac(tt, yy, yyp, res, cj, JJ):
        JJ[:, :] = dae.jacobian_matrix(tt, yy, cj).toarray()

    if scene.linear_solver == "band":
        return sun.ida.IDA(dae.residual, linsolver="band", lband=dae.lband, uband=dae.uband, jacfn=dense_jac, **common)
    return sun.ida.IDA(dae.residual, linsolver="dense", jacfn=dense_jac, **common)


def _gas_info(scene: Scene, V0, gas):
    info = {"V0": float(V0), "p0": scene.p0}
    if isinstance(gas, FixedAir):
        info["gas_lines"] = [{"Vc": gas.chamber_volume, "C": gas.content, "p_atm": gas.p_atm}]
    return info


# ====================================================================== quasi-static
def run_quasistatic(scene: Scene, progress=None, checkpoint=None, should_stop=None) -> Result:
    """A hyperelastic (or frozen) balloon under a voltage program: continuation in phi with jumps."""
    # the inflation is instantaneous (xi = 1); the path follows the short-time (xi = 1) or, for a
    # viscoelastic membrane, optionally the long-time (xi = l) equilibria with the same amount of air
    short = scene.material.short_time()
    if short.n_branches:
        raise ValueError("quasistatic analysis needs a hyperelastic membrane (material.k = 1) or equal Jlim")
    try:
        q, V0, gas, inflation_snaps = _inflate(scene, Membrane(scene.grid, short))
    except InflationFailed as exc:
        return _inflation_failed(scene, Membrane(scene.grid, short), exc)
    mat = short if scene.curve_limit == "short" else scene.material.long_time()
    if mat.k <= 0:
        raise ValueError("the long-time limit of a membrane with no equilibrium spring (k = 0) is a fluid")
    mem = Membrane(scene.grid, mat)
    rec = Recorder(scene, mem, lambda p: gas)
    rec.info.update(_gas_info(scene, V0, gas))
    rec.info["program"] = scene.voltage.kind
    _note_inflation(rec, inflation_snaps)
    if mat is not short:
        try:
            q, _ = Frozen(mem, gas, 0.0).descend(q, V_max=scene.runaway_V)  # full relaxation at phi = 0
        except (NoConvergence, InadmissibleState) as exc:
            kind, status = _no_landing(exc, scene, "in the long-time relaxation at phi = 0")
            rec.events.append(Event(kind, 0.0, 0.0, {"reason": str(exc)}))
            return rec.result(status)
    vp = scene.voltage
    # the voltage path as a list of (t, phi) nodes; time only labels states in a quasi-static run
    if vp.kind == "constant":
        path = [(0.0, 0.0), (0.0, vp.phi)]
    elif vp.kind == "ramp":
        phi_end = vp.phi_end if vp.phi_end is not None else vp.rate * scene.t_end
        path = [(0.0, 0.0), (phi_end / vp.rate, phi_end)]
    else:
        path = [(0.0, 0.0)] + [(float(a), float(b)) for a, b in vp.table]
    z1, z2 = _zeros(mem)
    rows = []
    rec.store(0.0, q, z1, z2, float(gas.pressure(mem.volume(q))), 0.0)
    prob = Frozen(mem, gas, 0.0, z1, z2)
    status = "complete"
    if scene.snap == "stop" and inflation_snaps:
        return rec.result("stopped: snap_through (during the inflation)")

    def t_of(phi, seg):
        (ta, pa), (tb, pb) = seg
        if pb == pa:
            return tb
        return ta + (phi - pa) * (tb - ta) / (pb - pa)

    for seg in zip(path[:-1], path[1:]):
        if should_stop is not None and should_stop():
            status = "interrupted"
            break
        target = seg[1][1]
        if target == prob.phi:
            continue

        def on_point(phi, st, qq, seg=seg):
            rec.steps += 1
            t = t_of(phi, seg)
            rec.store(t, qq, z1, z2, st["p"], phi)
            rec.step_t.append(t)
            rec.step_V.append(st["V"])
            rec.step_pole.append(st["pole_stretch"])
            rec.step_phi.append(phi)
            rows.append(st)
            if progress is not None:
                progress(t, path[-1][0], len(rec.events))

        try:
            q, jumps, points, prob = follow_voltage(prob, q, target, dphi=0.004, on_point=on_point,
                                                    V_max=scene.runaway_V)
        except (NoConvergence, InadmissibleState) as exc:
            kind, status = _no_landing(exc, scene)
            rec.events.append(Event(kind, rec.t[-1], prob.phi, {"reason": str(exc)}))
            break
        for jmp in jumps:
            tj = t_of(jmp.phi, seg)
            ib = rec.store(tj, jmp.before, z1, z2, jmp.state_before["p"], jmp.phi)
            ia = rec.store(tj, jmp.after, z1, z2, jmp.state_after["p"], jmp.phi)
            rec.events.append(_jump_event(tj, jmp.phi, jmp.state_before, jmp.state_after, ib, ia,
                                          jmp.state_before["potential"], jmp.state_after["potential"]))
        if scene.snap == "stop" and jumps:
            status = "stopped: snap_through"
            break
    # stored states are in path order except the jump pairs appended after their segment: sort by time, stably
    order = np.argsort(np.array(rec.t), kind="stable")
    _reorder(rec, order)
    curve = _curve_from(rows) if rows else None
    crit = _critical_from_history(rec) if vp.kind != "constant" else None
    return rec.result(status, curve=curve, critical=crit)


def _reorder(rec: Recorder, order):
    idx_map = {int(o): i for i, o in enumerate(order)}
    rec.t = [rec.t[i] for i in order]
    rec.rows = [rec.rows[i] for i in order]
    rec.nodes = [rec.nodes[i] for i in order]
    rec.cells = [rec.cells[i] for i in order]
    if rec.br:
        rec.br = [rec.br[i] for i in order]
    new_events = []
    for e in rec.events:
        d = dict(e.data)
        for key in ("index_before", "index_after"):
            if key in d:
                d[key] = idx_map[int(d[key])]
        new_events.append(Event(e.kind, e.t, e.phi, d))
    rec.events = new_events


def _curve_from(rows) -> Curve:
    col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    return Curve(V=col("V"), p=col("p"), phi=col("phi"), pole_stretch=col("pole_stretch"),
                 morse_index=col("morse_index").astype(int), convex=col("convex").astype(bool),
                 stable=col("stability") > 0, slack=col("slack").astype(bool))


# ====================================================================== p-V curves
def equilibrium_curve(material: Material, grid: Grid, phi: float, p_max: float = 2.5, V_max: float = 150.0,
                      max_points: int = 400, p_start: float = 1.0):
    """The p-V curve at fixed phi under pressure control, from V ~ 0.05 (or slack) to V_max (SPEC 2).

    Start: inflate at phi = 0 to p_start on the first branch, switch the voltage on at fixed p, then trace
    both ways. Returns CurvePoints (rows with V, p, morse_index, convex, stability, slack; states)."""
    mem = Membrane(grid, material)
    p_start = p_start * material.k  # stay below the first peak, which scales with the equilibrium share
    q, _ = inflate(mem, p_start)
    if phi:
        q, _, _, _ = follow_voltage(Frozen(mem, Pressure(p_start), 0.0), q, phi, V_max=V_max)
    p = float(p_start)
    ds_max = 0.08
    down = trace_pressure(mem, q, p, phi, direction=-1, ds=0.02, ds_max=ds_max, p_max=p_max, V_max=V_max,
                          max_points=max_points)
    up = trace_pressure(mem, q, p, phi, direction=+1, ds=0.02, ds_max=ds_max, p_max=p_max, V_max=V_max,
                        max_points=max_points)
    out = CurvePoints(rows=down.rows[::-1] + up.rows[1:], states=down.states[::-1] + up.states[1:],
                      stop_reason=f"low end: {down.stop_reason}; high end: {up.stop_reason}")
    return mem, out


def run_curve(scene: Scene, progress=None, checkpoint=None, should_stop=None) -> Result:
    """analysis: curve: the p-V equilibrium curve at voltage.phi, short-time (xi = 1) or long-time (xi = l)."""
    mat = scene.material.short_time() if scene.curve_limit == "short" else scene.material.long_time()
    if mat.k <= 0:
        raise ValueError("the long-time limit of a membrane with no equilibrium spring (k = 0) is a fluid: no curve")
    phi = scene.voltage.phi
    mem, pts = equilibrium_curve(mat, scene.grid, phi, scene.curve_p_max, scene.curve_V_max, scene.curve_points)
    rec = Recorder(scene, mem, lambda p: Pressure(p))
    curve = _curve_from(pts.rows)
    # gas lines through p0 on the same curve family (figs. 4, 6, 8)
    try:
        q0, _ = inflate(Membrane(scene.grid, scene.material.short_time()), scene.p0)
        V0 = mem.volume(q0)
        rec.info["gas_lines"] = [{"Vc": scene.chamber_volume, "C": (scene.p0 + scene.p_atm) * (V0 + scene.chamber_volume),
                                  "p_atm": scene.p_atm}]
        rec.info["V0"] = V0
    except (NoConvergence, InadmissibleState):
        pass
    rec.info["stop_reason"] = pts.stop_reason
    rec.info["limit"] = scene.curve_limit
    rec.steps = len(pts.rows)
    return rec.result("complete", curve=curve)


def equilibria_at(material: Material, grid: Grid, phi: float, p: float, p_max: float = 2.5, V_max: float = np.inf):
    """Every equilibrium at (p, phi) under pressure control: the traced curve crossed with p, refined by Newton."""
    mem, pts = equilibrium_curve(material, grid, phi, p_max=max(p_max, p + 0.5), V_max=V_max, max_points=2000)
    ps = np.array([r["p"] for r in pts.rows])
    out = []
    prob = Frozen(mem, Pressure(p), phi)
    for i in range(len(ps) - 1):
        a, b = ps[i] - p, ps[i + 1] - p
        if a == 0 or a * b < 0:
            w = a / (a - b) if a != b else 0.0
            guess = (1 - w) * pts.states[i] + w * pts.states[i + 1]
            try:
                q = prob.newton(guess)
            except (NoConvergence, InadmissibleState):
                continue
            st = prob.state(q)
            if any(abs(st["V"] - o["V"]) < 1e-6 * max(1.0, st["V"]) for o in out):
                continue
            stable = st["morse_index"] == 0
            out.append({"V": st["V"], "p": p, "phi": phi, "pole_stretch": st["pole_stretch"], "convex": st["convex"],
                        "morse_index": st["morse_index"], "stable": stable, "slack": st["slack"],
                        "x": mem.grid.split(q)[0].tolist(), "z": mem.grid.split(q)[1].tolist()})
    out.sort(key=lambda r: r["V"])
    return out

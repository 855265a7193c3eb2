"""Snap-throughs of a transient run located at the fold (issue 13) and state events recorded once per crossing."""

import numpy as np
import pytest

from dedae.io.config import load_config
from dedae.studies.job import run_config
from dedae.transient import events as ev
from support import config_path

#: fig. 7b, Vc = 5000: the fold from the independent references (finite differences through the fold in a
#: pseudo-arclength, and shooting; they agree to 1e-7), and the volume the balloon snaps to
FIG7_FOLD_T, FIG7_V_BEFORE, FIG7_V_AFTER = 4.41082, 5.812, 9.116


def _run(name, cells, rtol, **extra):
    import yaml

    cfg = yaml.safe_load(open(config_path(name)))
    cfg.setdefault("numerics", {}).update({"cells": cells, "rtol": rtol, "extrapolation": "none"})  # one grid
    for key, value in extra.items():
        cfg.setdefault(key, {}).update(value)
    return run_config(load_config(cfg))


def _snaps(res):
    return [e for e in res.events if e.kind == "snap_through" and e.data.get("stage") is None]


# ----------------------------------------------------------------------------- state events, once per crossing

PAST = {ev.HOOP: -1.0, ev.SLACK: -1.0, ev.BREAKDOWN: 1.0, ev.LOCK: 1.0}  # the value's sign past the event


@pytest.mark.parametrize("kind", [ev.HOOP, ev.SLACK, ev.BREAKDOWN, ev.LOCK],
                         ids=["hoop_compression", "slack", "breakdown", "gent_lock"])
def test_one_crossing_is_recorded_once(kind):
    """IDA reports the root; a restart past it (after a jump or an arclength leg) and a second report of the same
    root by IDA are no new crossings; a real sign change back and a new crossing are."""
    sides = ev.CrossingSides()
    past, before = PAST[kind], -PAST[kind]
    values = np.full(ev.N_EVENTS, np.nan)
    values[kind] = 0.3 * before
    assert not np.any(sides.update(values))  # the run starts before the event
    fired_by_ida = np.zeros(ev.N_EVENTS)
    fired_by_ida[kind] = past
    assert sides.accept(fired_by_ida)[kind] == past  # the crossing: recorded
    values[kind] = 0.01 * past
    assert not np.any(sides.update(values))  # a restart after a jump, still past it: nothing new
    assert not np.any(sides.accept(fired_by_ida))  # IDA reporting the same side again: nothing new
    values[kind] = 1e-13 * before  # a restart a hair from the root (roundoff): no sign change back
    assert not np.any(sides.update(values))
    values[kind] = 0.2 * before  # a real sign change back
    back = sides.update(values)
    assert back[kind] == (before if kind == ev.HOOP else 0.0)  # only hoop is watched both ways (hoop_release)
    values[kind] = 0.1 * past  # crossed again (found at a restart): a new event
    assert sides.update(values)[kind] == past


def test_a_state_already_past_an_event_at_the_start_counts_once():
    sides = ev.CrossingSides()
    values = np.array([np.nan, -0.5, -1.0, -0.1, -2.0])  # hoop compressive, slack from the start
    fired = sides.update(values)
    assert fired[ev.HOOP] == -1 and fired[ev.SLACK] == -1 and fired[ev.BREAKDOWN] == 0 and fired[ev.LOCK] == 0
    assert not np.any(sides.update(values))


# ----------------------------------------------------------------------------- the fold of fig. 7, Vc = 5000

def test_fig07_vc5000_one_snap_at_the_fold_converging_with_the_grid():
    """One snap-through, from the fold (not the false early one at V = 5.26), at 40 and 80 cells; the fold time
    and the volumes on either side converge at the discretisation's second order to the references' values
    (Richardson from 40 and 80 cells within 1e-4 in t and 1e-3 in V before the snap; the landed state's V
    converges more slowly on these coarse grids: 9.067 and 9.104 at 40 and 80 cells, 9.114 at 200, so its
    40/80 extrapolation is held to 3e-3). At rtol 1e-6, so that the tolerance's share of the fold time
    (about 1.3e-4 at rtol 1e-5: 4.41097 against 4.41110 at 80 cells) stays below the grid's."""
    found = {}
    for cells in (40, 80):
        res = _run("fig07_relax_fixed_vc5000", cells, 1e-6)
        assert res.status == "complete"
        (snap,) = _snaps(res)
        found[cells] = (snap.t, snap.data["V_before"], snap.data["V_after"])
        assert snap.data["V_before"] == pytest.approx(FIG7_V_BEFORE, abs=0.02)
        assert snap.data["V_after"] == pytest.approx(FIG7_V_AFTER, abs=0.06)
        assert snap.data["G_after"] < snap.data["G_before"]
    rich = [(4 * b - a) / 3 for a, b in zip(found[40], found[80])]
    assert rich[0] == pytest.approx(FIG7_FOLD_T, abs=1e-4)
    assert rich[1] == pytest.approx(FIG7_V_BEFORE, abs=1e-3)
    assert rich[2] == pytest.approx(FIG7_V_AFTER, abs=3e-3)


@pytest.mark.slow
@pytest.mark.parametrize("cells,rtol", [(40, 1e-6), (40, 1e-7), (80, 1e-6)])
def test_fig07_vc5000_extrapolated_from_40_cells_is_within_the_references(cells, rtol):
    """numerics.extrapolation: richardson from N and 2N cells (docs/numerics.md, Richardson): one snap-through on
    both grids, its time within 1e-4 of the references' and V after within 1e-3 from 40 cells on (one grid of 40
    cells: t = 4.41200)."""
    res = _run("fig07_relax_fixed_vc5000", cells, rtol, numerics={"extrapolation": "richardson"})
    assert res.info["extrapolation"]["events_matched"]
    (snap,) = _snaps(res)
    assert snap.t == pytest.approx(FIG7_FOLD_T, abs=1e-4)
    assert snap.data["V_before"] == pytest.approx(FIG7_V_BEFORE, abs=1e-3)
    assert snap.data["V_after"] == pytest.approx(FIG7_V_AFTER, abs=1e-3)


@pytest.mark.hard
@pytest.mark.parametrize("cells,rtol", [(200, 1e-5), (200, 1e-6), (400, 1e-6)])
def test_fig07_vc5000_fine_grids_one_snap_within_the_references(cells, rtol):
    res = _run("fig07_relax_fixed_vc5000", cells, rtol)
    (snap,) = _snaps(res)
    assert snap.t == pytest.approx(FIG7_FOLD_T, abs=1e-4)
    assert snap.data["V_after"] == pytest.approx(FIG7_V_AFTER, abs=2e-3 if cells < 400 else 1e-3)


def test_the_state_after_a_snap_is_the_other_branch_at_the_fold_itself():
    """V after the snap is the new branch's state at the fold's own dashpots, whatever the tolerance: the
    landing is made rtol t_f past the fold (so that the old branch is surely gone), where the new branch's
    volume has already moved by about 230 rtol on fig. 7b (9.1061 at rtol 1e-5 against 9.1038 at 1e-7, 80
    cells, when that landing was recorded); Newton back to the fold's dashpots removes it. The run goes on
    from the fold time with that state (the potential still falls across the jump)."""
    after = {}
    for rtol in (1e-5, 1e-7):
        res = _run("fig07_relax_fixed_vc5000", 40, rtol)
        (snap,) = _snaps(res)
        after[rtol] = snap.data["V_after"]
        assert snap.data["G_after"] < snap.data["G_before"]
        i = snap.data["index_after"]
        assert res.t[i] == snap.t  # the state after is stored at the fold time
    assert abs(after[1e-5] - after[1e-7]) < 2e-4, after


@pytest.mark.slow
def test_fold_time_converges_with_rtol():
    """At a fixed grid the fold time's error follows the tolerance (IDA and the leg's integrator are both
    tolerance-proportional): the change from rtol 1e-6 to 1e-7 is well below that from 1e-5 to 1e-6."""
    t = [_snaps(_run("fig07_relax_fixed_vc5000", 40, rtol))[0].t for rtol in (1e-5, 1e-6, 1e-7)]
    assert abs(t[2] - t[1]) < 0.3 * abs(t[1] - t[0])
    assert abs(t[2] - t[1]) < 2e-5


# ----------------------------------------------------------------------------- a small fold, not stepped over

def test_time_to_fold_from_the_square_root_law():
    from dedae.transient.segment import time_to_fold

    # lambda = sqrt(2 (1 - t)): the fold at t = 1
    lam = lambda t: np.sqrt(2.0 * (1.0 - t))
    assert time_to_fold(0.5, lam(0.5), 0.9, lam(0.9)) == pytest.approx(0.1, rel=1e-12)
    assert time_to_fold(0.5, 1.0, 0.9, 1.2) == np.inf  # rising: no fold ahead
    assert time_to_fold(0.5, 1.0, 0.9, -0.1) == np.inf  # already past the indicator's zero


def test_a_small_fold_pair_is_not_stepped_over_at_any_rtol():
    """The ramp K = 0.1 at Vc = 275 (fig. 15's chamber) passes a small fold: V 5.209 -> 5.225 at 40 cells, with
    the snap at t = 1.007534 at rtol 1e-8. At rtol 1e-6 and 1e-7 IDA and the arclength leg used to step
    across the fold pair (the indicator dips through zero and back inside one step; the run reported a
    steepest growth and no snap). One snap at every rtol, at the same time to the tolerance."""
    t = []
    for rtol in (1e-6, 1e-7):
        res = _run("fig12_ramp_K05_vc525", 40, rtol, voltage={"rate": 0.1}, air={"chamber_volume": 275},
                   time={"t_end": 1.05, "outputs": 21})
        (snap,) = _snaps(res)
        assert snap.data["V_before"] == pytest.approx(5.209, abs=2e-3)
        assert snap.data["V_after"] - snap.data["V_before"] == pytest.approx(0.0161, abs=4e-3)
        assert snap.data["G_after"] < snap.data["G_before"]
        t.append(snap.t)
    assert t[0] == pytest.approx(1.0075344, abs=2e-5) and t[1] == pytest.approx(1.0075344, abs=5e-6)


# ----------------------------------------------------------------------------- the leg stays on the equilibrium

def test_no_false_fold_before_slack_on_the_coarse_fig15_ramp():
    """The ramp K = 0.5 at Vc = 275 on 40 cells (rtol 1e-6) near its slack state: the leg used to drift off the
    equilibrium along the soft mode (up to 6e-3 in the node positions, the indicator 0.04 there), met a singular
    Jacobian at that off-equilibrium state at t = 0.343085 and recorded a snap V 7.8674 -> 7.8707 that the
    equilibrium does not make (at the fold's dashpots its state, V = 7.86702, is stable with indicator 0.036).
    Projected onto the equilibrium at every step the leg has one snap, the fold of fig. 15, and ends at slack,
    as at 50, 60, 80 cells and at rtol 1e-7 and 1e-8 (slack at t = 0.3463423, 0.3463425)."""
    res = _run("fig15_ramp_K05_vc275", 40, 1e-6)
    (snap,) = _snaps(res)
    assert snap.t == pytest.approx(0.2716396, abs=2e-6)
    assert snap.data["V_before"] == pytest.approx(4.2011, abs=1e-3)
    assert res.status.startswith("stopped: slack")
    (slack,) = [e for e in res.events if e.kind == "slack"]
    assert slack.t == pytest.approx(0.346342, abs=5e-6)


def test_the_leg_is_projected_onto_the_equilibrium():
    """project_onto_equilibrium: a state moved off E = 0 (the shape perturbed by 1e-3) comes back to force
    balance at Newton's accuracy and to the equilibrium it left, not along the soft mode elsewhere."""
    from dedae.analyses.scene import scene_from
    from dedae.analyses.inflation import inflate_scene
    from dedae.discrete.membrane import Membrane
    from dedae.transient.dae import BalloonDAE
    from dedae.transient.fold import ArclengthLeg, project_onto_equilibrium
    from dedae.analyses.recorder import zero_dashpots

    scene = scene_from(load_config("fig15_ramp_K05_vc275", [("numerics.cells", 12)]))  # phi(0) = 0: inflated is balanced
    mem = Membrane(scene.grid, scene.material)
    inflated = inflate_scene(scene, mem)
    dae = BalloonDAE(mem, inflated.gas, scene.voltage)
    z1, z2 = zero_dashpots(mem)
    y = dae.pack(inflated.q, z1, z2, float(inflated.gas.pressure(mem.volume(inflated.q))))
    Y = np.concatenate([y, [0.0]])
    leg = ArclengthLeg(dae)
    n = mem.n
    Y_off = Y.copy()
    Y_off[:n] += 1e-3 * np.sin(np.arange(n))
    res = np.zeros(len(y))
    alg = dae.layout.algebraic

    def residual(Yv):
        dae.residual(float(Yv[-1]), Yv[:-1], np.zeros(len(y)), res)
        return float(np.max(np.abs(res[alg])))

    before = residual(Y_off)
    Y_p = project_onto_equilibrium(leg, Y_off, 1e-6, 1e-8)
    # measured: 0.108 -> 4.9e-15, back to within 8.2e-7 of the equilibrium (t moved by 1.1e-6 along the tangent)
    assert before > 1e-2 and residual(Y_p) < 1e-12 * before
    assert np.max(np.abs(Y_p[:n] - Y[:n])) < 1e-5


@pytest.mark.slow
def test_a_slow_creep_to_a_fold_second_order_on_one_grid_and_richardson_near_the_limit():
    """k = 0.2, Vc = 100, p0 = 1.7 under phi = 0.13 (not a shipped scene) creeps for t ~ 4.9 to a snap whose time
    carries a large space error (README, Richardson): one grid converges at second order (40, 80, 160 cells:
    4.7759, 4.8481, 4.8663), and Richardson from 40/80 is within 3e-4 of the one-grid limit and of 80/160."""
    base = {"material": {"k": 0.2, "jlim": 270}, "air": {"control": "fixed", "p0": 1.7, "chamber_volume": 100},
            "voltage": {"program": "constant", "phi": 0.13}, "time": {"t_end": 5, "outputs": 21}}

    def snap_t(cells, extrapolation="none"):
        res = run_config(load_config(base, [f"numerics.cells={cells}", f"numerics.extrapolation={extrapolation}"]))
        (snap,) = _snaps(res)
        return snap.t

    t40, t80, t160 = snap_t(40), snap_t(80), snap_t(160)
    assert 3.5 < (t80 - t40) / (t160 - t80) < 4.5
    limit = t160 + (t160 - t80) / 3.0
    r40, r80 = snap_t(40, "richardson"), snap_t(80, "richardson")
    assert abs(r40 - limit) < 3e-4 and abs(r40 - r80) < 3e-4
    assert abs(t80 - limit) > 10 * abs(r40 - limit)  # what one grid of 80 cells misses

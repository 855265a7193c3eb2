"""Folds of traced p-V curves (solved for, not sampled) and the search for every equilibrium at a pressure.

The fold pressures are checked against an independent computation (the maximum of p(V) under volume control,
where p(V) is smooth through the fold), against the converged references of the issue (independent solvers
agreeing to 1e-7), and for their independence of the step control and of the grid (N and 2N cells)."""

import numpy as np
import pytest

from dedae.discrete.grid import STATIC_GRADING, Grid
from dedae.discrete.membrane import Membrane
from dedae.model.loading import Pressure
from dedae.model.material import Material
from dedae.static.continuation import trace_pressure
from dedae.static.descent import inflate
from dedae.static.equilibria import crossing_count, equilibrium_curve, join_traces, search_equilibria
from dedae.static.extrema import refine
from dedae.static.newton import bordered_newton, volume_constraint
from dedae.static.problem import EquilibriumProblem

HYPER = Material.paper(1.0)


def first_peak(cells: int, **kw):
    """The first pressure fold at phi = 0 from a trace up from p = 1 (stopped just past it)."""
    mem = Membrane(Grid.graded(cells), HYPER)
    q = inflate(mem, 1.0).q
    pts = trace_pressure(mem, q, 1.0, 0.0, direction=+1, ds=0.02, ds_max=0.08, V_max=4.0, **kw)
    assert pts.stop_reason.startswith("V >"), pts.stop_reason
    assert len(pts.folds) == 1 and pts.folds[0].maximum
    return mem, pts


def volume_controlled_peak(mem, pts):
    """The same fold as the maximum of p(V) at prescribed V (volume control has no fold there)."""
    f = pts.folds[0]
    state = {"q": f.q, "p": f.p}

    def p_of(V):
        sol = bordered_newton(EquilibriumProblem(mem, Pressure(state["p"]), 0.0), state["q"],
                              volume_constraint(V), state["p"], tol=1e-11, step_tol=1e-14, final_factor=None)
        state.update(q=sol.q, p=sol.p)
        return sol.p

    return refine(p_of, f.V - 0.05, f.V + 0.05, maximum=True, xatol=1e-9)


def test_first_peak_is_the_exact_fold_and_converges_to_the_reference():
    """The traced fold is the discrete maximum of p (to 1e-10, not a sample); on N = 40, 80, 160 graded cells
    its Richardson value is within 1e-5 of the reference p = 1.908685 (V = 2.9634)."""
    folds = {}
    for n in (40, 80, 160):
        mem, pts = first_peak(n)
        exact = volume_controlled_peak(mem, pts)
        f = pts.folds[0]
        assert f.p == pytest.approx(exact.value, abs=1e-10)
        assert f.V == pytest.approx(exact.x, abs=2e-4)  # a maximum: V is only O(sqrt(tol)) determined by p(V)
        assert f.p >= max(r["p"] for r in pts.rows)  # every traced point lies below it
        assert (f.morse_before, f.morse_after) == (0, 1)
        folds[n] = f
    p = [folds[n].p for n in (40, 80, 160)]
    order = np.log2((p[1] - p[0]) / (p[2] - p[1]))
    assert 1.7 < order < 2.5, order
    rich = p[2] + (p[2] - p[1]) / (2 ** order - 1)
    assert abs(rich - 1.908685) < 1e-5, rich
    assert abs(folds[160].V - 2.9634) < 2e-3


def test_fold_does_not_depend_on_the_step_control():
    """Tighter step bounds (a quarter of the tangent turn, a hundredth of the p defect) move the fold by
    roundoff only: it is solved for on the arc, not read off the steps."""
    _, a = first_peak(60)
    _, b = first_peak(60, turn_max=0.025, p_defect=1e-7)
    assert len(b.rows) > 2 * len(a.rows)
    assert b.folds[0].p == pytest.approx(a.folds[0].p, abs=1e-11)
    assert b.folds[0].V == pytest.approx(a.folds[0].V, abs=1e-5)


def trace_window(cells, phi, V_max=10.0, **kw):
    mem = Membrane(Grid.graded(cells), HYPER)
    q = inflate(mem, 1.0).q
    from dedae.static.continuation import follow_voltage

    if phi:
        q = follow_voltage(EquilibriumProblem(mem, Pressure(1.0), 0.0), q, phi).q
    return trace_pressure(mem, q, 1.0, phi, direction=+1, ds=0.02, ds_max=0.08, V_max=V_max, **kw)


def kinds(pts):
    return ["max" if f.maximum else "min" for f in pts.folds]


def test_phi_0145_has_two_maxima_and_two_minima_below_V10():
    """At phi = 0.145 the curve has the fold pair (4.758, 1.40932) / (5.078, 1.40574) past the first peak
    (references at 200 cells): the step control does not step over it. On 80 cells: within the grid error."""
    pts = trace_window(80, 0.145)
    assert kinds(pts) == ["max", "min", "max"], kinds(pts)
    _, lo, hi = pts.folds
    assert hi.p == pytest.approx(1.409323, abs=5e-4) and hi.V == pytest.approx(4.7580, abs=2e-2)
    assert lo.p == pytest.approx(1.405742, abs=5e-4) and lo.V == pytest.approx(5.0783, abs=2e-2)
    # the Morse index changes by one at each fold: 0 | 1 | 2 | 1
    assert [(f.morse_before, f.morse_after) for f in pts.folds] == [(0, 1), (1, 2), (2, 1)]


def test_second_maximum_appears_between_phi_01429_and_01449():
    """The second pressure maximum first appears at phi = 0.1439 (references): one maximum 1e-3 below,
    two 1e-3 above."""
    assert kinds(trace_window(80, 0.1429)) == ["max"]
    assert kinds(trace_window(80, 0.1449)) == ["max", "min", "max"]


@pytest.mark.slow
def test_second_maximum_first_appears_at_phi_01439():
    """Bisection on phi for the appearance of the second maximum, on 200 cells: within 1e-3 of 0.1439;
    and the fold pair at phi = 0.145 within 1e-4 in p of the references."""
    lo, hi = 0.140, 0.146
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        if len(kinds(trace_window(200, mid))) > 1:
            hi = mid
        else:
            lo = mid
    assert abs(0.5 * (lo + hi) - 0.1439) < 1e-3, (lo, hi)
    _, a, b = trace_window(200, 0.145).folds
    assert b.p == pytest.approx(1.409323, abs=1e-4) and b.V == pytest.approx(4.7580, abs=3e-3)
    assert a.p == pytest.approx(1.405742, abs=1e-4) and a.V == pytest.approx(5.0783, abs=3e-3)


# fig. 4 (k = 1) and fig. 8 (k = 0.5, short- and long-time limits) scenes
SCENES = [("fig04", 1.0, "short", phi) for phi in (0.0, 0.10, 0.12, 0.145, 0.17)] + \
         [("fig08", 0.5, lim, phi) for lim in ("short", "long") for phi in (0.11, 0.12)]


def fold_list(cells, k, limit, phi):
    """The folds of the scene's p-V curve on the curves' grid (numerics.grading of analysis: curve)."""
    mat = Material.paper(k)
    mat = mat.short_time() if limit == "short" else mat.long_time()
    pts = equilibrium_curve(mat, Grid.graded(cells, STATIC_GRADING), phi, p_max=2.5, V_max=150.0,
                            p_start=0.3 if limit == "long" else 1.0).points
    return pts


def _same_folds(a, b, tol_p):
    assert kinds(a) == kinds(b), (kinds(a), kinds(b))
    for fa, fb in zip(a.folds, b.folds):
        assert (fa.morse_before, fa.morse_after) == (fb.morse_before, fb.morse_after)
        assert abs(fa.p - fb.p) < tol_p * max(1.0, fa.p), (fa.as_row(), fb.as_row())


@pytest.mark.parametrize("fig,k,limit,phi", [SCENES[0], SCENES[7]], ids=["fig04_phi0", "fig08_long_phi011"])
def test_fold_list_same_at_N_and_2N_coarse(fig, k, limit, phi):
    _same_folds(fold_list(40, k, limit, phi), fold_list(80, k, limit, phi), 2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("fig,k,limit,phi", SCENES, ids=[f"{s[0]}_{s[2]}_phi{s[3]}" for s in SCENES])
def test_fold_list_same_at_N_and_2N(fig, k, limit, phi):
    """At phi = 0.17 (and its long-time twin, phi = 0.12 at k = 0.5: p_long(V; phi) = k p(V; phi/sqrt(k)) and
    0.12/sqrt(0.5) = 0.1697) the curve near V ~ 3.89 carries a fold pair 7e-4 apart in p (pole stretch 7.6-8.7,
    p = 1.47822 / 1.47896 at phi = 0.17): on the curves' grid (g = 3) the list is eight folds at 100, 200 and
    400 cells (docs/numerics.md; at g = 1.5 it was 6, 8 and 10). There N = 200 and 400. (At 800 and 1600
    cells a further pair 1e-5-1.5e-5 wide appears inside, near p = 1.47836: ten folds, docs/numerics.md.)"""
    n = 200 if phi in (0.17,) or (limit == "long" and phi == 0.12) else 100
    a, b = fold_list(n, k, limit, phi), fold_list(2 * n, k, limit, phi)
    _same_folds(a, b, 1e-3)
    if phi == 0.17:
        assert len(a.folds) == 8, [f.as_row() for f in a.folds]
        lo, hi = a.folds[3], a.folds[4]  # the pair: the window of seven ends at its minimum
        assert not lo.maximum and hi.maximum
        assert abs(lo.p - 1.47822) < 1e-4 and abs(hi.p - 1.47896) < 1e-4, (lo.p, hi.p)


# ---------------------------------------------------------------- every equilibrium at a pressure
P_GRID = np.geomspace(1e-6, 2.5, 8)


def independent_curve(mat, cells, phi):
    """The p-V curve traced with other step settings than the search's (half the tangent turn, a tenth of
    the p defect), down to p = 5e-7: the reference for the number of crossings."""
    mem = Membrane(Grid.graded(cells), mat)
    q = inflate(mem, 1.0).q
    from dedae.static.continuation import follow_voltage

    if phi:
        q = follow_voltage(EquilibriumProblem(mem, Pressure(1.0), 0.0), q, phi).q
    kw = dict(ds=0.01, ds_max=0.05, p_max=3.0, V_max=np.inf, turn_max=0.05, p_defect=1e-6)
    down = trace_pressure(mem, q, 1.0, phi, direction=-1, p_min=5e-7, **kw)
    up = trace_pressure(mem, q, 1.0, phi, direction=+1, **kw)
    return join_traces(down, up)


def _check_search(cells, phi, pressures):
    ref = independent_curve(HYPER, cells, phi)
    for p in pressures:
        found = search_equilibria(HYPER, Grid.graded(cells), phi, float(p))
        assert found.undecided == "", (p, found.undecided)
        assert len(found.states) == crossing_count(ref, float(p)), (cells, phi, p, [s["V"] for s in found.states])
        V = [s["V"] for s in found.states]
        assert np.all(np.diff(V) > 1e-9 * np.maximum(1.0, V[1:])), V
        # the Morse index of neighbouring crossings differs by one (each fold between them changes it by one)
        mi = [s["morse_index"] for s in found.states]
        assert mi[0] == 0 and mi[-1] == 0 and all(abs(a - b) == 1 for a, b in zip(mi[:-1], mi[1:])), mi


@pytest.mark.parametrize("phi", [0.0, 0.1])
def test_search_returns_every_crossing_on_a_log_grid_of_p_coarse(phi):
    _check_search(40, phi, P_GRID)


@pytest.mark.slow
@pytest.mark.parametrize("cells", [40, 100, 200])
@pytest.mark.parametrize("phi", [0.0, 0.1, 0.17])
def test_search_returns_every_crossing_on_a_log_grid_of_p(cells, phi):
    pressures = np.unique(np.concatenate([np.geomspace(1e-6, 2.5, 41), np.linspace(1.3, 1.95, 27)]))
    _check_search(cells, phi, pressures)


@pytest.mark.parametrize("cells", [50, 100])
def test_one_stable_state_at_small_pressure(cells):
    """phi = 0, p = 3e-4: exactly one state, stable, V = 0.044847 (references); no spurious state at 50 cells."""
    found = search_equilibria(HYPER, Grid.graded(cells), 0.0, 3e-4)
    assert len(found.states) == 1 and found.undecided == ""
    s = found.states[0]
    assert s["morse_index"] == 0 and s["convex"]
    assert s["V"] == pytest.approx(0.044847, rel=3e-4 if cells == 50 else 5e-5)


def test_foeppl_hencky_limit_of_the_searched_branch():
    """At p = 1e-6 the one state has V / (p/3)^(1/3) within 1e-3 of the Foeppl-Hencky constant 0.96516."""
    found = search_equilibria(HYPER, Grid.graded(100), 0.0, 1e-6)
    assert len(found.states) == 1
    assert found.states[0]["V"] / (1e-6 / 3) ** (1 / 3) == pytest.approx(0.96516, abs=1e-3)


# ---------------------------------------------------------------- voltage folds of quasi-static paths
def test_voltage_fold_of_a_fixed_air_ramp_is_solved_for():
    """The hyperelastic balloon with fixed air (p0 = 1.9, Vc = 525) under a rising voltage: the snap starts
    at a voltage fold that is the maximum of phi along the branch (phi(V) lower on both sides), where the
    Hessian of G is singular (indicator ~ 0 against O(1) on the path), Morse index 0 before and 1 after."""
    from dedae.model.loading import FixedAir
    from dedae.static.continuation import phi_at_volume, follow_voltage
    from dedae.static.stability import indicator_exact

    mem = Membrane(Grid.graded(40), HYPER)
    q = inflate(mem, 1.9).q
    gas = FixedAir.through(1.9, mem.volume(q), 525.0)
    prob = EquilibriumProblem(mem, gas, 0.0)
    path = follow_voltage(prob, q, 0.2, dphi=0.004)
    assert len(path.snaps) == 1
    snap = path.snaps[0]
    f = snap.fold
    assert f is not None and f.maximum and (f.morse_before, f.morse_after) == (0, 1)
    assert snap.phi == f.phi and 0.15 < f.phi < 0.16
    before = [ph for ph, st, _ in path.points if st["V"] < f.V]  # the stable branch up to the snap
    assert len(before) > 10 and max(before) <= f.phi and f.phi - max(before) < 1e-6
    at_fold = prob.at(phi=f.phi)
    lam = indicator_exact(mem, at_fold.terms(f.q))
    scale = indicator_exact(mem, prob.at(phi=0.1).terms(path.points[len(path.points) // 3][2]))
    assert abs(lam) < 1e-6 * abs(scale), (lam, scale)
    for dV in (-1e-3, 1e-3):
        _, ph = phi_at_volume(prob, f.q, f.phi, f.V + dV)
        assert ph < f.phi
    assert snap.state_after["V"] > f.V + 1.0  # it snaps to a larger balloon


def test_search_says_when_the_curve_leaves_the_range_it_can_decide():
    """phi = 0.25: past its last fold the traced curve (a non-convex branch of Morse index 1) falls below
    p = 0, where it is not followed: the search lists the two crossings at p = 1e-3 and says it cannot rule
    out more beyond that end, instead of passing the list off as complete."""
    found = search_equilibria(HYPER, Grid.graded(40), 0.25, 1e-3)
    assert [s["morse_index"] for s in found.states] == [1, 0]
    assert "not resolved" in found.undecided and "below p = 0" in found.undecided

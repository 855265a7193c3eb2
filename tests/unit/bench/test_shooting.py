"""The shooting solver (the paper's method, dedae.shooting) against the finite-difference membrane and the DAE.

Two independent discretisations of one model must agree to the FD scheme's discretisation error, and their
difference must shrink at the FD scheme's second order."""

import numpy as np
import pytest

from dedae.bench import shooting as sh
from dedae.static.problem import EquilibriumProblem
from dedae.static.descent import inflate
from dedae.static.newton import newton
from dedae.discrete.grid import Grid
from dedae.model.loading import Pressure, VoltageProgram
from dedae.model.material import Branch, Material, response
from dedae.discrete.membrane import Membrane
from support import scene as make_scene
from dedae.analyses.transient import run_transient


def test_springs_restate_the_material_law():
    """Shooting's fused spring sum equals material.response (sigma1, sigma2, and d sigma1 / d ln l1)."""
    mat = Material(k=0.3, jlim=200.0, branches=(Branch(0.4, 150.0, 1.0), Branch(0.3, 270.0, 4.0)))
    rng = np.random.default_rng(0)
    l1, l2 = 1.0 + 2.0 * rng.random(7), 1.0 + 2.0 * rng.random(7)
    z1, z2 = 0.3 * rng.random((2, 7)), 0.3 * rng.random((2, 7))
    ref = response(mat, l1, l2, z1, z2, 0.13)
    springs = sh.Springs(mat)
    S1, S2, H11 = springs.stress(l1, l2, *springs.ratios(z1, z2), 0.13)
    assert np.allclose(S1, ref.S[0], rtol=1e-13) and np.allclose(S2, ref.S[1], rtol=1e-13)
    assert np.allclose(H11, ref.H[0], rtol=1e-13)
    # and the inversion of the meridional force T / X = sigma1 / l1 recovers l1
    got, _, _ = sh.invert_l1(springs, ref.S[0] / l1, l2, *springs.ratios(z1, z2), 0.13, 1.5 * np.ones(7))
    assert np.allclose(got, l1, rtol=1e-12)


def test_scalar_right_hand_side_is_the_springs_law():
    """Shooter.rhs_factory (the scalar hot path, a restatement of the Gent law) against Springs and invert_l1:
    at points of a non-uniform dashpot field, l1 from T / X and the shape equations' right-hand sides."""
    mat = Material(k=0.3, jlim=200.0, branches=(Branch(0.4, 150.0, 1.0), Branch(0.3, 270.0, 4.0)))
    nodes = np.linspace(0.0, 1.0, 6)
    z1 = np.stack([0.2 * np.cos(nodes), 0.1 + 0.05 * nodes ** 2])
    z2 = np.stack([0.1 - 0.1 * nodes ** 2, 0.05 * np.cos(2 * nodes)])
    shooter = sh.Shooter(mat, 0.11, sh.DashpotField(nodes, z1, z2), rtol=1e-10)
    springs = shooter.springs
    for X, x, th, T, p in ((0.3, 0.5, 0.4, 0.35, 1.2), (0.8, 0.95, 0.9, 1.1, 0.7)):
        y = np.array([x, -0.1, th, T, 2.0])  # K = 1 trajectory: (x, z, theta, T, V)
        out = shooter.rhs_factory([p])(X, y)
        l2 = x / X
        r1, r2 = springs.ratios(*shooter.field.at(np.array([X])))
        l1, S1, S2 = sh.invert_l1(springs, np.array([T / X]), np.array([l2]), r1, r2, 0.11, np.array([l2]))
        l1, S2 = float(l1[0]), float(S2[0])
        np.testing.assert_allclose(out[0], l1 * np.cos(th), rtol=1e-9)
        np.testing.assert_allclose(out[2], (p * x * l1 - S2 * np.sin(th) / l2) / T, rtol=1e-9)
        np.testing.assert_allclose(out[3], S2 * np.cos(th) / l2, rtol=1e-9)
        np.testing.assert_allclose(out[4], np.pi * x * x * l1 * np.sin(th), rtol=1e-9)


def test_compiled_law_is_the_material_response():
    """The shot's compiled springs (shooting_kernels.spring_stress, on material.gent_point) and its scalar l1
    Newton against material.response at points of two branches with dashpots, phi > 0."""
    from dedae.bench import shooting_kernels as kern

    mat = Material(k=0.3, jlim=200.0, branches=(Branch(0.4, 150.0, 1.0), Branch(0.3, 270.0, 4.0)))
    springs = sh.Springs(mat)
    rng = np.random.default_rng(1)
    for _ in range(5):
        l1, l2 = 1.0 + 2.0 * rng.random(2)
        z1, z2 = 0.3 * rng.random((2, 2, 1))
        ref = response(mat, np.array([l1]), np.array([l2]), z1, z2, 0.13)
        r1, r2 = (np.ascontiguousarray(r[:, 0]) for r in springs.ratios(z1, z2))
        S1, S2, H11, ok = kern.spring_stress(l1 * l1, l2 * l2, r1, r2, springs.mu_flat, springs.jlim_flat, 0.13 ** 2)
        assert ok
        np.testing.assert_allclose([S1, S2, H11], [ref.S[0][0], ref.S[1][0], ref.H[0][0]], rtol=1e-13)
        status, got, _, _ = kern.invert_l1_point(S1 / l1, l2, 1.5, r1, r2, springs.mu_flat, springs.jlim_flat,
                                                 0.13 ** 2, 1e-13)
        assert status == kern.OK and got == pytest.approx(l1, rel=1e-12)


def test_compiled_shot_takes_the_steps_of_scipys_dop853():
    """A compiled shot (three stacked trajectories, a non-uniform dashpot field) against scipy's solve_ivp
    (DOP853, same tolerances, rtol 1e-9) on the same compiled right-hand side: the same right-hand-side count
    (as many steps), the same end state and dense output to the integration tolerance."""
    from scipy.integrate import solve_ivp

    mat = Material.paper(0.5)
    nodes = np.linspace(0.0, 1.0, 7)
    f1, f2 = _smooth_field(nodes)
    shooter = sh.Shooter(mat, 0.11, sh.DashpotField(nodes, f1[None], f2[None]), rtol=1e-9)
    lam, p = [1.5, 1.5 + 1e-7, 1.5], [1.2, 1.2, 1.2 + 1e-7]
    shot = shooter.shoot(lam, p, dense=True)
    ref = solve_ivp(shooter.rhs_factory(p), (shooter.eps, 1.0), shooter.pole_start(lam, p).ravel(), method="DOP853",
                    rtol=shooter.rtol, atol=shooter.atol, dense_output=True)
    assert ref.status == 0 and shot.nfev == ref.nfev
    end = ref.y[:, -1].reshape(5, 3)
    # the first steps' error estimates are at rounding level (z ~ eps^2, V ~ eps^4 near the pole), so scipy's
    # summation order moves the step points by up to 3e-4: the states then differ by the two step sequences'
    # integration errors (measured: 4e-11 at X = 1, 2.2e-10 inside), within the tolerance
    np.testing.assert_allclose(shot.x1, end[0], rtol=0.1 * shooter.rtol)
    np.testing.assert_allclose(shot.V, end[4], rtol=0.1 * shooter.rtol)
    X = np.linspace(shooter.eps, 1.0, 23)
    np.testing.assert_allclose(shot.sol(X), ref.sol(X), rtol=shooter.rtol, atol=shooter.atol)
    # the stacked trajectories differ by the perturbations: the Jacobian's differences are far above rounding
    assert abs(shot.x1[1] - shot.x1[0]) > 1e-4 * 1e-7 and abs(shot.x1[2] - shot.x1[0]) > 1e-4 * 1e-7


def _smooth_field(X):
    """A frozen, non-uniform dashpot field, even at the pole with xi1 = xi2 there (as relaxation makes it)."""
    return 0.15 * np.cos(0.5 * np.pi * X), 0.15 - 0.2 * X * X


CASES = {
    "hyperelastic_phi0": (Material.paper(1.0), 0.0, 1.5, False),
    "hyperelastic_phi0.1": (Material.paper(1.0), 0.1, 1.5, False),
    "viscoelastic_frozen_xi_phi0.05": (Material.paper(0.5), 0.05, 1.2, True),
}


@pytest.mark.parametrize("case", list(CASES))
def test_static_equilibrium_agrees_with_fd_at_second_order(case):
    mat, phi, p, with_field = CASES[case]
    vols, poles, shapes = {}, {}, {}
    for n in (25, 50, 100):
        grid = Grid.graded(n)
        mem = Membrane(grid, mat)
        z1 = z2 = None
        if with_field:
            f1, f2 = _smooth_field(grid.X_mid)
            z1, z2 = f1[None], f2[None]
        q = inflate(mem, p, 0.0, z1, z2).q
        if phi:
            q = newton(EquilibriumProblem(mem, Pressure(p), phi, z1, z2), q)
        vols[n], poles[n], shapes[n] = mem.volume(q), mem.pole_stretch(q), (grid.nodes, *grid.split(q))
    field = None
    if with_field:
        nodes = np.linspace(0.0, 1.0, 41)  # the spline's own error (~1e-10) is far below the FD error
        f1, f2 = _smooth_field(nodes)
        field = sh.DashpotField(nodes, f1[None], f2[None])
    shooter = sh.Shooter(mat, phi, field, rtol=1e-9)
    eq = sh.stretch_at_pressure(shooter, p, poles[100])
    d = {n: vols[n] - eq.V for n in vols}
    # second order: the difference falls four-fold per halving of the cells
    assert 3.6 < d[25] / d[50] < 4.4 and 3.6 < d[50] / d[100] < 4.4, d
    # within the FD error model (relative error in V ~ 2.4 / N^2 on the graded grid)
    for n in vols:
        assert abs(d[n]) / eq.V < 2.4 / n ** 2
    # the FD's Richardson extrapolation removes its leading error and meets the shooting far below it
    rich = vols[100] + (vols[100] - vols[50]) / 3.0
    assert abs(rich - eq.V) / eq.V < 2e-6, (rich, eq.V)
    assert abs(poles[100] - eq.lam) < abs(poles[50] - eq.lam) < abs(poles[25] - eq.lam)
    # the meridian itself: FD node positions against the shot's dense output, also second order
    dev = {}
    for n, (X, x, z) in shapes.items():
        f = shooter.profile(eq.lam, eq.p, X)
        assert abs(f["x"][-1] - 1.0) < 1e-8 and f["z"][-1] == 0.0  # the clamp
        # the vertical force balance integrates to T sin(theta) = p x^2 / 2 (T = X sigma1 / l1)
        first = X * f["sigma1"] / f["l1"] * np.sin(f["theta"]) - 0.5 * eq.p * f["x"] ** 2
        assert np.max(np.abs(first)) < 1e-6 * eq.p
        dev[n] = max(np.max(np.abs(x - f["x"])), np.max(np.abs(z - f["z"])))
    assert 3.5 < dev[25] / dev[50] < 4.5 and 3.5 < dev[50] / dev[100] < 4.5, dev


def test_pv_curve_first_pressure_peak_phi0():
    """Hyperelastic, phi = 0: the p(lam) curve passes the pressure fold; its first peak is 1.90869."""
    shooter = sh.Shooter(Material.paper(1.0), 0.0, rtol=1e-7)
    peak = sh.first_peak(shooter, 2.0, 2.6, 4)
    assert peak.p == pytest.approx(1.90869, abs=1e-4)
    # parametrised by the pole stretch the curve goes through the fold: p falls after it, V keeps growing
    cur = sh.pv_curve(shooter, [peak.lam - 0.1, peak.lam, peak.lam + 0.1], p_guess=peak.p)
    assert cur.p[0] < cur.p[1] and cur.p[2] < cur.p[1]
    assert np.all(np.diff(cur.V) > 0)


def _dae_s1(cells, t_out, t_end, snap):
    scene = make_scene(name="S1", grid=Grid.graded(cells), chamber_volume=275.0,
                       voltage=VoltageProgram("constant", phi=0.12), t_end=t_end, outputs=tuple(t_out), rtol=1e-7,
                       atol=1e-9, snap=snap)
    return run_transient(scene)


def test_time_stepping_matches_the_dae_on_s1():
    """Scene S1 (fig. 9: phi = 0.12, Vc = 275, p0 = 1.9): the shooting with dashpots on nine nodes against the
    DAE on graded grids N = 25, 50. V(t) at t = 0.1, 0.2: the raw N = 50 DAE is off by its O(N^-2) error; its
    Richardson extrapolation and the shooting agree far more closely than that."""
    t_out = np.array([0.0, 0.1, 0.2])
    res = sh.run_transient(Material.paper(0.5), 1.9, 275.0, 0.12, t_out, M=9, rtol=1e-6)
    assert res.status == "complete" and not res.snaps
    V = {}
    for n in (25, 50):
        r = _dae_s1(n, t_out, 0.2, "stop")
        keep = np.isin(np.round(r.t, 12), np.round(t_out, 12))
        V[n] = r.scalars["V"][keep][-3:]  # t = 0 is stored before and after the switch-on: take the latter
    rich = V[50] + (V[50] - V[25]) / 3.0
    raw_err = np.abs(V[50] - res.V) / res.V
    rich_err = np.abs(rich - res.V) / res.V
    assert np.all(raw_err < 2.4 / 50 ** 2)
    assert np.all(rich_err < 0.25 * raw_err), (raw_err, rich_err)
    assert np.all(rich_err < 2e-4)
    assert np.all(np.diff(res.V) > 0)  # the balloon creeps: V grows as the dashpots relax


@pytest.mark.slow
def test_snap_through_matches_the_dae_on_s1():
    """S1 through the snap-through: the shooting (steps past the fold have no equilibrium; landing by a scan of
    the frozen p(lam) curve) and the DAE (indicator event, descent) jump at the same time to the same volume."""
    res = sh.run_transient(Material.paper(0.5), 1.9, 275.0, 0.12, np.array([0.0, 0.33]), M=9, rtol=1e-6)
    assert res.status == "complete" and len(res.snaps) == 1
    snap = res.snaps[0]
    t_snap, V_after = {}, {}
    for n in (50, 100):
        e = [e for e in _dae_s1(n, (0.0, 0.33), 0.33, "jump").events if e.kind == "snap_through"][0]
        t_snap[n], V_after[n] = e.t, e.data["V_after"]
    rich = V_after[100] + (V_after[100] - V_after[50]) / 3.0
    assert abs(snap.t - t_snap[100]) < 1e-4, (snap.t, t_snap)
    assert abs(snap.V_after - rich) / rich < 1e-4, (snap.V_after, V_after)
    assert snap.V_after > snap.V_before and snap.p_after < snap.p_before


def test_equal_error_ratio_interpolates_the_pareto_fronts():
    """bench_baseline's comparison: on power-law fronts the ratio at equal error is the analytic one, and a
    dominated point (slower and less accurate) does not enter a front."""
    from dedae.bench.baseline import equal_error_ratios

    errs = np.geomspace(1e-6, 1e-2, 5)
    dae = [(e, 0.1 * e ** -0.5) for e in errs] + [(1e-3, 50.0)]  # the last one is dominated
    shoot = [(e, 0.5 * e ** -0.25) for e in errs]
    rows = equal_error_ratios(dae, shoot)
    assert rows and all(how == "interpolated" for *_, how in rows)
    for err, ta, tb, q, _ in rows:
        assert q == pytest.approx(0.2 * err ** -0.25, rel=1e-9)


def test_equal_error_ratio_reads_the_dae_front_at_a_single_shooting_point():
    from dedae.bench.baseline import equal_error_ratios

    dae = [(e, 0.1 * e ** -0.5) for e in np.geomspace(1e-6, 1e-2, 5)]
    inside = equal_error_ratios(dae, [(1e-4, 30.0)])
    assert inside[0][-1] == "interpolated" and inside[0][1] == pytest.approx(10.0, rel=1e-9)
    beyond = equal_error_ratios(dae, [(1e-8, 30.0)])  # more accurate than the whole DAE front
    assert beyond[0][-1] == "extrapolated" and beyond[0][1] == pytest.approx(1000.0, rel=1e-9)


def test_paper_time_scheme_is_first_order_and_agrees_with_the_adaptive_one():
    """stepper='euler' (the paper's fixed time increment, explicit dashpot update): halving dt halves the
    V(t) error against the adaptive Dormand-Prince run on the same nodes, to within 20 %."""
    mat, t_out = Material.paper(0.5), np.linspace(0.0, 0.1, 3)
    ref = sh.run_transient(mat, 1.9, 275.0, 0.12, t_out, M=5, rtol=1e-8)
    errs = []
    for dt in (1e-2, 5e-3):
        r = sh.run_transient(mat, 1.9, 275.0, 0.12, t_out, M=5, rtol=1e-8, stepper="euler", dt=dt)
        assert r.status == "complete" and r.steps == round(0.1 / dt)
        errs.append(np.max(np.abs(r.V - ref.V) / ref.V))
    assert 1e-6 < errs[1] < errs[0] < 1e-2
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.2)
    with pytest.raises(ValueError, match="dt > 0"):
        sh.run_transient(mat, 1.9, 275.0, 0.12, t_out, M=5, stepper="euler")


def test_s1_work_precision_runs_each_method_after_a_warm_up_and_keeps_the_fastest_repeat():
    """bench_baseline.s1_work_precision: errors of V at the six times against the reference, the largest of them,
    the fastest of the repeats; one warm-up run per method before the timed ones."""
    from dedae.bench import baseline as bb

    times = np.array(bb.S1_TIMES)
    ref = {"t": [0.0, *times], "values": {"V": [2.6, *(3.0 + times)]}}
    calls = []

    def run(setting):
        calls.append(setting)
        rel = np.where(times == 1.0, 2.0 * setting, setting)  # t = 1 carries the largest error
        return 7, 1e-6, (3.0 + times) * (1.0 + rel), 1.0 + 0.1 * (len(calls) % 3)

    pts = bb.s1_work_precision([bb.Method("toy", (1e-3, 1e-5), run)], ref, repeats=3)
    assert calls == [1e-3] + [1e-3] * 3 + [1e-5] * 3
    assert [p.err_V for p in pts] == pytest.approx([2e-3, 2e-5], rel=1e-12)
    assert pts[0].errors[0] == pytest.approx(1e-3, rel=1e-12)
    assert all(p.wall_s == pytest.approx(1.0) for p in pts)
    with pytest.raises(ValueError, match="no output"):
        bb.reference_at({"t": [0.0, 0.15], "values": {"V": [1.0, 2.0]}})

"""The viscoelastic DAE and the run loop: Jacobian, Lyapunov function, gas law, limits, branch equivalence."""

import numpy as np
import pytest

from dedae.transient.dae import BalloonDAE
from dedae.static.descent import inflate
from dedae.discrete.grid import Grid
from dedae.model.loading import FixedAir, VoltageProgram
from dedae.model.material import Branch, Material
from dedae.discrete.membrane import Membrane
from support import config_path
from support import scene as make_scene
from dedae.analyses.quasistatic import run_quasistatic
from dedae.analyses.transient import run_transient


def _scene(**kw):
    base = dict(grid=Grid.graded(16), chamber_volume=275.0, voltage=VoltageProgram("constant", phi=0.12),
                t_end=3.0, outputs=tuple(np.linspace(0, 3.0, 31)))
    base.update(kw)
    return make_scene(**base)


def test_dae_jacobian_matches_finite_differences():
    mat = Material(k=0.3, jlim=270.0, branches=(Branch(0.4, 200.0, 1.0), Branch(0.3, 270.0, 5.0)))
    grid = Grid.graded(10)
    mem = Membrane(grid, mat)
    q = inflate(Membrane(grid, mat.short_time()), 1.5).q
    dae = BalloonDAE(mem, FixedAir.through(1.5, mem.volume(q), 300.0), VoltageProgram("ramp", rate=1.0))
    rng = np.random.default_rng(3)
    z = 0.05 * rng.standard_normal((2, 2, grid.cells))
    y = dae.pack(q, z[0], z[1])
    y[-1] += 0.02
    yp = rng.standard_normal(len(y))
    t, cj, h = 0.11, 2.5, 1e-7
    J = dae.jacobian_matrix(t, y, cj).toarray()
    fd = np.zeros_like(J)
    for k in range(len(y)):
        e = np.zeros(len(y))
        e[k] = h
        rp, rm = np.zeros(len(y)), np.zeros(len(y))
        dae.residual(t, y + e, yp + cj * e, rp)
        dae.residual(t, y - e, yp - cj * e, rm)
        fd[:, k] = (rp - rm) / (2 * h)
    assert np.max(np.abs(fd - J)) < 1e-6 * np.max(np.abs(J))
    # the sparsity pattern holds every nonzero of the finite-difference Jacobian
    pattern = dae.sparsity.toarray() != 0
    assert not np.any((np.abs(fd) > 1e-9 * np.max(np.abs(J))) & ~pattern)


def test_dense_jacobian_is_the_sparse_one_and_auto_picks_the_solver_by_size():
    """The dense Jacobian (numerics.linear_solver dense, and auto below DENSE_MAX_STATES) holds the same values
    as the CSC one; auto is dense for a small system, sparse for a large one."""
    from dedae.transient.dae import DENSE_MAX_STATES
    from dedae.transient.segment import linear_solver_for

    mat = Material(k=0.3, jlim=270.0, branches=(Branch(0.4, 200.0, 1.0), Branch(0.3, 270.0, 5.0)))
    grid = Grid.graded(10)
    mem = Membrane(grid, mat)
    q = inflate(Membrane(grid, mat.short_time()), 1.5).q
    dae = BalloonDAE(mem, FixedAir.through(1.5, mem.volume(q), 300.0), VoltageProgram("ramp", rate=1.0))
    z = 0.05 * np.random.default_rng(4).standard_normal((2, 2, grid.cells))
    y = dae.pack(q, z[0], z[1])
    dense = np.full((len(y), len(y)), np.nan)  # every entry written, zeros included
    dae.jacobian_dense(0.2, y, 1.7, dense)
    assert np.array_equal(dense, dae.jacobian_matrix(0.2, y, 1.7).toarray())
    assert linear_solver_for("auto", dae) == "dense" and linear_solver_for("sparse", dae) == "sparse"
    big = BalloonDAE(Membrane(Grid.graded(DENSE_MAX_STATES // 4 + 1), Material.paper(0.5, 270.0)),
                     FixedAir.through(1.5, 1.0, 300.0), VoltageProgram("ramp", rate=1.0))
    assert big.layout.size > DENSE_MAX_STATES and linear_solver_for("auto", big) == "sparse"


def test_dashpot_push_is_the_jacobian_sliced():
    """The arclength leg's system (E_a and E_zeta r + E_t), as a CSC matrix and banded, assembled from the CSC
    values through fixed index maps, is the full Jacobian's algebraic rows sliced, under fixed air (the pressure
    row and column) and under pressure control."""
    from dedae.model.loading import Pressure

    mat = Material(k=0.3, jlim=270.0, branches=(Branch(0.4, 200.0, 1.0), Branch(0.3, 270.0, 5.0)))
    grid = Grid.graded(10)
    mem = Membrane(grid, mat)
    q = inflate(Membrane(grid, mat.short_time()), 1.5).q
    z = 0.05 * np.random.default_rng(5).standard_normal((2, 2, grid.cells))
    for gas in (FixedAir.through(1.5, mem.volume(q), 300.0), Pressure(1.5)):
        dae = BalloonDAE(mem, gas, VoltageProgram("ramp", rate=1.0))
        L = dae.layout
        y = dae.pack(q, z[0], z[1])
        t = 0.2
        J = dae.jacobian_matrix(t, y, 0.0).toarray()[L.algebraic]
        dif = np.r_[L.zeta1, L.zeta2]
        sparse, banded = dae.dashpot_push(t, y), dae.dashpot_push(t, y, banded=True)
        assert np.any(sparse.rates != 0) and np.array_equal(banded.rates, sparse.rates)
        push = J[:, dif] @ sparse.rates
        push[: L.n_shape] += mem.electric_gradient(q, dae.voltage(t)) * dae.voltage.rate_at(t)
        E = J[:, L.algebraic]
        assert np.array_equal(sparse.stiffness.toarray(), E)
        for d in (sparse, banded):
            assert np.allclose(d.push, push, rtol=1e-13, atol=1e-13 * np.max(np.abs(push)))
        # banded: the shape block's upper triangle mirrored (symmetric to roundoff), the pressure its border
        assert np.allclose(banded.stiffness.toarray(), E, rtol=0, atol=1e-13 * np.max(np.abs(E)))
        n = L.n_shape
        assert np.array_equal(banded.stiffness.B, E[:n, n:]) and np.array_equal(banded.stiffness.C, E[n:, :n])


def test_the_legs_banded_tangent_is_the_direct_solves():
    """The arclength leg's tangent and correction by block elimination on the banded shape block are those of a
    pivoted dense LU of the whole bordered system, at 10 and 100 cells."""
    from dedae.discrete.bordered import eliminate
    from dedae.transient.fold import with_border

    mat = Material.paper(0.5, 270.0)
    for cells in (10, 100):
        grid = Grid.graded(cells)
        mem = Membrane(grid, mat)
        q = inflate(Membrane(grid, mat.short_time()), 1.5).q
        dae = BalloonDAE(mem, FixedAir.through(1.5, mem.volume(q), 300.0), VoltageProgram("ramp", rate=1.0))
        z = 0.01 * np.random.default_rng(1).standard_normal((2, 1, cells))
        y = dae.pack(q, z[0], z[1])
        d = dae.dashpot_push(0.1, y, banded=True)
        row = np.random.default_rng(2).standard_normal(len(dae.layout.algebraic) + 1)
        rhs = np.random.default_rng(3).standard_normal((len(row), 2))
        system = with_border(d.stiffness, d.push, row)
        banded = eliminate(system, rhs)
        direct = np.linalg.solve(system.toarray(), rhs)
        assert np.allclose(banded, direct, rtol=0, atol=1e-10 * np.max(np.abs(direct)))


def test_lyapunov_potential_never_increases_and_gas_law_holds():
    """Fixed phi, fixed air: G = membrane + battery + gas can only decrease, also across a jump."""
    res = run_transient(_scene())
    assert res.status == "complete"
    G = res.scalars["potential"]
    steps = np.diff(G)
    assert np.all(steps <= 1e-6), steps.max()
    snaps = [e for e in res.events if e.kind == "snap_through"]
    assert snaps, "the fig. 9 scene (phi = 0.12, Vc = 275) must snap through"
    for e in snaps:
        assert e.data["G_after"] < e.data["G_before"]
        assert e.data["V_after"] > e.data["V_before"]
    C = res.info["gas_lines"][0]["C"]
    law = (res.scalars["p"] + 100.0) * (res.scalars["V"] + 275.0)
    assert np.max(np.abs(law - C)) / C < 1e-9


def test_balloon_turns_non_convex_and_hoop_stress_compressive():
    """Paper figs. 9-11: the relaxing balloon bulges at the pole; the hoop stress turns compressive."""
    res = run_transient(_scene(grid=Grid.graded(24)))
    mem = Membrane(Grid.graded(24), Material.paper())
    x, z = res.nodes["x"], res.nodes["z"]
    convex = [mem.is_convex(mem.grid.join(x[i], z[i])) for i in range(len(res.t))]
    assert convex[0] and not convex[-1]
    assert any(e.kind == "hoop_compression" for e in res.events)
    assert np.min(res.cells["sigma2"][-1]) < 0 < np.min(res.cells["sigma2"][0])


def test_two_half_branches_reproduce_one():
    one = run_transient(_scene(t_end=1.0, outputs=tuple(np.linspace(0, 1, 11))))
    two_mat = Material(k=0.5, jlim=270.0, branches=(Branch(0.25, 270.0, 1.0), Branch(0.25, 270.0, 1.0)))
    two = run_transient(_scene(material=two_mat, t_end=1.0, outputs=tuple(np.linspace(0, 1, 11))))
    assert one.status == two.status == "complete"
    n = min(len(one.t), len(two.t))
    assert np.allclose(one.scalars["V"][:n], two.scalars["V"][:n], rtol=1e-4)
    assert [e.kind for e in one.events] == [e.kind for e in two.events]


def test_hyperelastic_transient_is_the_quasistatic_answer():
    kw = dict(material=Material.paper(1.0), voltage=VoltageProgram("ramp", rate=1.0, phi_end=0.2), snap="stop",
              chamber_volume=525.0, t_end=0.2)
    a = run_transient(_scene(**kw))
    b = run_quasistatic(_scene(analysis="quasistatic", **kw))
    assert a.critical["kind"] == b.critical["kind"] == "snap_through"
    assert a.critical["phi"] == pytest.approx(b.critical["phi"], rel=1e-12)


def _ramp_critical(K, Vc=525.0, cells=16):
    sc = _scene(grid=Grid.graded(cells), chamber_volume=Vc, voltage=VoltageProgram("ramp", rate=K), t_end=0.2 / K,
                outputs=tuple(np.linspace(0, 0.2 / K, 21)), snap="stop")
    return run_transient(sc).critical


def _quasistatic_critical(limit, Vc=525.0, cells=16):
    sc = _scene(analysis="quasistatic", grid=Grid.graded(cells), chamber_volume=Vc, curve_limit=limit,
                voltage=VoltageProgram("ramp", rate=1.0, phi_end=0.2), snap="stop")
    return run_quasistatic(sc).critical


def test_fast_ramps_approach_the_short_time_limit():
    short = _quasistatic_critical("short")["phi"]
    fast = _ramp_critical(100.0)["phi"]
    faster = _ramp_critical(1000.0)["phi"]
    assert fast < short and faster < short  # viscosity lowers the critical voltage
    assert abs(faster - short) < abs(fast - short)  # and the gap closes as K grows
    assert abs(fast - short) / short < 0.01


def test_critical_voltage_falls_as_the_ramp_slows_and_as_vc_grows():
    """Paper figs. 12, 15: K = 1 snaps at a lower voltage than the viscosity-free balloon; Vc = 525 below 275."""
    k1_525 = _ramp_critical(1.0, 525.0)
    k1_275 = _ramp_critical(1.0, 275.0)
    k05_525 = _ramp_critical(0.5, 525.0)
    assert k1_525["kind"] == "snap_through"
    assert k05_525["phi"] < k1_525["phi"] < _quasistatic_critical("short")["phi"]
    assert k1_525["phi"] < k1_275["phi"]


def test_slow_ramp_follows_the_long_time_curve():
    sc_long = _scene(analysis="quasistatic", grid=Grid.graded(16), chamber_volume=525.0, curve_limit="long",
                     voltage=VoltageProgram("ramp", rate=1.0, phi_end=0.12))
    long = run_quasistatic(sc_long)
    slow = run_transient(_scene(grid=Grid.graded(16), chamber_volume=525.0, voltage=VoltageProgram("ramp", rate=0.01),
                                t_end=12.0, outputs=tuple(np.linspace(0, 12, 25))))
    fast = run_transient(_scene(grid=Grid.graded(16), chamber_volume=525.0, voltage=VoltageProgram("ramp", rate=1.0),
                                t_end=0.1, outputs=tuple(np.linspace(0, 0.1, 11))))
    for phi in (0.06, 0.1):
        v_long = np.interp(phi, long.scalars["phi"], long.scalars["V"])
        v_slow = np.interp(phi, slow.scalars["phi"], slow.scalars["V"])
        v_fast = np.interp(phi, fast.scalars["phi"], fast.scalars["V"])
        assert abs(v_slow - v_long) / v_long < 0.03
        assert abs(v_fast - v_long) / v_long > 0.2  # a fast ramp is far from the relaxed state


def test_fig7_vc500_creeps_vc5000_snaps():
    """Paper fig. 7b: phi = 0, k = 0.5, p0 = 1.2: a small chamber creeps to rest, a large one snaps."""
    kw = dict(p0=1.2, voltage=VoltageProgram("constant", phi=0.0), t_end=12.0, outputs=tuple(np.linspace(0, 12, 25)))
    small = run_transient(_scene(chamber_volume=500.0, **kw))
    large = run_transient(_scene(chamber_volume=5000.0, **kw))
    assert not [e for e in small.events if e.kind == "snap_through"]
    assert np.all(np.diff(small.scalars["V"]) >= -1e-9)  # creep: the volume only grows
    snaps = [e for e in large.events if e.kind == "snap_through"]
    assert snaps and 1.0 < snaps[0].t < 12.0


def test_breakdown_field_ends_the_run_where_the_field_peaks():
    res = run_transient(_scene(breakdown_field=2.0))
    assert res.status == "stopped: breakdown"
    ev = [e for e in res.events if e.kind == "breakdown"][0]
    assert ev.data["X"] < 0.3  # the field peaks in the thinned bulge near the pole
    assert np.max(res.cells["field"][-1]) == pytest.approx(2.0, rel=1e-3)
    assert np.max(res.cells["field"][0]) < 2.0


def test_gent_lock_event_stops_or_records():
    stop = run_transient(_scene(lock_fraction=0.5))
    assert stop.status == "stopped: gent_lock"
    assert any(e.kind == "gent_lock" for e in stop.events)
    record = run_transient(_scene(lock_fraction=0.5, gent_lock="record"))
    assert record.status == "complete"
    assert any(e.kind == "gent_lock" for e in record.events)
    assert record.t[-1] == pytest.approx(3.0)


def test_hoop_compression_can_stop_the_run():
    res = run_transient(_scene(hoop="stop"))
    assert res.status == "stopped: hoop_compression"
    assert np.min(res.cells["sigma2"][-1]) == pytest.approx(0.0, abs=1e-6)


def test_ramp_ends_slack_where_the_gauge_pressure_vanishes():
    """Past the snaps the voltage drives V to the gas's zero-gauge volume C/p_atm - Vc: with no pressure
    the meridian cannot stay curved under tension, sigma1 -> 0, and the run stops honestly (no tension field)."""
    res = run_transient(_scene(chamber_volume=275.0, voltage=VoltageProgram("ramp", rate=1.0), t_end=0.2,
                               outputs=tuple(np.linspace(0, 0.2, 11))))
    assert res.status.startswith("stopped: slack")
    assert abs(res.scalars["p"][-1]) < 1e-3
    C = res.info["gas_lines"][0]["C"]
    assert res.scalars["V"][-1] == pytest.approx(C / 100.0 - 275.0, rel=0.01)
    assert np.min(res.cells["sigma1"][-1]) == pytest.approx(0.0, abs=1e-6)


def test_a_switch_on_that_loses_the_tension_ends_slack_at_once():
    """An uninflated membrane (p0 = 1e-300) in a nearly rigid chamber is slack (sigma1 = 0) before any voltage:
    the switch-on ends the run there, with the slack event at t = 0, instead of crawling through slack states
    (this run took about 150 s of landings at dphi_min before; a hypothesis example of the config fuzzer)."""
    sc = make_scene({"numerics": {"cells": 10}, "time": {"t_end": 0.05, "outputs": 3}, "voltage": {"phi": 0.05},
                     "air": {"control": "fixed", "p_atm": 342114.3414964202, "p0": 1e-300}})
    res = run_transient(sc)
    assert res.status.startswith("stopped: slack")
    (event,) = res.events
    assert (event.kind, event.t, event.data["stage"]) == ("slack", 0.0, "switch-on")
    assert event.phi < sc.voltage.phi
    assert res.solver.steps == 0
    assert np.min(res.cells["sigma1"][-1]) <= 0.0


def test_a_quasistatic_path_that_loses_the_tension_ends_slack():
    """The same membrane on a quasi-static path: the path ends at the slack state with the slack event (it used to
    crawl for 150 s through slack states and report 'complete' at a balloon of V = -1.6e-8)."""
    sc = make_scene({"analysis": "quasistatic", "numerics": {"cells": 10}, "time": {"t_end": 0.05, "outputs": 3},
                     "voltage": {"phi": 0.05}, "air": {"control": "fixed", "p_atm": 342114.3414964202, "p0": 1e-300}})
    res = run_quasistatic(sc)
    assert res.status.startswith("stopped: slack")
    assert [e.kind for e in res.events] == ["slack"]
    assert np.min(res.cells["sigma1"][-1]) <= 0.0


def test_consistent_yp_keeps_the_algebraic_equations_satisfied_to_first_order():
    """d/dt of the algebraic residual along (yp, 1) vanishes: voltage ramp, fixed air, random dashpots."""
    mat = Material.paper(0.5)
    grid = Grid.graded(12)
    mem = Membrane(grid, mat)
    q = inflate(Membrane(grid, mat.short_time()), 1.5).q
    dae = BalloonDAE(mem, FixedAir.through(1.5, mem.volume(q), 275.0), VoltageProgram("ramp", rate=1.0))
    rng = np.random.default_rng(5)
    y = dae.pack(q, 0.05 * rng.standard_normal((1, 12)), 0.05 * rng.standard_normal((1, 12)))
    t, h = 0.05, 1e-6
    yp = dae.consistent_yp(t, y)
    rp, rm = np.zeros(len(y)), np.zeros(len(y))
    dae.residual(t + h, y + h * yp, yp, rp)
    dae.residual(t - h, y - h * yp, yp, rm)
    alg = dae.layout.algebraic
    scale = np.max(np.abs(dae.jacobian_matrix(t, y, 0.0).toarray()))
    assert np.max(np.abs((rp - rm)[alg] / (2 * h))) < 1e-8 * scale
    r = np.zeros(len(y))
    dae.residual(t, y, yp, r)
    assert np.max(np.abs(r[dae.layout.zeta1])) == 0.0 and np.max(np.abs(r[dae.layout.zeta2])) == 0.0


def test_outputs_interpolated_right_after_an_event_return():
    from pathlib import Path

    from dedae.studies.job import run_config
    from dedae.io.config import load_config

    # IDA reports a root it has just returned once more before it interpolates an output behind it: the
    # ramp at Vc = 1000 (N = 40) meets hoop compression just past an output time
    cfg = load_config(config_path("fig12_ramp_K05_vc525"), [
        ("voltage.rate", 1), ("numerics.cells", 40), ("air.chamber_volume", 1000), ("time.t_end", 0.2),
        ("events.critical", "stop")])
    r = run_config(cfg)
    assert r.status == "stopped: critical voltage reached", r.status
    assert [e.kind for e in r.events][:1] == ["hoop_compression"]
    assert np.all(np.diff(r.t) >= 0) and np.all(np.isfinite(r.scalars["V"]))
    assert r.critical["kind"] == "steepest_growth" and 0.09 < r.critical["phi"] < 0.11


def test_output_interpolant_is_exact_for_cubics_and_matches_a_step_to_its_order():
    """segment.hermite, used for outputs between IDA's returned points: exact on cubic polynomials (end values
    and slopes), and on exp(t) its error shrinks as h^4."""
    from dedae.transient.segment import hermite

    c = np.array([0.3, -1.2, 0.7, 2.0])  # y = c0 + c1 t + c2 t^2 + c3 t^3, two components
    f = lambda t: np.array([np.polyval(c[::-1], t), np.polyval(2 * c[::-1], t)])
    df = lambda t: np.array([np.polyval(np.polyder(c[::-1]), t), np.polyval(np.polyder(2 * c[::-1]), t)])
    for t in (0.31, 0.5, 0.97):
        np.testing.assert_allclose(hermite((0.2, f(0.2), df(0.2)), (1.1, f(1.1), df(1.1)), t), f(t), rtol=1e-13)
    errs = []
    for h in (0.1, 0.05):
        mid = hermite((0.0, np.exp(0.0), np.exp(0.0)), (h, np.exp(h), np.exp(h)), h / 2)
        errs.append(abs(mid - np.exp(h / 2)))
    assert errs[0] / errs[1] == pytest.approx(16.0, rel=0.1)


def test_compiled_residual_is_the_composed_one():
    """BalloonDAE.residual (one compiled pass) is the residual composed from the stages it fuses (the membrane's
    cell terms assembled, the material's dashpot rates, the gas law), for one and two branches, adiabatic fixed
    air and pressure control, with random dashpots and yp."""
    from dedae.model.loading import Pressure
    from dedae.model.material import dashpot_rates

    for mat in (Material.paper(0.5, 270.0),
                Material(k=0.3, jlim=270.0, branches=(Branch(0.4, 200.0, 1.0), Branch(0.3, 270.0, 5.0)))):
        grid = Grid.graded(16)
        mem = Membrane(grid, mat)
        q = inflate(Membrane(grid, mat.short_time()), 1.5).q
        for gas in (FixedAir.through(1.5, mem.volume(q), 300.0, kappa=1.4), Pressure(1.5)):
            dae = BalloonDAE(mem, gas, VoltageProgram("ramp", rate=1.0))
            L = dae.layout
            rng = np.random.default_rng(5)
            z = 0.05 * rng.standard_normal((2, mat.n_branches, grid.cells))
            y, t = dae.pack(q, z[0], z[1]), 0.13
            yp = rng.standard_normal(y.size)
            ct = mem.cell_terms(q, z[0], z[1], dae.voltage(t), hessian=False)
            p = dae.pressure_of(t, y)
            composed = np.zeros(L.size)
            composed[: L.n_shape] = mem.assemble_vector(ct.grad - p * ct.vgrad)
            r1, r2 = dashpot_rates(mat, ct.resp)
            composed[L.zeta1] = yp[L.zeta1] - r1.ravel()
            composed[L.zeta2] = yp[L.zeta2] - r2.ravel()
            if dae.fixed_air:
                composed[L.ip] = p - float(gas.pressure(ct.volume))
            compiled = np.full(L.size, np.nan)
            dae.residual(t, y, yp, compiled)
            assert np.allclose(compiled, composed, rtol=0, atol=1e-14 * np.max(np.abs(composed)))
            dashpot_rows = np.r_[L.zeta1, L.zeta2]  # rounded as the material rounds them (consistent_yp)
            assert np.array_equal(compiled[dashpot_rows], composed[dashpot_rows])


def test_sundials_messages_stay_off_stdout(capsys, caplog):
    """scikit-sundae prints SUNDIALS' error messages on stdout; a segment's solver logs them at debug level
    instead (a run recovers from or reports the failure itself; ``dedae run`` prints its summary there), per
    solver, so that other threads' output (a study's in-process workers) is untouched."""
    import logging
    import threading

    import sksundae as sun

    from dedae.transient.ida_messages import route_messages_to_log

    def blow_up(t, y, yp, r):  # y' = y^2 from y = 1: no solution past t = 1, too many steps on the way
        r[0] = yp[0] - y[0] ** 2

    def failing_step(routed):
        solver = sun.ida.IDA(blow_up, max_num_steps=5)
        solver.init_step(0.0, np.array([1.0]), np.array([1.0]))
        if routed:
            assert route_messages_to_log(solver)
        return solver.step(10.0, method="normal")

    assert failing_step(routed=False).status < 0
    assert "mxstep" in capsys.readouterr().out  # what scikit-sundae does on its own
    with caplog.at_level(logging.DEBUG, logger="dedae"):
        result = failing_step(routed=True)
        worker = threading.Thread(target=failing_step, args=(True,))
        worker.start()
        print("the main thread's own line")
        worker.join()
    assert result.status < 0 and "max_num_steps" in result.message  # the failure itself still comes back
    assert capsys.readouterr().out == "the main thread's own line\n"
    assert sum("SUNDIALS" in r.getMessage() and "mxstep" in r.getMessage() for r in caplog.records) == 2

"""Equilibria at frozen dashpots: exact identities, limits, grid convergence, the paper's fig. 4,
and the solvers' own promises (descent never raises G; Newton converges quadratically)."""

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from dedae.static.continuation import follow_voltage, trace_pressure
from dedae.static.problem import EquilibriumProblem
from dedae.static.descent import descend, inflate
from dedae.static.newton import newton
from dedae.static.stability import equilibrium_state, indicator
from dedae.discrete.grid import Grid
from dedae.model.loading import FixedAir, Pressure
from dedae.model.material import Material
from dedae.discrete.membrane import Membrane


# ---------------------------------------------------------------- helpers (independent of the tracer)
def at_volume(mem, q, V_target, phi=0.0, tol=1e-11, max_iter=30):
    """Equilibrium at a prescribed volume: Newton on grad F - p grad V = 0, V(q) = V_target, unknowns (q, p).
    Volume control has no folds where pressure control has them, so p(V) is a plain function here."""
    q = np.array(q, dtype=float)
    n = mem.n
    p = 0.0
    for _ in range(max_iter):
        prob = EquilibriumProblem(mem, Pressure(p), phi)
        T = prob.terms(q)
        u = T.volume_gradient
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = mem.sparse(T.stiffness).toarray()
        A[:n, n] = -u
        A[n, :n] = u
        rhs = -np.concatenate([T.gradient, [T.volume - V_target]])
        d = sla.solve(A, rhs)
        t = 1.0
        while not np.isfinite(EquilibriumProblem(mem, Pressure(p), phi).potential(q + t * d[:n])):
            t *= 0.5  # stay admissible (positive stretches, below the Gent lock)
            assert t > 1e-8, "no admissible step"
        q, p = q + t * d[:n], p + t * d[n]
        if t == 1.0 and np.max(np.abs(d)) < tol:
            return q, p
    raise AssertionError("volume-controlled Newton did not converge")


def cap_of_volume(grid, V):
    """The spherical cap (grid.cap) whose exact volume pi h (3 + h^2) / 6 is V."""
    roots = np.roots([np.pi / 6, 0.0, np.pi / 2, -V])
    h = float(np.real(roots[np.argmin(np.abs(roots.imag))]))
    return grid.cap(h)


def pressure_on_rising_branch(mem, p, phi=0.0):
    """Stable equilibrium at pressure p reached by inflation at phi = 0 and switching the voltage on."""
    q = inflate(mem, p).q
    if phi:
        path = follow_voltage(EquilibriumProblem(mem, Pressure(p), 0.0), q, phi)
        q = path.q
        assert not path.snaps
    return q


def extrema(p):
    """Indices of the interior local maxima and minima of p along a traced curve."""
    d = np.diff(p)
    idx = np.nonzero(d[:-1] * d[1:] < 0)[0] + 1
    return [i for i in idx if d[i - 1] > 0], [i for i in idx if d[i - 1] < 0]


# ---------------------------------------------------------------- (a) the long-time identity
@pytest.mark.parametrize("k", [0.5, 0.3])
@pytest.mark.parametrize("phi", [0.0, 0.08])
@pytest.mark.parametrize("grid", [Grid.uniform(15), Grid.graded(15)], ids=["uniform", "graded"])
def test_long_time_energy_is_k_times_hyperelastic_at_scaled_voltage(k, phi, grid):
    """xi = l: grad F_long(q; phi) = k grad F_el(q; phi / sqrt(k)) and the same for the Hessian, at any shape."""
    mat = Material.paper(k)
    mem_full = Membrane(grid, mat)
    mem_long = Membrane(grid, mat.long_time())
    mem_el = Membrane(grid, Material.paper(1.0))
    rng = np.random.default_rng(7)
    q = grid.cap(1.1) + 0.01 * rng.standard_normal(grid.n_unknowns)
    # the full model with the dashpots at xi = l, frozen: same energy as the long-time spring alone
    kin = mem_full.kinematics(q)
    z1, z2 = np.log(kin.l1)[None], np.log(kin.l2)[None]
    assert mem_full.energy(q, z1, z2, phi) == pytest.approx(mem_long.energy(q, phi=phi), rel=1e-12)
    a = mem_long.cell_terms(q, phi=phi)
    b = mem_el.cell_terms(q, phi=phi / np.sqrt(k))
    np.testing.assert_allclose(mem_long.assemble_vector(a.grad), k * mem_el.assemble_vector(b.grad),
                               rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(mem_long.sparse(a.hess).toarray(), k * mem_el.sparse(b.hess).toarray(),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("k,phi", [(0.5, 0.0), (0.5, 0.1), (0.3, 0.06)])
def test_long_time_pv_curve_is_k_times_hyperelastic_curve(k, phi):
    """p_long(V; phi) = k p_el(V; phi / sqrt(k)) (an exact check): solve both independently and compare.

    The long-time states are found by their own inflation (not from the hyperelastic shapes); the hyperelastic
    p-V relation is sampled at prescribed volumes by volume control (p is a function of V there)."""
    grid = Grid.graded(24)
    mem_long = Membrane(grid, Material.paper(k).long_time())
    mem_el = Membrane(grid, Material.paper(1.0))
    phi_el = phi / np.sqrt(k)
    for p_long in (0.5 * k, 1.0 * k, 1.5 * k):  # below the long-time peak (~ 1.9 k)
        q = pressure_on_rising_branch(mem_long, p_long, phi)
        V = mem_long.volume(q)
        assert V < 3.0
        # the hyperelastic balloon at the same volume (starting from a cap of the same volume, not from q)
        q_el, p_el = at_volume(mem_el, cap_of_volume(grid, V), V, 0.0)
        for s in np.linspace(0.25, 1.0, 4):  # switch the voltage on at fixed volume
            q_el, p_el = at_volume(mem_el, q_el, V, s * phi_el)
        assert p_long == pytest.approx(k * p_el, rel=1e-8)
        np.testing.assert_allclose(q_el, q, atol=1e-7)
    # and past the pressure peak (an unstable branch, found by volume control for both)
    for V in (6.0, 20.0):
        q_l, q_e = cap_of_volume(grid, V), cap_of_volume(grid, V)
        for s in np.linspace(0.0, 1.0, 5):
            q_l, p_l = at_volume(mem_long, q_l, V, s * phi)
            q_e, p_e = at_volume(mem_el, q_e, V, s * phi_el)
        assert p_l == pytest.approx(k * p_e, rel=1e-9)


# ---------------------------------------------------------------- (b) the small-pressure limit
def test_small_pressure_limit_is_foeppl_hencky_one_third_power():
    """No linear small-deflection regime: pole height and V grow like p^(1/3) (slope 1/3, not 1)."""
    grid = Grid.graded(40)
    mem = Membrane(grid, Material.paper(1.0))
    ps = np.geomspace(1e-4, 1e-2, 5)
    heights, vols = [], []
    q = grid.cap(0.66 * (ps[0] / 3) ** (1 / 3))
    for p in ps:
        prob = EquilibriumProblem(mem, Pressure(float(p)))
        q = descend(prob, q).q
        assert equilibrium_state(prob, q)["morse_index"] == 0
        heights.append(q[0])
        vols.append(mem.volume(q))
    sh = np.polyfit(np.log(ps), np.log(heights), 1)[0]
    sv = np.polyfit(np.log(ps), np.log(vols), 1)[0]
    assert abs(sh - 1 / 3) < 0.02, sh
    assert abs(sv - 1 / 3) < 0.02, sv
    # Hencky's clamped-membrane law w0 = c a (p a / (E h))^(1/3) with E = 3 mu: c is of order 0.6-0.66
    # (0.662 is the classical value at nu = 0.3); a sanity band, the exponent is the real check
    c = heights[0] / (ps[0] / 3.0) ** (1 / 3)
    assert 0.55 < c < 0.70, c


# ---------------------------------------------------------------- (c) grid convergence
def _order(vals):
    e = np.abs(np.diff(vals))
    return np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize("kind", ["graded", "uniform"])
def test_convergence_order_at_fixed_pressure(kind):
    """V and pole stretch at p = 1.5, phi = 0, k = 1 as N doubles: Richardson order >= 1.8.

    On the uniform grid the pole stretch converges more slowly (measured orders 1.38, 1.57, 1.67, 1.73 for
    N = 20 ... 640, consistent with an h^2 log h error at the pole): there only V is held to 1.8 and the pole
    stretch to a rising order >= 1.3; the default (graded) grid meets 1.8 for both."""
    Vs, poles = [], []
    for N in (20, 40, 80, 160):
        grid = Grid.uniform(N) if kind == "uniform" else Grid.graded(N)
        mem = Membrane(grid, Material.paper(1.0))
        inflation = inflate(mem, 1.5)
        q = inflation.q
        assert not inflation.jumped
        Vs.append(mem.volume(q))
        poles.append(mem.pole_stretch(q))
    oV, oP = _order(Vs), _order(poles)
    assert np.all(oV >= 1.8) and np.all(oV < 2.5), (Vs, oV)
    if kind == "graded":
        assert np.all(oP >= 1.8) and np.all(oP < 2.5), (poles, oP)
    else:
        assert np.all(oP >= 1.3) and oP[-1] > oP[0] and np.all(oP < 2.5), (poles, oP)


# ---------------------------------------------------------------- (d) paper fig. 4
@pytest.fixture(scope="module")
def curves_n60():
    out = {}
    grid = Grid.graded(60)
    mem = Membrane(grid, Material.paper(1.0))
    for phi in (0.0, 0.10):
        q = pressure_on_rising_branch(mem, 1.0, phi)
        down = trace_pressure(mem, q, 1.0, phi, direction=-1, ds=0.02, ds_max=0.08, p_max=2.5, V_max=np.inf)
        up = trace_pressure(mem, q, 1.0, phi, direction=+1, ds=0.02, ds_max=0.08, p_max=2.5, V_max=np.inf)
        rows = down.rows[::-1] + up.rows[1:]
        states = down.states[::-1] + up.states[1:]
        out[phi] = (mem, rows, states, up.stop_reason)
    return out


@pytest.mark.parametrize("phi", [0.0, 0.10])
def test_fig4_curve_is_N_shaped(curves_n60, phi):
    mem, rows, states, stop = curves_n60[phi]
    p = np.array([r["p"] for r in rows])
    V = np.array([r["V"] for r in rows])
    mi = np.array([r["morse_index"] for r in rows])
    assert stop.startswith("p outside"), stop  # the curve came back up through the Gent stiffening
    assert np.all(np.diff(V) > 0)  # at low voltage the curve is a graph over V
    maxima, minima = extrema(p)
    assert len(maxima) == 1 and len(minima) == 1
    i, j = maxima[0], minima[0]
    assert i < j and p[j] < p[i] and p[-1] > p[i]
    # stability under pressure control changes at every fold: index 0, then 1 on the falling part, then 0
    assert np.all(mi[: i - 1] == 0) and np.all(mi[i + 1: j - 1] == 1) and np.all(mi[j + 1:] == 0)
    # the stiffening branch comes from the Gent lock: I/J is large there, small before the peak
    assert rows[-1]["lock"] > 0.5 and rows[i]["lock"] < 0.1


def test_fig4_first_peak_at_phi0(curves_n60):
    """The peak, located by volume control (p(V) maximised) independently of the traced points."""
    mem, rows, states, _ = curves_n60[0.0]
    p = np.array([r["p"] for r in rows])
    i = extrema(p)[0][0]
    q0 = states[i]
    cache = {"q": q0}

    def neg_p(V):
        q, pp = at_volume(mem, cache["q"], V)
        cache["q"] = q
        return -pp

    res = minimize_scalar(neg_p, bounds=(rows[i - 1]["V"], rows[i + 1]["V"]), method="bounded",
                          options={"xatol": 1e-7})
    peak = -res.fun
    assert 1.90 < peak < 1.92, peak
    assert peak >= max(p[i - 1: i + 2]) - 1e-12  # the traced points lie below the true peak
    # voltage lowers the peak (paper fig. 4)
    p10 = np.array([r["p"] for r in curves_n60[0.10][1]])
    assert p10[extrema(p10)[0][0]] < peak - 0.03


# ---------------------------------------------------------------- (e) the solvers' own promises
class _Recording(EquilibriumProblem):
    """Records each iterate where the solver asks for the full Newton data (one call per iteration)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.iterates = []

    def terms(self, q, hessian=True):
        out = super().terms(q, hessian)
        if hessian:
            self.iterates.append((np.array(q), self.scaled_residual(out.gradient)))
        return out


@pytest.mark.parametrize("case", ["pressure", "fixed_air", "voltage_fixed_air"])
def test_descent_never_increases_G_and_lands_on_a_stable_state(case):
    grid = Grid.graded(30)
    mem = Membrane(grid, Material.paper(1.0))
    if case == "pressure":
        prob = _Recording(mem, Pressure(1.2))
        q0 = grid.cap(0.2)  # far too flat
    else:
        q1 = inflate(mem, 1.5).q
        gas = FixedAir.through(1.5, mem.volume(q1), 50.0)
        prob = _Recording(mem, gas, 0.0 if case == "fixed_air" else 0.12)
        q0 = grid.cap(2.2)  # far too big for this amount of air
    d = descend(prob, q0)
    q, it = d.q, d.iterations
    G = np.array([prob.potential(qq) for qq, _ in prob.iterates] + [prob.potential(q)])
    assert it > 3 and np.all(np.isfinite(G))
    assert np.all(np.diff(G) <= 1e-12 * np.abs(G[:-1]).clip(1.0)), np.diff(G).max()
    T = EquilibriumProblem.terms(prob, q)
    assert prob.scaled_residual(T.gradient) < 1e-8
    assert indicator(mem, T) > 0


def test_descent_from_a_fold_lands_at_lower_G_and_larger_volume():
    """Just past the first peak (pressure control, phi = 0) descent leaves the fold and lands on the stiffened
    branch: a snap-through at frozen xi lowers G."""
    grid = Grid.graded(30)
    mem = Membrane(grid, Material.paper(1.0))
    q = inflate(mem, 1.85).q
    V_before = mem.volume(q)
    prob = EquilibriumProblem(mem, Pressure(1.95))  # above the peak (~1.907): no equilibrium near q
    G0 = prob.potential(q)
    q2 = descend(prob, q).q
    st = equilibrium_state(prob, q2)
    assert st["V"] > 10 * V_before
    assert st["potential"] < G0
    assert st["stability"] > 0 and st["morse_index"] == 0


@pytest.mark.parametrize("gas_kind", ["pressure", "fixed"])
def test_newton_converges_quadratically(gas_kind):
    grid = Grid.graded(40)
    mem = Membrane(grid, Material.paper(1.0))
    q_eq = inflate(mem, 1.2).q
    gas = Pressure(1.2) if gas_kind == "pressure" else FixedAir.through(1.2, mem.volume(q_eq), 100.0)
    prob = _Recording(mem, gas, 0.0)
    rng = np.random.default_rng(3)
    q0 = q_eq + 2e-3 * rng.standard_normal(len(q_eq)) * grid.nodes[1:].repeat(2)[: len(q_eq)]
    q = newton(prob, q0, tol=1e-12)
    res = np.array([r for _, r in prob.iterates])
    assert res[-1] < 1e-12 and len(res) <= 8
    # quadratic: log r_{k+1} ~ 2 log r_k once in the basin (check the steps above roundoff)
    big = res[res > 1e-9]
    ratios = np.log(big[1:]) / np.log(big[:-1])
    assert len(ratios) >= 1 and np.all(ratios[-2:] > 1.6), res
    np.testing.assert_allclose(q, q_eq, atol=1e-8)


@pytest.mark.parametrize("control", ["fixed", "pressure"])
def test_warm_indicator_equals_the_exact_one_along_a_path(control):
    """The warm-started indicator (certified shifted inverse iteration) gives the banded eigensolver's
    value on every state of a load path, including an indefinite K stabilised by the gas (fixed air)."""
    from dedae.static.stability import IndicatorWarmStart

    mat = Material.paper(1.0)
    mem = Membrane(Grid.graded(30), mat)
    q = inflate(mem, 1.9).q
    V0 = mem.volume(q)
    gas = FixedAir.through(1.9, V0, 275.0) if control == "fixed" else Pressure(1.0)
    warm = IndicatorWarmStart()
    qq = q if control == "fixed" else inflate(mem, 1.0).q
    for phi in np.linspace(0.0, 0.12, 13):
        prob = EquilibriumProblem(mem, gas, float(phi))
        qq = newton(prob, qq)
        T = prob.terms(qq)
        exact = indicator(mem, T)
        assert indicator(mem, T, warm) == pytest.approx(exact, rel=1e-9, abs=1e-12)
    assert warm.fast >= 10  # the warm path did the work, the exact one only seeded it

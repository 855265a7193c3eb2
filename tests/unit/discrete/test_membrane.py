"""The discrete membrane: energy, exact gradient and Hessian, frustum volume, the frozen potential G,
the stability indicator and the Morse index, all checked against finite differences or dense linear algebra."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

from dedae.static.descent import descend
from dedae.static.newton import newton
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import indicator, morse_index
from dedae.discrete.grid import Grid
from dedae.model.loading import FixedAir, Pressure
from dedae.model.material import Branch, Material
from dedae.discrete.membrane import Membrane

RNG = np.random.default_rng(475)


def _grids(n=12):
    return [Grid.uniform(n), Grid.graded(n), Grid.graded(n, grading=2.5)]


def _materials():
    return [Material.paper(1.0), Material.paper(0.5),
            Material(k=0.3, jlim=80.0, branches=(Branch(0.5, 100.0, 1.0), Branch(0.2, 40.0, 5.0)))]


def _shape(grid, height=0.8, noise=0.02):
    """An inflated but irregular shape: a spherical cap with random node displacements."""
    q = grid.cap(height)
    return q + noise * RNG.standard_normal(len(q))


def _zeta(mem, spread=0.15):
    nb, n = mem.material.n_branches, mem.grid.cells
    return RNG.normal(0, spread, (nb, n)), RNG.normal(0, spread, (nb, n))


def _fd_gradient(f, q, h=1e-6, fourth=False):
    """Central differences; ``fourth``: the five-point stencil (for a large-valued f that needs a larger h)."""
    g = np.empty_like(q)
    for i in range(len(q)):
        e = np.zeros_like(q)
        e[i] = h
        if fourth:
            g[i] = (8 * (f(q + e) - f(q - e)) - (f(q + 2 * e) - f(q - 2 * e))) / (12 * h)
        else:
            g[i] = (f(q + e) - f(q - e)) / (2 * h)
    return g


def _fd_jacobian(grad, q, h=1e-6):
    J = np.empty((len(q), len(q)))
    for i in range(len(q)):
        e = np.zeros_like(q)
        e[i] = h
        J[:, i] = (grad(q + e) - grad(q - e)) / (2 * h)
    return J


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


# ---------------------------------------------------------------- energy
@pytest.mark.parametrize("gi", range(3))
@pytest.mark.parametrize("mi", range(3))
@pytest.mark.parametrize("phi", [0.0, 0.15])
def test_energy_gradient_and_hessian_match_finite_differences(gi, mi, phi):
    grid = _grids()[gi]
    mem = Membrane(grid, _materials()[mi])
    z1, z2 = _zeta(mem)
    q = _shape(grid)

    def grad(qq):
        return mem.assemble_vector(mem.cell_terms(qq, z1, z2, phi, hessian=False).grad)

    ct = mem.cell_terms(q, z1, z2, phi)
    g = mem.assemble_vector(ct.grad)
    g_fd = _fd_gradient(lambda qq: mem.energy(qq, z1, z2, phi), q)
    assert _rel(g, g_fd) < 1e-7
    Hs = mem.sparse(ct.hess).toarray()
    H_fd = _fd_jacobian(grad, q)
    assert _rel(Hs, H_fd) < 1e-6
    assert np.max(np.abs(Hs - Hs.T)) < 1e-12 * max(1.0, np.max(np.abs(Hs)))
    # banded: each cell couples unknowns at most three places apart
    i, j = np.nonzero(Hs)
    assert np.max(np.abs(i - j)) <= 3


def test_banded_storage_matches_the_sparse_matrix():
    grid = Grid.graded(9)
    mem = Membrane(grid, Material.paper(0.5))
    z1, z2 = _zeta(mem)
    ct = mem.cell_terms(_shape(grid), z1, z2, 0.1)
    A = mem.sparse(ct.hess).toarray()
    ab = mem.banded_upper(ct.hess)
    for off in range(4):
        np.testing.assert_allclose(ab[3 - off, off:], np.diag(A, off), rtol=1e-14, atol=1e-14)
    # the bordered Newton matrix from its fixed pattern is [[H, c], [r^T, d]]
    rng = np.random.default_rng(3)
    c, r = rng.normal(size=mem.n), rng.normal(size=mem.n)
    B = mem.bordered_band(ct.hess, c, r, 0.7).toarray()
    np.testing.assert_allclose(B[:-1, :-1], A, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(B[:-1, -1], c)
    np.testing.assert_array_equal(B[-1, :-1], r)
    assert B[-1, -1] == 0.7


def test_flat_membrane_energy_closed_form():
    """Flat and unstretched: F = 0 at phi = 0 and F = -(phi^2 / 2) * pi (area of the unit disc) with voltage."""
    for grid in _grids(17):
        mem = Membrane(grid, Material.paper(0.5))
        q = grid.cap(0.0)
        z = np.zeros((1, grid.cells))
        assert mem.energy(q, z, z, 0.0) == pytest.approx(0.0, abs=1e-14)
        assert mem.energy(q, z, z, 0.2) == pytest.approx(-0.02 * np.pi, rel=1e-12)
        # the flat state is balanced: every stretch is 1, no stress at phi = 0
        g = mem.assemble_vector(mem.cell_terms(q, z, z, 0.0).grad)
        assert np.max(np.abs(g)) < 1e-14


def test_cone_stretches_and_energy_closed_form():
    """A cone z = h (1 - X), x = X: l1 = sqrt(1 + h^2), l2 = 1 exactly on any grid, so F = pi W(l1, 1)."""
    h = 0.7
    l1 = np.sqrt(1 + h * h)
    J = 270.0
    inv = l1 ** 2 + 1 + l1 ** -2 - 3
    W = -0.5 * J * np.log(1 - inv / J)
    for grid in _grids(13):
        mem = Membrane(grid, Material.paper(1.0))
        X = grid.nodes
        q = grid.join(X.copy(), h * (1 - X))
        kin = mem.kinematics(q)
        np.testing.assert_allclose(kin.l1, l1, rtol=1e-13)
        np.testing.assert_allclose(kin.l2, 1.0, rtol=1e-13)
        assert mem.energy(q) == pytest.approx(np.pi * W, rel=1e-12)
        assert mem.volume(q) == pytest.approx(np.pi * h / 3, rel=1e-13)  # a cone is a frustum: exact


# ---------------------------------------------------------------- volume
@pytest.mark.parametrize("gi", range(3))
def test_volume_gradient_and_hessian_match_finite_differences(gi):
    grid = _grids(11)[gi]
    mem = Membrane(grid, Material.paper(1.0))
    q = _shape(grid, 1.3, 0.05)
    u = mem.volume_gradient(q)
    assert _rel(u, _fd_gradient(mem.volume, q)) < 1e-8
    _, Hv = mem.volume_cells(q)
    Hs = mem.sparse(Hv).toarray()
    assert _rel(Hs, _fd_jacobian(mem.volume_gradient, q)) < 1e-7
    np.testing.assert_allclose(Hs, Hs.T, atol=1e-14)


@pytest.mark.parametrize("height", [0.4, 1.0, 1.6])
@pytest.mark.parametrize("kind", ["uniform", "graded"])
def test_cap_volume_converges_at_second_order(height, kind):
    """Frustum sum of the inscribed cap -> pi h (3 a^2 + h^2) / 6 (a = 1) with error ~ N^-2."""
    exact = np.pi * height * (3 + height ** 2) / 6
    errs = []
    Ns = [10, 20, 40, 80]
    for N in Ns:
        grid = Grid.uniform(N) if kind == "uniform" else Grid.graded(N)
        errs.append(abs(Membrane(grid, Material.paper(1.0)).volume(grid.cap(height)) - exact))
    errs = np.array(errs)
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all(orders > 1.9) and np.all(orders < 2.1), orders
    assert errs[-1] / exact < 1e-3


# ---------------------------------------------------------------- the frozen potential G
@pytest.mark.parametrize("gi", range(2))
@pytest.mark.parametrize("gas_kind", ["fixed", "fixed_adiabatic", "pressure"])
def test_potential_gradient_and_hessian_with_gas(gi, gas_kind):
    grid = _grids(10)[gi]
    mem = Membrane(grid, Material.paper(0.5))
    z1, z2 = _zeta(mem)
    q = _shape(grid, 0.9, 0.02)
    V = mem.volume(q)
    gas = {"fixed": FixedAir.through(1.3, 0.8 * V, 30.0),
           "fixed_adiabatic": FixedAir.through(1.3, 0.8 * V, 30.0, kappa=1.4),
           "pressure": Pressure(1.3)}[gas_kind]
    prob = EquilibriumProblem(mem, gas, 0.12, z1, z2)
    T = prob.terms(q)
    g, K, u, gamma, p, Vt = T.gradient, T.stiffness, T.volume_gradient, T.gas_stiffness, T.pressure, T.volume
    assert Vt == pytest.approx(V)
    assert p == pytest.approx(float(gas.pressure(V)))
    # gas potential: dPi/dV = -p
    dV = 1e-4  # Pi ~ C ln(V + Vc) ~ 1e4: a larger step keeps the roundoff (1e-16 Pi / dV) small
    assert (gas.potential(V + dV) - gas.potential(V - dV)) / (2 * dV) == pytest.approx(-p, rel=1e-7, abs=1e-8)
    if gas_kind != "pressure":
        assert gamma == pytest.approx(-(gas.pressure(V + dV) - gas.pressure(V - dV)) / (2 * dV), rel=1e-6)
        assert gamma > 0
    else:
        assert gamma == 0.0
    assert _rel(g, _fd_gradient(prob.potential, q, h=1e-4, fourth=True)) < 1e-7
    A = mem.sparse(K).toarray() + gamma * np.outer(u, u)
    assert _rel(A, _fd_jacobian(lambda qq: prob.terms(qq, hessian=False).gradient, q)) < 1e-6


def test_potential_is_infinite_outside_the_admissible_set():
    grid = Grid.uniform(8)
    mem = Membrane(grid, Material.paper(1.0, jlim=5.0))
    prob = EquilibriumProblem(mem, Pressure(1.0))
    q = grid.cap(0.5)
    assert np.isfinite(prob.potential(q))
    bad = q.copy()
    bad[1] = -0.5  # x_1 < 0: hoop stretch of the pole cell negative
    assert prob.potential(bad) == np.inf
    assert prob.potential(grid.cap(0.5) * 3.0) == np.inf  # stretched beyond the Gent lock


# ---------------------------------------------------------------- indicator and Morse index
def _dense_pair(prob, q):
    T = prob.terms(q)
    mem = prob.membrane
    Kd = mem.sparse(T.stiffness).toarray()
    d = 1.0 / np.sqrt(mem.mass)
    A = (Kd + T.gas_stiffness * np.outer(T.volume_gradient, T.volume_gradient)) * d[:, None] * d[None, :]
    return T, Kd, A


@pytest.mark.parametrize("Vc", [None, 5.0, 50.0, 500.0])
@pytest.mark.parametrize("height,phi", [(0.3, 0.0), (1.2, 0.0), (1.0, 0.17), (2.0, 0.1)])
def test_indicator_is_the_smallest_scaled_eigenvalue(Vc, height, phi):
    grid = Grid.graded(14)
    mem = Membrane(grid, Material.paper(1.0))
    q = _shape(grid, height, 0.01)
    V = mem.volume(q)
    gas = Pressure(1.5) if Vc is None else FixedAir.through(1.5, V, Vc)
    prob = EquilibriumProblem(mem, gas, phi)
    T, Kd, A = _dense_pair(prob, q)
    lam = np.linalg.eigvalsh(A)
    ind = indicator(mem, T)
    assert ind == pytest.approx(lam[0], rel=1e-7, abs=1e-9 * max(1.0, abs(lam).max()))


def test_indicator_sign_changes_with_the_rank_one_gas_term():
    """A shape unstable under pressure control (negative smallest eigenvalue of K along a volume-changing
    mode) is stabilised by a stiff enough gas: the indicator must follow the dense eigenvalue through zero."""
    grid = Grid.graded(20)
    mem = Membrane(grid, Material.paper(1.0))
    # a state past the first pressure peak at phi = 0 (V ~ 20): unstable under pressure control
    q = grid.cap(2.0)
    prob = EquilibriumProblem(mem, Pressure(1.7))
    q = newton(prob, q)
    T, Kd, A = _dense_pair(prob, q)
    ind_p = indicator(mem, dataclasses.replace(T, gas_stiffness=0.0))
    assert ind_p < 0 and morse_index(mem, T) >= 1
    V = mem.volume(q)
    signs = set()
    for Vc in [1.0, 10.0, 100.0, 1000.0, 1e5]:
        fixed = EquilibriumProblem(mem, FixedAir.through(1.7, V, Vc), 0.0)
        T2, _, A2 = _dense_pair(fixed, q)
        ind = indicator(mem, T2)
        lam0 = np.linalg.eigvalsh(A2)[0]
        assert ind == pytest.approx(lam0, rel=1e-7, abs=1e-10)
        signs.add(np.sign(ind))
    assert signs == {-1.0, 1.0}


@pytest.mark.parametrize("height,phi,p", [(0.3, 0.0, 1.0), (1.4, 0.0, 1.8), (2.5, 0.17, 1.47), (1.0, 0.3, 0.5)])
def test_morse_index_equals_dense_negative_count(height, phi, p):
    grid = Grid.uniform(16)
    mem = Membrane(grid, Material.paper(1.0))
    q = _shape(grid, height, 0.03)
    prob = EquilibriumProblem(mem, Pressure(p), phi)
    T, Kd, A = _dense_pair(prob, q)
    assert morse_index(mem, T) == int(np.sum(np.linalg.eigvalsh(Kd) < 0))


def test_morse_index_at_equilibria_counts_unstable_modes():
    """On the rising branch the equilibrium is a minimum (index 0), just past the pressure peak index 1."""
    grid = Grid.graded(30)
    mem = Membrane(grid, Material.paper(1.0))
    prob = EquilibriumProblem(mem, Pressure(1.0))
    q = descend(prob, grid.cap(0.5)).q
    T = prob.terms(q)
    assert morse_index(mem, T) == 0
    assert np.all(sla.eigvalsh(mem.sparse(T.stiffness).toarray()) > 0)


# ---------------------------------------------------------------- outputs
def test_fields_and_pole_stretch_and_convexity():
    grid = Grid.graded(40)
    mem = Membrane(grid, Material.paper(1.0))
    q = grid.cap(0.8)
    f = mem.fields(q, phi=0.1)
    # a spherical cap with uniform meridional stretch: l1 = arc length of the meridian (= R angle)
    R = (1 + 0.64) / 1.6
    arc = R * np.arcsin(1 / R)
    chord = 2 * R * np.sin(np.arcsin(1 / R) * grid.dX / 2) / grid.dX
    np.testing.assert_allclose(f["l1"], chord, rtol=1e-12)
    np.testing.assert_allclose(f["field"], 0.1 * f["l1"] * f["l2"], rtol=1e-14)
    # pole: l2 -> the pole's meridional stretch (equibiaxial at the pole)
    assert mem.pole_stretch(q) == pytest.approx(arc, rel=2e-3)
    assert mem.is_convex(q)
    # a bulge at the centre (steep drop then a flatter skirt: an inflection) is non-convex (paper fig. 5 B, D, E)
    X = grid.nodes
    zb = 0.3 * (1 - X) + 0.2 * (1 - np.tanh((X - 0.4) / 0.05)) - 0.2 * (1 - np.tanh(0.6 / 0.05))
    assert not mem.is_convex(grid.join(X.copy(), zb))
    assert mem.is_convex(grid.join(X.copy(), 0.5 * (1 - X ** 2)))

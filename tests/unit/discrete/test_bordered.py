"""Bordered banded solves (discrete/bordered.py): block elimination on the banded L D L^T with refinement."""

import numpy as np
import pytest

from dedae.discrete.bordered import BorderedBand, NotConverged, eliminate, solve_bordered


def _system(n=60, hb=3, m=2, seed=0, smallest=None):
    """A symmetric banded S (optionally with one eigenvalue moved to ``smallest``: nearly singular, or exactly
    zero) bordered by random dense rows and columns, the bordered matrix itself regular."""
    rng = np.random.default_rng(seed)
    S = np.zeros((n, n))
    for o in range(hb + 1):
        v = rng.standard_normal(n - o)
        S[np.arange(n - o), np.arange(o, n)] = v
        S[np.arange(o, n), np.arange(n - o)] = v
    S += np.diag(np.full(n, 4.0 * hb))
    if smallest is not None:  # a diagonal shift keeps the band and moves the lowest eigenvalue to ``smallest``
        S -= (np.linalg.eigvalsh(S)[0] - smallest) * np.eye(n)
    band = np.zeros((hb + 1, n))
    for o in range(hb + 1):
        band[hb - o, o:] = S[np.arange(n - o), np.arange(o, n)]
    B, C, D = rng.standard_normal((n, m)), rng.standard_normal((m, n)), rng.standard_normal((m, m))
    return BorderedBand(band, B, C, D)


def test_the_storage_is_the_matrix():
    system = _system(n=12, hb=3, m=1)
    A = system.toarray()
    assert np.array_equal(A[:12, :12], A[:12, :12].T)
    assert np.all(A[:12, :12][np.abs(np.subtract.outer(np.arange(12), np.arange(12))) > 3] == 0)


@pytest.mark.parametrize("smallest", [None, 1e-3, 1e-9])
@pytest.mark.parametrize("m", [1, 2])
def test_solve_matches_a_pivoted_dense_solve_also_next_to_a_singular_band(m, smallest):
    """Regular S, and S one eigenvalue from singular (1e-3, 1e-9, where elimination alone loses ~7 digits):
    the refined solution is the dense LU's to roundoff of the whole (regular) bordered matrix."""
    system = _system(m=m, smallest=smallest, seed=3)
    A = system.toarray()
    rhs = np.random.default_rng(1).standard_normal((A.shape[0], 2))
    x = eliminate(system, rhs)
    exact = np.linalg.solve(A, rhs)
    cond = np.linalg.cond(A)
    assert np.max(np.abs(x - exact)) <= 1e3 * cond * np.finfo(float).eps * np.max(np.abs(exact))


def test_refinement_is_what_makes_the_nearly_singular_case_exact(monkeypatch):
    """Without refinement sweeps, elimination next to a singular S misses roundoff and says so."""
    import dedae.discrete.bordered as bordered

    system = _system(m=2, smallest=1e-9, seed=3)
    rhs = np.random.default_rng(1).standard_normal((system.toarray().shape[0], 2))
    monkeypatch.setattr(bordered, "REFINEMENTS", 0)
    with pytest.raises(NotConverged):
        eliminate(system, rhs)


def test_a_zero_pivot_is_reported_not_hidden():
    """S exactly singular in its leading entry: no factorisation without pivoting, NotConverged from the
    elimination, never a wrong answer; solve_bordered then solves the whole (regular) matrix by a pivoted LU."""
    system = _system(n=20, m=1)
    band = system.band.copy()
    band[-1, 0] = 0.0  # S[0, 0] = 0
    singular = BorderedBand(band, system.B, system.C, system.D)
    with pytest.raises(NotConverged):
        eliminate(singular, np.ones((21, 1)))
    exact = np.linalg.solve(singular.toarray(), np.ones(21))
    assert np.allclose(solve_bordered(singular, np.ones(21)), exact, rtol=0, atol=1e-12 * np.max(np.abs(exact)))


def _inflated_terms(cells=30):
    from dedae.discrete.grid import Grid
    from dedae.discrete.membrane import Membrane
    from dedae.model.loading import Pressure
    from dedae.model.material import Material
    from dedae.static.descent import inflate
    from dedae.static.problem import EquilibriumProblem

    mat = Material.paper(0.5, 270.0).short_time()
    mem = Membrane(Grid.graded(cells), mat)
    q = inflate(mem, 1.5).q
    prob = EquilibriumProblem(mem, Pressure(1.5), 0.1)
    return mem, prob, prob.terms(q)


def test_the_newton_matrix_solve_is_a_pivoted_lu_of_it():
    """EquilibriumProblem.solve_bordered (banded block elimination) against a dense pivoted LU of the Newton
    matrix built from the sparse Hessian: an inflated state with the gas row, and with an arclength-like row."""
    mem, prob, T = _inflated_terms()
    rng = np.random.default_rng(4)
    K = mem.sparse(T.stiffness).toarray()
    for row, corner in ((0.3 * T.volume_gradient, 1.0), (rng.standard_normal(mem.n), 0.7)):
        rhs = rng.standard_normal(mem.n + 1)
        x = prob.solve_bordered(T, rhs, last_row=row, corner=corner)
        A = np.block([[K, -T.volume_gradient[:, None]], [row[None, :], np.array([[corner]])]])
        exact = np.linalg.solve(A, rhs)
        assert np.allclose(x, exact, rtol=0, atol=1e-10 * np.max(np.abs(exact)))


def test_the_newton_matrix_solve_falls_back_to_the_sparse_lu(monkeypatch):
    """Where block elimination does not converge, the whole matrix is solved by the sparse LU (same answer)."""
    import scipy.sparse.linalg as spla

    import dedae.discrete.bordered as bordered

    mem, prob, T = _inflated_terms()
    rhs = np.random.default_rng(5).standard_normal(mem.n + 1)

    def refuse(system, rhs):
        raise NotConverged("forced")

    monkeypatch.setattr(bordered, "eliminate", refuse)
    x = prob.solve_bordered(T, rhs, last_row=T.volume_gradient, corner=1.0)
    exact = spla.spsolve(prob.bordered(T, last_row=T.volume_gradient, corner=1.0).tocsc(), rhs)
    assert np.array_equal(x, exact)

"""The compiled kernels: the banded L D L^T (inertia and solves) against dense linear algebra, and every
kernel's compiled result against its own source run by the interpreter (NUMBA_DISABLE_JIT=1)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dedae.static.stability import band_ldlt, band_ldlt_solve

#: computes a state's kernels' outputs and prints them as JSON: run compiled and interpreted
_PROBE = r"""
import json, sys
import numpy as np
from dedae.discrete.grid import Grid
from dedae.discrete.membrane import Membrane
from dedae.model.loading import FixedAir, VoltageProgram
from dedae.model.material import Branch, Material
from dedae.transient.dae import BalloonDAE
from dedae.static.problem import EquilibriumProblem
from dedae.static.stability import indicator, morse_index, IndicatorWarmStart
mat = Material(k=0.3, jlim=90.0, branches=(Branch(0.4, 60.0, 1.0), Branch(0.3, 90.0, 4.0)))
grid = Grid.graded(12)
mem = Membrane(grid, mat)
rng = np.random.default_rng(7)
q = grid.cap(0.8) + 0.01 * rng.standard_normal(grid.n_unknowns)
z1, z2 = 0.1 * rng.standard_normal((2, 2, grid.cells))
ct = mem.cell_terms(q, z1, z2, 0.11)
gas = FixedAir.through(1.2, ct.volume, 50.0)
dae = BalloonDAE(mem, gas, VoltageProgram("ramp", rate=1.0))
y = dae.pack(q, z1, z2)
res = np.empty(len(y))
dae.residual(0.11, y, np.zeros(len(y)), res)
T = EquilibriumProblem(mem, gas, 0.11, z1, z2).terms(q)
warm = IndicatorWarmStart()
lam0 = indicator(mem, T, warm)
out = {"grad": ct.grad.ravel().tolist(), "hess": ct.hess.ravel().tolist(), "vhess": ct.vhess.ravel().tolist(),
       "W": ct.resp.W.tolist(), "lock": ct.resp.lock.tolist(), "bh": np.ravel(ct.resp.branch_h).tolist(),
       "V": ct.volume, "res": res.tolist(), "jac": dae.jacobian_csc(0.11, y, 3.0).tolist(),
       "indicator": lam0, "warm": indicator(mem, T, warm), "morse": morse_index(mem, T)}
print(json.dumps(out))
"""


def _probe(disable_jit: bool) -> dict:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_compiled_kernels_equal_their_interpreted_source():
    """One copy of each kernel: compiled (nopython) and interpreted they give the same numbers, so the tests of
    the physics hold for the code that runs."""
    jit, py = _probe(False), _probe(True)
    for key in ("grad", "hess", "vhess", "W", "lock", "bh", "res", "jac"):
        a, b = np.asarray(jit[key]), np.asarray(py[key])
        assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(b))), key
    assert jit["V"] == pytest.approx(py["V"], rel=1e-13)
    assert jit["indicator"] == pytest.approx(py["indicator"], rel=1e-10)
    assert jit["warm"] == pytest.approx(py["warm"], rel=1e-8)
    assert jit["warm"] == pytest.approx(jit["indicator"], rel=1e-8)
    assert jit["morse"] == py["morse"]


def _banded(A: np.ndarray) -> np.ndarray:
    n = len(A)
    ab = np.zeros((4, n))
    for o in range(4):
        for j in range(o, n):
            ab[3 - o, j] = A[j - o, j]
    return ab


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shift", [0.0, 0.5, 2.0])
def test_band_ldlt_inertia_and_solve_match_dense_algebra(seed, shift):
    """Sylvester: the pivots' signs count the negative eigenvalues; the factors solve the system."""
    rng = np.random.default_rng(seed)
    n = 25
    A = np.zeros((n, n))
    for o in range(4):
        v = rng.standard_normal(n - o) * (1.0 if o else 2.0)
        A += np.diag(v, o) + (np.diag(v, -o) if o else 0)
    A += shift * np.eye(n)
    L, D = np.zeros((3, n)), np.empty(n)
    neg = band_ldlt(_banded(A), L, D)
    assert neg == int(np.sum(np.linalg.eigvalsh(A) < 0))
    b = rng.standard_normal(n)
    x = np.empty(n)
    band_ldlt_solve(L, D, b, x)
    assert np.allclose(A @ x, b, rtol=0, atol=1e-8 * np.max(np.abs(b)) * np.linalg.cond(A))


def test_band_ldlt_reports_a_zero_pivot():
    A = np.diag([1.0, 0.0, 2.0, 3.0])
    assert band_ldlt(_banded(A), np.zeros((3, 4)), np.empty(4)) == -1


def test_scaled_csc_is_the_mass_scaled_shifted_hessian():
    """The compatibility path (CSC of M^-1/2 H M^-1/2 - shift I, pattern built on first use) matches the dense form."""
    from dedae.discrete.grid import Grid
    from dedae.discrete.membrane import Membrane
    from dedae.model.material import Material

    grid = Grid.graded(10)
    mem = Membrane(grid, Material.paper(1.0))
    ct = mem.cell_terms(grid.cap(0.7))
    d = mem.inv_sqrt_mass
    dense = mem.sparse(ct.hess).toarray() * d[:, None] * d[None, :]
    for shift in (0.3, -1.0):
        assert np.allclose(mem.scaled_csc(ct.hess, shift).toarray(), dense - shift * np.eye(mem.n), rtol=0, atol=1e-12)

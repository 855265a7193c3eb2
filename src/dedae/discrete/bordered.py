"""Bordered banded systems: a symmetric banded block S (the shape unknowns' stiffness) with a few dense rows and
columns.

    [ S  B ] [x]   [f]
    [ C  D ] [y] = [g]          S: n x n symmetric, half bandwidth hb;  B: n x m;  C: m x n;  D: m x m,  m small

The arclength leg's systems (docs/numerics.md) and the equilibrium solvers' bordered Newton, continuation and
predictor systems have this form: S is the pressure-controlled Hessian of the discrete energy (the residual is its
exact gradient, so S is symmetric; a cell couples unknowns at most three apart), the borders are the pressure and
a constraint row (the gas law, an arclength or volume condition), and on the leg the dashpot push and tangent row.
Block elimination costs one banded L D L^T (O(n hb^2)) and an m x m Schur complement, in one compiled kernel, where
a dense LU of the whole matrix costs O(n^3) and SuperLU's set-up dominates at these sizes. The same L D L^T gives
the inertia (Sylvester) that the stability indicator and the Morse index read (static/stability.py).

Block elimination without pivoting is not backward stable where S is nearly singular (it is, exactly, at every
fold of the pressure-controlled curve, which a run at fixed air mass passes without a fold of its own). So each
solve is refined against the whole bordered matrix (iterative refinement on the same factors) until its
componentwise backward error is at roundoff; where it does not get there (or a pivot vanishes) the whole matrix is
solved by a pivoted sparse LU instead (:func:`solve_bordered`; :func:`eliminate` alone raises :class:`NotConverged`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

#: refinement sweeps at most; one or two reach roundoff away from a singular S
REFINEMENTS = 3
#: a solution stands when its componentwise backward error |r| / (|A| |x| + |rhs|) is below this multiple of eps
RESIDUAL_EPS = 64.0


class NotConverged(ArithmeticError):
    """Block elimination with refinement did not reach roundoff (S singular or too nearly so)."""


@dataclass(frozen=True)
class BorderedBand:
    """The pieces of one bordered system: ``band`` holds S's upper triangle in symmetric band storage (entry
    (i, j), i <= j, at band[hb + i - j, j], shape (hb + 1, n)), ``B``, ``C``, ``D`` the border."""

    band: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def n(self) -> int:
        return self.band.shape[1]

    @property
    def half_band(self) -> int:
        return self.band.shape[0] - 1

    def tocsc(self) -> sp.csc_matrix:
        """The whole matrix as a CSC matrix (for the pivoted LU where block elimination fails)."""
        n, hb = self.n, self.half_band
        offsets = list(range(-hb, hb + 1))
        diagonals = [self.band[hb - abs(o), abs(o):] for o in offsets]
        S = sp.diags(diagonals, offsets, shape=(n, n))
        return sp.bmat([[S, sp.csc_matrix(self.B)], [sp.csc_matrix(self.C), sp.csc_matrix(self.D)]], format="csc")

    def toarray(self) -> np.ndarray:
        """The whole matrix, dense (tests, small checks)."""
        return self.tocsc().toarray()


def solve_bordered(system: BorderedBand, rhs: np.ndarray) -> np.ndarray:
    """The solution of the bordered system for ``rhs`` of shape (n + m,) or (n + m, k): block elimination
    (:func:`eliminate`), and a pivoted sparse LU of the whole matrix where that does not reach roundoff (S singular
    or nearly so). NaNs where the whole matrix is singular, as scipy's spsolve gives them."""
    rhs = np.asarray(rhs, dtype=float)
    try:
        return eliminate(system, rhs.reshape(len(rhs), -1)).reshape(rhs.shape)
    except NotConverged:
        with warnings.catch_warnings():  # a singular matrix: NaNs, which the callers test for
            warnings.simplefilter("ignore", spla.MatrixRankWarning)
            return np.asarray(spla.spsolve(system.tocsc(), rhs)).reshape(rhs.shape)


def eliminate(system: BorderedBand, rhs: np.ndarray) -> np.ndarray:
    """Block elimination on the banded L D L^T of S with iterative refinement (module docstring), ``rhs`` of shape
    (n + m, k). Raises :class:`NotConverged` where a pivot vanishes or the residual does not reach roundoff."""
    rhs = np.ascontiguousarray(rhs, dtype=float)
    out = np.empty_like(rhs)
    status = _solve_kernel(system.band, np.ascontiguousarray(system.B), np.ascontiguousarray(system.C),
                           np.ascontiguousarray(system.D), rhs, out, REFINEMENTS, RESIDUAL_EPS * np.finfo(float).eps)
    if status == 1:
        raise NotConverged("a zero pivot in the banded block (no factorisation without pivoting)")
    if status == 2:
        raise NotConverged("singular Schur complement")
    if status == 3:
        raise NotConverged(f"residual above roundoff after {REFINEMENTS} refinements")
    return out


@njit(cache=True)
def band_ldlt(ab, L, D) -> int:
    """L D L^T of the symmetric band ab (upper storage: entry (i, j), i <= j, at ab[hb + i - j, j]) without
    pivoting: L[o - 1, j] = L_(j+o, j) (shape (hb, n)), D the pivots. Returns the number of negative pivots (the
    matrix's negative eigenvalues, Sylvester's law of inertia), or -1 when a pivot is zero or not finite (no
    factorisation without pivoting: the caller decides)."""
    hb = ab.shape[0] - 1
    n = ab.shape[1]
    neg = 0
    for j in range(n):
        dj = ab[hb, j]
        for k in range(max(0, j - hb), j):
            lk = L[j - k - 1, k]
            dj -= lk * lk * D[k]
        if not (dj != 0.0 and np.isfinite(dj)):
            return -1
        D[j] = dj
        if dj < 0.0:
            neg += 1
        for i in range(j + 1, min(n, j + hb + 1)):
            a = ab[hb + j - i, i]
            for k in range(max(0, i - hb), j):
                a -= L[i - k - 1, k] * L[j - k - 1, k] * D[k]
            L[i - j - 1, j] = a / dj
    return neg


@njit(cache=True)
def band_ldlt_solve(L, D, b, x) -> None:
    """x = (L D L^T)^-1 b from :func:`band_ldlt`'s factors, b and x of shape (n,)."""
    hb = L.shape[0]
    n = D.size
    for i in range(n):
        v = b[i]
        for k in range(max(0, i - hb), i):
            v -= L[i - k - 1, k] * x[k]
        x[i] = v
    for i in range(n):
        x[i] /= D[i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, min(n, i + hb + 1)):
            v -= L[k - i - 1, i] * x[k]
        x[i] = v


@njit(cache=True)
def band_matvec(ab, x, y) -> None:
    """y = S x for the symmetric band ab (upper storage)."""
    hb = ab.shape[0] - 1
    n = x.size
    for i in range(n):
        y[i] = ab[hb, i] * x[i]
    for o in range(1, hb + 1):
        for j in range(o, n):
            a = ab[hb - o, j]  # entry (j - o, j)
            y[j - o] += a * x[j]
            y[j] += a * x[j - o]


@njit(cache=True)
def band_abs_matvec(ab, x, y) -> None:
    """y = |S| |x| for the symmetric band ab (upper storage): the scale of each row's roundoff."""
    hb = ab.shape[0] - 1
    n = x.size
    for i in range(n):
        y[i] = abs(ab[hb, i]) * abs(x[i])
    for o in range(1, hb + 1):
        for j in range(o, n):
            a = abs(ab[hb - o, j])
            y[j - o] += a * abs(x[j])
            y[j] += a * abs(x[j - o])


@njit(cache=True)
def _small_lu(A, piv) -> bool:
    """LU of the small dense A in place, partial pivoting (piv the row swaps); False when singular."""
    m = A.shape[0]
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if not (A[p, c] != 0.0 and np.isfinite(A[p, c])):
            return False
        piv[c] = p
        if p != c:
            for j in range(m):
                A[c, j], A[p, j] = A[p, j], A[c, j]
        for r in range(c + 1, m):
            A[r, c] /= A[c, c]
            for j in range(c + 1, m):
                A[r, j] -= A[r, c] * A[c, j]
    return True


@njit(cache=True)
def _small_solve(LU, piv, b) -> None:
    """b = A^-1 b in place from :func:`_small_lu`'s factors."""
    m = LU.shape[0]
    for c in range(m):
        p = piv[c]
        if p != c:
            b[c], b[p] = b[p], b[c]
    for r in range(m):
        for j in range(r):
            b[r] -= LU[r, j] * b[j]
    for r in range(m - 1, -1, -1):
        for j in range(r + 1, m):
            b[r] -= LU[r, j] * b[j]
        b[r] /= LU[r, r]


@njit(cache=True)
def _eliminate(L, Dg, B, C, XB, LU, piv, f, g, x, y, tmp) -> None:
    """(x, y) solving [[S, B], [C, D]] (x, y) = (f, g) from S's factors (L, Dg), XB = S^-1 B and the LU of the
    Schur complement D - C XB."""
    n, m = XB.shape
    band_ldlt_solve(L, Dg, f, tmp)
    for i in range(m):
        acc = g[i]
        for j in range(n):
            acc -= C[i, j] * tmp[j]
        y[i] = acc
    _small_solve(LU, piv, y)
    for j in range(n):
        acc = tmp[j]
        for i in range(m):
            acc -= XB[j, i] * y[i]
        x[j] = acc


@njit(cache=True)
def _solve_kernel(ab, B, C, D, rhs, out, refinements, tol) -> int:
    """Block elimination with refinement into ``out``: 0 converged, 1 zero pivot, 2 singular Schur complement,
    3 not converged. Plain loops (no numba linear algebra: it compiles for seconds)."""
    n = ab.shape[1]
    hb = ab.shape[0] - 1
    m = D.shape[0]
    k = rhs.shape[1]
    L = np.zeros((max(hb, 1), n))
    Dg = np.empty(n)
    if band_ldlt(ab, L, Dg) < 0:
        return 1
    XB = np.empty((n, m))  # S^-1 B
    col = np.empty(n)
    tmp = np.empty(n)
    for c in range(m):
        for i in range(n):
            col[i] = B[i, c]
        band_ldlt_solve(L, Dg, col, tmp)
        for i in range(n):
            XB[i, c] = tmp[i]
    LU = np.empty((m, m))  # the Schur complement D - C XB
    for i in range(m):
        for j in range(m):
            acc = D[i, j]
            for l in range(n):
                acc -= C[i, l] * XB[l, j]
            LU[i, j] = acc
    piv = np.zeros(m, dtype=np.int64)
    if not _small_lu(LU, piv):
        return 2
    x = np.zeros(n)
    y = np.zeros(m)
    dx = np.empty(n)
    dy = np.empty(m)
    f = np.empty(n)
    g = np.empty(m)
    rt = np.empty(n)
    rb = np.empty(m)
    sx = np.empty(n)
    ax = np.empty(n)
    for r in range(k):
        for i in range(n):
            f[i] = rhs[i, r]
            x[i] = 0.0
        for i in range(m):
            g[i] = rhs[n + i, r]
            y[i] = 0.0
        converged = False
        for sweep in range(refinements + 1):
            # the residual of the current (x, y) (zero at the start: the first sweep solves for the rhs itself)
            # and, past the first, its componentwise backward error |r| / (|A| |x| + |rhs|)
            band_matvec(ab, x, sx)
            band_abs_matvec(ab, x, ax)
            worst = 0.0
            for i in range(n):
                acc, scale = f[i] - sx[i], ax[i] + abs(f[i])
                for j in range(m):
                    acc -= B[i, j] * y[j]
                    scale += abs(B[i, j]) * abs(y[j])
                rt[i] = acc
                worst = max(worst, abs(acc) / (scale + 1e-300))
            for i in range(m):
                acc, scale = g[i], abs(g[i])
                for j in range(n):
                    acc -= C[i, j] * x[j]
                    scale += abs(C[i, j]) * abs(x[j])
                for j in range(m):
                    acc -= D[i, j] * y[j]
                    scale += abs(D[i, j]) * abs(y[j])
                rb[i] = acc
                worst = max(worst, abs(acc) / (scale + 1e-300))
            if sweep > 0:
                if worst <= tol:
                    converged = True
                    break
                if sweep == refinements:
                    break
            _eliminate(L, Dg, B, C, XB, LU, piv, rt, rb, dx, dy, tmp)  # S dx + B dy = rt, C dx + D dy = rb
            for i in range(n):
                x[i] += dx[i]
            for i in range(m):
                y[i] += dy[i]
        if not converged:
            return 3
        for i in range(n):
            out[i, r] = x[i]
        for i in range(m):
            out[n + i, r] = y[i]
    return 0

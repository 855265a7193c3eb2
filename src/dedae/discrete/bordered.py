"""Bordered banded systems: a symmetric banded block S (the shape unknowns' stiffness) with a few dense rows and
columns.

    [ S  B ] [x]   [f]
    [ C  D ] [y] = [g]          S: n x n symmetric, half bandwidth hb;  B: n x m;  C: m x n;  D: m x m,  m small

The arclength leg's systems have this form (docs/numerics.md): S is the pressure-controlled Hessian of the discrete
energy (the residual is its exact gradient, so S is symmetric; a cell couples unknowns at most three apart), the
borders are the gas law's pressure and the leg's dashpot push and tangent row. Block elimination costs one banded
L D L^T (O(n hb^2)) and an m x m Schur complement, in one compiled kernel, where a dense LU of the whole matrix
costs O(n^3) and SuperLU's set-up dominates at these sizes.

Block elimination without pivoting is not backward stable where S is nearly singular (it is, exactly, at every
fold of the pressure-controlled curve, which a run at fixed air mass passes without a fold of its own). So each
solve is refined against the whole bordered matrix (iterative refinement on the same factors) until its
componentwise backward error is at roundoff, and :class:`NotConverged` is raised where it does not get there (or a
pivot vanishes): the caller then solves the whole matrix by a pivoted LU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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

    def toarray(self) -> np.ndarray:
        """The whole matrix, dense (tests, small checks)."""
        n, hb = self.n, self.half_band
        S = np.zeros((n, n))
        for o in range(hb + 1):
            idx = np.arange(o, n)
            S[idx - o, idx] = self.band[hb - o, o:]
            S[idx, idx - o] = self.band[hb - o, o:]
        return np.block([[S, self.B], [self.C, self.D]])


def solve_bordered(system: BorderedBand, rhs: np.ndarray) -> np.ndarray:
    """The solution of the bordered system for ``rhs`` of shape (n + m, k), by block elimination on the banded
    L D L^T of S with iterative refinement (module docstring). Raises :class:`NotConverged` where a pivot vanishes
    or the residual does not reach roundoff."""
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
def band_matvec(ab, x, y, absolute=False) -> None:
    """y = S x (or |S| |x| with ``absolute``) for the symmetric band ab (upper storage)."""
    hb = ab.shape[0] - 1
    n = x.size
    for i in range(n):
        a = ab[hb, i]
        y[i] = abs(a) * abs(x[i]) if absolute else a * x[i]
    for o in range(1, hb + 1):
        for j in range(o, n):
            a = ab[hb - o, j]  # entry (j - o, j)
            if absolute:
                y[j - o] += abs(a) * abs(x[j])
                y[j] += abs(a) * abs(x[j - o])
            else:
                y[j - o] += a * x[j]
                y[j] += a * x[j - o]


@njit(cache=True)
def _solve_kernel(ab, B, C, D, rhs, out, refinements, tol) -> int:
    """Block elimination with refinement into ``out``: 0 converged, 1 zero pivot, 2 singular Schur complement,
    3 not converged."""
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
    schur = D - C @ XB
    if m > 0:
        if not np.all(np.isfinite(schur)):
            return 2
        try:
            schur_inv = np.ascontiguousarray(np.linalg.inv(schur))
        except Exception:  # numba raises on an exactly singular matrix
            return 2
    else:
        schur_inv = np.zeros((0, 0))
    x = np.zeros(n)
    y = np.zeros(m)
    f = np.empty(n)
    g = np.empty(m)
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
            band_matvec(ab, x, sx, False)
            band_matvec(ab, x, ax, True)
            rt = f - sx - B @ y
            rb = g - C @ x - D @ y
            if sweep > 0:
                st = ax + np.abs(B) @ np.abs(y) + np.abs(f)
                sb = np.abs(C) @ np.abs(x) + np.abs(D) @ np.abs(y) + np.abs(g)
                worst = 0.0
                for i in range(n):
                    if abs(rt[i]) > worst * (st[i] + 1e-300):
                        worst = abs(rt[i]) / (st[i] + 1e-300)
                for i in range(m):
                    if abs(rb[i]) > worst * (sb[i] + 1e-300):
                        worst = abs(rb[i]) / (sb[i] + 1e-300)
                if worst <= tol:
                    converged = True
                    break
                if sweep == refinements:
                    break
            # correction: S dx + B dy = rt, C dx + D dy = rb
            band_ldlt_solve(L, Dg, rt, tmp)
            dy = schur_inv @ (rb - C @ tmp)
            dx = tmp - XB @ dy
            x += dx
            y += dy
        if not converged:
            return 3
        for i in range(n):
            out[i, r] = x[i]
        for i in range(m):
            out[n + i, r] = y[i]
    return 0

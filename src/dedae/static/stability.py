"""Stability at frozen dashpots: the snap-through indicator, the Morse index and the soft mode.

The indicator is the smallest eigenvalue of M^-1/2 (K + gamma u u^T) M^-1/2, M the lumped reference area (so
it does not depend on the grid): positive for a stable equilibrium, zero at a fold (docs/numerics.md). The
Morse index counts the negative eigenvalues of the pressure-controlled Hessian K (Sylvester inertia).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dgbsv as _dgbsv

from numba import njit

from dedae.discrete.bordered import band_ldlt, band_ldlt_solve, band_matvec
from dedae.discrete.membrane import Membrane
from dedae.static.problem import EquilibriumProblem, Terms

#: _inverse_iteration's answer when its shift is certified but it did not converge within max_iter
SLOW = "slow"


@dataclass
class IndicatorWarmStart:
    """The last smallest eigenpair of a trajectory (mutable, one per run): the warm start of
    :func:`indicator`. ``fast``/``exact`` count the evaluations of each kind (bench statistics)."""

    value: float = np.nan
    vector: np.ndarray | None = None
    change: float = 0.0  # |change| of the value at the last warm evaluation: sizes the next shift
    fast: int = 0
    exact: int = 0

    def reset(self) -> None:
        self.value, self.vector, self.change = np.nan, None, 0.0


def indicator(mem: Membrane, terms: Terms, warm: IndicatorWarmStart | None = None) -> float:
    """The snap-through indicator at a state whose :class:`Terms` carry the Hessian blocks (see _indicator)."""
    return _indicator(mem, terms.stiffness, terms.volume_gradient, terms.gas_stiffness, warm)


def indicator_exact(mem: Membrane, terms: Terms) -> float:
    """The indicator from the banded eigensolver and the secular equation (no warm start)."""
    return _indicator_exact(mem, terms.stiffness, terms.volume_gradient, terms.gas_stiffness)


def morse_index(mem: Membrane, terms: Terms) -> int:
    """Negative eigenvalues of the pressure-controlled Hessian K."""
    return _morse_index(mem, terms.stiffness)


def soft_mode(mem: Membrane, terms: Terms) -> np.ndarray:
    """The eigenvector of the indicator's eigenvalue (in the unknowns, not the scaled ones)."""
    return _soft_mode(mem, terms.stiffness, terms.volume_gradient, terms.gas_stiffness)


def equilibrium_state(problem: EquilibriumProblem, q, warm: IndicatorWarmStart | None = None) -> dict:
    """Scalars describing an equilibrium: V, p, pole stretch, indicator, Morse index, convexity, slack.
    ``warm``: the indicator warm-started from the previous state of a path (certified; see _indicator)."""
    T = problem.terms(q)
    mem = problem.membrane
    return {"V": T.volume, "p": T.pressure, "phi": problem.phi, "pole_stretch": mem.pole_stretch(q),
            "stability": indicator(mem, T, warm), "morse_index": morse_index(mem, T),
            "convex": mem.is_convex(q), "slack": bool(np.min(T.cells.resp.S[0]) <= 0.0),
            "lock": float(np.max(T.cells.resp.lock)), "potential": problem.potential(q)}


def _indicator(mem: Membrane, K_local, u, gamma, warm: IndicatorWarmStart | None = None) -> float:
    """Smallest eigenvalue of M^-1/2 (K + gamma u u^T) M^-1/2 (the snap-through indicator).

    Without ``warm``: the banded eigensolver and the secular equation (:func:`_indicator_exact`).
    With ``warm`` (the eigenpair of the previous state of a trajectory): certified shifted inverse
    iteration (:func:`_indicator_warm`), O(N) per call where the banded eigensolver is O(N^2) in
    scipy (it allocates an N x N work matrix); the same eigenvalue to ~1e-10 relative. Any doubt
    (no certified shift, slow convergence) falls back to the exact path, which also seeds ``warm``."""
    if warm is None:
        return _indicator_exact(mem, K_local, u, gamma)
    if warm.vector is not None and len(warm.vector) == mem.n and np.isfinite(warm.value):
        lam = _indicator_warm(mem, K_local, u, gamma, warm)
        if lam is not None:
            warm.fast += 1
            return lam
    lam, vec = _exact_pair(mem, K_local, u, gamma)
    warm.exact += 1
    if vec is not None:
        warm.value, warm.vector = lam, vec
    else:
        warm.reset()
    return lam

def _exact_pair(mem: Membrane, K_local, u, gamma):
    """The exact smallest eigenvalue and its unit eigenvector of M^-1/2 (K + gamma u u^T) M^-1/2 (None if
    inverse iteration shifted just below the value does not confirm it to 1e-8)."""
    lam = _indicator_exact(mem, K_local, u, gamma)
    shift = lam - 1e-3 * max(abs(lam), 1e-6)
    found = _inverse_iteration(mem, K_local, u, gamma, shift, np.ones(mem.n), lam)
    if isinstance(found, tuple) and abs(found[0] - lam) <= 1e-8 * max(1.0, abs(lam)):
        return lam, found[1]
    return lam, None

def _inverse_iteration(mem: Membrane, K_local, u, gamma, shift, v0, guess, max_iter: int = 25):
    """Smallest eigenpair of A = M^-1/2 (K + gamma u u^T) M^-1/2 by inverse iteration with a shift
    certified below it: A - shift is positive definite (Haynsworth inertia of the bordered matrix:
    neg(A - s) = neg(B) - 1 + [1 + gamma u^T B^-1 u > 0], B = K - s, gamma > 0), so the iteration
    converges to the smallest eigenvalue and to no other. B's inertia (Sylvester) and its solves come from
    one banded L D L^T factorisation without pivoting (compiled, O(N)). Returns (value, unit vector); None when
    the shift is not certified, SLOW when it is but max_iter iterations did not converge."""
    d = mem.inv_sqrt_mass
    ab = mem.banded_upper(K_local)
    x = np.array(v0, dtype=float)
    status, theta = _inverse_iteration_kernel(ab, d, float(shift), np.asarray(u, dtype=float) * d, float(gamma), x,
                                              float(guess), int(max_iter))
    if status == 0:
        return theta, x
    return SLOW if status == 2 else None


@njit(cache=True)
def _dot(a, b) -> float:
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


@njit(cache=True)
def _normalise(x) -> None:
    f = 1.0 / np.sqrt(_dot(x, x))
    for i in range(x.size):
        x[i] *= f


@njit(cache=True)
def _inverse_iteration_kernel(ab, d, shift, ut, gamma, x, guess, max_iter):
    """The compiled body of :func:`_inverse_iteration`. ab is scaled in place to M^-1/2 K M^-1/2 (d = M^-1/2);
    x holds the start vector and receives the eigenvector. Returns (status, value): 0 converged, 1 the shift is
    not certified (or the factorisation broke down), 2 certified but not converged."""
    n = d.size
    for o in range(4):
        for j in range(3 - o, n):
            ab[o, j] *= d[j] * d[j - 3 + o]
    B = ab.copy()
    for j in range(n):
        B[3, j] -= shift
    L = np.zeros((3, n))
    D = np.empty(n)
    neg = band_ldlt(B, L, D)
    if neg < 0:
        return 1, np.nan
    w = np.empty(n)
    s = 1.0
    if gamma > 0.0:
        band_ldlt_solve(L, D, ut, w)
        s = 1.0 + gamma * _dot(ut, w)
        if not np.isfinite(s) or s == 0.0:
            return 1, np.nan
        neg += -1 + (1 if s > 0.0 else 0)
    if neg != 0:
        return 1, np.nan  # the shift is not below the smallest eigenvalue
    y = np.empty(n)
    Ax = np.empty(n)
    _normalise(x)
    scale = max(abs(guess), 1.0)
    for _ in range(max_iter):
        band_ldlt_solve(L, D, x, y)
        if gamma > 0.0:  # Sherman-Morrison
            f = gamma * _dot(ut, y) / s
            for i in range(n):
                y[i] -= f * w[i]
        _normalise(y)
        for i in range(n):  # a loop: a slice assignment costs seconds of compilation
            x[i] = y[i]
        band_matvec(ab, x, Ax)
        if gamma > 0.0:
            f = gamma * _dot(ut, x)
            for i in range(n):
                Ax[i] += f * ut[i]
        theta = _dot(x, Ax)
        r = 0.0
        for i in range(n):
            r += (Ax[i] - theta * x[i]) ** 2
        # |theta - lambda_1| <= r^2 / gap: r = 1e-5 |theta| is ~1e-10 relative for gaps O(|theta|)
        if np.sqrt(r) <= 1e-5 * max(abs(theta), 1e-4 * scale):
            return 0, theta
    return 2, np.nan

def _indicator_warm(mem: Membrane, K_local, u, gamma, warm: IndicatorWarmStart):
    """The smallest eigenvalue from the previous eigenpair: shift a margin below the previous value
    (widened until the inertia certifies it), inverse iteration from the previous vector. A tight shift
    converges in a few iterations (rate (lambda_1 - shift) / (lambda_2 - shift)); a failed certificate
    costs one factorisation only; a certified shift that converges slowly goes to the exact path at once
    (a wider margin would only slow it further)."""
    prev = warm.value
    margin = max(0.01 * abs(prev), 2.0 * warm.change, 1e-8 * max(1.0, abs(prev)))
    for _ in range(6):
        out = _inverse_iteration(mem, K_local, u, gamma, prev - margin, warm.vector, prev, max_iter=10)
        if out is SLOW:
            return None
        if out is not None:
            warm.change = abs(out[0] - prev)
            warm.value, warm.vector = out
            return out[0]
        margin *= 8.0
    return None

def _indicator_exact(mem: Membrane, K_local, u, gamma) -> float:
    """Smallest eigenvalue of M^-1/2 (K + gamma u u^T) M^-1/2 (the snap-through indicator).

    The rank-one term is handled exactly by the secular equation 1 + gamma u^T (K - mu I)^-1 u = 0,
    whose root lies between K's two smallest eigenvalues; every evaluation is one banded solve."""
    d = 1.0 / np.sqrt(mem.mass)
    ab = mem.banded_upper(K_local)
    # scale rows/cols: entry (i, j) stored at ab[3 + i - j, j]
    n = mem.n
    for off in range(4):
        i0 = 3 - off  # superdiagonal index 'off'
        ab[i0, off:] *= d[: n - off] * d[off:]
    lam = sla.eigvals_banded(ab, lower=False, select="i", select_range=(0, min(1, n - 1)))
    if gamma == 0.0 or n < 2:
        return float(lam[0])
    ut = u * d
    # LAPACK band storage for dgbsv: kl = ku = 3, 2 kl + ku + 1 = 10 rows, the matrix in rows 3..9
    band = np.zeros((10, n))
    band[3:7] = ab
    for off in range(1, 4):
        band[6 + off, : n - off] = ab[3 - off, off:]
    lo, hi = float(lam[0]), float(lam[1])
    span = max(hi - lo, 1e-14 * max(1.0, abs(lo)))

    def secular(mu):
        """f = 1 + gamma u^T (K - mu)^-1 u and f' = gamma |(K - mu)^-1 u|^2 from one banded solve."""
        m = band.copy()
        m[6] -= mu
        _, _, x, info = _dgbsv(3, 3, m, ut, overwrite_ab=1, overwrite_b=0)
        if info != 0:
            return np.nan, np.nan
        return 1.0 + gamma * float(ut @ x), gamma * float(x @ x)

    a, b = lo + 1e-9 * span, hi - 1e-9 * span
    fa, fb = secular(a)[0], secular(b)[0]
    if not fa < 0:
        return lo
    if not fb > 0:
        return hi
    # safeguarded Newton: f increases monotonically from -inf to +inf on (lo, hi)
    mu = 0.5 * (a + b)
    for _ in range(60):
        f, df = secular(mu)
        if not np.isfinite(f):
            mu = 0.5 * (a + b)
            continue
        if f < 0:
            a = mu
        else:
            b = mu
        step = f / df if df > 0 else 0.0
        nxt = mu - step
        if not (a < nxt < b):
            nxt = 0.5 * (a + b)
        if abs(nxt - mu) <= 1e-12 * max(1.0, abs(mu)) or (b - a) <= 1e-13 * max(1.0, abs(mu)):
            return float(nxt)
        mu = nxt
    return float(mu)

def _morse_index(mem: Membrane, K_local) -> int:
    """Negative eigenvalues of the pressure-controlled Hessian K: Sylvester's inertia from the banded L D L^T
    without pivoting (compiled, O(N)), trusted when every pivot is well away from zero relative to the matrix;
    otherwise (a tiny or zero pivot: the factorisation may be inaccurate) the banded eigensolver's count."""
    ab = mem.banded_upper(K_local)
    L = np.zeros((3, mem.n))
    D = np.empty(mem.n)
    neg = band_ldlt(ab, L, D)
    if neg >= 0 and np.min(np.abs(D)) > 1e-10 * np.max(np.abs(ab)):
        return int(neg)
    lam = sla.eigvals_banded(ab, lower=False, select="v", select_range=(-1e300, 0.0))
    return int(len(lam))

def _soft_mode(mem: Membrane, K_local, u, gamma) -> np.ndarray:
    """Eigenvector of the smallest eigenvalue of K + gamma u u^T in the metric M (used once per snap).

    The eigenvalue from the banded path, the vector by inverse iteration shifted just below it
    (O(N)); the dense eigensolver (O(N^3)) only if that fails."""
    d = 1.0 / np.sqrt(mem.mass)
    _, vec = _exact_pair(mem, K_local, u, gamma)
    if vec is not None:
        return vec * d
    A = (mem.sparse(K_local).toarray() + gamma * np.outer(u, u)) * d[:, None] * d[None, :]
    w, v = sla.eigh(A, subset_by_index=[0, 0])
    return v[:, 0] * d

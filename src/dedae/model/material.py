"""The material law: Gent springs, Maxwell branches, ideal dielectric under voltage control.

Everything is per unit reference volume and dimensionless (mu = eps = H = 1, docs/model.md).
The paper's model (eq. 2.8) is one equilibrium spring of share ``k`` plus one Maxwell branch of share
``1 - k``; a hyperelastic membrane has no branch; any number of branches uses the same code path.

Stretches enter through logarithms. For a Gent spring with stretches a1, a2 and log-strains e_i = ln a_i,

    I = a1^2 + a2^2 + a1^-2 a2^-2 - 3,   W = -(mu J / 2) ln(1 - I/J)                     (paper 2.8)
    s_i = dW/de_i = mu (a_i^2 - a1^-2 a2^-2) / (1 - I/J)                                 (paper 2.10, 2.11)

so that ``s_i`` is the true stress the spring carries. Branch b sees a_i = l_i / xi_i, i.e.
e_i = ln l_i - zeta_i with zeta_i = ln xi_i the dashpot's log-stretch (the DAE's differential state).
The dashpot law (paper 2.12-2.14, time in units of t_v) in log form is

    d zeta_1/dt = (s_1b - s_2b/2) / (3 eta_b),   d zeta_2/dt = (s_2b - s_1b/2) / (3 eta_b),
    eta_b = share_b * tau_b

and it dissipates (s1b^2 - s1b s2b + s2b^2) / (3 eta_b) >= 0 (docs/model.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


class InadmissibleState(ValueError):
    """A state with non-positive stretches or at/beyond a Gent lock (I >= J)."""


@dataclass(frozen=True)
class Branch:
    """One Maxwell branch: a Gent spring of modulus share ``share`` in series with a dashpot."""

    share: float
    jlim: float
    tau: float = 1.0

    @property
    def viscosity(self) -> float:
        return self.share * self.tau


@dataclass(frozen=True)
class Material:
    """Equilibrium Gent spring (share ``k``, limit ``jlim``) in parallel with Maxwell ``branches``."""

    k: float = 0.5
    jlim: float = 270.0
    branches: tuple[Branch, ...] = ()

    @classmethod
    def paper(cls, k: float = 0.5, jlim: float = 270.0) -> "Material":
        """The paper's one-branch model (eq. 2.8); k = 1 gives the hyperelastic membrane."""
        branches = () if k >= 1.0 else (Branch(1.0 - k, jlim, 1.0),)
        return cls(k=k, jlim=jlim, branches=branches)

    @property
    def n_branches(self) -> int:
        return len(self.branches)

    def branch_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(shares, jlims) of the branches as float arrays: what the compiled response reads (built once per
        material, read-only: the residual asks for them at every call)."""
        cached = self.__dict__.get("_branch_arrays")
        if cached is None:
            shares = np.array([b.share for b in self.branches], dtype=float)
            jlims = np.array([b.jlim for b in self.branches], dtype=float)
            shares.flags.writeable = jlims.flags.writeable = False
            cached = (shares, jlims)
            object.__setattr__(self, "_branch_arrays", cached)  # a cache, not a field: eq and hash unchanged
        return cached

    def short_time(self) -> "Material":
        """xi = 1 frozen: every spring sees l. Equal Jlim gives the hyperelastic membrane of modulus 1;
        otherwise the branches stay, frozen (the caller keeps zeta = 0)."""
        if all(b.jlim == self.jlim for b in self.branches):
            return Material(k=self.k + sum(b.share for b in self.branches), jlim=self.jlim)
        return self

    def long_time(self) -> "Material":
        """xi = l: the branches carry no stress, only the equilibrium spring remains (docs/model.md, an exact check)."""
        return Material(k=self.k, jlim=self.jlim)


def gent(e1, e2, mu, jlim):
    """Gent spring in log-strains (paper 2.8, 2.10, 2.11).

    Returns W, (s1, s2) = dW/de, (h11, h12, h22) = d2W/de2 and g = 1 - I/J, all arrays of e1's shape.
    Where g <= 0 the values are NaN; callers decide whether that is an error (``check_admissible``)."""
    e1, e2 = np.broadcast_arrays(np.asarray(e1, dtype=float), np.asarray(e2, dtype=float))
    a1 = np.ascontiguousarray(np.exp(2.0 * e1)).ravel()
    a2 = np.ascontiguousarray(np.exp(2.0 * e2)).ravel()
    out = np.empty((7, a1.size))
    _gent_kernel(a1, a2, float(mu), float(jlim), out)
    W, s1, s2, h11, h12, h22, g = (v.reshape(e1.shape) for v in out)
    return W, (s1, s2), (h11, h12, h22), g


@njit(cache=True)
def gent_point(a1, a2, mu, jlim):
    """The Gent spring at one point from its squared stretches a_i = exp(2 e_i) (paper 2.8, 2.10, 2.11): the one
    copy of the law every compiled kernel calls. Returns (W, s1, s2, h11, h12, h22, g) with g = 1 - I/J; W, s and h
    are NaN where g <= 0 (past the lock) or a stretch is not positive (a NaN a_i)."""
    c = 1.0 / (a1 * a2)
    g = 1.0 - (a1 + a2 + c - 3.0) / jlim
    if not g > 0.0:
        return np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, g
    r = mu / g
    d1 = a1 - c
    d2 = a2 - c
    q = (2.0 / jlim) * r / g
    r2 = 2.0 * r
    return ((-0.5 * mu * jlim) * np.log(g), r * d1, r * d2,
            r2 * (a1 + c) + q * d1 * d1, r2 * c + q * d1 * d2, r2 * (a2 + c) + q * d2 * d2, g)


@njit(cache=True)
def _gent_kernel(a1, a2, mu, jlim, out):
    for j in range(a1.size):
        out[0, j], out[1, j], out[2, j], out[3, j], out[4, j], out[5, j], out[6, j] = gent_point(a1[j], a2[j], mu, jlim)


@dataclass(frozen=True)
class PointResponse:
    """Energy and its log-strain derivatives at a set of material points (cells).

    ``S`` = (sigma1, sigma2) are the true stresses l_i dW_hat/dl_i (paper 2.10, 2.11);
    ``H`` = (H11, H12, H22) are d2 W_hat / d(ln l_i) d(ln l_j).
    Per branch (arrays with a leading branch axis): ``branch_s`` = (s1b, s2b), ``branch_h`` = (h11, h12, h22),
    the spring's stresses and second derivatives in its own log-strains.
    ``lock`` is the largest I/J over all springs (1 means locked)."""

    W: np.ndarray
    S: tuple
    H: tuple
    branch_s: tuple
    branch_h: tuple
    lock: np.ndarray

    @classmethod
    def of_arrays(cls, point, branch, second: bool) -> "PointResponse":
        """From :func:`response_kernel`'s output arrays (views, not copies)."""
        pt, br = point, branch
        if second:
            return cls(pt[0], (pt[1], pt[2]), (pt[4], pt[5], pt[6]), (br[0], br[1]), (br[2], br[3], br[4]), pt[3])
        return cls(pt[0], (pt[1], pt[2]), None, (br[0], br[1]), None, pt[3])


def response(material: Material, l1, l2, zeta1=None, zeta2=None, phi: float = 0.0,
             second: bool = True) -> PointResponse:
    """W_hat = W - (phi^2/2) l1^2 l2^2 and its derivatives (docs/model.md: paper 2.8-2.11).

    ``zeta1, zeta2`` are the dashpot log-stretches, shape (n_branches, n_points) (None: all zero).
    ``second=False`` leaves out the second derivatives (``H`` and ``branch_h`` are None): residuals need
    only stresses. Each spring is a Gent spring in its own log-strains e_i - zeta_i, evaluated from
    the squared elastic stretches l_i^2 exp(-2 zeta_i) (one compiled pass over the points)."""
    l1, l2 = np.broadcast_arrays(np.asarray(l1, dtype=float), np.asarray(l2, dtype=float))
    shape = l1.shape
    n = l1.size
    nb = material.n_branches
    z1 = _branch_field(zeta1, nb, n)
    z2 = _branch_field(zeta2, nb, n)
    shares, jlims = material.branch_arrays()
    point = np.empty((7 if second else 4, n))
    branch = np.empty((5 if second else 2, nb, n))
    response_kernel(np.ascontiguousarray(l1).ravel(), np.ascontiguousarray(l2).ravel(), z1, z2,
                     float(material.k), float(material.jlim), shares, jlims, float(phi), second, point, branch)
    if len(shape) != 1:
        point = point.reshape((point.shape[0],) + shape)
        branch = branch.reshape((branch.shape[0], nb) + shape)
    return PointResponse.of_arrays(point, branch, second)


def _branch_field(zeta, nb: int, n: int) -> np.ndarray:
    if zeta is None:
        return np.zeros((nb, n))
    return np.ascontiguousarray(np.asarray(zeta, dtype=float).reshape(nb, n))


@njit(cache=True)
def response_kernel(l1, l2, z1, z2, k, jlim, shares, jlims, phi, second, point, branch):
    """``response`` over points j: point[0..3] = W_hat, S1, S2, lock (+ H11, H12, H22 in point[4..6] with
    ``second``); branch[0..1] = (s1b, s2b) (+ h11b, h12b, h22b in branch[2..4])."""
    nb = shares.size
    ph2 = phi * phi
    for j in range(l1.size):
        L1 = l1[j] * l1[j] if l1[j] > 0.0 else np.nan
        L2 = l2[j] * l2[j] if l2[j] > 0.0 else np.nan
        W = S1 = S2 = H11 = H12 = H22 = lock = 0.0
        for b in range(-1, nb):  # the equilibrium spring (b = -1, when k > 0), then each branch
            if b < 0:
                if k <= 0.0:
                    continue
                a1, a2, mu, jl = L1, L2, k, jlim
            else:
                a1, a2, mu, jl = L1 * np.exp(-2.0 * z1[b, j]), L2 * np.exp(-2.0 * z2[b, j]), shares[b], jlims[b]
            w, s1, s2, h11, h12, h22, g = gent_point(a1, a2, mu, jl)
            W += w
            S1 += s1
            S2 += s2
            v = 1.0 - g
            if lock == lock and not v <= lock:  # np.maximum: a NaN stays
                lock = v
            if b >= 0:
                branch[0, b, j] = s1
                branch[1, b, j] = s2
            if second:
                H11 += h11
                H12 += h12
                H22 += h22
                if b >= 0:
                    branch[2, b, j] = h11
                    branch[3, b, j] = h12
                    branch[4, b, j] = h22
        # ideal dielectric with the battery: -(phi^2/2) exp(2 e1 + 2 e2)
        el = ph2 * (L1 * L2)
        point[0, j] = W - 0.5 * el
        point[1, j] = S1 - el
        point[2, j] = S2 - el
        point[3, j] = lock
        if second:
            point[4, j] = H11 - 2.0 * el
            point[5, j] = H12 - 2.0 * el
            point[6, j] = H22 - 2.0 * el


def check_admissible(l1, l2, resp: PointResponse) -> None:
    """Raise InadmissibleState, loudly, for non-positive stretches or a state at/past a Gent lock."""
    if np.any(~(np.asarray(l1) > 0)) or np.any(~(np.asarray(l2) > 0)):
        raise InadmissibleState("non-positive stretch")
    if np.any(~np.isfinite(resp.W)) or np.any(resp.lock >= 1.0):
        raise InadmissibleState(f"Gent lock reached (max I/J = {np.nanmax(resp.lock):.4f})")


@njit(cache=True)
def dashpot_rate(s_own, s_other, viscosity):
    """d zeta_i / dt of a branch's dashpot (paper 2.12-2.14 in log form): (s_i - s_j / 2) / (3 eta), from the
    branch spring's stresses in the dashpot's direction and the other; scalars (the DAE residual's kernel) or
    arrays that broadcast (:func:`dashpot_rates`)."""
    return (s_own - 0.5 * s_other) / (3.0 * viscosity)


def dashpot_rates(material: Material, resp: PointResponse):
    """d zeta/dt per branch and cell (:func:`dashpot_rate`); returns (r1, r2), each (nb, n)."""
    s1, s2 = resp.branch_s
    eta = np.array([b.viscosity for b in material.branches]).reshape((-1,) + (1,) * (s1.ndim - 1))
    return dashpot_rate(s1, s2, eta), dashpot_rate(s2, s1, eta)


def dissipation(material: Material, resp: PointResponse) -> np.ndarray:
    """Dissipation rate per reference volume, summed over branches (>= 0)."""
    s1, s2 = resp.branch_s
    eta = np.array([b.viscosity for b in material.branches]).reshape((-1,) + (1,) * (s1.ndim - 1))
    return np.sum((s1 * s1 - s1 * s2 + s2 * s2) / (3.0 * eta), axis=0)

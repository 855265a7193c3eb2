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
    e1 = np.asarray(e1, dtype=float)
    e2 = np.asarray(e2, dtype=float)
    return _gent_squared(np.exp(2.0 * e1), np.exp(2.0 * e2), mu, jlim, True)


def _gent_squared(a1, a2, mu, jlim, second: bool):
    """``gent`` from the squared stretches a_i = exp(2 e_i) (the form response() has at hand: no log/exp
    round trip for the equilibrium spring); ``second=False`` skips the second derivatives (returns None)."""
    c = 1.0 / (a1 * a2)
    g = 1.0 - (a1 + a2 + c - 3.0) / jlim
    with np.errstate(invalid="ignore", divide="ignore"):
        gpos = g if np.all(g > 0.0) else np.where(g > 0.0, g, np.nan)
        r = mu / gpos
        W = (-0.5 * mu * jlim) * np.log(gpos)
        d1 = a1 - c
        d2 = a2 - c
        s1 = r * d1
        s2 = r * d2
        h = None
        if second:
            q = (2.0 / jlim) * r / gpos
            r2 = 2.0 * r
            h = (r2 * (a1 + c) + q * d1 * d1, r2 * c + q * d1 * d2, r2 * (a2 + c) + q * d2 * d2)
    return W, (s1, s2), h, g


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


def response(material: Material, l1, l2, zeta1=None, zeta2=None, phi: float = 0.0,
             second: bool = True) -> PointResponse:
    """W_hat = W - (phi^2/2) l1^2 l2^2 and its derivatives (docs/model.md: paper 2.8-2.11).

    ``zeta1, zeta2`` are the dashpot log-stretches, shape (n_branches, n_points) (None: all zero).
    ``second=False`` leaves out the second derivatives (``H`` and ``branch_h`` are None): residuals need
    only stresses. Each spring is a Gent spring in its own log-strains e_i - zeta_i, evaluated from
    the squared elastic stretches l_i^2 exp(-2 zeta_i)."""
    l1 = np.asarray(l1, dtype=float)
    l2 = np.asarray(l2, dtype=float)
    L1, L2 = l1 * l1, l2 * l2
    if not (np.all(l1 > 0) and np.all(l2 > 0)):
        L1 = np.where(l1 > 0, L1, np.nan)
        L2 = np.where(l2 > 0, L2, np.nan)
    nb = material.n_branches
    shape = l1.shape
    W, S1, S2, lock = np.zeros(shape), np.zeros(shape), np.zeros(shape), np.zeros(shape)
    H = [np.zeros(shape) for _ in range(3)] if second else None
    bs1, bs2 = np.empty((nb,) + shape), np.empty((nb,) + shape)
    bh = [np.empty((nb,) + shape) for _ in range(3)] if second else None
    springs = [(L1, L2, material.k, material.jlim, None)] if material.k > 0.0 else []
    for b, br in enumerate(material.branches):
        a1 = L1 if zeta1 is None else L1 * np.exp(-2.0 * zeta1[b])
        a2 = L2 if zeta2 is None else L2 * np.exp(-2.0 * zeta2[b])
        springs.append((a1, a2, br.share, br.jlim, b))
    for a1, a2, mu, jlim, b in springs:  # a handful of springs, never a loop over cells
        w, (s1, s2), h, g = _gent_squared(a1, a2, mu, jlim, second)
        W += w
        S1 += s1
        S2 += s2
        np.maximum(lock, 1.0 - g, out=lock)
        if b is not None:
            bs1[b], bs2[b] = s1, s2
        if second:
            for i in range(3):
                H[i] += h[i]
                if b is not None:
                    bh[i][b] = h[i]
    # ideal dielectric with the battery: -(phi^2/2) exp(2 e1 + 2 e2)
    el = (phi * phi) * (L1 * L2)
    W -= 0.5 * el
    S1 -= el
    S2 -= el
    if second:
        for acc in H:
            acc -= 2.0 * el
        return PointResponse(W, (S1, S2), tuple(H), (bs1, bs2), tuple(bh), lock)
    return PointResponse(W, (S1, S2), None, (bs1, bs2), None, lock)


def check_admissible(l1, l2, resp: PointResponse) -> None:
    """Raise InadmissibleState, loudly, for non-positive stretches or a state at/past a Gent lock."""
    if np.any(~(np.asarray(l1) > 0)) or np.any(~(np.asarray(l2) > 0)):
        raise InadmissibleState("non-positive stretch")
    if np.any(~np.isfinite(resp.W)) or np.any(resp.lock >= 1.0):
        raise InadmissibleState(f"Gent lock reached (max I/J = {np.nanmax(resp.lock):.4f})")


def dashpot_rates(material: Material, resp: PointResponse):
    """d zeta/dt per branch and cell (paper 2.12-2.14 in log form); returns (r1, r2), each (nb, n)."""
    s1, s2 = resp.branch_s
    eta = np.array([b.viscosity for b in material.branches]).reshape((-1,) + (1,) * (s1.ndim - 1))
    r1 = (s1 - 0.5 * s2) / (3.0 * eta)
    r2 = (s2 - 0.5 * s1) / (3.0 * eta)
    return r1, r2


def dissipation(material: Material, resp: PointResponse) -> np.ndarray:
    """Dissipation rate per reference volume, summed over branches (>= 0)."""
    s1, s2 = resp.branch_s
    eta = np.array([b.viscosity for b in material.branches]).reshape((-1,) + (1,) * (s1.ndim - 1))
    return np.sum((s1 * s1 - s1 * s2 + s2 * s2) / (3.0 * eta), axis=0)

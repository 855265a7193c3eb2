"""Equilibria at frozen dashpots: the potential G, Newton, descent (landing), stability and Morse index.

At frozen xi the shape is a stationary point of G(q) = F(q) + Pi(V(q)) (SPEC 1). Its Hessian is
K + gamma dV dV^T with K = Hess F - p Hess V and gamma = -dp/dV (0 under pressure control).
Stability: that Hessian positive definite. The snap-through indicator is its smallest eigenvalue in the
metric of the lumped reference area M (grid independent): K v + gamma u (u.v) = mu M v.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dgbsv as _dgbsv

from dedae.material import InadmissibleState
from dedae.membrane import Membrane


class NoConvergence(RuntimeError):
    pass


@dataclass
class Frozen:
    """The equilibrium problem at frozen dashpot log-stretches (zeta1, zeta2), voltage phi and a gas."""

    membrane: Membrane
    gas: object  # FixedAir or Pressure
    phi: float = 0.0
    zeta1: np.ndarray | None = None
    zeta2: np.ndarray | None = None

    # ------------------------------------------------------------------ values
    def potential(self, q) -> float:
        """G = F + Pi(V); +inf outside the admissible set (so descent never leaves it)."""
        mem = self.membrane
        kin = mem.kinematics(q)
        if np.any(kin.l2 <= 0) or np.any(kin.l1 <= 0):
            return np.inf
        F = mem.energy(q, self.zeta1, self.zeta2, self.phi)
        return self._total(F, mem.volume(q))

    def potential_of(self, ct) -> float:
        """G from cell terms already evaluated at the state (no second evaluation)."""
        return self._total(float(np.sum(self.membrane.weight * ct.resp.W)), ct.volume)

    def _total(self, F: float, V: float) -> float:
        if not np.isfinite(F):
            return np.inf
        if getattr(self.gas, "chamber_volume", None) is not None and V + self.gas.chamber_volume <= 0:
            return np.inf
        return F + self.gas.potential(V)

    def terms(self, q, hessian=True):
        """Gradient of G, the local blocks of K, u = dV/dq, gamma, p, V (all exact)."""
        mem = self.membrane
        ct = mem.cell_terms(q, self.zeta1, self.zeta2, self.phi, hessian=hessian)
        if np.any(~np.isfinite(ct.grad)):
            raise InadmissibleState("Gent lock or non-positive stretch")
        V = ct.volume
        p = float(self.gas.pressure(V))
        u = mem.assemble_vector(ct.vgrad)
        g = mem.assemble_vector(ct.grad) - p * u
        K = None if not hessian else ct.hess - p * ct.vhess
        return g, K, u, self.gas.stiffness(V), p, V, ct

    def scaled_residual(self, g) -> float:
        """max |g_i / m_i|: out-of-balance force per reference area (a stress)."""
        return float(np.max(np.abs(g / self.membrane.mass)))

    def balanced(self, g, ct, tol: float) -> bool:
        """Force balance to ``tol`` relative to the stress level: the gradient's roundoff grows with the
        stresses (the Gent-stiffened branch carries sigma ~ 500), so an absolute test cannot be met there."""
        return self.scaled_residual(g) < tol * max(1.0, float(np.max(np.abs(ct.resp.S))))

    # ------------------------------------------------------------------ linear algebra
    def bordered(self, K_local, u, gamma, last_row=None, corner: float = 1.0):
        """[[K, -u], [gamma u^T, 1]]: the Newton matrix with the pressure as an extra unknown
        (nonsingular exactly when K + gamma u u^T is). ``last_row``/``corner`` replace the gas row, as the
        arclength condition of a continuation does."""
        mem = self.membrane
        n = mem.n
        rows = np.concatenate([mem.h_rows, np.arange(n), np.full(n, n), [n]])
        cols = np.concatenate([mem.h_cols, np.full(n, n), np.arange(n), [n]])
        border = gamma * u if last_row is None else last_row
        vals = np.concatenate([mem.hessian_values(K_local), -u, border, [corner]])
        return sp.csc_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))

    def indicator(self, K_local, u, gamma) -> float:
        """Smallest eigenvalue of M^-1/2 (K + gamma u u^T) M^-1/2 (SPEC 1: the snap-through indicator).

        The rank-one term is handled exactly by the secular equation 1 + gamma u^T (K - mu I)^-1 u = 0,
        whose root lies between K's two smallest eigenvalues; every evaluation is one banded solve."""
        mem = self.membrane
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

    def morse_index(self, K_local) -> int:
        """Negative eigenvalues of the pressure-controlled Hessian K (Sylvester inertia of a banded matrix)."""
        ab = self.membrane.banded_upper(K_local)
        neg = sla.eigvals_banded(ab, lower=False, select="v", select_range=(-1e300, 0.0))
        return int(len(neg))

    def soft_mode(self, K_local, u, gamma) -> np.ndarray:
        """Eigenvector of the smallest eigenvalue of K + gamma u u^T (dense: used once per snap only)."""
        d = 1.0 / np.sqrt(self.membrane.mass)
        A = (self.membrane.sparse(K_local).toarray() + gamma * np.outer(u, u)) * d[:, None] * d[None, :]
        w, v = sla.eigh(A, subset_by_index=[0, 0])
        return v[:, 0] * d

    # ------------------------------------------------------------------ solvers
    def newton(self, q0, tol=1e-10, max_iter=40) -> np.ndarray:
        """Newton on grad G = 0 (any equilibrium, stable or not), with step halving to stay admissible."""
        q = np.array(q0, dtype=float)
        n = self.membrane.n
        for _ in range(max_iter):
            g, K, u, gamma, p, V, ct = self.terms(q)
            if self.balanced(g, ct, tol):
                return q
            A = self.bordered(K, u, gamma)
            try:
                step = spla.spsolve(A, np.concatenate([-g, [0.0]]))[:n]
            except Exception as exc:  # singular matrix
                raise NoConvergence(str(exc)) from exc
            if not np.all(np.isfinite(step)):
                raise NoConvergence("singular Newton matrix")
            if np.max(np.abs(step)) < 1e-12 * max(1.0, np.max(np.abs(q))):
                return q + step
            t = 1.0
            for _ in range(30):
                trial = q + t * step
                if np.isfinite(self.potential(trial)):
                    break
                t *= 0.5
            else:
                raise NoConvergence("no admissible Newton step")
            q = trial
        g, _, _, _, _, _, ct = self.terms(q, hessian=False)
        if self.balanced(g, ct, 100 * tol):
            return q
        raise NoConvergence(f"Newton did not converge (residual {self.scaled_residual(g):.2e})")

    def descend(self, q0, push=None, tol=1e-10, max_iter=2000, V_max=np.inf):
        """Minimise G from q0 (a modified Newton / Levenberg-Marquardt descent, G never increases).

        ``push`` (a direction) is tried first, with backtracking, to leave a marginal state along its soft
        mode. Returns (q, iterations). Raises NoConvergence if no minimum is found below the Gent lock or
        the volume passes V_max (a runaway)."""
        mem = self.membrane
        q = np.array(q0, dtype=float)
        G = self.potential(q)
        if not np.isfinite(G):
            raise InadmissibleState("descent started from an inadmissible state")
        if push is not None:
            t = 1.0
            while t > 1e-6:
                trial = q + t * push
                Gt = self.potential(trial)
                if Gt < G:
                    q, G = trial, Gt
                    break
                t *= 0.5
        tau = 0.0
        m = mem.mass
        for it in range(max_iter):
            g, K, u, gamma, p, V, _ = self.terms(q)
            if V > V_max:
                raise NoConvergence(f"runaway: V = {V:.4g} passed {V_max:.4g}")
            res = self.scaled_residual(g)
            if res < tol:
                return q, it
            ab = mem.banded_upper(K)
            accepted = False
            for _ in range(60):
                abt = ab.copy()
                abt[3] += tau * m
                try:
                    cb = sla.cholesky_banded(abt, lower=False, check_finite=False)
                except np.linalg.LinAlgError:
                    tau = max(4.0 * tau, 1e-4)
                    continue
                y = sla.cho_solve_banded((cb, False), -g, check_finite=False)
                if gamma > 0:
                    w = sla.cho_solve_banded((cb, False), u, check_finite=False)
                    y = y - w * (gamma * (u @ y) / (1.0 + gamma * (u @ w)))
                if tau == 0.0 and np.max(np.abs(y)) < 1e-12 * max(1.0, np.max(np.abs(q))):
                    return q, it  # a Newton step at roundoff level on a positive-definite Hessian
                trial = q + y
                Gt = self.potential(trial)
                # near convergence G's change drowns in roundoff: then judge by the residual instead
                tiny = abs(float(g @ y)) < 1e-13 * max(1.0, abs(G))
                if np.isfinite(Gt) and (Gt <= G + 1e-4 * float(g @ y) or
                                        (tiny and self.scaled_residual(self.terms(trial, hessian=False)[0]) < res)):
                    q, G = trial, Gt
                    tau = tau / 8.0 if tau > 1e-10 else 0.0
                    accepted = True
                    break
                tau = max(4.0 * tau, 1e-4)
            if not accepted:
                # no decrease possible at machine precision: accept if nearly balanced
                if res < 1e3 * tol:
                    return q, it
                raise NoConvergence(f"descent stalled (residual {res:.2e})")
        raise NoConvergence("descent: too many iterations")

    def state(self, q) -> dict:
        """Scalars describing an equilibrium: V, p, pole stretch, indicator, Morse index, convexity, slack."""
        g, K, u, gamma, p, V, ct = self.terms(q)
        return {"V": V, "p": p, "phi": self.phi, "pole_stretch": self.membrane.pole_stretch(q),
                "stability": self.indicator(K, u, gamma), "morse_index": self.morse_index(K),
                "convex": self.membrane.is_convex(q), "slack": bool(np.min(ct.resp.S[0]) <= 0.0),
                "lock": float(np.max(ct.resp.lock)), "potential": self.potential(q)}


def inflate(membrane: Membrane, p0: float, phi: float = 0.0, zeta1=None, zeta2=None, steps: int = 24,
            V_max: float = np.inf, on_jump=None):
    """Inflate the flat membrane to pressure p0 (pump, pressure control) through stable states.

    Continuation in p from a spherical cap sized by the Foeppl-Hencky law (pole height ~ 0.66 (p/E)^(1/3),
    E = 3); each step is a descent from the previous state, so a snap during inflation is followed.
    Returns (q, jumped) where ``jumped`` says whether the volume jumped on the way; ``on_jump(p_prev, q_prev,
    p, q)`` is called at each jump. A volume above V_max raises NoConvergence (a runaway)."""
    from dedae.loading import Pressure

    p_start = min(0.02, 0.5 * p0)
    q = membrane.grid.cap(0.66 * (p_start / 3.0) ** (1.0 / 3.0))
    pressures = np.geomspace(p_start, p0, steps)
    jumped = False
    V_prev = p_prev = None
    for p in pressures:
        prob = Frozen(membrane, Pressure(float(p)), phi, zeta1, zeta2)
        q_prev = q
        q, _ = prob.descend(q, V_max=V_max)
        V = membrane.volume(q)
        if V_prev is not None and V > 3.0 * V_prev + 1.0:
            jumped = True
            if on_jump is not None:
                on_jump(float(p_prev), q_prev, float(p), q)
        V_prev, p_prev = V, p
    return q, jumped

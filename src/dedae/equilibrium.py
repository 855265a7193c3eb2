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
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import dgbsv as _dgbsv

from dedae.material import InadmissibleState
from dedae.membrane import Membrane


class NoConvergence(RuntimeError):
    pass


class Runaway(NoConvergence):
    """A descent whose volume passed its V_max: no stable state below it (the run's runaway)."""


#: _inverse_iteration's answer when its shift is certified but it did not converge within max_iter
SLOW = "slow"


@dataclass
class IndicatorWarmStart:
    """The last smallest eigenpair of a trajectory (mutable, one per run): the warm start of
    :meth:`Frozen.indicator`. ``fast``/``exact`` count the evaluations of each kind (bench statistics)."""

    value: float = np.nan
    vector: np.ndarray | None = None
    change: float = 0.0  # |change| of the value at the last warm evaluation: sizes the next shift
    fast: int = 0
    exact: int = 0

    def reset(self) -> None:
        self.value, self.vector, self.change = np.nan, None, 0.0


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
        border = gamma * u if last_row is None else last_row
        return self.membrane.bordered_csc(K_local, -u, border, corner)

    def indicator(self, K_local, u, gamma, warm: IndicatorWarmStart | None = None) -> float:
        """Smallest eigenvalue of M^-1/2 (K + gamma u u^T) M^-1/2 (SPEC 1: the snap-through indicator).

        Without ``warm``: the banded eigensolver and the secular equation (:meth:`indicator_exact`).
        With ``warm`` (the eigenpair of the previous state of a trajectory): certified shifted inverse
        iteration (:meth:`_indicator_warm`), O(N) per call where the banded eigensolver is O(N^2) in
        scipy (it allocates an N x N work matrix); the same eigenvalue to ~1e-10 relative. Any doubt
        (no certified shift, slow convergence) falls back to the exact path, which also seeds ``warm``."""
        if warm is None:
            return self.indicator_exact(K_local, u, gamma)
        if warm.vector is not None and len(warm.vector) == self.membrane.n and np.isfinite(warm.value):
            lam = self._indicator_warm(K_local, u, gamma, warm)
            if lam is not None:
                warm.fast += 1
                return lam
        lam, vec = self._exact_pair(K_local, u, gamma)
        warm.exact += 1
        if vec is not None:
            warm.value, warm.vector = lam, vec
        else:
            warm.reset()
        return lam

    def _exact_pair(self, K_local, u, gamma):
        """The exact smallest eigenvalue and its unit eigenvector of M^-1/2 (K + gamma u u^T) M^-1/2 (None if
        inverse iteration shifted just below the value does not confirm it to 1e-8)."""
        lam = self.indicator_exact(K_local, u, gamma)
        shift = lam - 1e-3 * max(abs(lam), 1e-6)
        found = self._inverse_iteration(K_local, u, gamma, shift, np.ones(self.membrane.n), lam)
        if isinstance(found, tuple) and abs(found[0] - lam) <= 1e-8 * max(1.0, abs(lam)):
            return lam, found[1]
        return lam, None

    def _shifted(self, K_local, shift):
        """M^-1/2 K M^-1/2 - shift (CSC) and its no-pivot LU: the LDL^T factorisation, whose pivots
        give the inertia (Sylvester), and whose solves give the inverse iteration."""
        mem = self.membrane
        B = mem.scaled_csc(K_local, shift)
        lu = spla.splu(B, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        if not np.array_equal(lu.perm_r, mem.identity_perm):  # a pivot was exchanged: no inertia
            raise np.linalg.LinAlgError("pivoting in the shifted factorisation")
        return B, lu

    def _inverse_iteration(self, K_local, u, gamma, shift, v0, guess, max_iter: int = 25):
        """Smallest eigenpair of A = M^-1/2 (K + gamma u u^T) M^-1/2 by inverse iteration with a shift
        certified below it: A - shift is positive definite (Haynsworth inertia of the bordered matrix:
        neg(A - s) = neg(B) - 1 + [1 + gamma u^T B^-1 u > 0], B = K - s, gamma > 0), so the iteration
        converges to the smallest eigenvalue and to no other. Returns (value, unit vector); None when the
        shift is not certified, SLOW when it is but max_iter iterations did not converge."""
        mem = self.membrane
        d = 1.0 / np.sqrt(mem.mass)
        try:
            B, lu = self._shifted(K_local, shift)
        except (RuntimeError, np.linalg.LinAlgError):
            return None
        neg = int(np.count_nonzero(lu.U.diagonal() < 0.0))
        ut = u * d
        if gamma > 0.0:
            w = lu.solve(ut)
            s = 1.0 + gamma * float(ut @ w)
            if not np.isfinite(s) or s == 0.0:
                return None
            neg += -1 + (1 if s > 0.0 else 0)
        if neg != 0:
            return None  # the shift is not below the smallest eigenvalue

        def apply(x):
            Ax = B @ x + shift * x
            return Ax + (gamma * float(ut @ x)) * ut if gamma > 0.0 else Ax

        def solve(x):
            y = lu.solve(x)
            return y - w * (gamma * float(ut @ y) / s) if gamma > 0.0 else y  # Sherman-Morrison

        x = v0 / np.linalg.norm(v0)
        scale = max(abs(guess), 1.0)
        for _ in range(max_iter):
            x = solve(x)
            x /= np.linalg.norm(x)
            Ax = apply(x)
            theta = float(x @ Ax)
            r = float(np.linalg.norm(Ax - theta * x))
            # |theta - lambda_1| <= r^2 / gap: r = 1e-5 |theta| is ~1e-10 relative for gaps O(|theta|)
            if r <= 1e-5 * max(abs(theta), 1e-4 * scale):
                return theta, x
        return SLOW

    def _indicator_warm(self, K_local, u, gamma, warm: IndicatorWarmStart):
        """The smallest eigenvalue from the previous eigenpair: shift a margin below the previous value
        (widened until the inertia certifies it), inverse iteration from the previous vector. A tight shift
        converges in a few iterations (rate (lambda_1 - shift) / (lambda_2 - shift)); a failed certificate
        costs one factorisation only; a certified shift that converges slowly goes to the exact path at once
        (a wider margin would only slow it further)."""
        prev = warm.value
        margin = max(0.01 * abs(prev), 2.0 * warm.change, 1e-8 * max(1.0, abs(prev)))
        for _ in range(6):
            out = self._inverse_iteration(K_local, u, gamma, prev - margin, warm.vector, prev, max_iter=10)
            if out is SLOW:
                return None
            if out is not None:
                warm.change = abs(out[0] - prev)
                warm.value, warm.vector = out
                return out[0]
            margin *= 8.0
        return None

    def indicator_exact(self, K_local, u, gamma) -> float:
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
        """Eigenvector of the smallest eigenvalue of K + gamma u u^T in the metric M (used once per snap).

        The eigenvalue from the banded path, the vector by inverse iteration shifted just below it
        (O(N)); the dense eigensolver (O(N^3)) only if that fails."""
        d = 1.0 / np.sqrt(self.membrane.mass)
        _, vec = self._exact_pair(K_local, u, gamma)
        if vec is not None:
            return vec * d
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
        polished = False
        best_res, best_it = np.inf, 0
        for it in range(max_iter):
            g, K, u, gamma, p, V, ct = self.terms(q)
            if V > V_max:
                raise Runaway(f"runaway: V = {V:.4g} passed {V_max:.4g}")
            res = self.scaled_residual(g)
            if res < tol:
                return q, it
            if res < 0.5 * best_res:
                best_res, best_it = res, it
            elif it - best_it > 50 and res < 1e3 * tol:
                return q, it  # balanced to the residual's roundoff floor, no progress for 50 iterations
            if not polished and gamma > 0 and res < 1e-4 * max(1.0, float(np.max(np.abs(ct.resp.S)))):
                # near a minimum held by the gas (K indefinite, K + gamma u u^T not) the damped steps
                # below converge only linearly and can stall at G's roundoff (S1 at N = 400): finish by
                # Newton, kept when it lands on a stable state without raising G
                polished = True
                try:
                    qn = self.newton(q, tol=tol)
                    _, Kn, un, gam_n, _, _, ct_n = self.terms(qn)
                    Gn = self.potential_of(ct_n)
                    if Gn <= G + 1e-12 * max(1.0, abs(G)) and self.indicator_exact(Kn, un, gam_n) > 0:
                        return qn, it
                except (NoConvergence, InadmissibleState):
                    pass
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
                if tau == 0.0 and (np.max(np.abs(y)) < 1e-12 * max(1.0, np.max(np.abs(q)))
                                   or abs(float(g @ y)) < 1e-20 * max(1.0, abs(G))):
                    # a Newton step on a positive-definite Hessian at roundoff level, or one whose predicted
                    # decrease of G is 1e-4 of G's own rounding: the residual's floor on a fine grid (N = 613:
                    # 6e-10) is above tol, and the steps after this one only random-walk on G's roundoff
                    return q, it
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
        q, _ = prob.descend(q, V_max=V_max, max_iter=10000)  # a snap here is a long descent, as a landing
        V = membrane.volume(q)
        if V_prev is not None and V > 3.0 * V_prev + 1.0:
            jumped = True
            if on_jump is not None:
                on_jump(float(p_prev), q_prev, float(p), q)
        V_prev, p_prev = V, p
    return q, jumped

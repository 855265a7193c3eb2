"""The paper's method, independently: shooting from the pole along X (paper section 2, eqs. 2.1-2.19).

An independent cross-check of the finite-difference membrane (membrane.py); only the constitutive law
(material.gent_point in the compiled shots, material.response and material.dashpot_rates for the dashpot
rates; Springs restates the law in numpy for the fields along X, tested against it) is shared.

The shots are compiled (shooting_kernels: numba, DOP853 with scipy's step control, the l1 Newton, the spline
of the dashpot field, the pole series); the Newton on (lam, p) and the time stepping are Python.

State along X, per trajectory: (x, z, theta, T, V) with the meridional force T = X sigma1 / l1
(= sigma1 h x with h = 1 / (l1 l2): the force per radian of the parallel circle, the bracket of the paper's
2.5, 2.6 without cos/sin theta). z decreases from the pole, theta is the tangent's angle below the horizontal.
The force balance in the conservative form of docs/model.md (the paper's 2.5, 2.6 combined; also the
Euler-Lagrange equations of the potential G, whose z equation integrates to T sin(theta) = p x^2 / 2):

    x' = l1 cos(theta),  z' = -l1 sin(theta)                                     (paper 2.1, 2.2)
    T' = sigma2 cos(theta) / l2                                                  (docs/model.md, from 2.5, 2.6)
    theta' = (p x l1 - sigma2 sin(theta) / l2) / T                                (paper 2.15)
    V' = pi x^2 l1 sin(theta)                                                    (enclosed volume)

with l2 = x / X (paper 2.4) and l1 recovered at every point from T / X = sigma1 / l1 = dW_hat/dl1 at the
local dashpot stretches xi(X) (a scalar Newton per trajectory and point, compiled in shooting_kernels).
Because l1 is recovered from T rather than integrated from the paper's eq. (2.16), the terms
-X (d(sigma1/l1)/dxi1 xi1' + d(sigma1/l1)/dxi2 xi2') that the printed (2.16) omits (docs/model.md,
"Where the printed equations are incomplete") are present automatically: T' does not involve xi'.

Pole series (X -> 0, theta(0) = 0, eq. 2.17): l1 = l2 = lam (the pole stretch), x = lam X,
theta = a X, T = X sigma1(lam, lam) / lam, z = z0 - lam a X^2 / 2, V = pi lam^3 a X^4 / 4, all to a
relative O(X^2), where the limit of (paper 2.15) gives a = p lam^3 / (sigma1 + sigma2) at the pole
(a = p lam^3 / (2 sigma) for the isotropic pole: the pole's curvature a / lam is that of a sphere,
p = 2 sigma h / r). The integration starts at X = eps ~ 0.1 sqrt(rtol), so the start's error
(relative eps^2) stays below the integration tolerance.

Boundary conditions at the clamp: x(1) = 1 (paper 2.17), and z is shifted so that z(1) = 0. The
unknowns are the pole stretch lam and, depending on the load, the pressure p:
* pressure control: lam from x(1) = 1 at given p;
* a p-V curve: p from x(1) = 1 at given lam (passes pressure folds, where lam is monotone);
* fixed air: (lam, p) from x(1) = 1 and (p + p_atm)(V + Vc)^kappa = C (paper 2.19);
* volume control: (lam, p) from x(1) = 1 and V = V*.
Each Newton iteration integrates the base trajectory and one perturbed trajectory per unknown *together*
(one compiled shot, shared adaptive steps), so the finite-difference Jacobian is free of step-selection
noise (internal numerical differentiation).

Time (the paper's approach, after eq. 2.18): the dashpot log-stretches zeta = ln xi live on M nodes in X,
interpolated by a cubic spline that is even at the pole (zero slope at X = 0); the dashpot ODEs
(paper 2.12-2.13, material.dashpot_rates) are advanced by an explicit adaptive Dormand-Prince 5(4) method
in t, and the shape is re-shot at every stage. A step whose stage has no equilibrium near the last one is
rejected; when such steps shrink below h_min the run has met a fold (the snap-through), and the landed
state is found at frozen xi by scanning the pole stretch towards larger V (``land``).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from dedae.bench import shooting_kernels as kern
from dedae.discrete.grid import Grid
from dedae.model.loading import FixedAir
from dedae.model.material import Material, dashpot_rates, response
from dedae.static.extrema import local_extrema, refine


class ShootingFailure(RuntimeError):
    """A trajectory left the admissible set (slack: T <= 0, Gent lock, no l1 for T) or Newton failed."""


# ====================================================================== the dashpot field zeta(X)
class DashpotField:
    """zeta_1(X), zeta_2(X) per branch: a cubic spline through node values, even at the pole.

    ``nodes`` (M,) from 0 to 1; ``zeta1``, ``zeta2`` (n_branches, M). Zero slope at X = 0 (the field is a
    function of X^2 by symmetry), not-a-knot at X = 1. The spline's coefficients are linear in the node values:
    scipy's CubicSpline of the identity on these nodes is computed once per node set (``spline_basis``) and a
    field's coefficients are that basis applied to its values."""

    def __init__(self, nodes, zeta1, zeta2):
        self.nodes = np.asarray(nodes, dtype=float)
        z1 = np.atleast_2d(np.asarray(zeta1, dtype=float))
        z2 = np.atleast_2d(np.asarray(zeta2, dtype=float))
        self.nb = z1.shape[0]
        self.zeta1, self.zeta2 = z1, z2
        vals = np.concatenate([z1, z2]).T  # (M, 2 nb)
        basis = spline_basis(self.nodes)  # (4, M - 1, M)
        self.coef = np.ascontiguousarray(basis @ vals)  # (4, M - 1, 2 nb): the power basis per interval
        self.knots = self.nodes
        self.is_zero = self.nb == 0 or not (np.any(z1) or np.any(z2))

    @classmethod
    def zero(cls, material: Material):
        nodes = np.linspace(0.0, 1.0, 5)
        z = np.zeros((material.n_branches, len(nodes)))
        return cls(nodes, z, z)

    def at(self, X):
        """(zeta1, zeta2) at scalar or array X: each of shape (nb,) or (nb, len(X))."""
        Xa = np.atleast_1d(np.asarray(X, dtype=float))
        i = np.clip(np.searchsorted(self.knots, Xa, side="right") - 1, 0, len(self.knots) - 2)
        d = (Xa - self.knots[i])[:, None]
        c = self.coef[:, i, :]
        v = ((c[0] * d + c[1]) * d + c[2]) * d + c[3]  # (n, 2 nb)
        if np.ndim(X) == 0:
            return v[0, : self.nb], v[0, self.nb:]
        return v[:, : self.nb].T, v[:, self.nb:].T


_BASES: dict = {}


def spline_basis(nodes: np.ndarray) -> np.ndarray:
    """(4, M - 1, M): the coefficients of the even-at-the-pole, not-a-knot cubic spline through each unit vector
    of the M nodes (a field's spline is this basis applied to its node values; cached per node set)."""
    key = nodes.tobytes()
    if key not in _BASES:
        M = len(nodes)
        sp = CubicSpline(nodes, np.eye(M), axis=0, bc_type=((1, np.zeros(M)), "not-a-knot"))
        _BASES[key] = np.ascontiguousarray(sp.c)
    return _BASES[key]


class DenseShot:
    """The dense output of one compiled shot (scipy's DOP853 interpolant per step, shooting_kernels.dense_at):
    called at X (scalar or array) it returns the stacked state, (5 K,) or (5 K, len(X)), as OdeSolution does."""

    def __init__(self, ts, y_old, F):
        self.ts, self.y_old, self.F = ts, y_old, F

    def __call__(self, X):
        Xa = np.atleast_1d(np.asarray(X, dtype=float))
        n_steps = len(self.y_old)
        i = np.clip(np.searchsorted(self.ts, Xa, side="left") - 1, 0, n_steps - 1)
        x = ((Xa - self.ts[i]) / (self.ts[i + 1] - self.ts[i]))[:, None]
        y = np.zeros((len(Xa), self.y_old.shape[1]))
        for r, f in enumerate(self.F[i].transpose(1, 0, 2)[::-1]):  # Horner in x and 1 - x, as Dop853DenseOutput
            y += f
            y *= x if r % 2 == 0 else 1.0 - x
        y += self.y_old[i]
        return y[0] if np.ndim(X) == 0 else y.T


# ====================================================================== constitutive law at points
class Springs:
    """The material's Gent springs stacked on a leading axis, for the shooting's small vectors.

    The same law as material.gent / material.response (paper 2.8, 2.10, 2.11), written in squared stretches
    with every spring in one set of array operations, for ``fields`` (an equilibrium's state at many points);
    the shots use the compiled shooting_kernels.spring_stress on material.gent_point.
    tests/unit/bench/test_shooting.py checks both against material.response."""

    def __init__(self, material: Material):
        self.material = material
        mus = ([material.k] if material.k > 0 else []) + [b.share for b in material.branches]
        jl = ([material.jlim] if material.k > 0 else []) + [b.jlim for b in material.branches]
        self.mu = np.array(mus)[:, None]
        self.jlim = np.array(jl)[:, None]
        self.mu_flat, self.jlim_flat = np.ascontiguousarray(mus, dtype=float), np.ascontiguousarray(jl, dtype=float)
        self.eq = 1 if material.k > 0 else 0  # springs before the branches

    def ratios(self, z1, z2):
        """Per spring, exp(-2 zeta): spring b sees l_i^2 exp(-2 zeta_i) (the equilibrium spring: 1)."""
        nb = self.material.n_branches
        r1 = np.ones((len(self.mu),) + np.shape(z1)[1:])
        r2 = np.ones_like(r1)
        if nb:
            r1[self.eq:] = np.exp(-2.0 * np.asarray(z1))
            r2[self.eq:] = np.exp(-2.0 * np.asarray(z2))
        return r1.reshape(len(self.mu), -1), r2.reshape(len(self.mu), -1)

    def stress(self, l1, l2, r1, r2, phi):
        """sigma1, sigma2 (true stresses, paper 2.10, 2.11) and H11 = d sigma1 / d ln l1 at points."""
        q1, q2 = l1 * l1, l2 * l2
        a1, a2 = q1 * r1, q2 * r2
        c = 1.0 / (a1 * a2)
        g = 1.0 - (a1 + a2 + c - 3.0) / self.jlim
        g = np.where(g > 0.0, g, np.nan)
        m = self.mu / g
        d1 = a1 - c
        S1 = np.sum(m * d1, axis=0)
        S2 = np.sum(m * (a2 - c), axis=0)
        H11 = np.sum(2.0 * m * (a1 + c + d1 * d1 / (self.jlim * g)), axis=0)
        el = phi * phi * q1 * q2
        return S1 - el, S2 - el, H11 - 2.0 * el


def invert_l1(springs: Springs, w, l2, r1, r2, phi, guess, tol=1e-13, max_iter=50):
    """l1 with sigma1(l1, l2) / l1 = w (= T / X): safeguarded Newton, vectorised over the points.

    d(sigma1/l1)/dl1 = (H11 - sigma1) / l1^2 must stay positive (no loss of ellipticity); steps are capped
    at 20 % of l1, and an iterate at the Gent lock is pulled back halfway to the last admissible one.
    Returns (l1, sigma1, sigma2) at the accepted iterate (its error is below the last step, < tol l1)."""
    l1 = np.array(guess, dtype=float)
    good = None
    for _ in range(max_iter):
        S1, S2, H11 = springs.stress(l1, l2, r1, r2, phi)
        if not np.all(np.isfinite(S1)):
            if good is None:
                l1 = np.where(np.isfinite(S1), l1, 0.8 * l1)
            else:
                l1 = np.where(np.isfinite(S1), l1, 0.5 * (l1 + good))
            continue
        fp = (H11 - S1) / (l1 * l1)
        if np.any(fp <= 0):
            raise ShootingFailure("sigma1/l1 not increasing in l1 (loss of ellipticity)")
        step = (w - S1 / l1) / fp
        step = np.clip(step, -0.2 * l1, 0.2 * l1)
        if np.all(np.abs(step) < tol * l1):
            return l1, S1, S2
        good = l1
        l1 = l1 + step
    raise ShootingFailure("no l1 for the meridional force")


# ====================================================================== one shot
@dataclass(frozen=True)
class Shot:
    """The end of the trajectories of one shot (arrays over the stacked trajectories)."""

    x1: np.ndarray  # x(1)
    z1: np.ndarray  # z(1) - z(0): minus the pole height
    V: np.ndarray  # enclosed volume
    nfev: int
    sol: object  # DenseShot (dense output) or None
    h: np.ndarray | None = None  # the parameter perturbations of the stacked trajectories (set by Newton)


class Shooter:
    """Integrates the shape equations (module docstring) from the pole for given (lam, p) pairs."""

    def __init__(self, material: Material, phi: float = 0.0, field: DashpotField | None = None,
                 rtol: float = 1e-8):
        self.material = material
        self.springs = Springs(material)
        self.phi = float(phi)
        self.field = field if field is not None else DashpotField.zero(material)
        self.rtol = float(rtol)
        self.atol = 1e-3 * self.rtol
        self.eps = min(1e-3, 0.1 * np.sqrt(self.rtol))
        self.nfev = 0  # right-hand-side evaluations (each a vector over the stacked trajectories)
        self.shots = 0

    def _ratios(self, X):
        """Per-spring exp(-2 zeta(X)) (all ones without branches)."""
        if self.material.n_branches == 0:
            return self.springs.ratios((), ())
        return self.springs.ratios(*self.field.at(X))

    def pole_start(self, lam, p):
        """State (5, K) at X = eps from the pole series (module docstring; shooting_kernels.pole_start)."""
        lam = np.ascontiguousarray(np.atleast_1d(lam), dtype=float)
        p = np.ascontiguousarray(np.atleast_1d(p), dtype=float) * np.ones_like(lam)
        n_spr = len(self.springs.mu_flat)
        y0 = kern.pole_start(lam, p, self.eps, *self._kernel_args(), np.empty(n_spr), np.empty(n_spr),
                             np.empty(max(self.field.coef.shape[2], 1)))
        return y0.reshape(5, len(lam))

    def _kernel_args(self):
        """The springs and the dashpot spline as the compiled kernels read them (shooting_kernels)."""
        field = self.field
        return (self.springs.mu_flat, self.springs.jlim_flat, self.springs.eq, field.knots, field.coef,
                field.is_zero, self.phi * self.phi)

    def _l1_tol(self):
        return min(1e-10, max(1e-14, 1e-4 * self.rtol))

    def rhs_factory(self, p):
        """The right-hand side for K stacked trajectories (the compiled shooting_kernels.shape_rhs, the law of
        ``Springs.stress``; tests/unit/bench/test_shooting.py checks it against Springs and invert_l1).

        Each factory keeps its own secant history of l1 (a predictor for the Newton), as a shot does."""
        p = np.ascontiguousarray(p, dtype=float).ravel()
        K = len(p)
        args = self._kernel_args()
        tol = self._l1_tol()
        hist, nhist = np.zeros((K, 2, 2)), np.zeros(K, dtype=np.int64)
        n_spr = len(args[0])
        r1, r2, zv = np.empty(n_spr), np.empty(n_spr), np.empty(max(args[4].shape[2], 1))

        def rhs(X, y):
            out = np.empty(5 * K)
            status = kern.shape_rhs(float(X), np.ascontiguousarray(y, dtype=float), p, args[0], args[1], args[2],
                                    args[3], args[4], args[5], args[6], tol, hist, nhist, r1, r2, zv, out)
            if status != kern.OK:
                raise ShootingFailure(kern.MESSAGES[status])
            self.nfev += 1
            return out

        return rhs

    def shoot(self, lam, p, dense: bool = False) -> Shot:
        """Integrate the stacked trajectories (lam_k, p_k) from X = eps to 1 (one compiled DOP853 run,
        shooting_kernels.shoot_dop853)."""
        lam = np.atleast_1d(np.asarray(lam, dtype=float))
        p = np.ascontiguousarray(np.atleast_1d(np.asarray(p, dtype=float)) * np.ones_like(lam))
        self.shots += 1
        status, y, nfev, steps, ts, y_old, F = kern.shoot_dop853(
            lam, p, self.eps, 1.0, self.rtol, self.atol, *self._kernel_args(), self._l1_tol(), dense,
            kern.DOP853_A, kern.DOP853_B, kern.DOP853_C, kern.DOP853_E3, kern.DOP853_E5, kern.DOP853_D)
        self.nfev += nfev
        if status != kern.OK:
            raise ShootingFailure(kern.MESSAGES[status])
        yend = y.reshape(5, len(lam))
        sol = DenseShot(ts[: steps + 1], y_old[:steps], F[:steps]) if dense else None
        return Shot(yend[0], yend[1], yend[4], nfev, sol)

    def node_stretches(self, eq: "Equilibrium", X) -> tuple[np.ndarray, np.ndarray]:
        """l1, l2 of an equilibrium at the points X (the compiled ``fields``: what the dashpot rates need)."""
        sol = eq.sol
        return kern.node_stretches(sol.ts, sol.y_old, sol.F, len(sol.y_old), np.asarray(eq.weights, dtype=float),
                                   np.ascontiguousarray(X, dtype=float), self.eps, float(eq.lam),
                                   *self._kernel_args(), 1e-13)

    # ------------------------------------------------------------------ fields along X
    def profile(self, lam: float, p: float, X) -> dict:
        """x, z (z(1) = 0), theta, l1, l2, sigma1, sigma2 at the points X (X = 0 allowed: the pole)."""
        shot = self.shoot([lam], [p], dense=True)
        return self.fields(Equilibrium(lam, p, float(shot.V[0]), float(-shot.z1[0]), self.phi, 0, 1, 0, shot.sol), X)

    def fields(self, eq: "Equilibrium", X) -> dict:
        """The fields of an equilibrium (its dense solution's trajectories combined by eq.weights) at X."""
        lam, pole_height, V = eq.lam, eq.pole_height, eq.V
        X = np.asarray(X, dtype=float)
        Xi = np.clip(X, self.eps, 1.0)
        w = np.asarray(eq.weights)
        y = np.tensordot(eq.sol(Xi).reshape(5, len(w), -1), w, axes=([1], [0]))  # (5, n)
        x, z, th, T = y[0], y[1] + pole_height, y[2], y[3]
        pole = X < self.eps
        # inside the start interval use the series (the pole itself: l1 = l2 = lam)
        x = np.where(pole, lam * X, x)
        l2 = np.where(X > 0, x / np.where(X > 0, X, 1.0), lam)
        r1, r2 = self._ratios(X)
        w = np.where(X > 0, T / np.where(X > 0, X, 1.0), 0.0)
        lam_arr = np.full_like(X, lam)
        S1p, _, _ = self.springs.stress(lam_arr, lam_arr, r1, r2, self.phi)
        w = np.where(pole, S1p / lam, w)
        l1, S1, S2 = invert_l1(self.springs, w, l2, r1, r2, self.phi, l2.copy())
        return {"X": X, "x": x, "z": z, "theta": th, "l1": l1, "l2": l2, "sigma1": S1, "sigma2": S2,
                "V": V, "pole_height": pole_height}


# ====================================================================== equilibria (Newton on lam, p)
@dataclass(frozen=True)
class Equilibrium:
    """A shot equilibrium: pole stretch, pressure, volume, pole height; cost counters."""

    lam: float
    p: float
    V: float
    pole_height: float
    phi: float
    iterations: int
    shots: int
    nfev: int
    sol: object = None  # dense output of the stacked trajectories
    weights: tuple = (1.0,)  # the equilibrium's trajectory as a combination of the stacked ones


def _newton(shooter: Shooter, lam, p, free, gas: FixedAir | None = None, tol=None, max_iter=30, step_cap=0.1,
            dense=False, linear_finish=False, max_halvings=20):
    """Newton on the clamp residual x(1) - 1 (and the gas law of ``gas`` when both unknowns are free), compiled
    (shooting_kernels.newton_shots).

    ``free``: "lam", "p" or "lam,p". The Jacobian is a forward difference with the perturbed trajectories
    integrated together with the base one (shared steps). Steps are capped (relative ``step_cap`` in lam
    and in p), and halved when a trajectory fails or the residual more than doubles. ``dense`` keeps the
    dense output (for ``fields``). Below ~10 rtol a residual that no longer falls by 4 is the integration's
    noise (a new step sequence changes x(1) by ~rtol): the iteration stops there.

    ``linear_finish``: when the Newton step d is so small that the residual after it, O(|d|^2), is below
    ``tol``, take the step without another shot: the state at u + d is the stacked trajectories' linear
    combination y_0 + sum_k (y_k - y_0) d_k / h_k (the same finite-difference sensitivities as the Jacobian)."""
    tol = max(2e-14, 1e-3 * shooter.rtol) if tol is None else tol
    mode = {"lam": kern.FREE_LAM, "p": kern.FREE_P, "lam,p": kern.FREE_LAM_P}[free]
    u = np.array([lam, p] if mode == kern.FREE_LAM_P else [lam if mode == kern.FREE_LAM else p], dtype=float)
    g = np.array([gas.p_atm, gas.chamber_volume, gas.kappa, gas.content] if gas is not None else [0.0] * 4)
    status, it, u, V, z, weights, shots, nfev, steps, ts, y_old, F = kern.newton_shots(
        mode, u, float(lam), float(p), g, float(tol), int(max_iter), float(step_cap), bool(linear_finish),
        int(max_halvings), shooter.eps, shooter.rtol, shooter.atol, *shooter._kernel_args(), shooter._l1_tol(),
        bool(dense), kern.DOP853_A, kern.DOP853_B, kern.DOP853_C, kern.DOP853_E3, kern.DOP853_E5, kern.DOP853_D)
    shooter.shots += shots
    shooter.nfev += nfev
    if status != kern.OK:
        raise ShootingFailure(kern.MESSAGES[status])
    la = u[0] if mode != kern.FREE_P else lam
    pa = u[0] if mode == kern.FREE_P else (u[1] if mode == kern.FREE_LAM_P else p)
    sol = DenseShot(ts[: steps + 1], y_old[:steps], F[:steps]) if dense else None
    return Equilibrium(float(la), float(pa), float(V), float(-z), shooter.phi, int(it), int(shots), shooter.nfev, sol,
                       tuple(float(w) for w in weights))


def pressure_at_stretch(shooter: Shooter, lam: float, p_guess: float, **kw) -> Equilibrium:
    """The equilibrium with pole stretch lam: p from x(1) = 1 (a point of the p-V curve)."""
    return _newton(shooter, lam, p_guess, "p", **kw)


def stretch_at_pressure(shooter: Shooter, p: float, lam_guess: float, **kw) -> Equilibrium:
    """Pressure control: lam from x(1) = 1 at given p (the root nearest lam_guess)."""
    return _newton(shooter, lam_guess, p, "lam", **kw)


def fixed_air(shooter: Shooter, gas: FixedAir, lam_guess: float, p_guess: float, **kw) -> Equilibrium:
    """Fixed amount of air: (lam, p) from x(1) = 1 and (p + p_atm)(V + Vc)^kappa = C (paper 2.19)."""
    return _newton(shooter, lam_guess, p_guess, "lam,p", gas=gas, **kw)


# ====================================================================== p-V curves
@dataclass(frozen=True)
class PVCurve:
    """The p-V curve parametrised by the pole stretch (x(1) = 1 solved for p at each lam)."""

    lam: np.ndarray
    p: np.ndarray
    V: np.ndarray
    pole_height: np.ndarray
    stop_reason: str


def pv_curve(shooter: Shooter, lams, p_guess: float = 0.3) -> PVCurve:
    """p and V along the given increasing pole stretches, each Newton warm-started (secant predictor)
    from the previous ones. Stops at the first lam without a solution (slack, lock) and says why."""
    out_l, out_p, out_V, out_h = [], [], [], []
    reason = "complete"
    for lam in lams:
        if len(out_p) >= 2:
            guess = out_p[-1] + (out_p[-1] - out_p[-2]) * (lam - out_l[-1]) / (out_l[-1] - out_l[-2])
        elif out_p:
            guess = out_p[-1]
        else:
            guess = p_guess
        try:
            eq = pressure_at_stretch(shooter, float(lam), float(guess))
        except ShootingFailure as exc:
            reason = f"stopped at lam = {lam:.6g}: {exc}"
            break
        out_l.append(eq.lam)
        out_p.append(eq.p)
        out_V.append(eq.V)
        out_h.append(eq.pole_height)
    return PVCurve(np.array(out_l), np.array(out_p), np.array(out_V), np.array(out_h), reason)


def first_peak(shooter: Shooter, lam_lo: float = 1.05, lam_hi: float = 2.5, n_scan: int = 30,
               xtol: float = 1e-5) -> Equilibrium:
    """The first local maximum of p along the curve (the pressure peak, a fold under pressure control): a scan
    in lam, then Brent's bounded maximisation of p(lam), each evaluation a Newton in p warm-started by
    interpolation. p is stationary there, so its error is ~ p'' xtol^2 / 2."""
    lams = np.linspace(lam_lo, lam_hi, n_scan)
    cur = pv_curve(shooter, lams)
    i = next((j for j, maximum in local_extrema(cur.p) if maximum), None)
    if i is None:
        raise ShootingFailure("no pressure peak in the scanned stretch range")
    a, b = float(cur.lam[i - 1]), float(cur.lam[i + 1])
    memo = {}

    def p_of(lam):
        if lam not in memo:
            guess = float(np.interp(lam, cur.lam, cur.p))
            memo[lam] = pressure_at_stretch(shooter, lam, guess)
        return memo[lam].p

    best = refine(p_of, a, b, maximum=True, xatol=xtol)
    return memo[best.x] if best.x in memo else pressure_at_stretch(shooter, best.x, best.value)


def inflate_to(shooter: Shooter, p0: float, lam_lo: float = 1.0, dlam: float = 0.15) -> Equilibrium:
    """The first-branch (pre-peak, stable) state at pressure p0: march lam up the p-V curve until p >= p0
    (each point a Newton in p, started by quadratic extrapolation), then Newton in lam from the inverse
    interpolation of the bracket (the pump inflates through stable states from the flat membrane)."""
    pts = [(lam_lo, 0.0)]
    lam = lam_lo + dlam
    while lam < 10.0:
        ls, ps = np.array([a for a, _ in pts]), np.array([b for _, b in pts])
        guess = float(np.polyval(np.polyfit(ls[-3:], ps[-3:], min(2, len(ls) - 1)), lam)) if len(ls) > 1 else 0.3
        eq = pressure_at_stretch(shooter, lam, max(guess, 1e-3))
        if eq.p >= p0:
            break
        if eq.p < pts[-1][1]:
            raise ShootingFailure(f"p0 = {p0} is above the first pressure peak (~{pts[-1][1]:.5f})")
        pts.append((lam, eq.p))
        lam += dlam
    else:
        raise ShootingFailure("no inflation to p0 below lam = 10")
    ls = np.array([a for a, _ in pts[-2:]] + [lam])
    ps = np.array([b for _, b in pts[-2:]] + [eq.p])
    # inverse quadratic interpolation lam(p) through the last points (p increases along them)
    lam_guess = float(np.polyval(np.polyfit(ps, ls, len(ps) - 1), p0))
    lam_guess = min(max(lam_guess, ls[-2]), ls[-1])
    return stretch_at_pressure(shooter, p0, lam_guess, step_cap=0.02)


# ====================================================================== time stepping (paper section 2)
@dataclass(frozen=True)
class Snap:
    """A snap-through found by the shooting: the last equilibrium before the fold and the landed one."""

    t: float  # fold time (the last accepted time; the step past it had no equilibrium)
    V_before: float
    V_after: float
    p_before: float
    p_after: float
    lam_before: float
    lam_after: float


@dataclass(frozen=True)
class TransientResult:
    """V(t), p(t), pole stretch at the output times; the dashpot node values; snaps; cost counters."""

    t: np.ndarray
    V: np.ndarray
    p: np.ndarray
    lam: np.ndarray
    nodes: np.ndarray
    zeta1: np.ndarray  # (n_out, nb, M)
    zeta2: np.ndarray
    snaps: tuple
    status: str
    wall_s: float
    rhs_evals: int  # outer (time) right-hand sides = equilibrium solves
    steps: int  # accepted time steps
    rejected: int  # rejected steps (error test or no equilibrium at a stage)
    shots: int
    V0: float


def graded_nodes(M: int) -> np.ndarray:
    """M nodes in [0, 1], denser at the pole: the FD membrane's default graded grid (Grid.graded)."""
    return Grid.graded(M - 1).nodes.copy()


# Dormand-Prince 5(4) (the RK45 pair), first same as last
_DP_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_DP_A = ((), (1 / 5,), (3 / 40, 9 / 40), (44 / 45, -56 / 15, 32 / 9),
         (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
         (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
         (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84))
_DP_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])


class NoEquilibrium(ShootingFailure):
    """No equilibrium near the last one at a stage's dashpot state: the step went past a fold."""


def land(shooter: Shooter, gas: FixedAir, lam: float, p: float, dlam_rel: float = 0.02, lam_max: float = 12.0):
    """The state a snap-through lands on (docs/numerics.md: frozen xi, unchanged load, towards larger volume).

    Along the frozen p(lam) curve (each point: x(1) = 1 solved for p), the gas-law residual
    g = (p + p_atm)(V + Vc) - C is < 0 just past the fold (the fixed-air solution is lost there). Scan lam
    upwards from the last equilibrium until g turns positive again, then refine the root by Newton in (lam, p)
    from the interpolated bracket: the first fixed-air equilibrium beyond the fold."""
    def g_of(eq):  # < 0 where the gas pushes less than the membrane needs (same root as the gas law)
        return eq.p - float(gas.pressure(eq.V))

    prev = pressure_at_stretch(shooter, lam * (1 + dlam_rel), p)
    gp = g_of(prev)
    la = prev.lam
    while la < lam_max:
        la = la * (1 + dlam_rel)
        cur = pressure_at_stretch(shooter, la, prev.p)
        gc = g_of(cur)
        if gp < 0 <= gc:
            w = gp / (gp - gc)
            lam_g = prev.lam + w * (cur.lam - prev.lam)
            p_g = prev.p + w * (cur.p - prev.p)
            return fixed_air(shooter, gas, lam_g, p_g, step_cap=0.01, dense=True)
        prev, gp = cur, gc
    raise ShootingFailure("no landing below lam_max (a runaway)")


def run_transient(material: Material, p0: float, chamber_volume: float, phi: float, t_out, M: int = 17,
                  rtol: float = 1e-8, time_rtol: float | None = None, p_atm: float = 100.0,
                  switch_steps: int = 3, snap: str = "land", h_min: float = 1e-6, stepper: str = "dopri",
                  dt: float | None = None) -> TransientResult:
    """Constant voltage phi switched on at t = 0+ with a fixed amount of air (paper figs. 9-11).

    Inflate at phi = 0, xi = 1 to p0 (the first branch); the gas line through (V0, p0); switch the voltage on
    at frozen xi = 1 in ``switch_steps`` steps of phi; then advance zeta on M graded nodes in t, the shape
    re-shot (fixed air: lam and p) at every stage:
    * ``stepper="dopri"``: an adaptive Dormand-Prince 5(4) method (tolerance ``time_rtol``, default 10 rtol);
    * ``stepper="euler"``: the paper's scheme as it describes it (after eq. 2.18): a fixed "appropriate time
      increment" ``dt``, xi(t + dt) from the dashpot equations at t (forward Euler), then the shape and the
      gas-law pressure at t + dt. First order in dt.
    A step with a stage that has no equilibrium near the last one is rejected like one that fails the error
    test; when such steps shrink below ``h_min`` the run is at a fold: with ``snap="land"`` the state lands
    (``land``) and time stepping goes on from there, with ``"stop"`` it ends."""
    if stepper not in ("dopri", "euler"):
        raise ValueError(f"stepper must be 'dopri' or 'euler', not {stepper!r}")
    if stepper == "euler" and not (dt is not None and dt > 0):
        raise ValueError("stepper 'euler' needs a time increment dt > 0")
    t0 = _time.perf_counter()
    t_out = np.asarray(t_out, dtype=float)
    t_end = float(t_out[-1])
    nodes = graded_nodes(M)
    nb = material.n_branches
    zero = np.zeros((nb, M))
    sh = Shooter(material, 0.0, DashpotField(nodes, zero, zero), rtol)
    eq = inflate_to(sh, p0)
    V0 = eq.V
    gas = FixedAir.through(p0, V0, chamber_volume, p_atm)
    for ph in np.linspace(0.0, phi, switch_steps + 1)[1:]:
        sh.phi = float(ph)
        eq = fixed_air(sh, gas, eq.lam, eq.p)
    tol_t = time_rtol if time_rtol is not None else 10 * rtol
    tol_eq = 0.1 * rtol
    hist = [(0.0, eq.lam, eq.p)]  # (t, lam, p) of recent accepted solves: a polynomial predictor in t
    counters = {"rhs": 0}

    def predict(t):
        """(lam, p) at t from the interpolating polynomial (Lagrange form) through the last accepted solves."""
        ts = [h[0] for h in hist]
        if len(ts) == 1 or max(ts) - min(ts) < 1e-12:
            return hist[-1][1], hist[-1][2]
        lam_p = [0.0, 0.0]
        for i, (ti, li, pi_) in enumerate(hist):
            w = 1.0
            for j, tj in enumerate(ts):
                if j != i:
                    w *= (t - tj) / (ti - tj)
            lam_p[0] += w * li
            lam_p[1] += w * pi_
        return lam_p[0], lam_p[1]

    def split(zeta):
        return zeta[: nb * M].reshape(nb, M), zeta[nb * M:].reshape(nb, M)

    def equilibrium(t, zeta):
        sh.field = DashpotField(nodes, *split(zeta))
        lam_g, p_g = predict(t)
        # few iterations: from the predictor Newton converges in one or two; a stage past a fold should fail fast
        kw = dict(step_cap=0.02, dense=True, linear_finish=True, tol=tol_eq, max_iter=5, max_halvings=2)
        try:
            return fixed_air(sh, gas, lam_g, p_g, **kw)
        except ShootingFailure as exc:
            raise NoEquilibrium(str(exc)) from exc

    def rates(t, zeta):
        """d zeta / dt at the nodes (paper 2.12-2.13) and the equilibrium they came from."""
        counters["rhs"] += 1
        e = equilibrium(t, zeta)
        z1, z2 = split(zeta)
        l1, l2 = sh.node_stretches(e, nodes)
        resp = response(material, l1, l2, z1, z2, sh.phi)
        r1, r2 = dashpot_rates(material, resp)
        return np.concatenate([r1.ravel(), r2.ravel()]), e

    y = np.zeros(2 * nb * M)
    t = 0.0
    out_t, out_V, out_p, out_l, out_z1, out_z2 = [], [], [], [], [], []
    snaps = []

    def record(t, y, e):
        z1, z2 = split(y)
        out_t.append(t)
        out_V.append(e.V)
        out_p.append(e.p)
        out_l.append(e.lam)
        out_z1.append(z1.copy())
        out_z2.append(z2.copy())

    def advance(t, y, k1, hh):
        """One step from (t, y) with slope k1: (y_new, stage slopes (last = at y_new), its equilibrium, error
        norm relative to the tolerance; 0 for forward Euler, which has no error test)."""
        if stepper == "euler":
            k_new, e_new = rates(t + hh, y + hh * k1)
            return y + hh * k1, [k1, k_new], e_new, 0.0
        ks = [k1]
        for i in range(1, 7):
            yi = y + hh * sum(a * kk for a, kk in zip(_DP_A[i], ks))
            ki, ei = rates(t + _DP_C[i] * hh, yi)
            ks.append(ki)
        # stage 7 is the new point (first same as last)
        err_vec = hh * sum(c * kk for c, kk in zip(_DP_E, ks))
        scale = 1e-3 * tol_t + tol_t * np.maximum(np.abs(y), np.abs(yi))
        return yi, ks, ei, float(np.sqrt(np.mean((err_vec / scale) ** 2)))

    k1, e_cur = rates(t, y)
    k_out = 0
    while k_out < len(t_out) and t_out[k_out] <= 0.0:
        record(0.0, y, e_cur)
        k_out += 1
    h0 = dt if stepper == "euler" else 1e-3 * max(t_end, 1e-3)
    h = h0
    steps = rejected = 0
    status = "complete"
    while t < t_end * (1 - 1e-14):
        t_next = t_out[k_out] if k_out < len(t_out) else t_end
        hh = min(h, t_next - t)
        try:
            y_new, ks, e_new, err = advance(t, y, k1, hh)
        except NoEquilibrium:
            rejected += 1
            if hh < h_min * max(1.0, t_end):
                # at a fold: the equilibrium is lost within h_min of t (paper fig. 9: the snap-through)
                if snap != "land":
                    snaps.append(Snap(t, e_cur.V, np.nan, e_cur.p, np.nan, e_cur.lam, np.nan))
                    status = "stopped: snap_through"
                    break
                sh.field = DashpotField(nodes, *split(y))
                try:
                    landed = land(sh, gas, e_cur.lam, e_cur.p)
                except ShootingFailure as exc:
                    status = f"stopped: no landing ({exc})"
                    break
                snaps.append(Snap(t, e_cur.V, landed.V, e_cur.p, landed.p, e_cur.lam, landed.lam))
                hist[:] = [(t, landed.lam, landed.p)]
                k1, e_cur = rates(t, y)
                h = h0
                continue
            h = 0.25 * hh
            continue
        if err > 1.0:
            rejected += 1
            h = hh * max(0.2, 0.9 * err ** -0.2)
            continue
        t, y, k1, e_cur = t + hh, y_new, ks[-1], e_new
        steps += 1
        hist.append((t, e_cur.lam, e_cur.p))
        del hist[:-3]
        if k_out < len(t_out) and abs(t - t_out[k_out]) <= 1e-12 * max(1.0, t):
            t = float(t_out[k_out])
            record(t, y, e_cur)
            k_out += 1
        if stepper == "euler":
            h = min(dt, 2.0 * h)  # back to the fixed increment after a fold search shortened it
        else:
            h = hh * min(5.0, 0.9 * err ** -0.2) if err > 0 else 5.0 * hh
    return TransientResult(np.array(out_t), np.array(out_V), np.array(out_p), np.array(out_l), nodes,
                           np.array(out_z1), np.array(out_z2), tuple(snaps), status,
                           _time.perf_counter() - t0, counters["rhs"], steps, rejected, sh.shots, V0)

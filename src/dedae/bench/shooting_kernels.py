"""Compiled kernels of the shooting baseline (dedae.bench.shooting: the paper's section 2 method, eqs. 2.1-2.19).

One shot integrates K stacked trajectories (x, z, theta, T, V) from X = eps to 1 with the explicit Runge-Kutta
pair DOP853 (Hairer's 8(5,3) method with its 7th-order dense output). The coefficients, the error norm, the
step-size rule and the initial step are those of scipy's ``solve_ivp(method="DOP853")``, so a compiled shot takes
the steps the former scipy shot took and agrees with it to rounding (tests/unit/bench/test_shooting.py).

The right-hand side is the shape equations of dedae.bench.shooting's module docstring: l1 recovered at every
point from T / X = sigma1 / l1 by a safeguarded scalar Newton at the local dashpot log-stretches (the cubic
spline of ``DashpotField``), the springs' law being material.gent_point, the one compiled copy of the Gent law
(paper 2.8, 2.10, 2.11). All trajectories of a shot share the steps, so the finite-difference Jacobian of the
Newton on (lam, p) is free of step-selection noise.

Status codes (``MESSAGES``): a kernel returns the first failure it meets and the caller raises ShootingFailure.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop853

from dedae.model.material import gent_point

OK, SLACK, ELLIPTICITY, NO_L1, STEP_TOO_SMALL, NOT_FINITE = 0, 1, 2, 3, 4, 5
MESSAGES = {
    SLACK: "slack or folded-back trajectory (T <= 0 or x <= 0)",
    ELLIPTICITY: "sigma1/l1 not increasing in l1 (loss of ellipticity)",
    NO_L1: "no l1 for the meridional force",
    STEP_TOO_SMALL: "integration failed: required step size is less than spacing between numbers",
    NOT_FINITE: "integration failed: a non-finite state",
}

#: DOP853's tableau (12 stages, 3 more for the dense output), as scipy stores it
DOP853_A = np.ascontiguousarray(_dop853.A, dtype=float)
DOP853_B = np.ascontiguousarray(_dop853.B, dtype=float)
DOP853_C = np.ascontiguousarray(_dop853.C, dtype=float)
DOP853_E3 = np.ascontiguousarray(_dop853.E3, dtype=float)
DOP853_E5 = np.ascontiguousarray(_dop853.E5, dtype=float)
DOP853_D = np.ascontiguousarray(_dop853.D, dtype=float)


@njit(cache=True)
def field_at(X, knots, coef, out):
    """The dashpot spline's 2 nb values (zeta1 of each branch, then zeta2) at X; ``coef`` (4, n_knots - 1, 2 nb)
    is the piecewise power basis of scipy's CubicSpline (the interval's left knot as origin)."""
    n = knots.size
    i = np.searchsorted(knots, X, side="right") - 1
    i = min(max(i, 0), n - 2)
    d = X - knots[i]
    for j in range(out.size):
        out[j] = ((coef[0, i, j] * d + coef[1, i, j]) * d + coef[2, i, j]) * d + coef[3, i, j]


@njit(cache=True)
def spring_ratios(X, n_eq, knots, coef, zero_field, zv, r1, r2):
    """Per spring, exp(-2 zeta_i(X)): spring s sees l_i^2 exp(-2 zeta_i) (the equilibrium spring, s < n_eq: 1)."""
    nb = r1.size - n_eq
    for s in range(r1.size):
        r1[s] = 1.0
        r2[s] = 1.0
    if zero_field or nb == 0:
        return
    field_at(X, knots, coef, zv)
    for b in range(nb):
        r1[n_eq + b] = np.exp(-2.0 * zv[b])
        r2[n_eq + b] = np.exp(-2.0 * zv[nb + b])


@njit(cache=True)
def spring_stress(q1, q2, r1, r2, mu, jl, phi2):
    """sigma1, sigma2 (paper 2.10, 2.11, with the dielectric's -phi^2 l1^2 l2^2) and H11 = d sigma1 / d ln l1 from
    the squared stretches q_i = l_i^2; ``admissible`` is False at or past a Gent lock."""
    S1 = S2 = H11 = 0.0
    for s in range(mu.size):
        _, s1, s2, h11, _, _, g = gent_point(q1 * r1[s], q2 * r2[s], mu[s], jl[s])
        if not g > 0.0:
            return np.nan, np.nan, np.nan, False
        S1 += s1
        S2 += s2
        H11 += h11
    el = phi2 * q1 * q2
    return S1 - el, S2 - el, H11 - 2.0 * el, True


@njit(cache=True)
def invert_l1_point(w, l2, l1, r1, r2, mu, jl, phi2, tol):
    """l1 with sigma1(l1, l2) / l1 = w (= T / X) from the guess l1: Newton with d(sigma1/l1)/dl1 = (H11 - sigma1)
    / l1^2 > 0, steps capped at 20 % of l1, an iterate past the Gent lock pulled back halfway to the last
    admissible one. Returns (status, l1, sigma1, sigma2)."""
    q2 = l2 * l2
    good = -1.0
    for _ in range(60):
        q1 = l1 * l1
        S1, S2, H11, admissible = spring_stress(q1, q2, r1, r2, mu, jl, phi2)
        if not admissible:
            l1 = 0.8 * l1 if good < 0.0 else 0.5 * (l1 + good)
            continue
        fp = (H11 - S1) / q1
        if not fp > 0.0:
            return ELLIPTICITY, l1, S1, S2
        step = (w - S1 / l1) / fp
        cap = 0.2 * l1
        step = cap if step > cap else (-cap if step < -cap else step)
        if abs(step) < tol * l1:
            return OK, l1, S1, S2
        good = l1
        l1 += step
    return NO_L1, l1, np.nan, np.nan


@njit(cache=True)
def shape_rhs(X, y, p, mu, jl, n_eq, knots, coef, zero_field, phi2, tol, hist, nhist, r1, r2, zv, out):
    """d/dX of the K stacked trajectories y = (x, z, theta, T, V) (component-major, 5 K): paper 2.1, 2.2, 2.15
    and T' = sigma2 cos(theta) / l2 (docs/model.md), l1 from T / X. ``hist`` (K, 2, 2) keeps each trajectory's
    last two (X, l1): a secant predictor for the Newton. Returns a status code."""
    K = p.size
    spring_ratios(X, n_eq, knots, coef, zero_field, zv, r1, r2)
    for k in range(K):
        x, th, T = y[k], y[2 * K + k], y[3 * K + k]
        l2 = x / X
        if not (l2 > 0.0 and T > 0.0):
            return SLACK
        nh = nhist[k]
        if nh == 2 and abs(hist[k, 1, 0] - hist[k, 0, 0]) > 1e-3 * abs(X - hist[k, 1, 0]):
            xa, la, xb, lb = hist[k, 0, 0], hist[k, 0, 1], hist[k, 1, 0], hist[k, 1, 1]
            l1 = lb + (lb - la) * ((X - xb) / (xb - xa))
            if abs(l1 - lb) > 0.2 * lb:
                l1 = lb
        elif nh > 0:
            l1 = hist[k, nh - 1, 1]
        else:
            l1 = l2
        status, l1, S1, S2 = invert_l1_point(T / X, l2, l1, r1, r2, mu, jl, phi2, tol)
        if status != OK:
            return status
        if nh == 0 or X != hist[k, nh - 1, 0]:
            if nh < 2:
                hist[k, nh, 0], hist[k, nh, 1] = X, l1
                nhist[k] = nh + 1
            else:
                hist[k, 0, 0], hist[k, 0, 1] = hist[k, 1, 0], hist[k, 1, 1]
                hist[k, 1, 0], hist[k, 1, 1] = X, l1
        c, s = np.cos(th), np.sin(th)
        out[k] = l1 * c
        out[K + k] = -l1 * s
        out[2 * K + k] = (p[k] * x * l1 - S2 * s / l2) / T
        out[3 * K + k] = S2 * c / l2
        out[4 * K + k] = np.pi * x * x * l1 * s
    return OK


@njit(cache=True)
def _rms(v):
    return np.sqrt(np.sum(v * v) / v.size)


@njit(cache=True)
def pole_start(lam, p, eps, mu, jl, n_eq, knots, coef, zero_field, phi2, r1, r2, zv):
    """The stacked state at X = eps from the pole series (dedae.bench.shooting's module docstring, paper 2.17):
    x = lam eps, z = -lam a eps^2 / 2, theta = a eps, T = eps sigma1 / lam, V = pi lam^3 a eps^4 / 4 with
    a = p lam^3 / (sigma1 + sigma2) at the isotropic pole."""
    K = lam.size
    y0 = np.empty(5 * K)
    spring_ratios(0.0, n_eq, knots, coef, zero_field, zv, r1, r2)
    for k in range(K):
        S1, S2, _, _ = spring_stress(lam[k] * lam[k], lam[k] * lam[k], r1, r2, mu, jl, phi2)
        a = p[k] * lam[k] ** 3 / (S1 + S2)
        y0[k] = lam[k] * eps
        y0[K + k] = -0.5 * lam[k] * a * eps * eps
        y0[2 * K + k] = a * eps
        y0[3 * K + k] = eps * S1 / lam[k]
        y0[4 * K + k] = 0.25 * np.pi * lam[k] ** 3 * a * eps ** 4
    return y0


@njit(cache=True)
def shoot_dop853(lam, p, x0, x1, rtol, atol, mu, jl, n_eq, knots, coef, zero_field, phi2, tol, dense,
                 A, B, C, E3, E5, D):
    """Integrate the stacked trajectories (lam_k, p_k) from the pole series at X = x0 to x1 (scipy's DOP853
    algorithm, module docstring).

    Returns (status, y(x1), right-hand-side evaluations, accepted steps, ts, y_old, F): with ``dense`` the step
    points ts (n_steps + 1), each step's start state and its 7 interpolation vectors (scipy's Dop853DenseOutput)."""
    K = p.size
    n = 5 * K
    hist = np.zeros((K, 2, 2))
    nhist = np.zeros(K, dtype=np.int64)
    r1, r2 = np.empty(mu.size), np.empty(mu.size)
    zv = np.empty(max(coef.shape[2], 1))
    y0 = pole_start(lam, p, x0, mu, jl, n_eq, knots, coef, zero_field, phi2, r1, r2, zv)
    cap = 64 if dense else 1
    ts, y_old, F = np.empty(cap + 1), np.empty((cap, n)), np.empty((cap, 7, n))
    Kst = np.empty((16, n))
    f, y_new, ys, y = np.empty(n), np.empty(n), np.empty(n), y0.copy()
    nfev, steps = 1, 0
    status = shape_rhs(x0, y, p, mu, jl, n_eq, knots, coef, zero_field, phi2, tol, hist, nhist, r1, r2, zv, f)
    if status != OK:
        return status, y, nfev, steps, ts, y_old, F
    # the initial step (Hairer, Norsett, Wanner II.4, as scipy's select_initial_step, error order 7)
    scale = atol + np.abs(y0) * rtol
    d0, d1 = _rms(y0 / scale), _rms(f / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, abs(x1 - x0))
    for i in range(n):
        ys[i] = y0[i] + h0 * f[i]
    nfev += 1
    status = shape_rhs(x0 + h0, ys, p, mu, jl, n_eq, knots, coef, zero_field, phi2, tol, hist, nhist, r1, r2, zv,
                       Kst[0])
    if status != OK:
        return status, y, nfev, steps, ts, y_old, F
    d2 = _rms((Kst[0] - f) / scale) / h0
    h1 = max(1e-6, h0 * 1e-3) if (d1 <= 1e-15 and d2 <= 1e-15) else (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100.0 * h0, h1, abs(x1 - x0))
    t = x0
    if dense:
        ts[0] = x0
    while t < x1:
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        h_abs = max(h_abs, min_step)
        rejected = False
        while True:
            if h_abs < min_step:
                return STEP_TOO_SMALL, y, nfev, steps, ts, y_old, F
            t_new = min(t + h_abs, x1)
            h = t_new - t
            h_abs = abs(h)
            Kst[0, :] = f
            for s in range(1, 13):  # stages 1..11, then the new point (stage 12 = f(t + h, y_new))
                for i in range(n):
                    acc = 0.0
                    if s < 12:
                        for j in range(s):
                            acc += Kst[j, i] * A[s, j]
                        ys[i] = y[i] + acc * h
                    else:
                        for j in range(12):
                            acc += Kst[j, i] * B[j]
                        y_new[i] = y[i] + h * acc
                nfev += 1
                status = shape_rhs(t + (C[s] if s < 12 else 1.0) * h, ys if s < 12 else y_new, p, mu, jl, n_eq,
                                   knots, coef, zero_field, phi2, tol, hist, nhist, r1, r2, zv, Kst[s])
                if status != OK:
                    return status, y, nfev, steps, ts, y_old, F
            e5 = e3 = 0.0
            for i in range(n):
                sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                a5 = a3 = 0.0
                for j in range(13):
                    a5 += Kst[j, i] * E5[j]
                    a3 += Kst[j, i] * E3[j]
                e5 += (a5 / sc) ** 2
                e3 += (a3 / sc) ** 2
            err = 0.0 if (e5 == 0.0 and e3 == 0.0) else h_abs * e5 / np.sqrt((e5 + 0.01 * e3) * n)
            if err < 1.0:
                factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** (-1.0 / 8.0))
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(0.2, 0.9 * err ** (-1.0 / 8.0))
            rejected = True
        if dense:
            if steps == cap:  # grow the dense store
                cap *= 2
                ts2, yo2, F2 = np.empty(cap + 1), np.empty((cap, n)), np.empty((cap, 7, n))
                ts2[: steps + 1], yo2[:steps], F2[:steps] = ts[: steps + 1], y_old[:steps], F[:steps]
                ts, y_old, F = ts2, yo2, F2
            for s in range(13, 16):
                for i in range(n):
                    acc = 0.0
                    for j in range(s):
                        acc += Kst[j, i] * A[s, j]
                    ys[i] = y[i] + acc * h
                nfev += 1
                status = shape_rhs(t + C[s] * h, ys, p, mu, jl, n_eq, knots, coef, zero_field, phi2, tol, hist,
                                   nhist, r1, r2, zv, Kst[s])
                if status != OK:
                    return status, y, nfev, steps, ts, y_old, F
            for i in range(n):
                dy = y_new[i] - y[i]
                F[steps, 0, i] = dy
                F[steps, 1, i] = h * Kst[0, i] - dy
                F[steps, 2, i] = 2.0 * dy - h * (Kst[12, i] + Kst[0, i])
                for r in range(4):
                    acc = 0.0
                    for j in range(16):
                        acc += D[r, j] * Kst[j, i]
                    F[steps, 3 + r, i] = h * acc
                y_old[steps, i] = y[i]
            ts[steps + 1] = t_new
        steps += 1
        t = t_new
        y[:] = y_new
        f[:] = Kst[12]
    for i in range(n):
        if not np.isfinite(y[i]):
            return NOT_FINITE, y, nfev, steps, ts, y_old, F
    return OK, y, nfev, steps, ts, y_old, F


@njit(cache=True)
def dense_at(ts, y_old, F, n_steps, X, out):
    """The dense solution at X (scipy's OdeSolution: the segment with ts[i] < X <= ts[i + 1], clipped)."""
    i = np.searchsorted(ts[: n_steps + 1], X, side="left") - 1
    i = min(max(i, 0), n_steps - 1)
    x = (X - ts[i]) / (ts[i + 1] - ts[i])
    for c in range(out.size):
        v = 0.0
        for r in range(7):
            v += F[i, 6 - r, c]
            v *= x if r % 2 == 0 else 1.0 - x
        out[c] = v + y_old[i, c]


@njit(cache=True)
def node_stretches(ts, y_old, F, n_steps, weights, X, eps, lam, mu, jl, n_eq, knots, coef, zero_field, phi2, tol):
    """l1, l2 at the points X of an equilibrium: its trajectory is the ``weights`` combination of the stacked ones;
    below X = eps the pole series (x = lam X; at X = 0 l1 = l2 = lam), l1 from T / X as in the shot."""
    K = weights.size
    n = y_old.shape[1]
    r1, r2 = np.empty(mu.size), np.empty(mu.size)
    zv = np.empty(max(coef.shape[2], 1))
    yv = np.empty(n)
    l1s, l2s = np.empty(X.size), np.empty(X.size)
    for j in range(X.size):
        dense_at(ts, y_old, F, n_steps, min(max(X[j], eps), 1.0), yv)
        x = T = 0.0
        for k in range(K):
            x += weights[k] * yv[k]
            T += weights[k] * yv[3 * K + k]
        spring_ratios(X[j], n_eq, knots, coef, zero_field, zv, r1, r2)
        if X[j] < eps:
            x = lam * X[j]
        l2 = x / X[j] if X[j] > 0.0 else lam
        if X[j] < eps:
            S1p, _, _, _ = spring_stress(lam * lam, lam * lam, r1, r2, mu, jl, phi2)
            w = S1p / lam
        else:
            w = T / X[j]
        status, l1, _, _ = invert_l1_point(w, l2, l2, r1, r2, mu, jl, phi2, tol)
        if status != OK:
            l1 = np.nan
        l1s[j], l2s[j] = l1, l2
    return l1s, l2s


# ====================================================================== the Newton on (lam, p)
#: what a Newton solves for: lam at given p, p at given lam, or (lam, p) with the gas law (paper 2.19)
FREE_LAM, FREE_P, FREE_LAM_P = 0, 1, 2
SINGULAR, NO_STEP, NO_CONVERGENCE = 6, 7, 8
MESSAGES.update({SINGULAR: "singular shooting Jacobian (a fold)", NO_STEP: "Newton: no admissible step",
                 NO_CONVERGENCE: "Newton did not converge"})


@njit(cache=True)
def _residuals(mode, u, lam_fixed, p_fixed, gas, x0, rtol, atol, mu, jl, n_eq, knots, coef, zero_field, phi2, tol_l1,
               dense, A, B, C, E3, E5, D):
    """One shot of the base trajectory and one perturbed trajectory per unknown (forward differences h_k =
    1e-7 max(1, |u_k|)): the residuals x(1) - 1 (and the gas law's ((p + p_atm)(V + Vc)^kappa - C) / C) of the
    base, their Jacobian, and the shot."""
    nu = 1 if mode != FREE_LAM_P else 2
    K = nu + 1
    h = np.empty(nu)
    for k in range(nu):
        h[k] = 1e-7 * max(1.0, abs(u[k]))
    la = u[0] if mode != FREE_P else lam_fixed
    pa = u[0] if mode == FREE_P else (u[1] if mode == FREE_LAM_P else p_fixed)
    lams, ps = np.full(K, la), np.full(K, pa)
    if mode == FREE_P:
        ps[1] += h[0]
    else:
        lams[1] += h[0]
    if mode == FREE_LAM_P:
        ps[2] += h[1]
    status, y, nfev, steps, ts, y_old, F = shoot_dop853(lams, ps, x0, 1.0, rtol, atol, mu, jl, n_eq, knots, coef,
                                                        zero_field, phi2, tol_l1, dense, A, B, C, E3, E5, D)
    R = np.zeros((nu, K))
    for k in range(K):
        R[0, k] = y[k] - 1.0
        if mode == FREE_LAM_P:  # gas = (p_atm, chamber volume, kappa, content)
            R[1, k] = ((ps[k] + gas[0]) * (y[4 * K + k] + gas[1]) ** gas[2] - gas[3]) / gas[3]
    J = np.empty((nu, nu))
    for i in range(nu):
        for k in range(nu):
            J[i, k] = (R[i, k + 1] - R[i, 0]) / h[k]
    return status, R[:, 0].copy(), J, h, y, nfev, steps, ts, y_old, F


@njit(cache=True)
def _solve_small(J, r):
    """d with J d = -r for one or two unknowns (Cramer); ok False when J is singular."""
    d = np.empty(r.size)
    if r.size == 1:
        if J[0, 0] == 0.0:
            return d, False
        d[0] = -r[0] / J[0, 0]
        return d, True
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    if det == 0.0 or not np.isfinite(det):
        return d, False
    d[0] = (-r[0] * J[1, 1] + r[1] * J[0, 1]) / det
    d[1] = (-r[1] * J[0, 0] + r[0] * J[1, 0]) / det
    return d, True


@njit(cache=True)
def newton_shots(mode, u, lam_fixed, p_fixed, gas, tol, max_iter, step_cap, linear_finish, max_halvings,
                 x0, rtol, atol, mu, jl, n_eq, knots, coef, zero_field, phi2, tol_l1, dense, A, B, C, E3, E5, D):
    """Newton on the clamp residual x(1) - 1 (and the gas law), each iteration one shot of the stacked base and
    perturbed trajectories (dedae.bench.shooting._newton documents the safeguards: capped steps, halving on a
    failed shot or a residual that more than doubles, a finish by the shot's linear combination, the stall at
    the integration's noise).

    Returns (status, iterations, u, V, z(1) - z(0), weights, shots, nfev, n_steps, ts, y_old, F) of the last shot."""
    nu = u.size
    u = u.copy()
    shots = 1
    status, r, J, h, y, nfev, steps, ts, y_old, F = _residuals(mode, u, lam_fixed, p_fixed, gas, x0, rtol, atol, mu,
                                                               jl, n_eq, knots, coef, zero_field, phi2, tol_l1,
                                                               dense, A, B, C, E3, E5, D)
    K = nu + 1
    weights = np.zeros(K)
    weights[0] = 1.0
    if status != OK:
        return status, 0, u, np.nan, np.nan, weights, shots, nfev, steps, ts, y_old, F
    tiny = False
    for it in range(max_iter):
        rmax = np.max(np.abs(r))
        if rmax < tol or tiny:
            return OK, it, u, y[4 * K], y[K], weights, shots, nfev, steps, ts, y_old, F
        d, ok = _solve_small(J, r)
        if not ok:
            return SINGULAR, it, u, np.nan, np.nan, weights, shots, nfev, steps, ts, y_old, F
        rel = 0.0
        for k in range(nu):
            rel = max(rel, abs(d[k]) / max(abs(u[k]), 1.0))
        if linear_finish and rel * rel < tol:
            weights[0] = 1.0
            for k in range(nu):
                weights[k + 1] = d[k] / h[k]
                weights[0] -= weights[k + 1]
            V = z = 0.0
            for k in range(K):
                V += weights[k] * y[4 * K + k]
                z += weights[k] * y[K + k]
            return OK, it + 1, u + d, V, z, weights, shots, nfev, steps, ts, y_old, F
        scale = 1.0
        for k in range(nu):
            scale = min(scale, step_cap * max(abs(u[k]), 1.0) / max(abs(d[k]), 1e-300))
        d = d * scale
        found = False
        for _ in range(max_halvings):
            shots += 1
            st, r_new, J_new, h_new, y_new, nf, st_new, ts_new, yo_new, F_new = _residuals(
                mode, u + d, lam_fixed, p_fixed, gas, x0, rtol, atol, mu, jl, n_eq, knots, coef, zero_field, phi2,
                tol_l1, dense, A, B, C, E3, E5, D)
            nfev += nf
            if st != OK:
                d = 0.5 * d
                continue
            if np.max(np.abs(r_new)) < 2.0 * rmax + tol or scale < 1.0:
                found = True
                break
            d = 0.5 * d
        if not found:
            return NO_STEP, it, u, np.nan, np.nan, weights, shots, nfev, steps, ts, y_old, F
        # a new step sequence changes x(1) by ~ rtol: below ~ 10 rtol a residual that no longer falls is noise
        rn = np.max(np.abs(r_new))
        stalled = rn > 0.25 * rmax and rn < 10.0 * rtol
        tiny = stalled
        if not stalled:
            tiny = True
            for k in range(nu):
                if not abs(d[k]) < 1e-13 * max(abs(u[k]), 1.0):
                    tiny = False
        u = u + d
        r, J, h, y, steps, ts, y_old, F = r_new, J_new, h_new, y_new, st_new, ts_new, yo_new, F_new
    return NO_CONVERGENCE, max_iter, u, np.nan, np.nan, weights, shots, nfev, steps, ts, y_old, F

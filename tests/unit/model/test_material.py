"""The material law: Gent springs, Maxwell branches, ideal dielectric under voltage control.

Every derivative is checked against central finite differences; closed forms are written out here
independently of the code (no value computed by the code is used as a reference)."""

import numpy as np
import pytest

from dedae.model.material import (Branch, InadmissibleState, Material, check_admissible, dashpot_rates, dissipation,
                            gent, response)

RNG = np.random.default_rng(20190316)
H = 1e-6  # finite-difference step in log-strain


def _fd_rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b) / (1.0 + np.abs(b)))


def _random_states(n=50, lo=0.6, hi=2.2):
    l1 = RNG.uniform(lo, hi, n)
    l2 = RNG.uniform(lo, hi, n)
    return l1, l2


def _multi_material():
    return Material(k=0.3, jlim=60.0, branches=(Branch(0.5, 80.0, 1.0), Branch(0.2, 40.0, 7.0)))


def _random_zeta(material, l1, l2, spread=0.3):
    nb = material.n_branches
    z1 = np.log(l1)[None, :] * RNG.uniform(0, 1, (nb, len(l1))) + RNG.normal(0, spread, (nb, len(l1)))
    z2 = np.log(l2)[None, :] * RNG.uniform(0, 1, (nb, len(l1))) + RNG.normal(0, spread, (nb, len(l1)))
    return z1, z2


# ---------------------------------------------------------------- gent: first and second derivatives
@pytest.mark.parametrize("mu,jlim", [(1.0, 270.0), (0.37, 12.0), (2.0, 5.0)])
def test_gent_derivatives_match_central_differences(mu, jlim):
    e1 = RNG.uniform(-0.4, 0.6, 40)
    e2 = RNG.uniform(-0.4, 0.6, 40)
    W, (s1, s2), (h11, h12, h22), g = gent(e1, e2, mu, jlim)
    assert np.all(g > 0) and np.all(np.isfinite(W))
    Wp1 = gent(e1 + H, e2, mu, jlim)[0]
    Wm1 = gent(e1 - H, e2, mu, jlim)[0]
    Wp2 = gent(e1, e2 + H, mu, jlim)[0]
    Wm2 = gent(e1, e2 - H, mu, jlim)[0]
    assert _fd_rel(s1, (Wp1 - Wm1) / (2 * H)) < 1e-6
    assert _fd_rel(s2, (Wp2 - Wm2) / (2 * H)) < 1e-6
    sp1 = gent(e1 + H, e2, mu, jlim)[1]
    sm1 = gent(e1 - H, e2, mu, jlim)[1]
    sp2 = gent(e1, e2 + H, mu, jlim)[1]
    sm2 = gent(e1, e2 - H, mu, jlim)[1]
    assert _fd_rel(h11, (sp1[0] - sm1[0]) / (2 * H)) < 1e-6
    assert _fd_rel(h12, (sp1[1] - sm1[1]) / (2 * H)) < 1e-6  # d s2 / d e1
    assert _fd_rel(h12, (sp2[0] - sm2[0]) / (2 * H)) < 1e-6  # d s1 / d e2: symmetry
    assert _fd_rel(h22, (sp2[1] - sm2[1]) / (2 * H)) < 1e-6


def test_gent_closed_form_energy():
    """W = -(mu J/2) ln(1 - I/J), I = a1^2 + a2^2 + a1^-2 a2^-2 - 3 (paper 2.8), written out here."""
    a1, a2, mu, J = 1.7, 0.8, 0.6, 30.0
    inv = a1 ** 2 + a2 ** 2 + 1 / (a1 * a2) ** 2 - 3
    W, (s1, s2), _, g = gent(np.log(a1), np.log(a2), mu, J)
    assert W == pytest.approx(-0.5 * mu * J * np.log(1 - inv / J), rel=1e-13)
    assert g == pytest.approx(1 - inv / J, rel=1e-13)
    assert s1 == pytest.approx(mu * (a1 ** 2 - 1 / (a1 * a2) ** 2) / (1 - inv / J), rel=1e-13)
    # unstretched spring: no energy, no stress
    W0, (t1, t2), _, g0 = gent(np.array(0.0), np.array(0.0), mu, J)
    assert W0 == 0.0 and t1 == 0.0 and t2 == 0.0 and g0 == 1.0


# ---------------------------------------------------------------- response: W_hat, S, H with branches and voltage
@pytest.mark.parametrize("phi", [0.0, 0.13, 0.3])
@pytest.mark.parametrize("which", ["paper", "multi", "hyper"])
def test_response_derivatives_match_central_differences(phi, which):
    mat = {"paper": Material.paper(0.5), "multi": _multi_material(), "hyper": Material.paper(1.0)}[which]
    l1, l2 = _random_states(40, 0.7, 2.0)
    z1, z2 = _random_zeta(mat, l1, l2)
    r = response(mat, l1, l2, z1, z2, phi)
    check_admissible(l1, l2, r)
    f = np.exp(H)

    def R(a, b):
        return response(mat, a, b, z1, z2, phi)

    rp1, rm1, rp2, rm2 = R(l1 * f, l2), R(l1 / f, l2), R(l1, l2 * f), R(l1, l2 / f)
    # true stresses are d W_hat / d ln l_i
    assert _fd_rel(r.S[0], (rp1.W - rm1.W) / (2 * H)) < 1e-6
    assert _fd_rel(r.S[1], (rp2.W - rm2.W) / (2 * H)) < 1e-6
    # H_ij = d S_i / d ln l_j, and the mixed derivative is the same both ways
    assert _fd_rel(r.H[0], (rp1.S[0] - rm1.S[0]) / (2 * H)) < 1e-6
    assert _fd_rel(r.H[1], (rp1.S[1] - rm1.S[1]) / (2 * H)) < 1e-6
    assert _fd_rel(r.H[1], (rp2.S[0] - rm2.S[0]) / (2 * H)) < 1e-6
    assert _fd_rel(r.H[2], (rp2.S[1] - rm2.S[1]) / (2 * H)) < 1e-6


def test_branch_stresses_are_derivatives_in_the_branch_strain():
    """branch_s is d W_b / d e_b with e_b = ln l - zeta_b: so d W_hat / d zeta_b = -branch_s."""
    mat = _multi_material()
    l1, l2 = _random_states(30, 0.8, 1.8)
    z1, z2 = _random_zeta(mat, l1, l2)
    r = response(mat, l1, l2, z1, z2, 0.2)
    for b in range(mat.n_branches):
        dz = np.zeros_like(z1)
        dz[b] = H
        d1 = (response(mat, l1, l2, z1 + dz, z2, 0.2).W - response(mat, l1, l2, z1 - dz, z2, 0.2).W) / (2 * H)
        d2 = (response(mat, l1, l2, z1, z2 + dz, 0.2).W - response(mat, l1, l2, z1, z2 - dz, 0.2).W) / (2 * H)
        assert _fd_rel(r.branch_s[0][b], -d1) < 1e-6
        assert _fd_rel(r.branch_s[1][b], -d2) < 1e-6


def test_electric_term_is_minus_half_phi2_l1sq_l2sq():
    """W_hat(phi) - W_hat(0) = -(phi^2/2) l1^2 l2^2 and sigma_i(phi) - sigma_i(0) = -phi^2 l1^2 l2^2 (paper 2.10)."""
    mat = Material.paper(0.5)
    l1, l2 = _random_states(20)
    z1, z2 = _random_zeta(mat, l1, l2)
    phi = 0.21
    r0 = response(mat, l1, l2, z1, z2, 0.0)
    r = response(mat, l1, l2, z1, z2, phi)
    el = phi ** 2 * l1 ** 2 * l2 ** 2
    np.testing.assert_allclose(r.W - r0.W, -0.5 * el, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.S[0] - r0.S[0], -el, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.S[1] - r0.S[1], -el, rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------- closed forms
def test_equibiaxial_neo_hookean_limit():
    """k = 1, huge Jlim: sigma = l^2 - l^-4 (neo-Hookean equibiaxial); with voltage minus phi^2 l^4."""
    mat = Material.paper(1.0, jlim=1e8)
    lam = np.linspace(0.8, 4.0, 30)
    r = response(mat, lam, lam)
    np.testing.assert_allclose(r.S[0], lam ** 2 - lam ** -4, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r.S[1], lam ** 2 - lam ** -4, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r.W, 0.5 * (2 * lam ** 2 + lam ** -4 - 3), rtol=1e-5, atol=1e-7)
    phi = 0.15
    rv = response(mat, lam, lam, phi=phi)
    np.testing.assert_allclose(rv.S[0], lam ** 2 - lam ** -4 - phi ** 2 * lam ** 4, rtol=1e-6, atol=1e-9)


def test_equibiaxial_gent_closed_form_and_its_stiffening():
    mat = Material.paper(1.0, jlim=270.0)
    lam = np.linspace(1.0, 8.0, 40)
    r = response(mat, lam, lam)
    inv = 2 * lam ** 2 + lam ** -4 - 3
    sig = (lam ** 2 - lam ** -4) / (1 - inv / 270.0)
    np.testing.assert_allclose(r.S[0], sig, rtol=1e-12)
    np.testing.assert_allclose(r.lock, inv / 270.0, rtol=1e-12, atol=1e-15)
    # the equibiaxial p-lambda of a spherical balloon, 2 sigma / (R lambda^3) (thin shell, R = H = 1),
    # has a maximum (neo-Hookean) and then the Gent stiffening makes it rise again: non-monotone
    pr = 2 * r.S[0] / lam ** 3
    d = np.diff(pr)
    assert np.any(d > 0) and np.any(d < 0) and d[-1] > 0


def test_uniaxial_stress_closed_form():
    """l2 = l1^-1/2 is the uniaxial-stress state: sigma2 = 0 exactly, sigma1 = (l^2 - 1/l) / (1 - I/J)."""
    J = 50.0
    mat = Material.paper(1.0, jlim=J)
    lam = np.linspace(0.6, 5.0, 25)
    r = response(mat, lam, lam ** -0.5)
    inv = lam ** 2 + 2 / lam - 3
    np.testing.assert_allclose(r.S[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.S[0], (lam ** 2 - 1 / lam) / (1 - inv / J), rtol=1e-12)
    # small strain: Young's modulus 3 mu (E = 3 mu)
    eps = 1e-5
    rs = response(mat, np.array([1 + eps]), np.array([(1 + eps) ** -0.5]))
    assert rs.S[0][0] / eps == pytest.approx(3.0, rel=1e-4)


def test_short_and_long_time_limits():
    """xi = 1: the paper's model is a hyperelastic spring of modulus 1; xi = l: only spring alpha (share k)."""
    k = 0.4
    mat = Material.paper(k)
    l1, l2 = _random_states(25)
    z0 = np.zeros((1, 25))
    full_short = response(mat, l1, l2, z0, z0, 0.1)
    short = response(mat.short_time(), l1, l2, phi=0.1)
    np.testing.assert_allclose(full_short.W, short.W, rtol=1e-12)
    np.testing.assert_allclose(full_short.S[0], short.S[0], rtol=1e-12)
    zl1, zl2 = np.log(l1)[None], np.log(l2)[None]
    full_long = response(mat, l1, l2, zl1, zl2, 0.1)
    longm = response(mat.long_time(), l1, l2, phi=0.1)
    np.testing.assert_allclose(full_long.W, longm.W, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(full_long.S[1], longm.S[1], rtol=1e-12, atol=1e-14)
    # ... but a relaxed branch is still stiff: at a = 1 its log-strain Hessian is (1-k) [[4, 2], [2, 4]]
    np.testing.assert_allclose(full_long.H[0] - longm.H[0], 4 * (1 - k), rtol=1e-12)
    np.testing.assert_allclose(full_long.H[1] - longm.H[1], 2 * (1 - k), rtol=1e-12)
    np.testing.assert_allclose(full_long.H[2] - longm.H[2], 4 * (1 - k), rtol=1e-12)
    # long-time: W_k(l, phi) = k W_1(l, phi / sqrt(k)) (an exact check)
    one = response(Material.paper(1.0), l1, l2, phi=0.1 / np.sqrt(k))
    np.testing.assert_allclose(longm.W, k * one.W, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(longm.S[0], k * one.S[0], rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------- dashpots
def test_dashpot_rates_vanish_when_the_branch_is_relaxed():
    mat = _multi_material()
    l1, l2 = _random_states(30)
    z1 = np.repeat(np.log(l1)[None], 2, axis=0)
    z2 = np.repeat(np.log(l2)[None], 2, axis=0)
    r = response(mat, l1, l2, z1, z2, 0.2)
    r1, r2 = dashpot_rates(mat, r)
    np.testing.assert_allclose(r1, 0.0, atol=1e-13)
    np.testing.assert_allclose(r2, 0.0, atol=1e-13)
    np.testing.assert_allclose(dissipation(mat, r), 0.0, atol=1e-13)


def test_dashpot_law_of_the_paper():
    """d xi1/dt = xi1 (s1b - s2b/2) / (3 (1 - k)) (paper 2.12-2.14), s_b computed here from l/xi."""
    k = 0.5
    mat = Material.paper(k)
    l1, l2 = _random_states(20)
    xi1, xi2 = RNG.uniform(0.7, 1.6, 20), RNG.uniform(0.7, 1.6, 20)
    r = response(mat, l1, l2, np.log(xi1)[None], np.log(xi2)[None], 0.1)
    a1, a2 = l1 / xi1, l2 / xi2
    inv = a1 ** 2 + a2 ** 2 + (a1 * a2) ** -2 - 3
    s1b = (1 - k) * (a1 ** 2 - (a1 * a2) ** -2) / (1 - inv / 270.0)
    s2b = (1 - k) * (a2 ** 2 - (a1 * a2) ** -2) / (1 - inv / 270.0)
    r1, r2 = dashpot_rates(mat, r)
    # d zeta/dt = (d xi/dt) / xi
    np.testing.assert_allclose(r1[0], (s1b - s2b / 2) / (3 * (1 - k)), rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(r2[0], (s2b - s1b / 2) / (3 * (1 - k)), rtol=1e-11, atol=1e-13)


def test_dissipation_nonnegative_and_equal_to_dashpot_power():
    mat = _multi_material()
    l1, l2 = _random_states(200, 0.5, 2.5)
    z1, z2 = _random_zeta(mat, l1, l2, spread=0.5)
    r = response(mat, l1, l2, z1, z2, 0.25)
    ok = r.lock < 1.0  # keep admissible states only
    assert ok.sum() > 100
    l1, l2, z1, z2 = l1[ok], l2[ok], z1[:, ok], z2[:, ok]
    r = response(mat, l1, l2, z1, z2, 0.25)
    check_admissible(l1, l2, r)
    D = dissipation(mat, r)
    assert np.all(D >= 0.0)
    assert np.all(D > 0.0)  # random states are never exactly relaxed
    r1, r2 = dashpot_rates(mat, r)
    s1, s2 = r.branch_s
    # power into the dashpots: sum_b s_b . d zeta_b / dt
    np.testing.assert_allclose(D, np.sum(s1 * r1 + s2 * r2, axis=0), rtol=1e-12)
    # and the free energy rate at fixed l is minus that power (the dashpots relax the springs)
    dt = 1e-7
    Wp = response(mat, l1, l2, z1 + dt * r1, z2 + dt * r2, 0.25).W
    Wm = response(mat, l1, l2, z1 - dt * r1, z2 - dt * r2, 0.25).W
    np.testing.assert_allclose((Wp - Wm) / (2 * dt), -D, rtol=1e-5, atol=1e-9)


def test_relaxation_time_scales_the_rates():
    l1, l2 = _random_states(10)
    z = np.zeros((1, 10))
    m1 = Material(0.5, 270.0, (Branch(0.5, 270.0, 1.0),))
    m4 = Material(0.5, 270.0, (Branch(0.5, 270.0, 4.0),))
    r1 = dashpot_rates(m1, response(m1, l1, l2, z, z))
    r4 = dashpot_rates(m4, response(m4, l1, l2, z, z))
    np.testing.assert_allclose(r4[0], r1[0] / 4.0, rtol=1e-12)


def test_two_half_branches_equal_one_branch():
    l1, l2 = _random_states(30)
    z1 = RNG.normal(0, 0.3, (1, 30))
    z2 = RNG.normal(0, 0.3, (1, 30))
    one = Material(0.3, 100.0, (Branch(0.7, 80.0, 2.0),))
    two = Material(0.3, 100.0, (Branch(0.35, 80.0, 2.0), Branch(0.35, 80.0, 2.0)))
    r1 = response(one, l1, l2, z1, z2, 0.17)
    r2 = response(two, l1, l2, np.vstack([z1, z1]), np.vstack([z2, z2]), 0.17)
    np.testing.assert_allclose(r2.W, r1.W, rtol=1e-12)
    for i in range(2):
        np.testing.assert_allclose(r2.S[i], r1.S[i], rtol=1e-12, atol=1e-13)
    for i in range(3):
        np.testing.assert_allclose(r2.H[i], r1.H[i], rtol=1e-12, atol=1e-13)
    # each half branch relaxes at the rate of the whole one (same tau), and dissipates half
    d1 = dashpot_rates(one, r1)
    d2 = dashpot_rates(two, r2)
    np.testing.assert_allclose(d2[0][0], d1[0][0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(d2[0][1], d1[0][0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(dissipation(two, r2), dissipation(one, r1), rtol=1e-12)


def test_zero_branches_is_the_hyperelastic_path():
    mat = Material(1.0, 270.0, ())
    l1, l2 = _random_states(10)
    r = response(mat, l1, l2, phi=0.1)
    assert r.branch_s[0].shape == (0, 10)
    assert np.all(np.isfinite(r.W))
    assert mat.short_time() == mat and mat.long_time() == mat


# ---------------------------------------------------------------- admissibility
@pytest.mark.parametrize("l1,l2", [(0.0, 1.0), (1.0, 0.0), (-1.2, 1.0), (1.1, -0.3), (np.nan, 1.0),
                                   (1.0, np.nan), (np.inf, 1.0)])
def test_non_positive_or_nan_stretch_is_rejected(l1, l2):
    mat = Material.paper(0.5)
    a = np.array([1.2, l1, 1.0])
    b = np.array([1.1, l2, 1.0])
    z = np.zeros((1, 3))
    with np.errstate(all="ignore"):
        r = response(mat, a, b, z, z, 0.1)
    with pytest.raises(InadmissibleState):
        check_admissible(a, b, r)


def test_gent_lock_is_rejected_for_the_equilibrium_spring_and_for_a_branch():
    J = 10.0
    mat = Material(0.5, J, (Branch(0.5, J, 1.0),))
    # equibiaxial I = 2 l^2 + l^-4 - 3 = J at l ~ 2.55: just below and just above
    ok = np.array([2.5])
    bad = np.array([2.6])
    z = np.zeros((1, 1))
    r_ok = response(mat, ok, ok, z, z)
    check_admissible(ok, ok, r_ok)
    assert 0.9 < r_ok.lock[0] < 1.0
    with np.errstate(all="ignore"):
        r_bad = response(mat, bad, bad, z, z)
    with pytest.raises(InadmissibleState):
        check_admissible(bad, bad, r_bad)
    # spring alpha fine (relaxed to xi = l it would be ... ) but the branch is over-stretched by a small xi
    zb = np.full((1, 1), np.log(0.5))
    with np.errstate(all="ignore"):
        r_b = response(mat, np.array([1.5]), np.array([1.5]), zb, zb)
    with pytest.raises(InadmissibleState):
        check_admissible(np.array([1.5]), np.array([1.5]), r_b)


def test_nan_never_escapes_check_admissible():
    """Any NaN that reaches a response (stretch, dashpot state, past-lock) makes check_admissible raise."""
    mat = _multi_material()
    l1, l2 = _random_states(8, 0.9, 1.3)
    z1, z2 = _random_zeta(mat, l1, l2, spread=0.05)
    for case in range(3):
        a, b, y1, y2 = l1.copy(), l2.copy(), z1.copy(), z2.copy()
        if case == 0:
            y1[1, 3] = np.nan
        elif case == 1:
            y2[0, 5] = np.nan
        else:
            a[2] = np.nan
        with np.errstate(all="ignore"):
            r = response(mat, a, b, y1, y2, 0.1)
        assert not np.all(np.isfinite(r.W))  # the NaN is visible ...
        with pytest.raises(InadmissibleState):  # ... and never accepted
            check_admissible(a, b, r)
    # and the gent() primitive never returns a finite value past the lock
    W, s, h, g = gent(np.array([1.5]), np.array([1.5]), 1.0, 5.0)
    assert g[0] <= 0 and np.isnan(W[0]) and np.isnan(s[0][0]) and np.isnan(h[0][0])


def test_admissible_random_states_pass():
    mat = _multi_material()
    l1, l2 = _random_states(100, 0.7, 1.8)
    z1, z2 = _random_zeta(mat, l1, l2, spread=0.1)
    r = response(mat, l1, l2, z1, z2, 0.1)
    check_admissible(l1, l2, r)
    assert np.all(np.isfinite(r.W)) and np.all(r.lock < 1)

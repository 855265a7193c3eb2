"""The paper's equilibrium figures (Lv et al. 2019): fig. 5 (seven coexisting equilibria at phi = 0.17,
p = 1.47) and the change of the fig. 4 p-V curves above phi = 0.1439 (hyperelastic, k = 1, Jlim = 270).

What the paper states is asserted as stated; what our model gives beyond that is reported in the issue.
Measured on the curves' grid (graded, g = 3; docs/numerics.md): the seven-state window at N = 100 is
1.46795 < p < 1.478307, then nine states up to the fold at 1.478798 (converged: 1.467606, 1.478223, 1.478961;
paper: 1.468 < p < 1.478). On the g = 1.5 grid the D-E part of the curve, with its bulge localised within
X < 0.01, was mesh sensitive (nine equilibria at N = 80, the fold pair missing at N = 100)."""

import numpy as np
import pytest

from dedae.analyses.equilibria import equilibria
from dedae.discrete.grid import STATIC_GRADING, Grid
from dedae.model.material import Material
from dedae.static.equilibria import equilibria_at, equilibrium_curve

PHI5, P5 = 0.17, 1.47
#: fig. 5's seven volumes, converged: Richardson (order 2) from 400 and 800 cells of the g = 3 grid (observed
#: orders 2.00-2.03 from 200/400/800; the extrapolations from 200/400 and 400/800 agree to 7.6e-7 relative)
FIG5_V = (1.469696, 2.191758, 3.896786, 3.930997, 4.025825, 4.169468, 288.368611)


def curves_grid(cells: int) -> Grid:
    """The grid of analysis: curve and dedae equilibria (numerics.grading null there: g = 3)."""
    return Grid.graded(cells, STATIC_GRADING)


# paper fig. 5: A, C, F, G convex; B, D, E not (labels in order of volume)
CONVEX_PATTERN = [True, False, True, False, False, True, True]


def _check_fig5(rows):
    V = [r["V"] for r in rows]
    assert V == sorted(V)
    assert len(rows) == 7, [(round(r["V"], 4), r["convex"], r["morse_index"]) for r in rows]
    assert [r["convex"] for r in rows] == CONVEX_PATTERN
    assert sum(r["convex"] for r in rows) == 4
    # under pressure control only the smallest (A, first branch) and largest (G, Gent-stiffened) are stable
    assert [r["stable"] for r in rows] == [True] + [False] * 5 + [True]
    assert all(r["morse_index"] >= 1 for r in rows[1:-1])
    assert rows[0]["V"] < 2.0 and rows[-1]["V"] > 100.0
    # the non-convex states carry the bulge at the centre: large pole stretch
    for r in rows:
        if not r["convex"]:
            assert r["pole_stretch"] > 7.0
    assert all(not r["slack"] for r in rows)


@pytest.fixture(scope="module")
def fig5_n100():
    return equilibria_at(Material.paper(1.0), curves_grid(100), PHI5, P5, V_max=np.inf)


def test_fig5_seven_equilibria_four_convex(fig5_n100):
    _check_fig5(fig5_n100)


def test_fig5_with_default_arguments():
    """`dedae equilibria --phi 0.17 --p 1.47` must list all seven (the command promises all equilibria), their
    volumes within 1.25e-3 of the converged ones at the default 100 cells (measured: 1.2e-3, state E; 5.7e-3 on
    the g = 1.5 grid), and nine equilibria at p = 1.4785, inside the fold pair 1.478223 / 1.478961."""
    rows = equilibria(PHI5, P5, k=1.0, cells=100)
    assert len(rows) == 7
    err = np.abs(np.array([r["V"] for r in rows]) / np.array(FIG5_V) - 1.0)
    assert np.all(err < 1.25e-3), err
    assert len(equilibria(PHI5, 1.4785, k=1.0, cells=100)) == 9


@pytest.mark.slow
def test_fig5_seven_equilibria_on_a_finer_grid():
    rows = equilibria_at(Material.paper(1.0), curves_grid(200), PHI5, P5, V_max=np.inf)
    _check_fig5(rows)
    err = np.abs(np.array([r["V"] for r in rows]) / np.array(FIG5_V) - 1.0)
    assert np.all(err < 3e-4), err  # second order: a quarter of the 100-cell error (measured 2.9e-4)


def _count_crossings(rows, p):
    ps = np.array([r["p"] for r in rows])
    a = ps[:-1] - p
    b = ps[1:] - p
    return int(np.sum(a * b < 0))


@pytest.fixture(scope="module")
def curve017():
    pts = equilibrium_curve(Material.paper(1.0), curves_grid(100), PHI5, p_max=2.5, V_max=np.inf,
                            max_points=3000).points
    return pts


def test_fig5_window_of_seven(curve017):
    """Seven equilibria throughout the paper's window 1.468 < p < 1.478, fewer just outside it."""
    inside = [1.469, 1.471, 1.473, 1.475, 1.477]
    for p in inside:
        assert _count_crossings(curve017.rows, p) == 7, p
    for p in (1.465, 1.485):
        assert _count_crossings(curve017.rows, p) == 5, p


@pytest.mark.slow
def test_fig5_window_by_newton():
    """The same window through the public call (each crossing refined by Newton)."""
    for p in (1.469, 1.477):
        assert len(equilibria_at(Material.paper(1.0), curves_grid(100), PHI5, p, V_max=np.inf)) == 7
    for p in (1.465, 1.485):
        assert len(equilibria_at(Material.paper(1.0), curves_grid(100), PHI5, p, V_max=np.inf)) == 5


def _maxima(pts):
    p = pts.column("p")
    d = np.diff(p)
    return int(np.sum((d[:-1] > 0) & (d[1:] < 0)))


def _fold_count(pts):
    """Folds of p along the curve change the Morse index by one: robust even if a tiny wiggle falls between
    two traced points."""
    mi = pts.column("morse_index")
    return int(np.sum(mi[1:] != mi[:-1]))


def _solved_maxima(pts):
    """Pressure maxima among the curve's solved-for folds."""
    return sum(f.maximum for f in pts.folds)


@pytest.mark.parametrize("phi,maxima", [(0.12, 1), (0.145, 2)])
def test_fig4_pressure_maxima_below_and_above_phi_01439(phi, maxima):
    """One pressure maximum at phi = 0.12; two at phi = 0.145 (the second appears at phi = 0.1439; the
    paper: about 0.145): the solved-for folds, the sampled points and the Morse index agree."""
    pts = equilibrium_curve(Material.paper(1.0), curves_grid(100), phi, p_max=2.5, V_max=np.inf).points
    assert _solved_maxima(pts) == maxima and len(pts.folds) == 2 * maxima
    assert _maxima(pts) == maxima
    assert _fold_count(pts) == 2 * maxima


def test_fig4_more_than_one_pressure_maximum_at_phi_017(curve017):
    assert _maxima(curve017) >= 2 and _solved_maxima(curve017) >= 2
    assert _fold_count(curve017) >= 4
    assert curve017.column("morse_index").max() >= 2


@pytest.mark.slow
def test_fig4_more_than_one_pressure_maximum_at_phi_016():
    pts = equilibrium_curve(Material.paper(1.0), curves_grid(100), 0.16, p_max=2.5, V_max=np.inf).points
    assert _maxima(pts) >= 2 and _fold_count(pts) >= 4

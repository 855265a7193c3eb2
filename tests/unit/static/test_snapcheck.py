"""A snap-through verified against the equilibrium curve through its fold (issue 13, point 3): the landing is the
first stable state past the fold on the curve at the fold's frozen dashpots (or the end of a descent that never
raises the potential), and a wrong landing is refused by either method."""

import numpy as np
import pytest

from dedae.discrete.grid import Grid
from dedae.discrete.membrane import Membrane
from dedae.model.loading import FixedAir
from dedae.model.material import Material
from dedae.static.continuation import follow_voltage
from dedae.static.descent import inflate
from dedae.static.problem import EquilibriumProblem
from dedae.static.snapcheck import verify_snap, verify_voltage_snap

HYPER = Material.paper(1.0)


@pytest.fixture(scope="module")
def ramp_snap():
    """The hyperelastic balloon (p0 = 1.9, Vc = 525, 40 cells) under a rising voltage: one snap from the
    voltage fold at phi ~ 0.155 to a larger balloon (fig. 12's quasi-static path)."""
    mem = Membrane(Grid.graded(40), HYPER)
    q = inflate(mem, 1.9).q
    prob = EquilibriumProblem(mem, FixedAir.through(1.9, mem.volume(q), 525.0), 0.0)
    path = follow_voltage(prob, q, 0.2, dphi=0.004)
    (snap,) = path.snaps
    return prob, snap


def test_the_landing_is_the_first_stable_state_past_the_fold(ramp_snap):
    prob, snap = ramp_snap
    check = verify_voltage_snap(prob, snap)
    assert check.verified and check.method == "curve", check.detail
    assert check.fold_V == pytest.approx(snap.state_before["V"], abs=1e-12)
    assert check.landing_V == pytest.approx(snap.state_after["V"], abs=1e-12)
    assert check.landing_V > check.fold_V + 1.0
    # at the fold's voltage the curve's state is 2e-5 from the landing, found 2e-7 further in phi (2 dphi_min);
    # continued to the landing's voltage it is the landing to Newton's tolerance (measured 4.5e-13)
    assert check.curve_V == pytest.approx(check.landing_V, rel=1e-5)
    assert check.curve_V != check.landing_V
    assert check.landing_dV < 1e-10 * check.landing_V
    assert check.potential_drop > 0
    assert check.curve_points > 3


def _perturbed(mem, q, factor):
    """q with every height scaled by ``factor``: a state at another volume."""
    x, z = mem.grid.split(q)
    return mem.grid.join(x, factor * z)


def test_a_wrong_landing_is_refused_by_the_curve(ramp_snap):
    """A landing perturbed to another volume (1% higher balloon), and the fold state itself (no jump), are not
    the first stable state past the fold."""
    prob, snap = ramp_snap
    mem = prob.membrane
    wrong = _perturbed(mem, snap.after, 1.01)
    assert abs(mem.volume(wrong) - mem.volume(snap.after)) > 1e-3 * mem.volume(snap.after)
    fold, landed = prob.at(phi=snap.phi), prob.at(phi=snap.state_after["phi"])
    check = verify_snap(fold, snap.before, landed, wrong)
    assert check.method == "curve" and not check.verified
    assert check.curve_V == pytest.approx(snap.state_after["V"], rel=1e-5)  # the curve still finds the real one
    stay = verify_snap(fold, snap.before, landed, snap.before)
    assert not stay.verified and stay.potential_drop == pytest.approx(0.0, abs=1e-12)


def test_the_descent_check_verifies_the_landing_and_refuses_a_wrong_one(ramp_snap):
    """With the curve cut after two points (no stable state past the fold on it) the check falls back to the
    recorded descent: it reaches the landing with G never rising, and does not reach a perturbed one."""
    prob, snap = ramp_snap
    mem = prob.membrane
    fold, landed = prob.at(phi=snap.phi), prob.at(phi=snap.state_after["phi"])
    check = verify_snap(fold, snap.before, landed, snap.after, max_points=2)
    assert check.method == "descent" and check.verified, check.detail
    assert check.curve_V is None and check.landing_dV < 1e-6 * check.landing_V
    wrong = verify_snap(fold, snap.before, landed, _perturbed(mem, snap.after, 1.01), max_points=2)
    assert wrong.method == "descent" and not wrong.verified
    assert np.isfinite(wrong.landing_dV) and wrong.landing_dV > 1e-3

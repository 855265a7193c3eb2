"""analysis: curve: curve.points states stored, the pressure folds as events at their solved-for places."""

import numpy as np
import pytest

from support import scene


def test_curve_points_are_what_is_stored_and_the_folds_are_events():
    from dedae.analyses.curve import run_curve

    points = 60
    sc = scene({"analysis": "curve", "material": {"k": 1}, "voltage": {"program": "constant", "phi": 0.0},
                "curve": {"points": points, "V_max": 10.0}, "numerics": {"cells": 30}})
    res = run_curve(sc)
    folds = [e for e in res.events if e.kind == "fold"]
    assert len(folds) == 1  # below V = 10 at phi = 0: the first pressure maximum only
    f = folds[0].data
    assert f["extremum"] == "maximum" and (f["morse_index_before"], f["morse_index_after"]) == (0, 1)
    c = res.curve
    assert len(c.V) == points + len(folds)
    # the fold is on the stored curve, and no stored point lies above it
    assert np.max(c.p) == pytest.approx(f["p"], abs=1e-12)
    assert c.V[int(np.argmax(c.p))] == pytest.approx(f["V"], abs=1e-12)
    assert 1.90 < f["p"] < 1.92
    assert np.all(np.hypot(np.diff(c.V), np.diff(c.p)) > 0)  # no point stored twice


def test_quasistatic_ramp_stores_its_voltage_fold_beside_the_snap():
    """A hyperelastic fixed-air ramp (p0 = 1.9, Vc = 525): one snap-through, starting at a 'fold' event at the
    same voltage with the state before the snap (Morse index of G 0 before, 1 after)."""
    from dedae.analyses.quasistatic import run_quasistatic

    sc = scene({"analysis": "quasistatic", "material": {"k": 1},
                "air": {"control": "fixed", "p0": 1.9, "chamber_volume": 525},
                "voltage": {"program": "ramp", "rate": 1, "phi_end": 0.2}, "time": {"t_end": 0.2, "outputs": 11},
                "numerics": {"cells": 30}})
    res = run_quasistatic(sc)
    snaps = [e for e in res.events if e.kind == "snap_through"]
    folds = [e for e in res.events if e.kind == "fold"]
    assert len(snaps) == 1 and len(folds) == 1
    f, s = folds[0], snaps[0]
    assert f.phi == s.phi and 0.15 < f.phi < 0.16
    assert f.data["V"] == pytest.approx(s.data["V_before"], rel=1e-10)
    assert f.data["parameter"] == "phi" and f.data["extremum"] == "maximum"
    assert (f.data["morse_index_before"], f.data["morse_index_after"]) == (0, 1)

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

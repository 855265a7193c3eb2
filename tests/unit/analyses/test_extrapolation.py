"""numerics.extrapolation: richardson -- runs on N and 2N cells combined to fourth order in 1/N
(dedae.analyses.extrapolation, docs/numerics.md, Richardson)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dedae
from dedae.analyses.extrapolation import combine, extrapolate
from dedae.analyses.result import Event, Result, SolverStats
from dedae.analyses.run import run_scene
from dedae.analyses.scene import scene_from
from dedae.io.config import load_config

OUTPUTS = [0.0, 0.1, 0.2, 0.4, 0.5]


def _s1_window(cells: int, extrapolation: str = "none"):
    """The bench's S1 (fig. 9: phi = 0.12 at t = 0+, Vc = 275, p0 = 1.9) through its snap-through at t ~ 0.312;
    rtol far below the space error so that the order in N shows."""
    cfg = load_config({"name": "s1_window", "material": {"k": 0.5},
                       "air": {"control": "fixed", "p0": 1.9, "chamber_volume": 275},
                       "voltage": {"program": "constant", "phi": 0.12},
                       "time": {"t_end": 0.5, "outputs": OUTPUTS},
                       "numerics": {"cells": cells, "rtol": 1e-9, "atol": 1e-11, "extrapolation": extrapolation}})
    return run_scene(scene_from(cfg))


def _at_outputs(res, name):
    """The scalar at each output time (the later state where an instant is stored twice)."""
    return np.array([res.scalars[name][np.flatnonzero(np.isclose(res.t, t, rtol=0, atol=1e-12))[-1]]
                     for t in OUTPUTS])


def _snap(res):
    return next(e for e in res.events if e.kind == "snap_through")


@pytest.fixture(scope="module")
def ladder():
    return {n: _s1_window(n, "richardson") for n in (20, 40, 80)}


def test_extrapolated_run_is_fourth_order_in_V_and_in_the_snap(ladder):
    """The observed order of the extrapolated V(t) and snap-through time from three levels is about 4 (a second
    order scheme without the cancellation shows 2), and it beats the plain run on its own fine grid."""
    R = {n: _at_outputs(r, "V") for n, r in ladder.items()}
    order_V = math.log2(np.max(np.abs(R[20] - R[40])) / np.max(np.abs(R[40] - R[80])))
    assert order_V > 3.3
    ts = {n: _snap(r).t for n, r in ladder.items()}
    order_t = math.log2(abs(ts[20] - ts[40]) / abs(ts[40] - ts[80]))
    assert order_t > 3.0
    # the extrapolation from 40 and 80 cells is nearer the 80/160 one than the plain 80-cell run is, by far
    fine80 = _s1_window(80)
    err_plain = np.max(np.abs(_at_outputs(fine80, "V") - R[80]))
    err_rich = np.max(np.abs(R[40] - R[80]))
    assert err_rich < err_plain / 20


def test_extrapolated_numbers_are_richardson_of_the_two_runs(ladder):
    """The result is the 2N-cell run's with V, the snap's instant and its jump combined by f2 + (f2 - f1)/3."""
    res = ladder[40]
    coarse, fine = _s1_window(40), _s1_window(80)
    assert np.allclose(_at_outputs(res, "V"), extrapolate(_at_outputs(coarse, "V"), _at_outputs(fine, "V")),
                       rtol=1e-12, atol=0)
    s, c, f = _snap(res), _snap(coarse), _snap(fine)
    assert s.t == pytest.approx(f.t + (f.t - c.t) / 3, rel=1e-12)
    assert s.data["V_after"] == pytest.approx(extrapolate(c.data["V_after"], f.data["V_after"]), rel=1e-12)
    # the fields are the fine grid's; the record says how the numbers were made
    assert len(res.X) == 81 and res.nodes["x"].shape[1] == 81
    x = res.info["extrapolation"]
    assert x["cells"] == [40, 80] and x["events_matched"] and x["extrapolated_until"] is None
    assert res.solver.steps == coarse.solver.steps + fine.solver.steps
    # the error estimate is the fine run's distance from the extrapolation
    assert x["error_estimate"]["V"] == pytest.approx(
        np.max(np.abs(_at_outputs(res, "V") - _at_outputs(fine, "V")) / _at_outputs(res, "V")), rel=1e-6)


def test_extrapolation_round_trips_through_the_archive(ladder, tmp_path):
    import dedae.io.archive  # noqa: F401  (Result.save needs the archive stage)

    path = ladder[20].save(tmp_path / "r.h5")
    d = dedae.info(path)
    assert d["extrapolation"]["cells"] == [20, 40] and d["extrapolation"]["method"] == "richardson"
    assert d["events"][0]["t"] == pytest.approx(_snap(ladder[20]).t, rel=1e-12)


def _hand_result(cells: int, t, V, events, status="complete"):
    t = np.asarray(t, float)
    V = np.asarray(V, float)
    return Result(name="x", analysis="transient", status=status, X=np.linspace(0, 1, cells + 1), t=t,
                  scalars={"V": V, "p": V * 0 + 1.0, "phi": V * 0 + 0.1}, nodes={}, cells={}, branches={},
                  events=tuple(events), solver=SolverStats(steps=10))


def test_runs_that_meet_different_events_are_extrapolated_only_before_the_first_difference():
    """A fold on one grid only (say the coarse one): the outputs and events before it are combined, the rest is
    the fine run's, and the record says from where."""
    snap = lambda t, v: Event("snap_through", t, 0.1, {"V_before": v, "V_after": v + 1})
    coarse = _hand_result(10, [0, 1, 1.5, 1.5, 2, 2.5, 2.5, 3], [1, 2, 3, 4, 5, 6, 7, 8],
                          [snap(1.5, 3.0), snap(2.5, 6.0)])
    fine = _hand_result(20, [0, 1, 1.6, 1.6, 2, 3], [1.3, 2.3, 3.3, 4.3, 5.3, 8.3], [snap(1.6, 3.3)])
    out = combine(coarse, fine)
    x = out.info["extrapolation"]
    assert not x["events_matched"] and x["extrapolated_until"] == 2.5 and "snap_through" in x["note"]
    assert out.scalars["V"][:2] == pytest.approx([1.4, 2.4])  # outputs before the difference: combined
    assert out.scalars["V"][-1] == 8.3  # after it: the fine run's
    assert out.events[0].t == pytest.approx(1.6 + 0.1 / 3) and out.events[0].data["V_before"] == pytest.approx(3.4)
    assert len(out.events) == 1
    # the event instants are left unpaired (their counts differ): the fine run's
    assert out.t[2] == 1.6 and out.scalars["V"][2] == 3.3


def test_runs_that_agree_shift_their_event_instants_with_the_events():
    coarse = _hand_result(10, [0, 1, 1.5, 1.5, 2], [1, 2, 3, 4, 5], [Event("snap_through", 1.5, 0.1, {})])
    fine = _hand_result(20, [0, 1, 1.2, 1.2, 2], [1.3, 2.3, 3.3, 4.3, 5.3], [Event("snap_through", 1.2, 0.1, {})])
    out = combine(coarse, fine)
    assert out.info["extrapolation"]["events_matched"]
    assert out.t[2] == out.t[3] == pytest.approx(1.1) and out.events[0].t == pytest.approx(1.1)
    assert out.scalars["V"] == pytest.approx([1.4, 2.4, 3.4, 4.4, 5.4])

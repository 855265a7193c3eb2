"""Hard cases of issue #7 (run level): every run ends where the physics says or with an honest status.

Each case states its expected outcome. Every run goes through the real solvers, is written to an archive and
read back (archive.load and archive.info): the status must be one of complete | stopped: <why> | failed: <why>
| interrupted, and nothing stored may be NaN. The coarse versions run in ``make test``; the full versions
(finer grids, longer times) carry the ``hard`` marker and run with ``make hard``.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from dedae.analyses import transient
from dedae.analyses.equilibria import equilibria
from dedae.static import equilibria as static_equilibria
from dedae.static.stability import equilibrium_state
from dedae.studies.job import run_config
from support import config_path
from dedae.io import archive
from dedae import cli
from dedae.io.config import ConfigError, load_config
from dedae.static.problem import EquilibriumProblem
from dedae.discrete.grid import Grid
from dedae.model.loading import FixedAir
from dedae.model.material import Material
from dedae.discrete.membrane import Membrane
from dedae.static.equilibria import equilibrium_curve

HONEST = re.compile(r"^(complete|interrupted|stopped: \S.*|failed: \S.*)$")
LEVELS = ["coarse", pytest.param("full", marks=pytest.mark.hard)]


@pytest.fixture(params=LEVELS)
def level(request):
    return request.param


def pick(level, coarse, full):
    return coarse if level == "coarse" else full


def run_archived(tmp_path, name, cfg: dict):
    """Run a config through the job path, write its archive, read it back; check honesty and finiteness."""
    cfg = load_config({"name": name, **cfg})
    res = run_config(cfg)
    path = tmp_path / f"{name}.h5"
    archive.write(res, path, cfg.yaml)
    back, d = archive.load(path), archive.info(path)
    assert HONEST.match(back.status), back.status
    assert d["status"] == back.status == res.status
    for part in (back.scalars, back.nodes, back.cells, back.branches):
        for key, v in part.items():
            assert np.all(np.isfinite(v)), f"{name}: non-finite values in {key}"
    assert np.all(np.diff(back.t) >= 0)
    return back, d


def snaps(res, stage=None):
    return [e for e in res.events if e.kind == "snap_through" and e.data.get("stage") == stage]


def assert_gas_law(res, Vc, p_atm=100.0):
    """The gas law at every stored state, to the algebraic tolerance of IDA's Newton iteration (measured
    <= 2e-9 relative on 60 cells at Vc = 1, below 1e-10 on the coarse grids)."""
    C = res.info["gas_lines"][0]["C"]
    law = (res.scalars["p"] + p_atm) * (res.scalars["V"] + Vc)
    assert np.max(np.abs(law - C)) / C < 1e-8


def assert_lyapunov(res):
    """Fixed phi and a fixed amount of air: G never increases, also across a jump."""
    assert np.all(np.diff(res.scalars["potential"]) <= 1e-6)
    for e in res.events:
        if e.kind == "snap_through":
            assert e.data["G_after"] < e.data["G_before"]


# ----------------------------------------------------------------------------- seven equilibria (fig. 5)

def _crossings(rows, p):
    ps = np.array([r["p"] for r in rows]) - p
    return int(np.sum(ps[:-1] * ps[1:] < 0))


def test_seven_equilibria_window(level, monkeypatch):
    """phi = 0.17, k = 1: seven equilibria for 1.468 < p < 1.478 (folds a few 1e-3 apart in p), fewer outside
    (N = 60 is the coarsest graded grid with all seven: N = 40 and 50 resolve five; on the curves' grid, g = 3, which
    dedae equilibria uses, the window at N = 100 is 1.46795 < p < 1.47831, nine states up to 1.47880)."""
    cells = pick(level, 60, 100)
    traced = []
    real = static_equilibria.equilibrium_curve
    monkeypatch.setattr(static_equilibria, "equilibrium_curve",
                        lambda *a, **k: traced.append(real(*a, **k)) or traced[-1])
    eqs = equilibria(0.17, 1.47, k=1.0, cells=cells)
    assert len(eqs) == 7 and sum(e["stable"] for e in eqs) == 2
    if level == "coarse":  # the curve equilibria crossed, crossed again just outside the window
        rows = traced[0].points.rows
        assert _crossings(rows, 1.47) == 7
        assert _crossings(rows, 1.462) < 7 and _crossings(rows, 1.486) < 7
    else:
        for p in (1.469, 1.477):
            assert len(equilibria(0.17, p, k=1.0, cells=cells)) == 7, p
        for p in (1.462, 1.486):
            assert len(equilibria(0.17, p, k=1.0, cells=cells)) < 7, p


# ----------------------------------------------------------------------------- inflation above the peak

def test_inflation_above_the_first_peak_snaps_and_says_so(tmp_path, level):
    """p0 = 2 > 1.9087 (first peak at phi = 0): the pumped inflation snaps at the peak onto the Gent-stiffened
    branch; the run records that snap (stage: inflation) and goes on from the landed state."""
    cells = pick(level, 16, 100)
    res, d = run_archived(tmp_path, "above", {"air": {"p0": 2.0}, "numerics": {"cells": cells},
                                              "time": {"t_end": pick(level, 1.0, 10.0), "outputs": 5}})
    assert res.status == "complete" and res.t[-1] == pytest.approx(pick(level, 1.0, 10.0))
    (e,) = snaps(res, "inflation")
    assert e.t == 0.0 and e.phi == 0.0 and "inflation" in res.info
    # the jump happens at this grid's first peak of the short-time p-V curve
    pts = equilibrium_curve(Material.paper(1.0), Grid.graded(cells), 0.0, p_max=2.5, V_max=10.0).points
    ps = np.array([r["p"] for r in pts.rows])
    first_peak = ps[np.argmax(np.diff(ps) < 0)]
    assert e.data["p_before"] == pytest.approx(first_peak, rel=2e-3)
    assert e.data["V_after"] > 20 * e.data["V_before"] and e.data["G_after"] < e.data["G_before"]
    assert res.info["V0"] == pytest.approx(res.scalars["V"][0], rel=1e-12) and res.info["V0"] > 100
    assert_gas_law(res, 525.0)
    assert_lyapunov(res)
    assert d["events"][0]["stage"] == "inflation"


def test_inflation_snap_stops_a_run_that_stops_at_snaps(tmp_path):
    res, _ = run_archived(tmp_path, "above_stop", {"air": {"p0": 2.0}, "numerics": {"cells": 12},
                                                   "events": {"snap_through": "stop"}})
    assert res.status == "stopped: snap_through (during the inflation)"
    assert len(res.t) == 1 and res.scalars["V"][0] > 100


def test_inflation_with_no_stable_state_is_a_runaway_not_a_traceback(tmp_path, capsys):
    """Jlim = 1e5: past the peak nothing stops the balloon below runaway_V: a clear stop, exit 0."""
    f = tmp_path / "runaway.yaml"
    f.write_text("material: {jlim: 1.0e5}\nair: {p0: 2.0}\nnumerics: {cells: 12}\n")
    assert cli.main(["run", str(f), "-o", str(tmp_path / "r.h5")]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    d = archive.info(tmp_path / "r.h5")
    assert d["status"].startswith("stopped: runaway during the inflation") and "passed 1000" in d["status"]
    assert d["events"][0]["kind"] == "runaway" and d["samples"]["t"] == []


# ----------------------------------------------------------------------------- the equilibrium share k

@pytest.mark.parametrize("k", [0.01, 0.99])
def test_nearly_fluid_and_nearly_elastic(tmp_path, level, k):
    """The instantaneous response does not depend on k (xi = 1: both springs see l); the creep does.
    k = 0.99 relaxes to its long-time (xi = l) equilibrium, close to the short-time one; k = 0.01 has
    a long-time peak of 0.019 < p0 and creeps far, snapping under fixed air: G drops all along."""
    cells, t_end = pick(level, 16, 60), pick(level, 3.0, 20.0)
    base = {"air": {"p0": 1.2}, "numerics": {"cells": cells}, "material": {"k": k}}
    res, _ = run_archived(tmp_path, f"k{k}", {**base, "time": {"t_end": t_end, "outputs": 7}})
    ref, _ = run_archived(tmp_path, "k05", {**base, "material": {"k": 0.5}, "time": {"t_end": 0.01, "outputs": 2}})
    assert res.info["V0"] == pytest.approx(ref.info["V0"], rel=1e-12)
    assert res.status == "complete"
    assert_gas_law(res, 525.0)
    assert_lyapunov(res)
    V = res.scalars["V"]
    assert np.all(np.diff(V) >= -1e-9)  # creep: the volume only grows at phi = 0
    if k == 0.99:
        long, _ = run_archived(tmp_path, "k099_long", {**base, "analysis": "quasistatic",
                                                       "curve": {"limit": "long"}})
        V_long = long.scalars["V"][0]
        assert V[0] < V[-1] <= V_long * (1 + 1e-6)
        assert (V_long - V[-1]) < 0.1 * (V_long - V[0])  # t_end >> t_v: mostly relaxed
        assert (V_long - V[0]) / V[0] < 0.05  # nearly elastic: short and long time nearly agree
    else:
        assert V[-1] > 3 * V[0]


def test_k1_exactly_is_hyperelastic_and_in_equilibrium(tmp_path):
    """k = 1: no dashpots, no time dependence: the transient is the equilibrium at phi (no xi fields)."""
    cells = 16
    res, _ = run_archived(tmp_path, "k1", {"material": {"k": 1.0}, "voltage": {"phi": 0.1},
                                           "numerics": {"cells": cells}, "time": {"t_end": 2.0, "outputs": 5}})
    assert res.status == "complete" and res.branches == {}
    grid = Grid.graded(cells)
    mem = Membrane(grid, Material.paper(1.0))
    q = grid.join(res.nodes["x"][-1], res.nodes["z"][-1])
    prob = EquilibriumProblem(mem, FixedAir.through(1.9, res.info["V0"], 525.0), 0.1)
    T = prob.terms(q)
    assert prob.balanced(T.gradient, T.cells, 1e-7)
    assert equilibrium_state(prob, q)["stability"] > 0 and res.scalars["phi"][-1] == 0.1


@pytest.mark.parametrize("analysis", ["quasistatic", "curve"])
def test_k0_long_time_analyses_are_refused(tmp_path, capsys, analysis):
    """k = 0: no equilibrium spring, so no long-time equilibrium: analyses that need it are config errors."""
    with pytest.raises(ConfigError) as err:
        load_config({"analysis": analysis, "material": {"k": 0}, "curve": {"limit": "long"}})
    assert err.value.key == "material.k"
    f = tmp_path / "k0.yaml"
    f.write_text(f"analysis: {analysis}\nmaterial: {{k: 0}}\ncurve: {{limit: long}}\n")
    assert cli.main(["run", str(f), "-o", str(tmp_path / "k0.h5")]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith("dedae: error: material.k: ") and "\n" not in line
    assert not (tmp_path / "k0.h5").exists()
    # the short-time limit of the same material exists (xi = 1: modulus 1)
    load_config({"analysis": analysis, "material": {"k": 0}, "curve": {"limit": "short"}})


def test_k0_transient_creeps_to_the_gas_and_says_there_is_no_long_time_equilibrium(tmp_path, level):
    """k = 0, fixed air: the fluid membrane flows while the gauge pressure lasts; V tends to the gas's
    zero-gauge volume C/p_atm - Vc from below and p to 0, never to an equilibrium of the membrane."""
    res, _ = run_archived(tmp_path, "k0", {"material": {"k": 0.0}, "air": {"p0": 1.2},
                                           "numerics": {"cells": pick(level, 16, 60)},
                                           "time": {"t_end": pick(level, 5.0, 20.0), "outputs": 11}})
    # the gauge pressure decays exponentially (2e-14 of p0 by t = 19 at 60 cells): with nothing else to carry the
    # membrane, its tension goes with it, and a run that gets there ends at the slack state, honestly
    assert res.status == "complete" or (res.status.startswith("stopped: slack")
                                        and res.scalars["p"][-1] < 1e-9 * res.scalars["p"][0]), res.status
    assert "no long-time equilibrium" in res.info["long_time"]
    assert_gas_law(res, 525.0)
    assert_lyapunov(res)
    C = res.info["gas_lines"][0]["C"]
    V_zero = C / 100.0 - 525.0
    V, p = res.scalars["V"], res.scalars["p"]
    assert np.all(np.diff(V) >= -1e-9) and np.all(np.diff(p) <= 1e-12)
    assert 0 < p[-1] < 1e-2 * p[0]
    assert 0 < V_zero - V[-1] < 0.01 * V_zero


@pytest.mark.hard
def test_k0_under_pressure_control_ends_at_an_honest_stop(tmp_path):
    """k = 0 at a held pressure: nothing resists the creep; the balloon snaps and ends at the Gent lock."""
    res, _ = run_archived(tmp_path, "k0p", {"material": {"k": 0.0}, "air": {"p0": 1.2, "control": "pressure"},
                                            "numerics": {"cells": 16}, "time": {"t_end": 5.0, "outputs": 5}})
    assert res.status in ("stopped: gent_lock",) or res.status.startswith("stopped: runaway")
    assert res.scalars["V"][-1] > 100 * res.scalars["V"][0]
    assert np.all(res.scalars["p"] == 1.2)


# ----------------------------------------------------------------------------- chamber volume extremes

def test_huge_chamber_is_pressure_control(tmp_path, level):
    """Vc = 1e6 holds the pressure: V(t) matches pressure control to 1e-3 (relative), and the gap shrinks
    like 1/Vc (dp = -(p + p_atm) dV / Vc): ten times larger at Vc = 1e5."""
    # t_end = 3: before the creep reaches the fold (p0 = 1.2 is above the long-time peak 0.954)
    common = {"air": {"p0": 1.2}, "numerics": {"cells": pick(level, 16, 60)}, "time": {"t_end": 3.0, "outputs": 7}}
    press, _ = run_archived(tmp_path, "press", {**common, "air": {"p0": 1.2, "control": "pressure"}})
    gaps = {}
    for Vc in (1e5, 1e6):
        res, _ = run_archived(tmp_path, f"vc{Vc:g}", {**common, "air": {"p0": 1.2, "chamber_volume": Vc}})
        assert res.status == press.status == "complete"
        assert np.allclose(res.t, press.t)
        assert_gas_law(res, Vc)
        gaps[Vc] = np.max(np.abs(res.scalars["V"] - press.scalars["V"]) / press.scalars["V"])
        dp = res.scalars["p"] - 1.2
        assert np.allclose(dp, -(1.2 + 100) * (res.scalars["V"] - res.scalars["V"][0]) / Vc, rtol=1e-3, atol=1e-12)
    assert gaps[1e6] < 1e-3
    assert 5 < gaps[1e5] / gaps[1e6] < 20
    assert press.scalars["V"][-1] > 1.5 * press.scalars["V"][0]  # the creep the comparison is about


def test_tiny_chamber_holds_the_balloon(tmp_path, level):
    """Vc = 1: the gas is stiff; the balloon can grow only until the gauge pressure vanishes,
    V < C/p_atm - Vc, so the fig. 9 voltage that snaps at Vc = 275 only lets the pressure fall."""
    res, _ = run_archived(tmp_path, "vc1", {"air": {"chamber_volume": 1.0}, "voltage": {"phi": 0.12},
                                            "numerics": {"cells": pick(level, 16, 60)},
                                            "time": {"t_end": pick(level, 3.0, 10.0), "outputs": 7}})
    assert res.status == "complete"
    assert_gas_law(res, 1.0)
    assert_lyapunov(res)
    C = res.info["gas_lines"][0]["C"]
    assert np.all(res.scalars["V"] < C / 100.0 - 1.0) and np.all(res.scalars["p"] > 0)
    assert res.scalars["p"][-1] < 0.6 * res.info["p0"]
    assert not snaps(res)


# ----------------------------------------------------------------------------- ramp-rate extremes

def test_very_fast_ramp_follows_the_short_time_curve(tmp_path, level):
    """K = 100: the dashpots have no time (t = phi/K ~ 1e-3): V(phi) is the short-time (xi = 1) curve within
    1 %, a little above it (creep only adds volume), the gap growing with phi."""
    cells = pick(level, 16, 60)
    short, _ = run_archived(tmp_path, "short", {"analysis": "quasistatic", "numerics": {"cells": cells},
                                                "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.145}})
    fast, _ = run_archived(tmp_path, "fast", {"voltage": {"program": "ramp", "rate": 100.0},
                                              "numerics": {"cells": cells}, "time": {"t_end": 0.0014, "outputs": 15}})
    assert fast.status == "complete" and not snaps(fast)
    gaps = []
    for phi in (0.05, 0.1, 0.14):
        v_fast = np.interp(phi, fast.scalars["phi"], fast.scalars["V"])
        v_short = np.interp(phi, short.scalars["phi"], short.scalars["V"])
        gaps.append((v_fast - v_short) / v_short)
    assert all(0 < g < 0.01 for g in gaps) and gaps == sorted(gaps)


def test_very_slow_ramp_follows_the_long_time_curve(tmp_path, level):
    """K = 0.001: the dashpots keep up (t_v << phi/K): V(phi) is the long-time (xi = l) curve to 5e-4, and
    far (> 100 %) from the short-time one."""
    cells = pick(level, 16, 40)
    long, _ = run_archived(tmp_path, "long", {"analysis": "quasistatic", "curve": {"limit": "long"},
                                              "numerics": {"cells": cells},
                                              "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.07}})
    short, _ = run_archived(tmp_path, "short", {"analysis": "quasistatic", "numerics": {"cells": cells},
                                                "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.07}})
    slow, _ = run_archived(tmp_path, "slow", {"voltage": {"program": "ramp", "rate": 0.001},
                                              "numerics": {"cells": cells},
                                              "time": {"t_end": pick(level, 60.0, 70.0), "outputs": 13}})
    assert slow.status == "complete"
    for phi in (0.02, 0.04, 0.06):
        v = {n: np.interp(phi, r.scalars["phi"], r.scalars["V"]) for n, r in
             (("slow", slow), ("long", long), ("short", short))}
        assert abs(v["slow"] - v["long"]) / v["long"] < 5e-4, (phi, v)
        assert v["slow"] > 2 * v["short"]


# ----------------------------------------------------------------------------- long times, grids

def test_long_relaxation_ends_at_the_long_time_equilibrium(tmp_path, level):
    """t_end = 1000 t_v, fixed air Vc = 500, p0 = 1.2 (fig. 7b, creeps to rest): the end state is the xi = l
    equilibrium on the same gas line (quasistatic, curve.limit long), to 1e-5."""
    cells = pick(level, 16, 100)
    common = {"air": {"p0": 1.2, "chamber_volume": 500.0}, "numerics": {"cells": cells}}
    res, _ = run_archived(tmp_path, "t1000", {**common, "time": {"t_end": 1000.0, "outputs": 11}})
    long, _ = run_archived(tmp_path, "long", {**common, "analysis": "quasistatic", "curve": {"limit": "long"}})
    assert res.status == "complete" and res.t[-1] == 1000.0 and not snaps(res)
    assert res.scalars["V"][-1] == pytest.approx(long.scalars["V"][0], rel=1e-5)
    assert res.scalars["pole_stretch"][-1] == pytest.approx(long.scalars["pole_stretch"][0], rel=1e-5)
    # xi = l reached: the dashpot stretches equal the total ones
    assert np.allclose(res.branches["xi1"][-1, 0], res.cells["l1"][-1], rtol=1e-4)
    assert np.allclose(res.branches["xi2"][-1, 0], res.cells["l2"][-1], rtol=1e-4)


FIG9 = {"voltage": {"phi": 0.12}, "air": {"chamber_volume": 275.0}}


def _fig9_snap_time(tmp_path, cells, t_end, lyapunov=True):
    """The fig. 9 scene on ``cells`` cells: complete, one snap-through (and G never rising); its time."""
    res, _ = run_archived(tmp_path, f"n{cells}", {**FIG9, "numerics": {"cells": cells},
                                                  "time": {"t_end": t_end, "outputs": 3}})
    assert res.status == "complete"
    if lyapunov:
        assert_lyapunov(res)
    (e,) = snaps(res)
    return e.t


def test_coarsest_grid_still_snaps_where_a_finer_one_does(tmp_path):
    """N = 10: the fig. 9 scene (phi = 0.12, Vc = 275) snaps at the time a finer grid gives, within 2 %."""
    assert _fig9_snap_time(tmp_path, 10, 0.5) == pytest.approx(_fig9_snap_time(tmp_path, 16, 0.5), rel=0.02)


@pytest.mark.hard
def test_finest_grid_1600_cells(tmp_path):
    """N = 1600 (graded): the same snap as N = 200 (space error ~ N^-2), an honest end, finite fields."""
    t_snap = {cells: _fig9_snap_time(tmp_path, cells, 0.4, lyapunov=False) for cells in (200, 1600)}
    assert t_snap[1600] == pytest.approx(t_snap[200], rel=2e-3)


# ----------------------------------------------------------------------------- Gent lock, runaway

def _max_lock(res, jlim=270.0):
    l1, l2 = res.cells["l1"], res.cells["l2"]
    Ia = l1 ** 2 + l2 ** 2 + 1 / (l1 * l2) ** 2 - 3
    out = Ia / jlim
    if res.branches:
        x1, x2 = res.branches["xi1"][:, 0], res.branches["xi2"][:, 0]
        Ib = (l1 / x1) ** 2 + (l2 / x2) ** 2 + (x1 * x2 / (l1 * l2)) ** 2 - 3
        out = np.maximum(out, Ib / jlim)
    return out.max(axis=1)


def test_load_driving_to_the_gent_lock_gives_the_event_not_nan(tmp_path, level):
    """A rising voltage at a held pressure: snap onto the Gent branch, then I/J -> 1. The run stops at
    gent_lock_fraction (0.98) with a gent_lock event; with gent_lock: record it goes on (I/J < 1 always)."""
    common = {"air": {"p0": 1.5, "control": "pressure"}, "voltage": {"program": "ramp", "rate": 1.0},
              "numerics": {"cells": pick(level, 16, 60)}, "time": {"t_end": 1.0, "outputs": 5}}
    stop, _ = run_archived(tmp_path, "lock", common)
    assert stop.status == "stopped: gent_lock"
    assert [e.kind for e in stop.events][-1] == "gent_lock" and snaps(stop)
    lock = _max_lock(stop)
    assert lock[-1] == pytest.approx(0.98, abs=2e-3) and np.all(lock <= 0.98 + 2e-3)
    if level == "coarse":
        return
    rec, _ = run_archived(tmp_path, "lock_rec", {**common, "events": {"gent_lock": "record"}})
    assert HONEST.match(rec.status) and any(e.kind == "gent_lock" for e in rec.events)
    assert np.all(_max_lock(rec) < 1.0)
    if rec.status == "complete":
        assert rec.t[-1] == pytest.approx(1.0)


def test_snap_with_no_landing_below_the_lock_is_a_runaway(tmp_path):
    """Jlim = 1e5 at a held p = 1.2 above the long-time peak (0.954): the creep ends in a fold past which no
    state exists below runaway_V: status runaway, the last stored state the one before the fold."""
    res, d = run_archived(tmp_path, "runaway", {"material": {"jlim": 1e5}, "air": {"p0": 1.2, "control": "pressure"},
                                                "numerics": {"cells": 16}, "time": {"t_end": 10.0, "outputs": 5}})
    assert res.status == "stopped: runaway (no stable landing below V = 1000)"
    last = res.events[-1]
    assert last.kind == "runaway" and 0 < last.t < 10 and "passed 1000" in last.data["reason"]
    assert res.scalars["V"][-1] < 10 and res.t[-1] <= last.t
    assert d["final"]["t"] == pytest.approx(res.t[-1])


# ----------------------------------------------------------------------------- repeated snaps, hysteresis

def test_snap_then_creep_with_no_false_second_snap(tmp_path, level):
    """Full: phi = 0.15 held at Vc = 400: the creep reaches a fold at t = 0.0465, the balloon snaps onto a
    shallow state and creeps on towards zero gauge pressure with no second fold. (Earlier versions recorded a
    second 'snap' at t = 1.179, V 10.189 -> 10.215 at a gauge pressure of 0.015, G unchanged to 4e-7 of
    itself: the fold extrapolated from the indicator's fall towards slack, the artefact of issue 13; the
    arclength leg meets no fold there.) Coarse: relaxation with no voltage, k = 0.5, p0 = 1.2, Vc = 5000
    (fig. 7b), which has ONE snap (the independent references). Every jump grows V and lowers G; V grows
    after it."""
    if level == "coarse":
        cfg = {"air": {"p0": 1.2, "chamber_volume": 5000.0}, "numerics": {"cells": 16},
               "time": {"t_end": 5.0, "outputs": 6}}
    else:
        cfg = {"voltage": {"phi": 0.15}, "air": {"chamber_volume": 400.0}, "numerics": {"cells": 60},
               "time": {"t_end": 1.2, "outputs": 4}}
    count, gap = 1, 0.0
    res, _ = run_archived(tmp_path, "twice", cfg)
    assert res.status == "complete"
    s = snaps(res)
    assert len(s) == count and all(0 < a.t < b.t - gap for a, b in zip(s, s[1:]))
    for e in s:
        assert e.data["V_after"] > e.data["V_before"] and e.data["G_after"] < e.data["G_before"]
    assert all(b.data["V_before"] > a.data["V_after"] for a, b in zip(s, s[1:]))  # creep in between
    assert_lyapunov(res)
    assert_gas_law(res, cfg["air"]["chamber_volume"])


@pytest.mark.hard
def test_snap_then_voltage_off_and_on_again_under_a_table_program(tmp_path):
    """phi up to 0.13 (snap at phi ~ 0.103), held, down to 0 and held, up again. The snapped balloon does not
    come back: at phi = 0 it keeps creeping outwards (V grows from t = 4 to 6, far above the first snap's
    V_before). The second ramp raises it to a second, smaller fold at nearly the same voltage (t = 6.795,
    phi = 0.1034): V 5.949 -> 6.006 at 16 cells, a jump that grows under refinement (0.057, 0.099, 0.107 at 16,
    32 and 64 cells), so it is the model's, not the grid's. (It is a fold pair closer than one step of the
    arclength leg: the leg of issue 13 stepped over it and this test asserted one snap; the leg now bounds the
    indicator's change per step.)"""
    table = [[0, 0], [1, 0.13], [3, 0.13], [4, 0], [6, 0], [7, 0.13], [8, 0.13]]
    res, _ = run_archived(tmp_path, "twice_table", {"voltage": {"program": "table", "table": table},
                                                    "air": {"chamber_volume": 275.0}, "numerics": {"cells": 16},
                                                    "time": {"t_end": 8.0, "outputs": 17}})
    assert res.status == "complete"
    s = snaps(res)
    assert len(s) == 2
    first, second = s
    assert 0 < first.t < 1 and first.phi == pytest.approx(0.1034, abs=2e-3)
    assert 6 < second.t < 7 and second.phi == pytest.approx(0.1034, abs=2e-3)
    for e in s:
        assert e.data["V_after"] > e.data["V_before"] and e.data["G_after"] < e.data["G_before"]
    assert second.data["V_after"] - second.data["V_before"] == pytest.approx(0.057, abs=0.01)
    t, V = res.t, res.scalars["V"]
    off = (t >= 4.0) & (t <= 6.0)
    assert np.all(np.diff(V[off]) > 0) and V[off][0] > first.data["V_before"]  # creeping outwards at phi = 0
    assert second.data["V_before"] > V[off][-1]  # the second ramp raises it to its fold


def test_voltage_up_and_down_is_hysteretic(tmp_path, level):
    """Hyperelastic (k = 1), Vc = 525: phi up to 0.17 and back to 0. The balloon snaps up at phi_up and back
    down (V falls) at phi_down < phi_up; between them the down path holds a larger V than the up path;
    at phi = 0 it is back at V0 (elastic)."""
    res, _ = run_archived(tmp_path, "hyst", {"material": {"k": 1.0}, "numerics": {"cells": pick(level, 16, 60)},
                                             "voltage": {"program": "table", "table": [[0, 0], [1, 0.17], [2, 0]]},
                                             "time": {"t_end": 2.0, "outputs": 5}})
    assert res.status == "complete"
    s = snaps(res)
    ups = [e for e in s if e.t < 1 and e.data["V_after"] > e.data["V_before"]]
    downs = [e for e in s if e.t > 1 and e.data["V_after"] < e.data["V_before"]]
    assert ups and downs
    phi_up, phi_down = ups[0].phi, downs[-1].phi
    assert phi_down < phi_up - 0.005
    t, phi, V = res.t, res.scalars["phi"], res.scalars["V"]
    mid = 0.5 * (phi_up + phi_down)
    up = np.interp(mid, phi[t <= 1], V[t <= 1])
    down = np.interp(mid, phi[t >= 1][::-1], V[t >= 1][::-1])
    assert down > 1.1 * up
    assert V[-1] == pytest.approx(res.info["V0"], rel=1e-6)
    assert res.critical["kind"] == "snap_through" and res.critical["phi"] == pytest.approx(phi_up)


@pytest.mark.hard
def test_viscoelastic_up_and_down_is_hysteretic(tmp_path):
    """k = 0.5, Vc = 275: phi up to 0.13 (snap) and back to 0: on the way down V exceeds the up path's."""
    res, _ = run_archived(tmp_path, "hyst_ve", {"voltage": {"program": "table", "table": [[0, 0], [1, 0.13], [2, 0]]},
                                                "air": {"chamber_volume": 275.0}, "numerics": {"cells": 16},
                                                "time": {"t_end": 2.0, "outputs": 11}})
    assert res.status == "complete" and snaps(res)
    t, phi, V = res.t, res.scalars["phi"], res.scalars["V"]
    for p in (0.05, 0.1):
        up = np.interp(p, phi[t <= 1], V[t <= 1])
        down = np.interp(p, phi[t >= 1][::-1], V[t >= 1][::-1])
        assert down > 1.1 * up  # a loop far wider than the space error at N = 16 (~1 %)
    # the critical voltage of a table program is a voltage of the table (not rate * t)
    assert 0 < res.critical["phi"] <= 0.13


def test_a_landing_that_does_not_converge_is_a_failure_not_a_runaway(tmp_path, monkeypatch, capsys):
    """A descent that finds no minimum (e.g. near zero gauge pressure, where the membrane goes slack) is not
    evidence of a runaway: the status says 'failed: no landing found', exit 1, the archive is written."""
    from dedae.static.errors import NoConvergence

    def stuck(problem, q, V_max=1e3, max_iter=10000, direction=None):
        raise NoConvergence("descent: too many iterations")

    monkeypatch.setattr(transient, "land", stuck)
    f = tmp_path / "fig9.yaml"
    f.write_text("voltage: {phi: 0.12}\nair: {chamber_volume: 275}\nnumerics: {cells: 10}\n"
                 "time: {t_end: 0.5, outputs: 3}\n")
    assert cli.main(["run", str(f), "-o", str(tmp_path / "f.h5"), "--quiet"]) == 1
    d = archive.info(tmp_path / "f.h5")
    assert d["status"] == "failed: no landing found after the snap-through (descent: too many iterations)"
    assert d["events"][-1]["kind"] == "landing_failed" and 0.2 < d["events"][-1]["t"] < 0.5
    assert "Traceback" not in capsys.readouterr().err


def test_critical_voltage_of_a_table_program_is_a_table_voltage(tmp_path):
    """A table program without a snap (k = 1, Vc = 275, phi up to 0.15 and back): the steepest growth is
    reported at a voltage of the path (it was rate * t = t before, up to 2 here)."""
    res, _ = run_archived(tmp_path, "tab", {"material": {"k": 1.0}, "air": {"chamber_volume": 275.0},
                                            "numerics": {"cells": 12}, "time": {"t_end": 2.0, "outputs": 3},
                                            "voltage": {"program": "table", "table": [[0, 0], [1, 0.15], [2, 0]]}})
    assert res.status == "complete" and not snaps(res)
    c = res.critical
    assert c["kind"] == "steepest_growth" and 0.1 < c["phi"] <= 0.15 and c["t"] <= 1.0
    assert c["dV_dphi"] > 0


def test_a_failed_landing_still_marks_where_stability_was_lost(tmp_path, monkeypatch):
    """A ramp whose snap finds no landing: the critical voltage is that fold (as for a runaway)."""
    from dedae.static.errors import NoConvergence

    def stuck(problem, q, V_max=1e3, max_iter=10000, direction=None):
        raise NoConvergence("descent: too many iterations")

    monkeypatch.setattr(transient, "land", stuck)
    res, _ = run_archived(tmp_path, "ramp", {"voltage": {"program": "ramp", "rate": 1.0}, "numerics": {"cells": 10},
                                             "time": {"t_end": 0.2, "outputs": 3}})
    assert res.status.startswith("failed: no landing found")
    ev = res.events[-1]
    assert ev.kind == "landing_failed"
    assert res.critical["kind"] == "snap_through" and res.critical["phi"] == pytest.approx(ev.phi)
    assert res.critical["landing"].startswith("not found")


@pytest.mark.hard
def test_paper_fig12_fast_ramp_ends_at_slack_not_as_a_solver_failure(tmp_path):
    """configs/fig12_ramp_K1_vc525.yaml (80 cells): after its snap at phi = 0.1246 the balloon loses meridional
    tension near t = 0.1845, where IDA stalls just before the slack event's zero (min sigma1 ~ 6e-7). That is
    the slack event (analyses.transient.SLACK_EDGE), not a failure; the critical voltage is the snap's."""
    cfg = load_config(config_path("fig12_ramp_K1_vc525"))
    res = run_config(cfg)
    assert res.status.startswith("stopped: slack"), res.status
    assert res.events[-1].kind == "slack" and 0.18 < res.events[-1].t < 0.19
    assert res.critical["kind"] == "snap_through" and res.critical["phi"] == pytest.approx(0.1246, abs=5e-4)


@pytest.mark.hard
def test_paper_fig12_ramp_k05_reaches_slack_in_bounded_steps():
    """configs/fig12_ramp_K05_vc525.yaml as shipped (80 cells, rtol 1e-6): the cap's meridional tension vanishes
    at phi = 0.179426 (rtol 1e-7, with IDA's own step growth and with dedae's: 0.179427, 0.179426). On the
    approach IDA's hold-or-double step rule locked into a cycle at order one (an error-test failure every other
    step, a Jacobian every step): 10,795 steps with the node coordinates measured against themselves, 4,818
    against the clamp radius, 1,351 with the step grown by at most 1.3 (dedae.transient.step_growth). The slack
    state and the critical voltage stay within the tolerance's reach of their converged values."""
    res = run_config(load_config(config_path("fig12_ramp_K05_vc525")))
    assert res.status.startswith("stopped: slack"), res.status
    assert res.events[-1].kind == "slack" and res.events[-1].phi == pytest.approx(0.179426, abs=1e-4)
    assert res.critical["kind"] == "steepest_growth" and res.critical["phi"] == pytest.approx(0.10859, abs=2e-5)
    assert res.solver.steps < 1800, res.solver.steps


@pytest.mark.hard
@pytest.mark.parametrize("name,phi_fold", [("fig12_ramp_K1_vc525", 0.12457), ("fig15_ramp_K05_vc275", 0.13582),
                                           ("fig15_ramp_K1_vc275", 0.15369)])
def test_ramps_snap_once_at_the_fold_and_meet_no_other_until_slack(name, phi_fold):
    """Issue 13: the references (finite differences through the fold in arclength, shooting) have one fold on
    each of these ramps and none after it until the meridional tension is lost; the late tiny 'snaps' dedae
    used to record came from the indicator falling towards slack without a fold (the arclength leg shows dt/ds
    staying positive there)."""
    res = run_config(load_config(config_path(name)))
    kinds = [e.kind for e in res.events]
    assert kinds.count("snap_through") == 1, res.events
    (snap,) = [e for e in res.events if e.kind == "snap_through"]
    assert snap.phi == pytest.approx(phi_fold, abs=1e-4)
    assert snap.data["V_after"] > snap.data["V_before"]
    assert res.status.startswith("stopped: slack"), res.status
    for kind in set(kinds) - {"snap_through"}:  # each state event once per crossing (no repeat at the same X)
        xs = [e.data.get("X") for e in res.events if e.kind == kind]
        assert len(xs) == len(set(xs)), (kind, xs)


@pytest.mark.hard
def test_fig12_ramp_K05_vc525_records_each_hoop_crossing_once():
    """Issue 13: this ramp recorded hoop_compression at the same X twice (t = 0.35881 and 0.35899) with no
    release between; a crossing is recorded once, a new one only after a real sign change back."""
    res = run_config(load_config(config_path("fig12_ramp_K05_vc525")))
    hoop = [e for e in res.events if e.kind in ("hoop_compression", "hoop_release")]
    kinds = [e.kind for e in hoop]
    assert kinds and kinds[0] == "hoop_compression"
    assert all(a != b for a, b in zip(kinds, kinds[1:])), kinds  # compression and release alternate

"""Config schema: defaults, overrides, and every bad input of issue 4 giving a ConfigError that names the key."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import yaml

from _io_synthetic import leaf_keys
from dedae.io.config import Config, ConfigError, DEFAULTS, load_config, parse_yaml

LINE = re.compile(r"^(?P<key>\S+): (?P<what>.+); allowed: (?P<allowed>.+)$")


def test_interface_keys_have_documented_defaults(tmp_path):
    f = tmp_path / "scene9.yaml"
    f.write_text("voltage:\n  phi: 0.12\n")
    cfg = load_config(f)
    assert isinstance(cfg, Config)
    assert cfg.name == "scene9" and cfg.get("name") == "scene9"
    assert cfg.get("output.archive") == "outputs/scene9.h5"
    expected = {
        "material.jlim": 270, "material.k": 0.5, "material.branches": None, "air.control": "fixed",
        "air.p0": 1.9, "air.chamber_volume": 525, "air.p_atm": 100, "air.pressure": None,
        "voltage.program": "constant", "voltage.phi": 0.12, "voltage.rate": 1, "voltage.table": None,
        "analysis": "transient", "curve.limit": "short", "time.t_end": 10, "time.outputs": 200,
        "numerics.cells": 100, "numerics.rtol": 1e-6, "numerics.atol": 1e-8, "events.snap_through": "jump",
        "events.hoop_compression": "record", "events.breakdown_field": None,
        "numerics.grid": "graded", "numerics.grading": 1.5, "numerics.linear_solver": "auto",
        "numerics.accuracy": None, "numerics.max_steps": 200000, "air.adiabatic_exponent": 1.0,
        "voltage.phi_end": None, "curve.p_max": 2.5, "curve.V_max": 150, "curve.points": 400,
        "events.gent_lock": "stop", "events.gent_lock_fraction": 0.98, "events.runaway_V": 1000,
        "output.flush_seconds": 5, "events.verify_snaps": False,
    }
    for key, value in expected.items():
        assert cfg.get(key) == value, key
    # every default is present in the resolved data, and nothing else
    assert sorted(leaf_keys(cfg.data)) == sorted(leaf_keys(DEFAULTS))
    with pytest.raises(KeyError):
        cfg.get("material.nope")


def test_yaml_echo_round_trips_and_reads_1e_minus_6(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("numerics: {rtol: 1e-7, atol: 1e-10}\nvoltage: {program: table, table: [[0, 0], [2, 0.1]]}\n")
    cfg = load_config(f)
    assert cfg.get("numerics.rtol") == 1e-7 and cfg.get("numerics.atol") == 1e-10
    again = load_config(yaml.safe_load(cfg.yaml))
    assert again.data == cfg.data
    assert parse_yaml(cfg.yaml) == cfg.data


def test_overrides_parse_yaml_values():
    cfg = load_config({"name": "x"}, ["voltage.phi=0.11", "air.chamber_volume=275", "numerics.cells=40",
                                      "material.branches=[{share: 0.5, jlim: 100, tau: 2}]",
                                      "events.breakdown_field=null", "voltage.program=ramp"])
    assert cfg.get("voltage.phi") == 0.11 and cfg.get("air.chamber_volume") == 275.0
    assert cfg.get("numerics.cells") == 40 and isinstance(cfg.get("numerics.cells"), int)
    assert load_config({}, ["events.verify_snaps=true"]).get("events.verify_snaps") is True
    assert cfg.get("material.branches") == [{"share": 0.5, "jlim": 100.0, "tau": 2.0}]
    assert cfg.get("voltage.program") == "ramp"
    assert cfg.name == "x" and cfg.get("output.archive") == "outputs/x.h5"


def test_override_beats_file(tmp_path):
    f = tmp_path / "a.yaml"
    f.write_text("material: {k: 1}\noutput: {archive: elsewhere/a.h5}\n")
    cfg = load_config(f, ["material.k=0.25", "name=renamed"])
    assert cfg.get("material.k") == 0.25 and cfg.name == "renamed"
    assert cfg.get("output.archive") == "elsewhere/a.h5"


def test_branches_consistent_with_k():
    cfg = load_config({"material": {"k": 0.4, "branches": [{"share": 0.35, "jlim": 100, "tau": 1},
                                                            {"share": 0.25, "jlim": 50, "tau": 10}]}})
    assert [b["tau"] for b in cfg.get("material.branches")] == [1.0, 10.0]
    assert load_config({"material": {"k": 1, "branches": []}}).get("material.branches") == []


def test_explicit_output_times():
    cfg = load_config({"time": {"t_end": 5, "outputs": [0, 1, 2.5, 5]}})
    assert cfg.get("time.outputs") == [0.0, 1.0, 2.5, 5.0]


def _err(source, overrides=(), tmp_path=None) -> ConfigError:
    with pytest.raises(ConfigError) as ei:
        load_config(source, overrides)
    msg = str(ei.value)
    assert "\n" not in msg
    m = LINE.match(msg)
    assert m, msg
    return ei.value


BAD = [
    # (mapping, key named, fragment expected in the message)
    ({"material": {"jlimm": 100}}, "material.jlimm", "did you mean material.jlim"),
    ({"materail": {"k": 1}}, "materail", "did you mean material"),
    ({"bogus": 1}, "bogus", "unknown key"),
    ({"jlim": 100}, "jlim", "did you mean material.jlim"),
    ({"air": {"chamber_volume": "big"}}, "air.chamber_volume", "not a number"),
    ({"air": {"chamber_volume": 0}}, "air.chamber_volume", "out of range"),
    ({"air": {"chamber_volume": -5}}, "air.chamber_volume", "out of range"),
    ({"material": {"k": 1.5}}, "material.k", "out of range"),
    ({"material": {"k": -0.1}}, "material.k", "out of range"),
    ({"material": {"jlim": 3}}, "material.jlim", "out of range"),
    ({"material": {"jlim": 2}}, "material.jlim", "out of range"),
    ({"material": {"jlim": "lots"}}, "material.jlim", "not a number"),
    ({"material": {"jlim": True}}, "material.jlim", "not a number"),
    ({"material": {"jlim": float("nan")}}, "material.jlim", "not a finite number"),
    ({"air": {"p0": float("inf")}}, "air.p0", "not a finite number"),
    ({"numerics": {"cells": -10}}, "numerics.cells", "out of range"),
    ({"numerics": {"cells": 12.5}}, "numerics.cells", "not an integer"),
    ({"numerics": {"cells": 10 ** 6}}, "numerics.cells", "out of range"),
    ({"numerics": {"rtol": 0}}, "numerics.rtol", "out of range"),
    ({"numerics": {"rtol": -1e-6}}, "numerics.rtol", "out of range"),
    ({"numerics": {"atol": 0}}, "numerics.atol", "out of range"),
    ({"time": {"t_end": 0}}, "time.t_end", "out of range"),
    ({"time": {"t_end": -1}}, "time.t_end", "out of range"),
    ({"time": {"outputs": 1}}, "time.outputs", "out of range"),
    ({"time": {"outputs": [0, 2, 1]}}, "time.outputs[2]", "does not increase"),
    ({"time": {"t_end": 5, "outputs": [0, 6]}}, "time.outputs", "after time.t_end"),
    ({"voltage": {"program": "table", "table": [[0, 0], [2, 0.1], [1, 0.2]]}}, "voltage.table[2]",
     "does not increase"),
    ({"voltage": {"program": "table", "table": [[0, -0.1]]}}, "voltage.table[0]", "out of range"),
    ({"voltage": {"program": "table", "table": [[0, 0, 1]]}}, "voltage.table[0]", "pair"),
    ({"voltage": {"program": "table"}}, "voltage.table", "missing"),
    ({"voltage": {"program": "sawtooth"}}, "voltage.program", "not an option"),
    ({"voltage": {"phi": -0.1}}, "voltage.phi", "out of range"),
    ({"voltage": {"rate": 0}}, "voltage.rate", "out of range"),
    ({"air": {"p_atm": 0}}, "air.p_atm", "out of range"),
    ({"air": {"control": "volume"}}, "air.control", "not an option"),
    ({"air": {"adiabatic_exponent": 0.5}}, "air.adiabatic_exponent", "out of range"),
    ({"analysis": "transiant"}, "analysis", "did you mean 'transient'"),
    ({"material": {"k": 0.5, "branches": [{"share": 0.3, "jlim": 100, "tau": 1}]}}, "material.branches",
     "1 - material.k"),
    ({"material": {"branches": [{"share": 0.5, "jlim": 100}]}}, "material.branches[0].tau", "missing"),
    ({"material": {"branches": [{"share": 0.5, "jlim": 100, "tau": 0}]}}, "material.branches[0].tau",
     "out of range"),
    ({"material": {"branches": [{"share": 0.5, "jlim": 100, "tua": 1}]}}, "material.branches[0].tua",
     "did you mean"),
    ({"material": 5}, "material", "not a section"),
    ({"events": {"gent_lock_fraction": 1}}, "events.gent_lock_fraction", "out of range"),
    ({"events": {"snap_through": "record"}}, "events.snap_through", "not an option"),
    ({"events": {"verify_snaps": "yes"}}, "events.verify_snaps", "not true or false"),
    ({"events": {"verify_snaps": 1}}, "events.verify_snaps", "not true or false"),
    ({"numerics": {"accuracy": 0.5}}, "numerics.accuracy", "out of range"),
    ({"output": {"flush_seconds": 0}}, "output.flush_seconds", "out of range"),
    ({"name": "a/b"}, "name", "usable name"),
]


@pytest.mark.parametrize("mapping,key,fragment", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_input_names_key(mapping, key, fragment):
    e = _err(mapping)
    assert e.key == key, str(e)
    assert str(e).startswith(key + ": ")
    assert fragment in str(e)


def test_branches_error_names_both_keys():
    e = _err({"material": {"k": 0.2, "branches": [{"share": 0.5, "jlim": 100, "tau": 1}]}})
    assert "material.branches" in str(e) and "material.k" in str(e)


@pytest.mark.parametrize("text,fragment", [
    ("material: {k: [1, 2\n", "malformed YAML"),
    ("material:\n  k: 1\n k2: 3\n", "malformed YAML"),
    ("- 1\n- 2\n", "not a mapping"),
    ("just a string\n", "not a mapping"),
    ("", "empty"),
    ("# only a comment\n", "empty"),
])
def test_bad_files(tmp_path, text, fragment):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    e = _err(f)
    assert e.key == str(f) and fragment in str(e)


def test_missing_file_and_directory(tmp_path):
    e = _err(tmp_path / "nope.yaml")
    assert "no such file" in str(e)
    e = _err(tmp_path)
    assert "directory" in str(e)


@pytest.mark.parametrize("override,key", [
    ("voltage.phi", "--set"),
    ("voltage.phi=[1", "voltage.phi"),
    ("voltage.phii=0.1", "voltage.phii"),
    ("material.k.x=1", "material.k.x"),
    ("numerics.cells=abc", "numerics.cells"),
    ("=3", "--set"),
])
def test_bad_overrides(override, key):
    e = _err({}, [override])
    assert e.key == key, str(e)


def test_nan_via_yaml_and_override(tmp_path):
    f = tmp_path / "n.yaml"
    f.write_text("air:\n  chamber_volume: .nan\n")
    assert _err(f).key == "air.chamber_volume"
    assert _err({}, ["numerics.rtol=.inf"]).key == "numerics.rtol"
    assert math.isnan(float("nan"))  # (the check above must not rely on NaN comparisons passing)


def test_validation_never_mutates_input():
    raw = {"voltage": {"phi": 0.1}}
    load_config(raw, ["voltage.phi=0.2"])
    assert raw == {"voltage": {"phi": 0.1}}


# ------------------------------------------------------------------ explicit keys and numerics.accuracy

def test_explicit_keys_are_recorded_from_file_mapping_and_set(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("numerics: {cells: 60}\nvoltage: {phi: 0.1}\n")
    cfg = load_config(f, ["numerics.rtol=1e-5"])
    assert {"numerics.cells", "voltage.phi", "numerics.rtol"} <= cfg.explicit
    assert not cfg.is_explicit("numerics.atol") and cfg.is_explicit("numerics.cells")
    # a reloaded Config keeps what its user set (its data is resolved: every key is present)
    again = load_config(cfg, [("output.archive", "x.h5")])
    assert again.explicit == cfg.explicit | {"output.archive"}
    assert load_config({}).explicit == frozenset()


def test_accuracy_picks_cells_and_rtol_but_explicit_keys_win(tmp_path):
    from dedae.io.accuracy import accuracy_settings
    from dedae.analyses.scene import scene_from

    auto = accuracy_settings(1e-4)
    sc = scene_from(load_config({"numerics": {"accuracy": 1e-4}}))
    assert (sc.grid.cells, sc.rtol, sc.atol) == (auto.cells, auto.rtol, auto.atol)
    sc = scene_from(load_config({"numerics": {"accuracy": 1e-4, "cells": 37}}))
    assert sc.grid.cells == 37 and sc.rtol == auto.rtol
    sc = scene_from(load_config({"numerics": {"accuracy": 1e-4}}, ["numerics.rtol=3e-7"]))
    assert sc.grid.cells == auto.cells and sc.rtol == 3e-7
    # an explicit value equal to the default is still explicit
    sc = scene_from(load_config({"numerics": {"accuracy": 1e-4, "cells": 100}}))
    assert sc.grid.cells == 100
    # without accuracy, the config's numerics as they are
    sc = scene_from(load_config({}))
    assert (sc.grid.cells, sc.rtol, sc.atol) == (100, 1e-6, 1e-8)


def test_accuracy_maps_monotonically():
    from dedae.io.accuracy import accuracy_settings

    accs = [0.09, 3e-2, 1e-2, 1e-3, 1e-4, 3e-5, 1e-5, 1e-6, 1e-7]
    for dashpots in (True, False):
        picks = [accuracy_settings(a, dashpots=dashpots) for a in accs]
        for a, b in zip(picks[:-1], picks[1:]):
            assert b.rtol <= a.rtol and b.atol <= a.atol and b.cost >= a.cost
            if a.extrapolation == b.extrapolation:
                assert b.cells >= a.cells
        assert picks[-1].cost > picks[0].cost and picks[-1].rtol < picks[0].rtol
    # loose requests run once on N cells; tight ones of a viscoelastic run extrapolate from N and 2N cells
    # (fourth order), which the cost model prefers from 1e-4 down (docs/numerics.md, Richardson)
    assert accuracy_settings(1e-3).extrapolation == "none"
    tight = accuracy_settings(1e-6)
    assert tight.extrapolation == "richardson" and tight.cells < accuracy_settings(1e-4, dashpots=False).cells
    assert accuracy_settings(1e-6, dashpots=False).extrapolation == "none"
    assert accuracy_settings(1e-6, "curve").extrapolation == "none"


def test_accuracy_of_a_hyperelastic_run_in_time_does_not_extrapolate():
    """A hyperelastic membrane follows a quasi-static path, which is not extrapolated: its accuracy picks the
    plain grid (a Richardson pick would leave it on the coarse grid alone)."""
    visco = load_config({"numerics": {"accuracy": 1e-6}})
    hyper = load_config({"material": {"k": 1.0}, "numerics": {"accuracy": 1e-6}})
    assert visco.get("numerics.extrapolation") == "richardson"
    assert hyper.get("numerics.extrapolation") == "none" and hyper.get("numerics.cells") > visco.get("numerics.cells")
    # an explicit key wins
    assert load_config({"numerics": {"accuracy": 1e-6, "extrapolation": "none"}}).get("numerics.extrapolation") == "none"


def test_extrapolation_applies_to_runs_in_time_only():
    with pytest.raises(ConfigError, match="numerics.extrapolation"):
        load_config({"analysis": "curve", "voltage": {"program": "constant"},
                     "numerics": {"extrapolation": "richardson"}})


def test_accuracy_is_resolved_into_the_config_so_its_yaml_reruns_the_same_numerics():
    from dedae.io.accuracy import accuracy_settings

    cfg = load_config({"numerics": {"accuracy": 1e-4}})
    auto = accuracy_settings(1e-4)
    assert (cfg.get("numerics.cells"), cfg.get("numerics.rtol"), cfg.get("numerics.atol")) == \
        (auto.cells, auto.rtol, auto.atol)
    again = load_config(parse_yaml(cfg.yaml))  # an archive's config: every key explicit now
    assert again.data["numerics"] == cfg.data["numerics"]
    looser = load_config(cfg, ["numerics.accuracy=1e-3"])  # picked values follow a new accuracy
    assert looser.get("numerics.cells") == accuracy_settings(1e-3).cells
    back = load_config(cfg, ["numerics.accuracy=null"])  # and fall back to the defaults without one
    assert back.get("numerics.cells") == DEFAULTS["numerics"]["cells"]
    kept = load_config({"numerics": {"accuracy": 1e-4, "rtol": 1e-8}})
    assert kept.get("numerics.rtol") == 1e-8 and kept.get("numerics.cells") == auto.cells


def test_grading_null_resolves_by_analysis_and_an_explicit_value_wins():
    """numerics.grading null: the p-V curves' g = 3, runs in time g = 1.5 (docs/numerics.md, Grid), written
    into the resolved config and into the scene's grid (edge cell e^g times the pole cell)."""
    from dedae.analyses.scene import scene_from

    for analysis, g in (("curve", 3.0), ("transient", 1.5), ("quasistatic", 1.5)):
        cfg = load_config({"analysis": analysis, "voltage": {"program": "constant"}})
        assert cfg.get("numerics.grading") == g, analysis
        dX = scene_from(cfg).grid.dX
        assert dX[-1] / dX[0] == pytest.approx(np.exp(g), rel=0.05), analysis
    assert load_config({"analysis": "curve", "numerics": {"grading": 1.5}}).get("numerics.grading") == 1.5
    assert load_config({"analysis": "curve"}, ["numerics.grading=null"]).get("numerics.grading") == 3.0


def test_accuracy_of_a_curve_uses_the_curves_error_model():
    """A curve has no time error: its whole budget goes to the curves' grid, N = ceil(sqrt(C_CURVE / accuracy)),
    not the time runs' split and constant, and it is never extrapolated."""
    from dedae.io.accuracy import C_CURVE, accuracy_settings

    for acc in (1e-3, 1e-4, 1e-5):
        cfg = load_config({"analysis": "curve", "numerics": {"accuracy": acc}})
        picked = accuracy_settings(acc, "curve")
        assert cfg.get("numerics.cells") == picked.cells == math.ceil(math.sqrt(C_CURVE / acc))
        assert picked.cells != accuracy_settings(acc, dashpots=False).cells
        assert cfg.get("numerics.extrapolation") == "none"

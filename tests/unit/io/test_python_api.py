"""The Python interface: dedae.run(config, archive=), Result.config / save / repr, dedae.load, Result.to_xarray,
and quasi-static results over phi (no time)."""

from __future__ import annotations

import dataclasses
import math

import h5py
import numpy as np
import pytest

import dedae
from dedae.io import archive
from dedae.io.config import load_config, parse_yaml
from dedae.studies.sweep import row_of

from _io_synthetic import make_result

xr = pytest.importorskip("xarray")

COARSE = ["numerics.cells=12", "time.t_end=1", "time.outputs=11"]


@pytest.fixture(scope="module")
def coarse_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("run") / "sub" / "fig09.h5"
    return dedae.run("fig09_constant_phi012_vc275", COARSE, archive=path), path


def test_run_by_scene_name_keeps_its_config_and_writes_the_archive(coarse_run):
    res, path = coarse_run
    assert path.is_file()
    assert res.config.get("voltage.phi") == 0.12 and res.config.get("numerics.cells") == 12
    assert res.X.shape == (13,) and res.t[-1] == pytest.approx(1.0)
    back = dedae.load(path)
    np.testing.assert_array_equal(back.t, res.t)
    np.testing.assert_array_equal(back.scalars["V"], res.scalars["V"])
    assert back.config.data == res.config.data  # the archive's config is a rerunnable one
    assert [e.kind for e in back.events] == [e.kind for e in res.events]


def test_the_hoop_compression_instant_is_stored(coarse_run):
    """The state at a recorded event's instant is in the result: there sigma2 has just reached zero at X."""
    res, _ = coarse_run
    hoop = [e for e in res.events if e.kind == "hoop_compression"]
    assert len(hoop) == 1
    i = np.flatnonzero(res.t == hoop[0].t)
    assert len(i) == 1
    s2 = res.cells["sigma2"][i[0]]
    assert abs(s2.min()) < 1e-6 * s2.max()
    assert res.X_mid[np.argmin(s2)] == pytest.approx(hoop[0].data["X"])
    j = int(np.argmin(s2))
    before = res.cells["sigma2"][i[0] - 1]
    assert before[j] > 1e-3 * before.max()  # that cell still in tension at the output before


def test_save_and_load_round_trip_and_a_short_repr(coarse_run, tmp_path):
    res, _ = coarse_run
    out = res.save(tmp_path / "again.h5")
    back = dedae.load(out)
    np.testing.assert_array_equal(back.cells["sigma2"], res.cells["sigma2"])
    assert load_config(parse_yaml(dedae.info(out)["provenance"]["config_yaml"])).data == res.config.data
    text = repr(res)
    assert len(text) < 200 and "array" not in text
    assert "fig09_constant_phi012_vc275" in text and res.status in text and f"{len(res.t)} outputs" in text


def test_write_refuses_what_is_not_a_config(tmp_path):
    cfg = load_config({"voltage": {"phi": 0.1}})
    for bad in (repr(cfg), "just text", 3):
        with pytest.raises(ValueError, match="config"):
            archive.write(make_result(), tmp_path / "bad.h5", bad)
    assert not (tmp_path / "bad.h5").exists()
    archive.write(make_result(), tmp_path / "ok.h5", cfg)  # a Config is taken as its YAML
    assert load_config(parse_yaml(dedae.info(tmp_path / "ok.h5")["provenance"]["config_yaml"])).data == cfg.data


def _with_repeats():
    """A synthetic run whose t repeats at 0 (switch-on) and at 1 (a jump)."""
    r = make_result(n_out=6)
    return dataclasses.replace(r, t=np.array([0.0, 0.0, 0.5, 1.0, 1.0, 1.5]))


def test_to_xarray_has_a_strictly_increasing_t_that_interp_and_sel_use():
    r = _with_repeats()
    V = r.scalars["V"]
    ds = r.to_xarray()
    assert ds["V"].dims == ("t",) and np.all(np.diff(ds["t"].values) > 0)
    assert list(ds["jump"].values) == ["before", "after", "", "before", "after", ""]
    np.testing.assert_array_equal(ds["sample"].values, np.arange(6))
    # between stored states: linear in t, from the state after a jump, never across it
    assert float(ds["V"].interp(t=0.25)) == pytest.approx(0.5 * (V[1] + V[2]))
    assert float(ds["V"].interp(t=1.25)) == pytest.approx(0.5 * (V[4] + V[5]))
    assert float(ds["V"].sel(t=1.0)) == V[3]  # the instant itself: the state before the jump
    assert float(ds["V"].where(ds["jump"] == "after", drop=True).sel(t=1.0, method="nearest")) == V[4]
    assert float(ds["V"].sel(t=0.7, method="nearest")) == V[2]
    assert ds["sigma2"].dims == ("t", "X_mid") and ds["x"].dims == ("t", "X")
    assert ds["xi1"].dims == ("t", "branch", "X_mid")
    np.testing.assert_array_equal(ds["sigma2"].values, r.cells["sigma2"])
    assert ds["V"].attrs["description"].startswith("balloon volume")


def test_to_xarray_of_a_real_run_interpolates_between_its_outputs(coarse_run):
    res, _ = coarse_run
    ds = res.to_xarray()
    t, V = res.t, res.scalars["V"]
    i = int(np.searchsorted(t, 0.55))  # outputs every 0.1: 0.5 and 0.6 around 0.55 (no event between)
    assert t[i - 1] == pytest.approx(0.5) and t[i] == pytest.approx(0.6)
    assert float(ds["V"].interp(t=0.55)) == pytest.approx(0.5 * (V[i - 1] + V[i]))
    assert ds.attrs["config_yaml"] == res.config.yaml


def _quasistatic():
    r = make_result(analysis="quasistatic", n_out=5)
    phi = np.array([0.0, 0.05, 0.1, 0.1, 0.15])
    sc = {**r.scalars, "phi": phi}
    return dataclasses.replace(r, t=phi / 2.0, scalars=sc).on_phi_axis()


def test_a_quasistatic_result_is_over_phi_with_no_time(tmp_path):
    r = _quasistatic()
    assert r.axis == "phi"
    np.testing.assert_array_equal(r.t, r.scalars["phi"])
    assert all(math.isnan(e.t) for e in r.events) and r.critical["t"] is None
    path = archive.write(r, tmp_path / "q.h5", "name: q\n")
    with h5py.File(path) as f:
        assert "t" not in f and f.attrs["axis"] == "phi"
        assert "voltage phi" in f["phi"].attrs["description"] and "no time" in f["phi"].attrs["description"]
        assert f["scalars/V"].dims[0][0].name == "/phi"
    back = archive.load(path)
    assert back.axis == "phi"
    np.testing.assert_array_equal(back.t, r.scalars["phi"])
    d = archive.info(path)
    assert d["axis"] == "phi" and d["final"]["t"] is None and d["final"]["phi"] == 0.15
    assert d["samples"]["t"] == [None] * 5
    ds = back.to_xarray()
    assert "t" not in ds.dims and ds["V"].dims == ("phi",) and "phi" not in ds.data_vars
    assert list(ds["jump"].values) == ["", "", "before", "after", ""]
    row = row_of(path)  # a study's table: no time where none exists
    assert row["critical_phi"] == 0.12 and row.get("critical_t") is None
    assert row["snap_phi"] == 0.12 and row.get("snap_t") is None


def test_a_real_quasistatic_path_is_over_phi(tmp_path):
    res = dedae.run("fig12_quasistatic_vc525", ["numerics.cells=12"], archive=tmp_path / "q.h5")
    assert res.axis == "phi" and res.analysis == "quasistatic"
    np.testing.assert_array_equal(res.t, res.scalars["phi"])
    assert np.all(np.diff(res.t) >= 0) and res.t[-1] == pytest.approx(0.2)
    snaps = [e for e in res.events if e.kind == "snap_through" and e.after_start]
    assert snaps and all(math.isnan(e.t) and 0.1 < e.phi < 0.2 for e in snaps)
    assert row_of(str(tmp_path / "q.h5"))["snap_phi"] == pytest.approx(snaps[0].phi)


def test_run_with_an_archive_never_writes_over_a_users_file(tmp_path):
    from dedae.io.config import ConfigError

    notes = tmp_path / "notes.txt"
    notes.write_bytes(b"my notes\n")
    scene = tmp_path / "scene.yaml"
    scene.write_text("name: mine\nnumerics:\n  cells: 12\ntime:\n  t_end: 0.1\n")
    before = scene.read_bytes()
    with pytest.raises(ConfigError, match="archive"):
        dedae.run(str(scene), archive=notes)
    with pytest.raises(ConfigError, match="own config"):
        dedae.run(str(scene), archive=scene)
    assert notes.read_bytes() == b"my notes\n" and scene.read_bytes() == before

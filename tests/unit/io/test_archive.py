"""HDF5 archive: full round trip, atomic write, damaged files, the info JSON of `dedae info --json`."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest

from dedae.io import archive
from dedae.io.archive import ArchiveError
from dedae.analyses.result import Result

from _io_synthetic import make_curve_result, make_result

CONFIG_YAML = "name: synthetic\nvoltage:\n  phi: 0.12\n"


def _same(a: Result, b: Result):
    assert (a.name, a.analysis, a.status) == (b.name, b.analysis, b.status)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.t, b.t)
    for part in ("scalars", "nodes", "cells", "branches"):
        da, db = getattr(a, part), getattr(b, part)
        assert sorted(da) == sorted(db), part
        for k in da:
            np.testing.assert_array_equal(np.asarray(da[k]), db[k], err_msg=f"{part}.{k}")
    assert a.events == b.events
    assert a.critical == b.critical
    assert a.solver == b.solver
    assert a.info == b.info
    if a.curve is None:
        assert b.curve is None
    else:
        for k in a.curve.__dataclass_fields__:
            va, vb = np.asarray(getattr(a.curve, k)), getattr(b.curve, k)
            np.testing.assert_array_equal(va, vb, err_msg=k)
            assert vb.dtype == va.dtype or (va.dtype.kind == vb.dtype.kind), k


def test_round_trip_with_branches_events_curve(tmp_path):
    r = make_result()
    path = tmp_path / "r.h5"
    assert archive.write(r, path, CONFIG_YAML, {"command": "test"}) == str(path)
    back = archive.load(path)
    _same(r, back)
    assert back.branches["xi1"].shape == (7, 2, 6)
    assert back.curve.convex.dtype == bool and back.curve.morse_index.dtype.kind == "i"
    np.testing.assert_allclose(back.X_mid, r.X_mid)


def test_round_trip_empty_time_series(tmp_path):
    r = make_curve_result()
    path = tmp_path / "c.h5"
    archive.write(r, path, CONFIG_YAML)
    back = archive.load(path)
    _same(r, back)
    assert back.t.shape == (0,) and back.branches == {} and back.events == ()
    d = archive.info(path)
    assert d["final"] == {"t": None, "V": None, "p": None, "phi": None, "pole_stretch": None}
    assert d["samples"]["t"] == [] and len(d["curve"]["V"]) == 9
    json.dumps(d, allow_nan=False)


def test_hyperelastic_without_curve_or_events(tmp_path):
    r = make_result(n_branches=0, events=False, curve=False)
    archive.write(r, tmp_path / "h.h5", CONFIG_YAML)
    back = archive.load(tmp_path / "h.h5")
    _same(r, back)
    d = archive.info(tmp_path / "h.h5")
    assert d["events"] == [] and d["curve"] is None


def test_layout_units_descriptions_scales_compression(tmp_path):
    path = tmp_path / "r.h5"
    archive.write(make_result(), path, CONFIG_YAML, {"command": "test"})
    with h5py.File(path, "r") as f:
        a = f.attrs
        for key in ("status", "name", "analysis", "config_yaml", "dedae_version", "created", "platform",
                    "numpy_version", "scipy_version", "h5py_version", "sksundae_version", "solver_steps",
                    "solver_residual_evals", "solver_jacobian_evals", "solver_wall_s", "solver_linear_solver",
                    "critical"):
            assert key in a, key
        assert a["config_yaml"] == CONFIG_YAML and a["status"] == "complete"
        assert json.loads(a["critical"])["kind"] == "snap_through"
        for name in ("X", "X_mid", "t", "branch"):
            assert f[name].attrs["CLASS"] == b"DIMENSION_SCALE", name
        assert sorted(f["scalars"]) == sorted(["V", "p", "phi", "pole_stretch", "potential", "stability"])
        for name, dims in {"x": ("t", "X"), "z": ("t", "X"), "l1": ("t", "X_mid"), "sigma2": ("t", "X_mid"),
                           "field": ("t", "X_mid"), "xi1": ("t", "branch", "X_mid"),
                           "xi2": ("t", "branch", "X_mid")}.items():
            ds = f["fields"][name]
            assert ds.compression == "gzip" and ds.chunks is not None, name
            assert ds.attrs["units"] == "dimensionless" and ds.attrs["description"], name
            assert tuple(ds.dims[i][0].name.lstrip("/") for i in range(ds.ndim)) == dims, name
        assert f["scalars/V"].dims[0][0].name == "/t"
        assert list(f["events/kind"].asstr()[...]) == ["snap_through", "hoop_compression", "gent_lock"]
        np.testing.assert_array_equal(f["events/t"][...], [0.5, 1.25, 1.9])
        assert sorted(f["curve"]) == sorted(["V", "p", "phi", "pole_stretch", "morse_index", "convex", "stable",
                                              "slack", "point"])


INFO_KEYS = {"status", "name", "analysis", "final", "events", "critical", "samples", "curve", "solver",
             "provenance"}


def test_info_has_every_interface_key(tmp_path):
    path = tmp_path / "r.h5"
    r = make_result(status="stopped: snap_through")
    archive.write(r, path, CONFIG_YAML, {"command": "dedae run x"})
    d = archive.info(path)
    text = json.dumps(d, allow_nan=False)  # strict JSON
    assert json.loads(text) == d
    assert INFO_KEYS <= set(d)
    assert d["status"] == "stopped: snap_through" and d["name"] == "synthetic" and d["analysis"] == "transient"
    assert set(d["final"]) == {"t", "V", "p", "phi", "pole_stretch"}
    assert d["final"]["t"] == 2.0 and d["final"]["V"] == pytest.approx(float(r.scalars["V"][-1]))
    snap, hoop, lock = d["events"]
    assert {"kind", "t", "phi", "V_before", "V_after", "p_before", "p_after"} <= set(snap)
    assert hoop == {"kind": "hoop_compression", "t": 1.25, "phi": 0.12, "X": 0.8}
    assert {"kind", "t", "X"} <= set(lock)
    assert set(d["critical"]) >= {"kind", "t", "phi", "V"}
    assert set(d["samples"]) == {"t", "V", "p", "phi", "pole_stretch"}
    assert all(len(v) == 7 for v in d["samples"].values())
    assert {"V", "p", "phi", "morse_index", "convex"} <= set(d["curve"])
    assert d["curve"]["convex"][:2] == [True, False] and isinstance(d["curve"]["morse_index"][1], int)
    assert d["solver"] == {"steps": 42, "residual_evals": 300, "jacobian_evals": 12, "wall_s": 0.25,
                           "linear_solver": "sparse"}
    p = d["provenance"]
    assert {"dedae_version", "created", "config_yaml"} <= set(p)
    assert p["config_yaml"] == CONFIG_YAML and p["extra"] == {"command": "dedae run x"}


def test_atomic_write_replaces_and_leaves_no_temp_files(tmp_path):
    path = tmp_path / "r.h5"
    archive.write(make_result(status="interrupted"), path, CONFIG_YAML)
    archive.write(make_result(status="complete"), path, CONFIG_YAML)
    assert os.listdir(tmp_path) == ["r.h5"]
    assert archive.info(path)["status"] == "complete"


def test_failed_write_keeps_old_archive_and_cleans_up(tmp_path):
    path = tmp_path / "r.h5"
    archive.write(make_result(status="complete"), path, CONFIG_YAML)
    bad = make_result()
    bad.scalars["V"] = object()  # cannot be stored: the write fails half-way through
    with pytest.raises(Exception):
        archive.write(bad, path, CONFIG_YAML)
    assert os.listdir(tmp_path) == ["r.h5"]
    assert archive.info(path)["status"] == "complete"


@pytest.mark.parametrize("cut", [0, 100, 0.5, -16])
def test_truncated_file_is_archive_error(tmp_path, cut):
    path = tmp_path / "r.h5"
    archive.write(make_result(), path, CONFIG_YAML)
    raw = path.read_bytes()
    n = int(len(raw) * cut) if isinstance(cut, float) else (cut if cut >= 0 else len(raw) + cut)
    damaged = tmp_path / "damaged.h5"
    damaged.write_bytes(raw[:n])
    for fn in (archive.info, archive.load):
        with pytest.raises(ArchiveError) as ei:
            fn(damaged)
        assert str(ei.value).startswith(f"{damaged}: damaged or not a dedae archive (")


def test_not_hdf5_and_foreign_hdf5(tmp_path):
    text = tmp_path / "x.h5"
    text.write_text("hello\n")
    with pytest.raises(ArchiveError, match="damaged or not a dedae archive"):
        archive.info(text)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(ArchiveError, match="damaged or not a dedae archive"):
        archive.load(foreign)
    with pytest.raises(ArchiveError, match="no such archive"):
        archive.info(tmp_path / "missing.h5")


def test_dedae_load_and_info_are_lazy_wrappers(tmp_path):
    import dedae

    path = tmp_path / "r.h5"
    archive.write(make_result(), path, CONFIG_YAML)
    assert dedae.load(path).status == "complete"
    assert dedae.info(path)["name"] == "synthetic"


# ------------------------------------------------------------------------------------------ provenance

def test_provenance_has_the_git_commit_of_the_checkout(tmp_path):
    import shutil
    import subprocess

    if shutil.which("git") is None:
        pytest.skip("git not installed")
    pkg = os.path.dirname(archive.__file__)
    try:
        head = subprocess.run(["git", "-C", pkg, "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except subprocess.CalledProcessError:
        pytest.skip("dedae is not running from a git checkout")
    archive.git_commit.cache_clear()
    p = archive.write(make_result(), tmp_path / "g.h5", CONFIG_YAML)
    commit = archive.info(p)["provenance"]["git_commit"]
    assert commit.removesuffix("-dirty") == head and len(head) == 40


def test_provenance_commit_is_empty_without_git(tmp_path, monkeypatch):
    def no_git(*args, **kw):
        raise FileNotFoundError("git")

    monkeypatch.setattr(archive.subprocess, "run", no_git)
    archive.git_commit.cache_clear()
    try:
        p = archive.write(make_result(), tmp_path / "n.h5", CONFIG_YAML)
        assert archive.info(p)["provenance"]["git_commit"] == ""
    finally:
        archive.git_commit.cache_clear()


def test_is_archive_only_for_run_archives(tmp_path):
    run = archive.write(make_result(), tmp_path / "r.h5", CONFIG_YAML)
    text = tmp_path / "notes.txt"
    text.write_text("notes")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1.0]
    truncated = tmp_path / "cut.h5"
    truncated.write_bytes(open(run, "rb").read()[:600])
    assert archive.is_archive(run)
    assert not any(archive.is_archive(p) for p in (text, foreign, truncated, tmp_path / "missing.h5"))

"""Parameter studies (dedae.sweep, `dedae sweep`): case expansion, hashing, the table, dask execution,
resuming after a kill, failure tolerance."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dedae.io import archive
from dedae import cli
from dedae.studies import sweep
from support import CONFIGS, config_path
from dedae.io.config import ConfigError

BASE = {"material": {"k": 0.5}, "voltage": {"program": "constant", "phi": 0.0},
        "time": {"t_end": 0.3, "outputs": 4}, "numerics": {"cells": 10}}


def _study(tmp_path, **kw):
    d = {"name": "s", "base": BASE, "vary": {"air.chamber_volume": [200, 400, 800]}, "folder": str(tmp_path / "s")}
    d.update(kw)
    return d


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                       dashboard_address=None, silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


# ------------------------------------------------------------------------------------------- expansion

def test_product_zip_and_ranges(tmp_path):
    st = sweep.load_study(_study(tmp_path, vary={"voltage.phi": {"lin": [0.0, 0.1, 3]},
                                                 "air.chamber_volume": {"log": [100, 10000, 3]}},
                                 zip=[{"air.p0": [1.5, 1.9], "material.k": [0.4, 0.6]}]))
    runs = st.runs()
    assert len(runs) == 3 * 3 * 2
    vcs = sorted({c.params["air.chamber_volume"] for c in runs})
    assert np.allclose(vcs, [100, 1000, 10000])
    pairs = {(c.config["air"]["p0"], c.config["material"]["k"]) for c in runs}
    assert pairs == {(1.5, 0.4), (1.9, 0.6)}  # zipped, not crossed
    assert len({c.key for c in runs}) == len(runs)
    assert all(c.archive == os.path.join(st.folder, "cases", f"{c.key}.h5") for c in runs)


def test_hash_is_the_config_not_the_name(tmp_path):
    a = sweep.load_study(_study(tmp_path))
    b = sweep.load_study(_study(tmp_path, name="other", folder=str(tmp_path / "o")))
    assert [c.key for c in a.cases] == [c.key for c in b.cases]
    c = sweep.load_study(_study(tmp_path, set={"numerics.cells": 12}))
    assert not {x.key for x in a.cases} & {x.key for x in c.cases}


def test_ramp_end_and_limits(tmp_path):
    base = {**BASE, "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.2}}
    st = sweep.load_study(_study(tmp_path, base=base, vary={"voltage.rate": [0.1, 1.0, 10.0],
                                                             "air.chamber_volume": [275, 525]}, limits=True))
    runs = st.runs()
    assert len(runs) == 6
    for c in runs:  # the ramp ends at phi_end whatever its rate
        assert c.config["time"]["t_end"] == pytest.approx(0.2 / c.config["voltage"]["rate"])
    lims = [c for c in st.cases if c.role != "run"]
    assert len(lims) == 4  # short and long per chamber: the rate does not enter a quasi-static limit
    for c in lims:
        assert c.config["analysis"] == "quasistatic" and c.config["time"]["t_end"] == pytest.approx(0.2)
    keys = {c.key for c in lims}
    assert all(set(c.limits) <= keys and len(c.limits) == 2 for c in runs)


def test_a_fluid_membrane_gets_no_long_time_limit(tmp_path):
    base = {**BASE, "material": {"k": 0.0}, "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.2}}
    st = sweep.load_study(_study(tmp_path, base=base, vary={"voltage.rate": [1.0, 2.0]}, limits=True))
    assert [c.role for c in st.cases] == ["run", "run", "short_limit"]
    assert all(c.limits[1] == "" for c in st.runs())


@pytest.mark.parametrize("bad, key", [
    ({"vary": {"air.chamber_volum": [1, 2]}}, "air.chamber_volum"),
    ({"vary": {"air.chamber_volume": [100, -5]}}, "air.chamber_volume"),
    ({"vary": {"air.chamber_volume": {"log": [0, 10, 3]}}}, "vary.air.chamber_volume"),
    ({"vary": {"air.chamber_volume": []}}, "vary.air.chamber_volume"),
    ({"zip": [{"air.p0": [1, 2], "material.k": [0.5]}]}, "zip[0]"),
    ({"vary": {"air.p0": [1.0]}, "zip": [{"air.p0": [1.5]}]}, "vary.air.p0"),
    ({"basis": {}}, "basis"),
    ({"limits": True}, "limits"),  # a constant-voltage base has no ramp limits
])
def test_bad_study_is_one_clear_error(tmp_path, bad, key):
    with pytest.raises(ConfigError) as e:
        sweep.load_study(_study(tmp_path, **bad))
    assert e.value.key == key


def test_cli_bad_study_exit_2_nothing_written(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "st.yaml"
    f.write_text("base: {numerics: {cells: 10}}\nvary: {numerics.cells: [10, 2]}\n")
    assert cli.main(["sweep", str(f), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dedae: error: numerics.cells") and "numerics.cells=2" in err[0]
    assert not (tmp_path / "outputs").exists()
    assert cli.main(["sweep", str(f), "--workers", "0"]) == 2
    assert cli.main(["sweep", str(tmp_path / "missing.yaml")]) == 2


# ------------------------------------------------------------------------------------------- execution

def test_execute_table_and_resume(tmp_path, client):
    st = sweep.load_study(_study(tmp_path))
    out = sweep.execute(st, client=client)
    assert sorted(out.computed) == sorted(c.key for c in st.cases) and not out.errors
    rows = sweep.read_table(os.path.join(st.folder, "study.h5"))
    assert [r["case"] for r in rows] == [c.key for c in st.cases]
    for r, c in zip(rows, st.cases):
        assert r["status"] == "complete" and r["air.chamber_volume"] == c.params["air.chamber_volume"]
        # the row is what the case's own archive says
        assert r["final_V"] == pytest.approx(archive.info(c.archive)["final"]["V"])
    # physics through the table: at phi = 0 the creep from p0 = 1.9 grows V faster in a bigger chamber
    V = [r["final_V"] for r in sorted(rows, key=lambda r: r["air.chamber_volume"])]
    assert V[0] < V[1] < V[2]
    with open(os.path.join(st.folder, "study.csv")) as fh:
        got = list(csv.DictReader(fh))
    assert [g["case"] for g in got] == [r["case"] for r in rows]
    mtimes = {c.key: os.stat(c.archive).st_mtime_ns for c in st.cases}
    again = sweep.execute(st, client=client)
    assert not again.computed and sorted(again.skipped) == sorted(mtimes)
    assert {c.key: os.stat(c.archive).st_mtime_ns for c in st.cases} == mtimes
    # a grown study computes only its new case
    st2 = sweep.load_study(_study(tmp_path, vary={"air.chamber_volume": [200, 400, 800, 1600]}))
    more = sweep.execute(st2, client=client)
    assert len(more.computed) == 1 and st2.cases[-1].key in more.computed


def test_failing_case_is_a_row_not_the_end(tmp_path, client):
    st = sweep.load_study(_study(tmp_path, vary={"numerics.max_steps": [2, 100000]}))
    out = sweep.execute(st, client=client)
    by = {r["case"]: r for r in out.rows}
    bad, good = st.cases[0], st.cases[1]
    assert by[bad.key]["status"].startswith("failed: more than 2 steps")
    assert by[good.key]["status"] == "complete"
    assert archive.info(bad.archive)["status"].startswith("failed")  # what was computed is kept
    # failed cases count as done, unless asked to retry them
    assert sweep.is_done(bad.archive) and not sweep.is_done(bad.archive, retry_failed=True)


def test_exception_in_a_case_becomes_an_error_row(tmp_path):
    st = sweep.load_study(_study(tmp_path))
    cfg = dict(st.cases[0].config)
    cfg["material"] = {**cfg["material"], "k": 2.0}  # refused by the config layer on the worker
    row = sweep.run_case(cfg, str(tmp_path / "x.h5"), {})
    assert row["status"].startswith("error: ConfigError") and "material.k" in row["status"]
    assert not (tmp_path / "x.h5").exists()


# ------------------------------------------------------------------------------------------- CLI, kill

def _cli(*args, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "dedae", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, start_new_session=True, **kw)


def _done_rows(folder) -> int:
    try:
        rows = sweep.read_table(os.path.join(folder, "study.h5"))
    except Exception:
        return 0
    return sum(1 for r in rows if r["status"] != "pending")


def test_kill_midway_then_rerun_computes_only_the_missing(tmp_path, client):
    folder = tmp_path / "k"
    # cases long enough (about a second each) that the sweep is still running when two have finished
    base = {**BASE, "time": {"t_end": 10.0, "outputs": 5}, "numerics": {"cells": 64}}
    study = {"name": "k", "base": base, "vary": {"air.chamber_volume": [150, 250, 350, 450, 550, 650, 750, 850]},
             "folder": str(folder)}
    f = tmp_path / "k.yaml"
    import yaml
    f.write_text(yaml.safe_dump(study))
    st = sweep.load_study(study)
    proc = _cli("sweep", str(f), "--workers", "2", "--no-plots")
    deadline = time.monotonic() + 240
    # the case archives, not the table: the table is rewritten at most every few seconds
    while (sum(sweep.is_done(c.archive) for c in st.cases) < 2 and proc.poll() is None
           and time.monotonic() < deadline):
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGKILL)  # the whole tree: main process, nanny and workers
    proc.wait()
    done_before = {c.key for c in st.cases if sweep.is_done(c.archive)}
    assert 2 <= len(done_before) < len(st.cases)
    for c in st.cases:  # every archive on disk is readable with an honest status
        if os.path.exists(c.archive):
            assert archive.info(c.archive)["status"] in ("complete", "interrupted")
    out = sweep.execute(st, client=client)
    assert set(out.skipped) == done_before
    assert set(out.computed) == {c.key for c in st.cases} - done_before
    assert all(r["status"] == "complete" for r in out.rows)


def test_cli_sweep_runs_on_a_local_cluster_and_plots(tmp_path):
    base = {**BASE, "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.2}, "numerics": {"cells": 12},
            "events": {"critical": "stop"}, "time": {"outputs": 11}}
    import yaml
    f = tmp_path / "r.yaml"
    f.write_text(yaml.safe_dump({"base": base, "vary": {"voltage.rate": [1.0, 4.0], "air.chamber_volume": [275, 1000]},
                                 "limits": True, "folder": str(tmp_path / "r")}))
    proc = _cli("sweep", str(f), "--workers", "2")
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()
    assert b"Traceback" not in err
    rows = sweep.read_table(str(tmp_path / "r" / "study.h5"))
    runs = [r for r in rows if r["role"] == "run"]
    assert len(runs) == 4 and len(rows) == 8
    for r in runs:
        assert r["critical_kind"] in ("snap_through", "steepest_growth")
        assert np.isfinite(r["short_limit_phi"]) and np.isfinite(r["long_limit_phi"])
    # the paper's facts, on 12 cells: a bigger chamber lowers the critical voltage, a faster ramp raises it
    crit = {(r["voltage.rate"], r["air.chamber_volume"]): r["critical_phi"] for r in runs}
    assert crit[(1.0, 1000)] < crit[(1.0, 275)] and crit[(4.0, 1000)] < crit[(4.0, 275)]
    assert crit[(1.0, 275)] < crit[(4.0, 275)] and crit[(1.0, 1000)] < crit[(4.0, 1000)]
    short = {r["air.chamber_volume"]: r["short_limit_phi"] for r in runs}
    assert all(crit[(K, vc)] < short[vc] for K, vc in crit)  # no ramp beats the instantaneous response
    assert (tmp_path / "r" / "critical_vs_rate.png").stat().st_size > 10000
    assert (tmp_path / "r" / "critical_map.png").exists()


@pytest.mark.parametrize("name, runs, limits", [("study_fig12_fig15", 4, 4), ("study_ramp_wide", 30, 6),
                                                ("study_ramp_wide_p09", 39, 6)])
def test_shipped_studies_expand_and_validate(name, runs, limits):
    st = sweep.load_study(config_path(name))
    assert sum(c.role == "run" for c in st.cases) == runs and sum(c.role != "run" for c in st.cases) == limits


def test_from_a_long_time_stable_start_the_critical_voltage_is_monotone_between_its_limits(tmp_path, client):
    """configs/study_ramp_wide_p09.yaml in miniature (16 cells, K over four decades, two chambers): inflated to
    p0 = 0.9 < k x 1.909 (creep alone cannot pass the first pressure hump), every ramp snaps; the critical
    voltage rises with K, falls with Vc, and lies between the long-time and short-time limits, nearer the
    long-time one at K = 0.001 and the short-time one at K = 10."""
    import yaml

    study = yaml.safe_load(open(config_path("study_ramp_wide_p09")))
    study["base"] = str(CONFIGS / study["base"])
    study["set"]["numerics.cells"] = 16
    study["vary"] = {"voltage.rate": [0.001, 0.1, 10.0], "air.chamber_volume": [275, 1000]}
    study["folder"] = str(tmp_path / "p09")
    st = sweep.load_study(study)
    assert not sweep.execute(st, client=client).errors
    rows = sweep.read_table(os.path.join(st.folder, "study.h5"))
    runs = [r for r in rows if r["role"] == "run"]
    assert len(runs) == 6 and all(r["critical_kind"] == "snap_through" for r in runs)
    crit = {(r["voltage.rate"], r["air.chamber_volume"]): r for r in runs}
    for vc in (275, 1000):
        phis = [crit[(K, vc)]["critical_phi"] for K in (0.001, 0.1, 10.0)]
        lo, hi = crit[(0.1, vc)]["long_limit_phi"], crit[(0.1, vc)]["short_limit_phi"]
        assert lo < phis[0] < phis[1] < phis[2] < hi
        assert phis[0] - lo < 0.1 * lo and hi - phis[2] < 0.02 * hi
    for K in (0.001, 0.1, 10.0):
        assert crit[(K, 1000)]["critical_phi"] < crit[(K, 275)]["critical_phi"]


def test_unusable_study_folder_is_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the study folder's parent should be")
    f = tmp_path / "u.yaml"
    f.write_text("base: {numerics: {cells: 10}}\nvary: {air.chamber_volume: [200, 300]}\n")
    assert cli.main(["sweep", str(f), "-o", str(blocker / "s")]) == 2  # even root cannot make a folder in a file
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dedae: error: -o") and "Traceback" not in err[0]
    assert blocker.read_text().startswith("a file")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cli_sweep_signal_keeps_finished_cases(tmp_path, sig):
    import yaml
    folder = tmp_path / "i"
    base = {**BASE, "time": {"t_end": 2.0, "outputs": 5}, "numerics": {"cells": 24}}
    f = tmp_path / "i.yaml"
    f.write_text(yaml.safe_dump({"base": base, "folder": str(folder),
                                 "vary": {"air.chamber_volume": [150 + 50 * i for i in range(14)]}}))
    proc = _cli("sweep", str(f), "--workers", "2", "--no-plots")
    deadline = time.monotonic() + 240
    while _done_rows(folder) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.poll() is None
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # finished before the signal landed: nothing to check but the table
        pytest.skip("study finished before the signal")
    assert proc.returncode == 130, err.decode()
    assert b"Traceback" not in err
    rows = sweep.read_table(str(folder / "study.h5"))
    done = [r for r in rows if r["status"] == "complete"]
    assert done
    for r in done:
        assert archive.info(str(folder / "cases" / f"{r['case']}.h5"))["status"] == "complete"
    for p in (folder / "cases").glob("*.h5"):  # cases cut short: readable, honestly interrupted
        assert archive.info(str(p))["status"] in ("complete", "interrupted")
    assert not list(folder.glob(".*.tmp")) and not list((folder / "cases").glob(".*.tmp"))


def test_cli_on_an_existing_scheduler(tmp_path, client, capsys):
    import yaml
    f = tmp_path / "e.yaml"
    f.write_text(yaml.safe_dump({"base": BASE, "vary": {"air.chamber_volume": [300, 600]}, "folder": str(tmp_path / "e")}))
    assert cli.main(["sweep", str(f), "--scheduler", client.scheduler.address, "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "2 cases, 2 computed now" in out
    rows = sweep.read_table(str(tmp_path / "e" / "study.h5"))
    assert [r["status"] for r in rows] == ["complete", "complete"]
    assert len(client.scheduler_info()["workers"]) == 2  # the cluster outlives the study


@pytest.mark.hard
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
@pytest.mark.parametrize("moment", [1, 3, 6])
def test_signals_at_several_moments_of_a_study(tmp_path, client, sig, moment):
    """A handful of moments per signal: after `moment` finished cases the study is signalled (SIGKILL: the
    whole process tree); every archive left is readable and honest, and the rerun computes only the rest."""
    import yaml
    folder = tmp_path / "m"
    study = {"name": "m", "base": {**BASE, "time": {"t_end": 2.0, "outputs": 5}, "numerics": {"cells": 24}},
             "vary": {"air.chamber_volume": [150 + 50 * i for i in range(12)]}, "folder": str(folder)}
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(study))
    proc = _cli("sweep", str(f), "--workers", "2", "--no-plots")
    deadline = time.monotonic() + 300
    while _done_rows(folder) < moment and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    if proc.poll() is not None:
        pytest.skip("study finished before the signal")
    if sig == signal.SIGKILL:
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    assert b"Traceback" not in err
    if sig != signal.SIGKILL:
        assert proc.returncode == 130
    st = sweep.load_study(study)
    done_before = {c.key for c in st.cases if sweep.is_done(c.archive)}
    assert len(done_before) >= moment
    for c in st.cases:
        if os.path.exists(c.archive):
            assert archive.info(c.archive)["status"] in ("complete", "interrupted")
    out = sweep.execute(st, client=client)
    assert set(out.computed) == {c.key for c in st.cases} - done_before
    assert all(r["status"] == "complete" for r in out.rows)


# ------------------------------------------------------------------------------------------- at scale

def test_case_hash_includes_the_dedae_version(tmp_path, monkeypatch):
    from dedae import version

    a = sweep.load_study(_study(tmp_path))
    monkeypatch.setattr(version, "__version__", version.__version__ + ".post1")
    b = sweep.load_study(_study(tmp_path))
    assert not {c.key for c in a.cases} & {c.key for c in b.cases}  # an upgrade computes the cases afresh


@pytest.mark.parametrize("address", ["notanaddress", "tcp://127.0.0.1", "foo://host:8786", "tcp://host:70000",
                                     "tcp://:8786"])
def test_malformed_scheduler_is_one_line_exit_2(tmp_path, capsys, address):
    f = tmp_path / "a.yaml"
    f.write_text(f"base: {{numerics: {{cells: 10}}}}\nvary: {{air.chamber_volume: [200, 300]}}\n"
                 f"folder: {tmp_path / 'a'}\n")
    assert cli.main(["sweep", str(f), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dedae: error: --scheduler") and address in err[0]
    assert "tcp://host:8786" in err[0]  # what is allowed
    assert not (tmp_path / "a").exists()


def test_unreachable_scheduler_says_where_how_long_and_that_nothing_ran(tmp_path, capsys):
    f = tmp_path / "u.yaml"
    f.write_text(f"base: {{numerics: {{cells: 10}}}}\nvary: {{air.chamber_volume: [200, 300]}}\n"
                 f"folder: {tmp_path / 'u'}\n")
    t0 = time.monotonic()
    code = cli.main(["sweep", str(f), "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1.5"])
    waited = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1, err
    assert "tcp://127.0.0.1:1" in err[0] and "1.5 s" in err[0] and "nothing ran" in err[0]
    assert "table not written" not in err[0]
    assert not (tmp_path / "u" / "study.h5").exists() and not list((tmp_path / "u").rglob("*.h5"))
    assert waited < 60  # the given timeout, not dask's default 30 s connect retries piled up


def test_resume_takes_the_table_as_index_and_checks_it_against_the_archives(tmp_path, client):
    st = sweep.load_study(_study(tmp_path, vary={"air.chamber_volume": [200, 300, 400, 500]}))
    first = sweep.execute(st, client=client)
    assert first.opened == 0 and sorted(first.computed) == sorted(c.key for c in st.cases)
    again = sweep.execute(st, client=client)
    assert again.opened == 0 and not again.computed and sorted(again.skipped) == sorted(c.key for c in st.cases)
    def same(u, v):
        return u == v or (isinstance(u, float) and isinstance(v, float) and np.isnan(u) and np.isnan(v))

    for r1, r2 in zip(first.rows, again.rows):  # the rows the index gave are the archives' rows
        assert r1.keys() == r2.keys() and all(same(r1[k], r2[k]) for k in r1 if k != "skipped"), (r1, r2)
        assert r2["skipped"] == 1
    # an archive replaced since its row was made: opened, and its row is what it says now
    a, b, c, d = st.cases
    # a case finished after the last table write: the table does not vouch for it
    rows = {r["case"]: r for r in again.rows}
    sweep.write_table(st, again.rows, {}, {x.key: sweep.fingerprint(x.archive) for x in st.cases if x is not b})
    os.utime(a.archive, ns=(time.time_ns(), os.stat(a.archive).st_mtime_ns + 10**9))
    os.unlink(c.archive)  # a case lost since: computed again, its row not taken from the table
    out = sweep.execute(st, client=client)
    assert out.opened == 2 and out.computed == [c.key] and sorted(out.skipped) == sorted([a.key, b.key, d.key])
    table = {r["case"]: r for r in sweep.read_table(os.path.join(st.folder, "study.h5"))}
    for x in st.cases:  # never out of step with the archives
        assert table[x.key]["status"] == "complete"
        assert table[x.key]["final_V"] == pytest.approx(archive.info(x.archive)["final"]["V"])
    assert table[d.key]["final_V"] == rows[d.key]["final_V"]


def test_table_rewrites_are_throttled_and_the_last_one_is_complete(tmp_path, client, monkeypatch):
    st = sweep.load_study(_study(tmp_path, vary={"air.chamber_volume": [200 + 50 * i for i in range(8)]}))
    monkeypatch.setattr(sweep, "TABLE_MIN_INTERVAL_S", 1e9)
    out = sweep.execute(st, client=client)
    assert out.table_writes == 2  # the pending table before the cluster, the whole one at the end
    rows = sweep.read_table(os.path.join(st.folder, "study.h5"))
    assert [r["status"] for r in rows] == ["complete"] * 8
    with open(os.path.join(st.folder, "study.csv")) as fh:
        assert [g["status"] for g in csv.DictReader(fh)] == ["complete"] * 8
    monkeypatch.setattr(sweep, "TABLE_MIN_INTERVAL_S", 0.0)
    monkeypatch.setattr(sweep, "TABLE_SHARE", 1.0)
    fresh = sweep.load_study(_study(tmp_path, vary={"air.chamber_volume": [200 + 50 * i for i in range(8)]},
                                    folder=str(tmp_path / "fresh")))
    assert sweep.execute(fresh, client=client).table_writes > 2


def test_submission_is_bounded(tmp_path, client):
    st = sweep.load_study(_study(tmp_path, vary={"air.chamber_volume": [200 + 50 * i for i in range(10)]}))
    seen = []

    def progress(done, total, failed, running, elapsed):
        # the client's futures of cases not yet finished (finished ones are released asynchronously)
        seen.append(sum(1 for k, st_ in list(client.futures.items())
                        if str(k).startswith("dedae-case-") and st_.status == "pending"))

    out = sweep.execute(st, client=client, in_flight=2, progress=progress)
    assert len(out.computed) == 10 and not out.errors
    assert len(seen) == 11 and max(seen) <= 2 and seen[0] == 2  # never more than the window held


def test_cli_progress_shows_the_rate(tmp_path, client, capsys):
    import yaml
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump({"base": BASE, "vary": {"air.chamber_volume": [300, 600, 900]},
                                 "folder": str(tmp_path / "p")}))
    assert cli.main(["sweep", str(f), "--scheduler", client.scheduler.address, "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "3/3 cases done" in err and "cases/s" in err
    assert "dashboard" not in err  # this cluster has none


def test_cli_prints_the_dashboard_of_a_cluster_that_has_one(tmp_path, capsys):
    import yaml

    distributed = pytest.importorskip("distributed")
    f = tmp_path / "d.yaml"
    f.write_text(yaml.safe_dump({"base": BASE, "vary": {"air.chamber_volume": [300]}, "folder": str(tmp_path / "d")}))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0",
                                  silence_logs=40) as cluster:
        assert cli.main(["sweep", str(f), "--scheduler", cluster.scheduler_address, "--no-plots"]) == 0
        port = cluster.scheduler.http_server.port
    err = capsys.readouterr().err
    assert "dask dashboard: http://" in err and f":{port}/status" in err


LOST_WORKER_SCRIPT = """
import json, os, sys
from dedae.studies import sweep


def main(folder, base):
    st = sweep.load_study({"name": "s", "base": base, "folder": os.path.join(folder, "s"),
                           "vary": {"air.chamber_volume": [200, 400, 800]}})
    always, once, raises = st.cases
    tally = os.path.join(folder, "tally")
    os.makedirs(tally)

    def runner(config, path, provenance):
        key = provenance["case"]
        mark = os.path.join(tally, key)
        with open(mark, "a") as fh:
            fh.write("x")
        attempts = os.path.getsize(mark)
        if key == raises.key:
            raise ValueError("a bug in the runner")
        if key == always.key or (key == once.key and attempts == 1):
            os._exit(1)  # the worker process dies, as under an OOM kill
        return sweep.run_case(config, path, provenance)

    # one case at a time: a dying worker costs an attempt to every case it holds, running or waiting there
    out = sweep.execute(st, workers=2, in_flight=1, runner=runner, retries=1)
    by = {r["case"]: r["status"] for r in out.rows}
    print(json.dumps({"always": by[always.key], "once": by[once.key], "raises": by[raises.key],
                      "attempts": [os.path.getsize(os.path.join(tally, c.key)) for c in (always, once, raises)],
                      "retried": sorted(out.retried) == sorted([always.key, once.key]),
                      "errors": sorted(out.errors) == sorted([always.key, raises.key])}))


if __name__ == "__main__":
    main(sys.argv[1], json.loads(sys.argv[2]))
"""


def test_lost_worker_is_retried_a_bounded_number_of_times(tmp_path):
    """Runners that kill their own worker process: once (then run the case), always, or raise an exception.
    In a process of its own (a LocalCluster's worker processes under pytest's output capture hang)."""
    import json

    script = tmp_path / "lost.py"
    script.write_text(LOST_WORKER_SCRIPT)
    proc = subprocess.run([sys.executable, str(script), str(tmp_path), json.dumps(BASE)], capture_output=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr.decode()[-3000:]
    got = json.loads(proc.stdout.decode().strip().splitlines()[-1])
    assert got["once"] == "complete"
    assert got["always"].startswith("error: worker lost (2 attempts)")
    assert got["raises"].startswith("error: task: ValueError")
    assert got["attempts"] == [2, 2, 1]  # always: 1 + 1 retry; once: died, then ran; raises: never retried
    assert got["retried"] and got["errors"]


def _wait_rows(folder, n, proc, seconds):
    deadline = time.monotonic() + seconds
    while _done_rows(folder) < n and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)


@pytest.mark.slow
def test_sigkill_midway_then_rerun_runs_only_the_missing_and_trusts_the_table(tmp_path, client):
    """SIGKILL of a study's whole process tree midway (cases of ~1.4 s: 64 cells to t_end = 10): the rerun
    computes exactly the cases not done on disk, takes the rows the killed study's table vouches for without
    opening their archives, and leaves a table in step with every archive."""
    import yaml
    folder = tmp_path / "k"
    base = {**BASE, "time": {"t_end": 10.0, "outputs": 5}, "numerics": {"cells": 64}}
    study = {"name": "k", "base": base, "vary": {"air.chamber_volume": [150 + 50 * i for i in range(16)]},
             "folder": str(folder)}
    f = tmp_path / "k.yaml"
    f.write_text(yaml.safe_dump(study))
    proc = _cli("sweep", str(f), "--workers", "2", "--no-plots")
    _wait_rows(folder, 4, proc, 400)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    st = sweep.load_study(study)
    done_before = {c.key for c in st.cases if sweep.is_done(c.archive)}
    assert 4 <= len(done_before) < len(st.cases)
    vouched = {k for k, (row, fp) in sweep.read_index(str(folder)).items()
               if row["status"] == "complete" and fp == sweep.fingerprint(os.path.join(folder, "cases", f"{k}.h5"))}
    assert len(vouched) >= 4 and vouched <= done_before
    on_disk = sum(1 for c in st.cases if os.path.exists(c.archive))
    out = sweep.execute(st, client=client)
    assert set(out.skipped) == done_before
    assert set(out.computed) == {c.key for c in st.cases} - done_before
    assert out.opened == on_disk - len(vouched)  # only the archives the table did not vouch for were opened
    rows = sweep.read_table(str(folder / "study.h5"))
    assert [r["case"] for r in rows] == [c.key for c in st.cases]
    for r in rows:
        assert r["status"] == "complete"
        assert r["final_V"] == pytest.approx(archive.info(str(folder / "cases" / f"{r['case']}.h5"))["final"]["V"])


def _dask(*args, env=None):
    exe = os.path.join(os.path.dirname(sys.executable), "dask")
    return subprocess.Popen([exe, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, **(env or {})), start_new_session=True)


@pytest.mark.slow
def test_sigkill_of_a_worker_of_a_command_line_cluster_mid_study(tmp_path):
    """`dask scheduler` and two `dask worker`s from the command line; one worker (nanny and all) is SIGKILLed
    while the study runs: its case is submitted again and the study completes with no failed row."""
    import json

    import yaml
    if not os.path.exists(os.path.join(os.path.dirname(sys.executable), "dask")):
        pytest.skip("no dask command")
    sched_file = tmp_path / "scheduler.json"
    # allowed-failures 0: the scheduler gives a lost case back at once, so the study's own retry is what saves it
    env = {"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0", "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                   "--scheduler-file", str(sched_file), env=env)]
    try:
        deadline = time.monotonic() + 120
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(_dask("worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"))
        folder = tmp_path / "w"
        # enough work that the study still runs when the worker is killed (10 cases of 64 cells took 3 s in all
        # once the dense solver came in for small systems, and the study ended before the kill)
        n_cases = 30
        base = {**BASE, "time": {"t_end": 10.0, "outputs": 5}, "numerics": {"cells": 160}}
        f = tmp_path / "w.yaml"
        f.write_text(yaml.safe_dump({"name": "w", "base": base, "folder": str(folder),
                                     "vary": {"air.chamber_volume": [150 + 15 * i for i in range(n_cases)]}}))
        proc = _cli("sweep", str(f), "--scheduler", address, "--no-plots", "--connect-timeout", "60")
        _wait_rows(folder, 2, proc, 400)
        assert proc.poll() is None, proc.communicate()
        os.killpg(procs[1].pid, signal.SIGKILL)  # the first worker: nanny and worker process
        out, err = proc.communicate(timeout=900)
        assert proc.returncode == 0, err.decode()
        rows = sweep.read_table(str(folder / "study.h5"))
        assert len(rows) == n_cases and [r["status"] for r in rows] == ["complete"] * n_cases
        print(out.decode())  # says how many cases were resubmitted after the lost worker
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


@pytest.mark.slow
def test_bench_sweep_ladder_reports_each_size(tmp_path):
    proc = _cli("bench", "--sweep", "--ladder", "4,12", "-o", str(tmp_path))
    out, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, err.decode()
    text = (tmp_path / "sweep_ladder.md").read_text()
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [int(r[0]) for r in rows] == [4, 12]
    for r in rows:
        cells = [c.strip() for c in r]
        assert cells[-1] == "0"  # every case complete
        assert cells[-3] == "0"  # the resume opened no archive: the table vouched for all
        assert float(cells[-2]) > 0  # the client's peak memory
        assert np.isfinite(float(cells[4]))  # overhead per case
    assert "overhead per case at 12 cases / at 4 cases" in text


def test_bench_ladder_sizes_are_checked(tmp_path, capsys):
    assert cli.main(["bench", "--sweep", "--ladder", "100,x", "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dedae: error: --ladder")

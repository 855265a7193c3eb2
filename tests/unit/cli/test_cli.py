"""The dedae CLI, subprocess-free: main([...]) with faked solvers (no physics)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import sys
import types

import pytest

import dedae
from dedae.io import archive
from dedae import cli
from dedae.io.config import Config

from _io_synthetic import make_result
from support import TESTS



@pytest.fixture
def api(fake_solver):
    """The solvers behind the CLI, faked (see conftest.fake_solver)."""
    return fake_solver


def _files(root):
    return sorted(os.path.relpath(os.path.join(d, n), root) for d, _, ns in os.walk(root) for n in ns)


def _one_error_line(capsys) -> str:
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("dedae: error: "), err
    assert "Traceback" not in err and out == ""
    return lines[0]


# ------------------------------------------------------------------------------------------------ run

def test_run_writes_archive_with_resolved_config(api, scene, tmp_path, capsys):
    code = cli.main(["run", str(scene), "-o", "out/s.h5", "--set", "voltage.phi=0.11"])
    assert code == 0
    (cfg,) = api.calls
    assert cfg.get("voltage.phi") == 0.11 and cfg.get("air.chamber_volume") == 275
    assert cfg.get("output.archive") == "out/s.h5" and cfg.name == "scene"
    d = archive.info(tmp_path / "out/s.h5")
    assert d["status"] == "complete" and d["name"] == "scene"
    assert d["provenance"]["config_yaml"] == cfg.yaml
    assert "phi: 0.11" in d["provenance"]["config_yaml"]
    assert d["provenance"]["extra"]["overrides"] == ["voltage.phi=0.11"]
    out, err = capsys.readouterr()
    assert "out/s.h5: complete" in out and "\r" not in err  # stderr is not a tty: no progress
    assert _files(tmp_path) == ["out/s.h5", "scene.yaml"]


def test_run_default_archive_path(api, scene, tmp_path):
    assert cli.main(["run", str(scene), "--quiet"]) == 0
    assert archive.info(tmp_path / "outputs/scene.h5")["status"] == "complete"


BAD_SCENES = {
    "malformed": "voltage: {phi: [0.1\n",
    "unknown": "colour: red\n",
    "misspelt": "material:\n  jlmi: 100\n",
    "wrong_type": "material:\n  k: high\n",
    "vc_zero": "air:\n  chamber_volume: 0\n",
    "vc_negative": "air:\n  chamber_volume: -275\n",
    "k_above": "material:\n  k: 1.2\n",
    "k_below": "material:\n  k: -0.5\n",
    "jlim_low": "material:\n  jlim: 3\n",
    "jlim_nan": "material:\n  jlim: .nan\n",
    "jlim_text": "material:\n  jlim: infinite\n",
    "cells_negative": "numerics:\n  cells: -100\n",
    "rtol_zero": "numerics:\n  rtol: 0\n",
    "t_end_zero": "time:\n  t_end: 0\n",
    "table_decreasing": "voltage:\n  program: table\n  table: [[0, 0], [5, 0.1], [3, 0.12]]\n",
    "branches_vs_k": "material:\n  k: 0.5\n  branches: [{share: 0.7, jlim: 100, tau: 1}]\n",
    "empty": "",
    "list": "- 1\n",
}
KEYS = {"misspelt": "material.jlmi", "wrong_type": "material.k", "vc_zero": "air.chamber_volume",
        "k_above": "material.k", "jlim_low": "material.jlim", "jlim_nan": "material.jlim",
        "jlim_text": "material.jlim", "cells_negative": "numerics.cells", "rtol_zero": "numerics.rtol",
        "t_end_zero": "time.t_end", "table_decreasing": "voltage.table", "branches_vs_k": "material.branches"}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_run_bad_scene_exit_2_nothing_written(api, tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "bad.yaml"
    f.write_text(BAD_SCENES[case])
    assert cli.main(["run", str(f), "-o", "out/bad.h5"]) == 2
    line = _one_error_line(capsys)
    if case in KEYS:
        assert line.startswith(f"dedae: error: {KEYS[case]}"), line
        assert "; allowed: " in line
    if case == "misspelt":
        assert "did you mean material.jlim" in line
    assert api.calls == []
    assert _files(tmp_path) == ["bad.yaml"]


@pytest.mark.parametrize("argv,fragment", [
    (["run", "missing.yaml"], "missing.yaml: no such file"),
    (["run", "scene.yaml", "--set", "voltage.phi"], "--set"),
    (["run", "scene.yaml", "--set", "voltage.phi=-1"], "voltage.phi"),
    (["run", "scene.yaml", "--set", "numerics.cells=-5"], "numerics.cells"),
    (["run", "scene.yaml", "--set", "nmerics.cells=5"], "did you mean numerics"),
    (["run", "scene.yaml", "-o", "/dev/null/x.h5"], "-o"),
    (["run", "scene.yaml", "--set", "output.archive=/dev/null/sub/x.h5"], "output.archive"),
    (["run", "scene.yaml", "-o", "."], "is a folder"),
    (["run"], "required"),
    (["run", "scene.yaml", "--frobnicate"], "unrecognized arguments"),
    (["launch", "scene.yaml"], "invalid choice"),
    ([], "required"),
])
def test_run_bad_command_line_exit_2(api, scene, tmp_path, capsys, argv, fragment):
    assert cli.main(argv) == 2
    assert fragment in _one_error_line(capsys)
    assert api.calls == []
    assert _files(tmp_path) == ["scene.yaml"]


def test_unwritable_output_folder_under_a_file(api, scene, tmp_path, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert cli.main(["run", str(scene), "-o", str(blocker / "sub" / "x.h5")]) == 2
    assert "cannot create folder" in _one_error_line(capsys)
    assert api.calls == [] and _files(tmp_path) == ["afile", "scene.yaml"]


def test_failed_run_exit_1_archive_written(api, scene, tmp_path, capsys):
    api.status = "failed: IDA convergence failure at t = 3.2"
    assert cli.main(["run", str(scene), "-o", "f.h5"]) == 1
    d = archive.info(tmp_path / "f.h5")
    assert d["status"] == "failed: IDA convergence failure at t = 3.2"
    assert len(d["samples"]["t"]) == 7


def test_stopped_run_exit_0(api, scene, tmp_path):
    api.status = "stopped: snap_through"
    assert cli.main(["run", str(scene), "-o", "s.h5", "--quiet"]) == 0
    assert archive.info(tmp_path / "s.h5")["status"] == "stopped: snap_through"


def test_interrupted_checkpoint_then_exit_130(api, scene, tmp_path):
    seen = {}

    def script(config, observer, partial):
        observer.checkpoint(lambda: partial)  # flush_seconds is tiny: this writes the archive now
        seen["mid"] = archive.info(tmp_path / "i.h5")
        return dataclasses.replace(partial, status="interrupted")

    api.script = script
    assert cli.main(["run", str(scene), "-o", "i.h5", "--quiet", "--set", "output.flush_seconds=1e-9"]) == 130
    assert seen["mid"]["status"] == "interrupted" and len(seen["mid"]["samples"]["t"]) == 3
    back = archive.load(tmp_path / "i.h5")
    assert back.status == "interrupted" and len(back.t) == 3
    assert _files(tmp_path) == ["i.h5", "scene.yaml"]


def test_checkpoints_are_throttled(api, scene, tmp_path):
    seen = {}

    def script(config, observer, partial):
        observer.checkpoint(lambda: partial)  # default flush_seconds = 5: too early, nothing written
        seen["exists"] = os.path.exists(tmp_path / "t.h5")
        return None

    api.script = script
    assert cli.main(["run", str(scene), "-o", "t.h5", "--quiet"]) == 0
    assert seen["exists"] is False
    assert archive.info(tmp_path / "t.h5")["status"] == "complete"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_sets_should_stop_and_run_ends_interrupted(api, scene, tmp_path, sig):
    seen = {}

    def script(config, observer, partial):
        seen["before"] = observer.should_stop()
        os.kill(os.getpid(), sig)
        seen["after"] = observer.should_stop()
        return dataclasses.replace(partial, status="complete")  # a solver that ignores the flag

    api.script = script
    before = signal.getsignal(sig)
    assert cli.main(["run", str(scene), "-o", "k.h5", "--quiet"]) == 130
    assert seen == {"before": False, "after": True}
    assert archive.info(tmp_path / "k.h5")["status"] == "interrupted"
    assert signal.getsignal(sig) is before  # handlers restored


def test_progress_only_on_tty_and_not_quiet(api, scene, monkeypatch, capsys):
    from dedae.studies import progress

    monkeypatch.setattr(progress, "PROGRESS_AFTER_S", -1.0)
    monkeypatch.setattr(cli, "isatty", lambda stream: True)
    assert cli.main(["run", str(scene), "-o", "p.h5"]) == 0
    err = capsys.readouterr().err
    assert "\rt = 1 / 10  events: 0  [0 s" in err  # with the elapsed time
    assert cli.main(["run", str(scene), "-o", "p.h5", "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out == ""
    monkeypatch.setattr(progress, "PROGRESS_AFTER_S", 2.0)
    assert cli.main(["run", str(scene), "-o", "p.h5"]) == 0
    assert "\r" not in capsys.readouterr().err  # a run shorter than 2 s shows none


# ------------------------------------------------------------------------------- never destroy a user's file

def test_output_onto_config_or_a_user_file_is_refused_byte_for_byte(api, scene, tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_bytes(b"my notes\x00\xff\n")
    before = {p: p.read_bytes() for p in (scene, notes)}
    assert cli.main(["run", str(scene), "-o", str(scene)]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("dedae: error: -o: ") and "own config" in line
    assert cli.main(["run", str(scene), "-o", "notes.txt"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("dedae: error: -o: ") and "not a dedae archive" in line
    assert {p: p.read_bytes() for p in (scene, notes)} == before
    assert api.calls == []  # refused before anything ran
    assert _files(tmp_path) == ["notes.txt", "scene.yaml"]


def test_output_archive_key_onto_a_user_file_is_refused(api, scene, tmp_path, capsys):
    hdf = tmp_path / "other.h5"  # an HDF5 file that a run did not write
    import h5py

    with h5py.File(hdf, "w") as f:
        f["data"] = [1.0, 2.0]
    before = hdf.read_bytes()
    assert cli.main(["run", str(scene), "--set", "output.archive=other.h5"]) == 2
    assert _one_error_line(capsys).startswith("dedae: error: output.archive: ")
    assert hdf.read_bytes() == before and api.calls == []


def test_output_replaces_an_existing_archive_and_help_says_so(api, scene, tmp_path, capsys):
    assert cli.main(["run", str(scene), "-o", "a.h5", "--quiet"]) == 0
    assert archive.is_archive(tmp_path / "a.h5")
    api.status = "stopped: snap_through"
    assert cli.main(["run", str(scene), "-o", "a.h5", "--quiet"]) == 0
    assert archive.info(tmp_path / "a.h5")["status"] == "stopped: snap_through"
    capsys.readouterr()
    assert cli.main(["run", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert "existing dedae archive there is replaced" in help_text and "refused" in help_text


# ------------------------------------------------------------------------------------------------ info

INFO_KEYS = {"status", "name", "analysis", "final", "events", "critical", "samples", "curve", "solver",
             "provenance"}


def test_info_json_has_every_key(api, scene, tmp_path, capsys):
    assert cli.main(["run", str(scene), "-o", "a.h5", "--quiet"]) == 0
    capsys.readouterr()
    assert cli.main(["info", "a.h5", "--json"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out)
    assert INFO_KEYS <= set(d)
    assert set(d["final"]) == {"t", "V", "p", "phi", "pole_stretch"}
    assert {"steps", "residual_evals", "jacobian_evals", "wall_s"} <= set(d["solver"])
    assert {"dedae_version", "created", "config_yaml"} <= set(d["provenance"])
    assert d["events"][0]["kind"] == "snap_through" and d["events"][1]["X"] == 0.8
    assert set(d["samples"]) == {"t", "V", "p", "phi", "pole_stretch"}


def test_info_human_summary(api, scene, capsys):
    cli.main(["run", str(scene), "-o", "a.h5", "--quiet"])
    assert cli.main(["info", "a.h5"]) == 0
    out = capsys.readouterr().out
    assert "status: complete" in out and "snap_through" in out and "42 steps" in out


@pytest.mark.parametrize("content", [b"", b"not hdf5 at all\n", None])
def test_info_damaged_or_missing_exit_2(tmp_path, capsys, content):
    path = tmp_path / "d.h5"
    if content is not None:
        path.write_bytes(content)
    assert cli.main(["info", str(path), "--json"]) == 2
    line = _one_error_line(capsys)
    assert str(path) in line


def test_info_truncated_archive_exit_2(tmp_path, capsys):
    good = tmp_path / "g.h5"
    archive.write(make_result(), good, "a: 1\n")
    cut = tmp_path / "cut.h5"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    assert cli.main(["info", str(cut)]) == 2
    assert "damaged or not a dedae archive" in _one_error_line(capsys)


# ------------------------------------------------------------------------------------------------ equilibria

EQS = [{"V": 30.0, "p": 1.47, "phi": 0.17, "pole_stretch": 2.0, "convex": True, "morse_index": 0, "stable": True},
       {"V": 5.0, "p": 1.47, "phi": 0.17, "pole_stretch": 1.2, "convex": True, "morse_index": 0, "stable": True},
       {"V": 12.0, "p": 1.47, "phi": 0.17, "pole_stretch": 1.5, "convex": False, "morse_index": 1,
        "stable": False}]


def test_equilibria_json_sorted_by_V(api, capsys):
    api.equilibria_result = EQS
    assert cli.main(["equilibria", "--phi", "0.17", "--p", "1.47", "--k", "1", "--cells", "60", "--json"]) == 0
    assert api.calls == [dict(phi=0.17, p=1.47, k=1.0, jlim=270.0, limit="short", cells=60)]
    d = json.loads(capsys.readouterr().out)
    assert [e["V"] for e in d] == [5.0, 12.0, 30.0]
    assert set(d[0]) == {"V", "p", "phi", "pole_stretch", "convex", "morse_index", "stable"}


def test_equilibria_table(api, capsys):
    api.equilibria_result = EQS
    assert cli.main(["equilibria", "--phi", "0.17", "--p", "1.47", "--limit", "long"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("3 equilibria") and "long" in out[0]
    assert out[1].split() == ["V", "p", "phi", "pole_stretch", "convex", "morse_index", "stable"]
    assert out[2].split()[0] == "5" and out[3].split()[4] == "no"


def test_equilibria_says_when_it_cannot_decide(api, capsys):
    """An incomplete search is not passed off as a complete list: the table ends with the note, the JSON
    list with an {"undecided": ...} row."""
    api.equilibria_result = EQS[:1]
    api.equilibria_undecided = "below p = 0.01 the traced branch ends in slack states"
    assert cli.main(["equilibria", "--phi", "0.17", "--p", "0.001"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == "undecided: below p = 0.01 the traced branch ends in slack states"
    assert cli.main(["equilibria", "--phi", "0.17", "--p", "0.001", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d) == 2 and d[-1] == {"undecided": api.equilibria_undecided} and d[0]["V"] == 30.0
    api.equilibria_undecided = ""
    assert cli.main(["equilibria", "--phi", "0.17", "--p", "1.47", "--json"]) == 0
    assert all("undecided" not in e for e in json.loads(capsys.readouterr().out))


@pytest.mark.parametrize("argv,fragment", [
    (["--phi", "x", "--p", "1"], "--phi"),
    (["--phi", "0.1"], "required"),
    (["--phi", "-0.1", "--p", "1"], "--phi"),
    (["--phi", "0.1", "--p", "0"], "--p"),
    (["--phi", "0.1", "--p", "nan"], "--p"),
    (["--phi", "0.1", "--p", "1", "--k", "1.5"], "--k"),
    (["--phi", "0.1", "--p", "1", "--jlim", "2"], "--jlim"),
    (["--phi", "0.1", "--p", "1", "--cells", "-3"], "--cells"),
    (["--phi", "0.1", "--p", "1", "--limit", "medium"], "--limit"),
])
def test_equilibria_bad_arguments(api, capsys, argv, fragment):
    assert cli.main(["equilibria", *argv]) == 2
    assert fragment in _one_error_line(capsys)
    assert api.calls == []


# ------------------------------------------------------------------------------------------------ plot, API

def test_plot_calls_plot_archive(monkeypatch, tmp_path, capsys):
    calls = []
    from dedae.plots import results

    def plot_archive(path, outdir, file_format="png", dpi=None):
        calls.append((path, outdir))
        return [os.path.join(outdir, "V_t.png")]

    monkeypatch.setattr(results, "plot_archive", plot_archive)
    a = tmp_path / "a.h5"
    archive.write(make_result(), a, "a: 1\n")
    assert cli.main(["plot", str(a), "-o", str(tmp_path / "figs")]) == 0
    assert calls == [(str(a), str(tmp_path / "figs"))]
    assert capsys.readouterr().out.strip() == str(tmp_path / "figs" / "V_t.png")
    assert cli.main(["plot", str(a)]) == 0
    assert calls[-1][1] == str(tmp_path / "a_plots")
    assert cli.main(["plot", str(tmp_path / "missing.h5")]) == 2
    assert cli.main(["plot", str(a), "-o", "/dev/null/figs"]) == 2
    assert len(calls) == 2


def test_python_api_run_wrapper(api):
    r = dedae.run({"name": "nb", "voltage": {"phi": 0.1}}, overrides=["air.chamber_volume=275"])
    assert r.name == "nb" and api.calls[-1].get("air.chamber_volume") == 275
    cfg = dedae.load_config({"name": "again"})
    assert dedae.run(cfg).name == "again" and api.calls[-1] is cfg


def test_help_and_version_exit_0(capsys):
    assert cli.main(["--version"]) == 0
    assert "dedae" in capsys.readouterr().out
    assert cli.main(["run", "--help"]) == 0


# ------------------------------------------------------------------------------------------------ real signals

DRIVER = r"""
import dataclasses, sys, time, types
import numpy as np
from _io_synthetic import make_result
def run(config, observer):
    for i in range(100000):
        partial = make_result(name=config.name, status="running", n_out=2 + i % 40, n_cells=300)
        observer.checkpoint(lambda: partial)
        if observer.should_stop():
            return dataclasses.replace(partial, status="interrupted")
        time.sleep(0.002)
    return make_result(name=config.name)
from dedae.studies import job
job.run_config = run
from dedae.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _spawn(tmp_path, scene):
    import subprocess

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    return subprocess.Popen([sys.executable, "-c", DRIVER, "run", str(scene), "-o", str(tmp_path / "live.h5"),
                             "--quiet", "--set", "output.flush_seconds=1e-9"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for(path, proc, timeout=20.0):
    import time

    t0 = time.monotonic()
    while not os.path.exists(path):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "no checkpoint appeared"
        time.sleep(0.01)


def test_sigkill_mid_run_leaves_readable_archive(scene, tmp_path):
    import time

    proc = _spawn(tmp_path, scene)
    try:
        _wait_for(tmp_path / "live.h5", proc)
        time.sleep(0.3)  # many checkpoints are being rewritten now: kill at an arbitrary moment
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    d = archive.info(tmp_path / "live.h5")  # readable, never half-written
    assert d["status"] == "interrupted"
    assert archive.load(tmp_path / "live.h5").cells["l1"].shape[1] == 300


def test_sigint_writes_interrupted_archive_and_exits_130(scene, tmp_path):
    proc = _spawn(tmp_path, scene)
    try:
        _wait_for(tmp_path / "live.h5", proc)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err.decode()
    assert archive.info(tmp_path / "live.h5")["status"] == "interrupted"
    assert [n for n in os.listdir(tmp_path) if n.endswith(".tmp")] == []


def test_second_signal_stops_at_once(api, scene, tmp_path, capsys):
    def script(config, observer, partial):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)  # impatient user: raises KeyboardInterrupt inside the solver
        raise AssertionError("not reached")

    api.script = script
    assert cli.main(["run", str(scene), "-o", "k2.h5", "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler

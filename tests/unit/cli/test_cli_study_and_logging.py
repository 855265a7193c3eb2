"""`dedae info` / `dedae plot` on a study's study.h5, logging with -v / -q, a run's progress with an estimate."""

from __future__ import annotations

import json
import os

import pytest

from dedae import cli
from dedae.studies import progress as progress_mod
from dedae.studies import sweep
from dedae.studies.table import is_study_table

BASE = {"material": {"k": 0.5}, "voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.2},
        "time": {"outputs": 4}, "numerics": {"cells": 10}}


def _study_table(tmp_path):
    """A 2 x 2 study's study.h5 with synthetic rows (no solver): the critical voltage falls with Vc."""
    st = sweep.load_study({"name": "mini", "base": BASE, "folder": str(tmp_path / "mini"),
                           "vary": {"voltage.rate": [0.5, 1.0], "air.chamber_volume": [275, 525]}})
    crit = {}
    for c in st.cases:
        K, vc = c.params["voltage.rate"], c.params["air.chamber_volume"]
        crit[c.key] = {"status": "complete", "critical_kind": "snap_through" if K == 1.0 else "steepest_growth",
                       "critical_phi": 0.1 + 0.02 * K - 1e-4 * vc, "snap_t": 0.3 if K == 1.0 else float("nan")}
    crit[st.cases[-1].key]["status"] = "failed: IDA convergence at t = 0.1"
    sweep.write_table(st, sweep.table(st, crit), {"cases": len(st.cases), "runs": len(st.cases), "wall_s": 1.5})
    return st, os.path.join(st.folder, "study.h5")


def test_info_on_a_study_table_summarises_it(tmp_path, capsys):
    st, path = _study_table(tmp_path)
    assert is_study_table(path)
    assert cli.main(["info", path]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "damaged" not in out
    assert "study: mini   cases: 4 (3 complete, 1 failed)" in out
    assert "varied: voltage.rate, air.chamber_volume" in out
    lines = [ln for ln in out.splitlines() if ln.strip().startswith("run ")]
    assert len(lines) == 4 and any("snap_through" in ln and "0.0925" in ln for ln in lines)
    assert cli.main(["info", path, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["kind"] == "study" and d["cases"] == 4 and d["status"] == {"complete": 3, "failed": 1}
    assert d["varied"] == ["voltage.rate", "air.chamber_volume"]
    by_params = {(r["voltage.rate"], r["air.chamber_volume"]): r for r in d["rows"]}
    assert by_params[(1.0, 525.0)]["critical_phi"] == pytest.approx(0.1 + 0.02 - 0.0525)
    assert by_params[(0.5, 275.0)]["snap_t"] is None  # NaN is null in strict JSON


def test_plot_on_a_study_table_draws_the_study(tmp_path, capsys):
    _, path = _study_table(tmp_path)
    out_dir = tmp_path / "figs"
    assert cli.main(["plot", path, "-o", str(out_dir)]) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(os.path.basename(p) for p in printed) == ["critical_map.png", "critical_vs_rate.png"]
    assert all(os.path.getsize(p) > 5000 for p in printed)


def test_a_damaged_study_table_is_still_exit_2(tmp_path, capsys):
    _, path = _study_table(tmp_path)
    data = open(path, "rb").read()
    open(path, "wb").write(data[: len(data) // 3])
    assert cli.main(["info", path]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dedae: error: ") and "damaged" in err and len(err.splitlines()) == 1


def test_verbose_logs_the_run_quiet_silences_it(fake_solver, scene, capsys, monkeypatch):
    monkeypatch.setattr(cli, "isatty", lambda stream: False)
    assert cli.main(["run", str(scene), "-o", "a.h5"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out.startswith("a.h5: complete")  # default: warnings only, no progress off a terminal
    assert cli.main(["run", str(scene), "-o", "a.h5", "-v"]) == 0
    out, err = capsys.readouterr()
    info = [ln for ln in err.splitlines() if ln.startswith("dedae: info: run scene: ")]
    assert len(info) == 2 and "100 cells" in info[0] and info[1].startswith("dedae: info: run scene: complete")
    assert cli.main(["run", str(scene), "-o", "a.h5", "-vv"]) == 0
    err = capsys.readouterr().err
    assert "dedae: debug: event snap_through at t = " in err
    assert cli.main(["run", str(scene), "-o", "a.h5", "-q"]) == 0
    assert capsys.readouterr() == ("", "")


def test_checkpoint_failure_is_a_logged_warning_unless_quiet(fake_solver, scene, capsys, monkeypatch):
    from dedae.io import archive

    real_write = archive.write

    def write(result, path, *a, **kw):  # the checkpoint hits a full disk; the final write succeeds
        if result.status == "interrupted":
            raise OSError(28, "No space left on device")
        return real_write(result, path, *a, **kw)

    monkeypatch.setattr(archive, "write", write)
    fake_solver.script = lambda config, observer, partial: observer.checkpoint(lambda: partial)
    assert cli.main(["run", str(scene), "-o", "w.h5", "--set", "output.flush_seconds=1e-9"]) == 0
    err = capsys.readouterr().err
    assert err == "dedae: warning: checkpoint not written ([Errno 28] No space left on device)\n"
    assert cli.main(["run", str(scene), "-o", "w.h5", "-q", "--set", "output.flush_seconds=1e-9"]) == 0
    assert capsys.readouterr() == ("", "")


def test_verbose_run_off_a_terminal_logs_progress_with_elapsed_and_estimate(fake_solver, scene, capsys,
                                                                            monkeypatch):
    monkeypatch.setattr(cli, "isatty", lambda stream: False)
    monkeypatch.setattr(progress_mod, "PROGRESS_AFTER_S", -1.0)
    assert cli.main(["run", str(scene), "-o", "p.h5", "-v"]) == 0
    err = capsys.readouterr().err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("t = 1 / 10")]
    assert "\r" not in err and "[0 s, about " in line and " to go]" in line


def test_progress_estimate_is_linear_in_the_work_done(monkeypatch):
    clock = iter([100.0, 130.0, 130.0])  # start, then 30 s elapsed
    monkeypatch.setattr(progress_mod.time, "monotonic", lambda: next(clock))
    p = progress_mod.Progress(enabled=True, tty=False)
    assert p.line(2.5, 10.0, "t = 2.5 / 10") == "t = 2.5 / 10  [30 s, about 90 s to go]"
    clock2 = iter([0.0, 600.0, 600.0])
    monkeypatch.setattr(progress_mod.time, "monotonic", lambda: next(clock2))
    p = progress_mod.Progress(enabled=True, tty=False)
    assert p.line(10.0, 10.0, "done") == "done  [10 min]"  # finished: no estimate
    assert p.line(1e-8, 10.0, "t = 1e-08 / 10") == "t = 1e-08 / 10  [10 min]"  # too early to extrapolate

"""Faults of a real ``dedae run`` (issue #7): signals at random moments of a live run, an output location that
goes away, a full disk, an archive truncated on disk.

After each: nothing completed is lost (the archive holds a prefix of the uninterrupted run, at least what the
last checkpoint held), every archive present is readable with an honest status, and no traceback is printed.
tests/test_cli.py covers the same paths with a fake solver; these use the real one. The default set tries one
moment per signal; the ``hard`` set tries several random moments each.
"""

from __future__ import annotations

import errno
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import numpy as np
import pytest

from dedae.studies.job import run_config
from support import SRC as _SRC
from dedae.io import archive
from dedae import cli
from dedae.io.archive import ArchiveError
from dedae.io.config import load_config

from _io_synthetic import make_result

SRC = str(_SRC)
# fig. 9 on a coarse grid: a snap at t = 0.31, hoop compression, then creep to t = 10 (a few seconds of work)
LIVE = "voltage: {phi: 0.12}\nair: {chamber_volume: 275}\nnumerics: {cells: 24}\ntime: {t_end: 10, outputs: 40}\n"
FLUSH = "output.flush_seconds=0.3"
TINY = "voltage: {phi: 0.05}\nnumerics: {cells: 10}\ntime: {t_end: 0.2, outputs: 3}\n"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run of LIVE, in-process (the solver is deterministic)."""
    d = tmp_path_factory.mktemp("ref")
    (d / "live.yaml").write_text(LIVE)
    res = run_config(load_config(str(d / "live.yaml"), [FLUSH]))
    assert res.status == "complete"
    return res


def _spawn(folder, out, extra_env=None, preexec=None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]),
               PYTHONDONTWRITEBYTECODE="1", PYTHONFAULTHANDLER="1", **(extra_env or {}))
    return subprocess.Popen([sys.executable, "-m", "dedae", "run", "live.yaml", "-o", str(out), "--quiet",
                             "--set", FLUSH], cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=preexec)


@contextmanager
def _reaped(proc):
    """The child never outlives the test: killed and waited for if it is still running when the block ends."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _wait_for(path, proc, timeout=60.0):
    t0 = time.monotonic()
    while not os.path.exists(path):
        if proc.poll() is not None:
            pytest.fail(f"run ended before its first checkpoint: {proc.communicate()}")
        assert time.monotonic() - t0 < timeout, "no checkpoint appeared"
        time.sleep(0.02)


def _assert_prefix_of(ref, path):
    """The archive at path is readable, honest, finite and a prefix of the uninterrupted run."""
    back, d = archive.load(path), archive.info(path)
    assert back.status == d["status"] == "interrupted"
    n = len(back.t)
    assert 0 < n <= len(ref.t)
    np.testing.assert_allclose(back.t, ref.t[:n], rtol=0, atol=1e-12)
    for key in ("V", "p", "pole_stretch", "potential"):
        np.testing.assert_allclose(back.scalars[key], ref.scalars[key][:n], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(back.nodes["z"], ref.nodes["z"][:n], rtol=1e-9, atol=1e-12)
    assert [e.kind for e in back.events] == [e.kind for e in ref.events][: len(back.events)]
    for part in (back.scalars, back.nodes, back.cells, back.branches):
        for v in part.values():
            assert np.all(np.isfinite(v))
    return n


def _assert_complete(ref, path):
    back = archive.load(path)
    assert back.status == "complete" and len(back.t) == len(ref.t)
    np.testing.assert_allclose(back.scalars["V"], ref.scalars["V"], rtol=1e-9, atol=1e-12)


def _signal_at_random_moment(tmp_path, ref, sig, rng):
    (tmp_path / "live.yaml").write_text(LIVE)
    out = tmp_path / "live.h5"
    with _reaped(_spawn(tmp_path, out)) as proc:
        _wait_for(out, proc)
        time.sleep(rng.uniform(0.0, 1.5))
        n_seen = len(archive.info(out)["samples"]["t"]) if proc.poll() is None else 0
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    err = err.decode()
    assert "Traceback" not in err
    if archive.info(out)["status"] == "complete":
        # the run had finished before the signal arrived: exit 0, or killed by the signal itself once the
        # handlers were restored (after the final write); either way nothing is lost
        assert proc.returncode in (0, -sig), (proc.returncode, err)
        _assert_complete(ref, out)
        return "finished first"
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
        # the archive is the last checkpoint: whole, never half-written; a temporary file may be left
        assert all(n == "live.h5" or (n.startswith(".live.h5.") and n.endswith(".tmp"))
                   for n in os.listdir(tmp_path) if n != "live.yaml")
    else:
        assert proc.returncode == 130, err
        assert [n for n in os.listdir(tmp_path) if n.endswith(".tmp")] == []
    n = _assert_prefix_of(ref, out)
    assert n >= n_seen  # nothing a checkpoint held is lost
    return n


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["INT", "TERM", "KILL"])
def test_signal_at_a_random_moment_of_a_live_run(tmp_path, reference, sig):
    _signal_at_random_moment(tmp_path, reference, sig, random.Random(int(sig)))


@pytest.mark.hard
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["INT", "TERM", "KILL"])
def test_signals_at_many_random_moments(tmp_path, reference, sig, seed):
    _signal_at_random_moment(tmp_path, reference, sig, random.Random(1000 * seed + int(sig)))


CRASH = r"""
import faulthandler; faulthandler.enable()
from dedae.analyses.scene import scene_from
from dedae.io.config import load_config
from dedae.analyses.observer import Observer
from dedae.analyses.transient import run_transient
class Stop(Observer):
    def should_stop(self):
        return True
cfg = load_config({"voltage": {"phi": 0.12}, "air": {"chamber_volume": 275}, "numerics": {"cells": 10},
                   "time": {"t_end": 1, "outputs": 3}})
print(run_transient(scene_from(cfg), Stop()).status)
"""


def test_a_stop_request_before_the_first_ida_step_does_not_crash():
    """Found by the signal tests: a stop polled right after a segment's solver was made (a signal during a
    snap-through's landing) freed a SuperLU_MT solver that had never factorised: SIGSEGV in sksundae's dealloc."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", CRASH], env=env, capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr.decode()[-2000:]
    assert proc.stdout.decode().strip() == "interrupted"


def test_output_folder_removed_during_the_run(tmp_path, reference):
    """The folder of the archive disappears mid-run: checkpoints and the final write fail; the run says so
    in one warning and one error line, exit 1, no traceback."""
    (tmp_path / "live.yaml").write_text(LIVE)
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "live.h5"
    with _reaped(_spawn(tmp_path, out)) as proc:
        _wait_for(out, proc)
        shutil.rmtree(folder)
        _, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("dedae: error: ")]
    assert len(errors) == 1 and "archive not written" in errors[0] and "the run ended complete" in errors[0]
    assert not folder.exists()


def _run_in_process(tmp_path, argv):
    (tmp_path / "tiny.yaml").write_text(TINY)
    return cli.main(["run", str(tmp_path / "tiny.yaml"), "--quiet", *argv])


def test_disk_full_on_the_final_write_keeps_the_old_archive(tmp_path, monkeypatch, capsys):
    """ENOSPC while the archive is written: one error line, exit 1, the archive already there (an earlier run)
    is untouched and no temporary file is left."""
    out = tmp_path / "tiny.h5"
    archive.write(make_result(), out, "a: 1\n")  # an earlier run's archive
    before = out.read_bytes()
    real = archive._write_into

    def full(f, *a, **k):
        real(f, *a, **k)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(archive, "_write_into", full)
    assert _run_in_process(tmp_path, ["-o", str(out), "--set", "voltage.phi=0.11"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dedae: error: ") and "No space left on device" in err
    assert "Traceback" not in err
    assert out.read_bytes() == before and archive.info(out)["status"] == "complete"
    assert sorted(os.listdir(tmp_path)) == ["tiny.h5", "tiny.yaml"]


def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))


def test_file_size_limit_like_a_full_disk(tmp_path):
    """A real OS-level write failure (RLIMIT_FSIZE: every write past 8 kB fails, as on a full disk)."""
    (tmp_path / "live.yaml").write_text(TINY)
    out = tmp_path / "tiny.h5"
    with _reaped(_spawn(tmp_path, out, preexec=_limit_file_size)) as proc:
        _, err = proc.communicate(timeout=120)
    err = err.decode()
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    errors = [ln for ln in lines if ln.startswith("dedae: error: ")]
    assert len(errors) == 1 and "archive not written (File too large)" in errors[0]
    assert all(ln == errors[0] or ln.startswith("dedae: warning: checkpoint not written") for ln in lines)
    assert not out.exists() and [n for n in os.listdir(tmp_path) if n.endswith(".tmp")] == []


def test_truncated_archive_is_damaged_everywhere(tmp_path, capsys):
    """A real archive cut at random lengths: info (text and JSON) and plot exit 2 with one 'damaged' line;
    load raises ArchiveError. The whole file still reads."""
    out = tmp_path / "tiny.h5"
    assert _run_in_process(tmp_path, ["-o", str(out)]) == 0
    data = out.read_bytes()
    rng = random.Random(7)
    cuts = sorted({0, 1, 8, 512, len(data) - 1, len(data) // 2, *(rng.randrange(1, len(data)) for _ in range(6))})
    for n in cuts:
        cut = tmp_path / f"cut{n}.h5"
        cut.write_bytes(data[:n])
        capsys.readouterr()
        for argv in (["info", str(cut)], ["info", str(cut), "--json"], ["plot", str(cut), "-o", str(tmp_path / "p")]):
            assert cli.main(argv) == 2, (n, argv)
            out_, err = capsys.readouterr()
            lines = err.splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"dedae: error: {cut}: damaged"), (n, err)
            assert out_ == "" and "Traceback" not in err
        with pytest.raises(ArchiveError):
            archive.load(cut)
    assert not (tmp_path / "p").exists()
    assert archive.info(out)["status"] == "complete"

"""The examples/ scripts run (coarse settings) and show what they say: each is executed as a file, as a user
would, and its main() called with --coarse's settings."""

from __future__ import annotations

import math
import runpy
import subprocess
import sys

import pytest

from support import ROOT

EXAMPLES = ROOT / "examples"
pytest.importorskip("xarray")


def _main(name: str):
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="example")["main"]


def test_every_example_is_tested_here():
    here = (ROOT / "tests" / "unit" / "examples" / "test_examples.py").read_text()
    for path in EXAMPLES.glob("*.py"):
        assert path.stem in here, path.name


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """One output folder for the examples, as a user running them in order has: 02 reads 01's archive."""
    return tmp_path_factory.mktemp("examples")


def test_run_a_scene_as_a_script_keeps_an_archive_that_reads_back(folder):
    res = subprocess.run([sys.executable, str(EXAMPLES / "01_run_a_scene.py"), str(folder), "--coarse"],
                         capture_output=True, text=True, timeout=600, cwd=folder)
    assert res.returncode == 0, res.stderr
    assert (folder / "fig09.h5").is_file()
    assert "snap_through" in res.stdout and "V at t = 0.5:" in res.stdout
    V = float(res.stdout.split("V at t = 0.5:")[1].split()[0])
    assert 2.0 < V < 20.0  # between the inflated balloon and the runaway limit


def test_plot_for_a_paper_writes_a_pdf(folder):
    path = _main("02_plot_for_a_paper")(folder, True)
    assert path.read_bytes().startswith(b"%PDF")


def test_compare_two_runs_the_smaller_chamber_snaps_later(tmp_path):
    snaps = _main("03_compare_two_runs")(tmp_path, True)
    assert snaps[275] is not None and snaps[525] is not None and snaps[275] > snaps[525]
    assert (tmp_path / "compare_vc.png").is_file()


@pytest.mark.slow  # a dask cluster and two ramps with their limits: half a minute
def test_sweep_from_python_gives_a_table_over_the_rate(tmp_path):
    table, fig = _main("04_sweep_from_python")(tmp_path, True)
    ds = table.to_xarray()
    phi = ds["critical_phi"].values
    assert ds["critical_phi"].dims == ("voltage.rate",) and len(phi) == 2
    assert all(math.isfinite(v) for v in phi) and phi[1] > phi[0]  # a faster ramp: a higher critical voltage
    assert (tmp_path / "critical_vs_rate.svg").is_file() and fig.axes[0].get_xscale() == "log"

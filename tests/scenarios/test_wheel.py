"""The built wheel, installed (not editable) into a fresh virtual environment, works from an empty folder:
shipped scenes by name, run, info, plot --format pdf, xarray, a study whose base is a scene name.

Slow (a wheel build and a full install of the dependencies, a few minutes): ``make test-slow``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from support import ROOT

pytestmark = pytest.mark.slow

COARSE = ["--set", "numerics.cells=12", "--set", "time.t_end=1"]
STUDY = """base: fig15_ramp_K1_vc275
set: {numerics.cells: 10, time.outputs: 11, events.critical: stop}
vary: {voltage.rate: [0.5, 2.0]}
folder: study
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(bin folder of a fresh venv holding the wheel, an empty working folder)."""
    root = tmp_path_factory.mktemp("wheel")
    # built from a copy: setuptools writes build/ and *.egg-info beside the sources it builds
    source = root / "source"
    shutil.copytree(ROOT, source, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "outputs", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis"))
    dist = root / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "-w", str(dist), "-q"],
                   check=True, timeout=900, capture_output=True)
    wheels = list(dist.glob("dedae-*.whl"))
    assert len(wheels) == 1
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=True, system_site_packages=False)
    bin_dir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    subprocess.run([str(bin_dir / "python"), "-m", "pip", "install", "-q", f"{wheels[0]}[xarray]"],
                   check=True, timeout=1800, capture_output=True)
    work = root / "empty"
    work.mkdir()
    return bin_dir, work


def _run(installed, *args, ok=True):
    bin_dir, work = installed
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    res = subprocess.run([str(bin_dir / args[0]), *args[1:]], cwd=work, capture_output=True, text=True,
                         timeout=900, env=env)
    if ok:
        assert res.returncode == 0, (args, res.stdout, res.stderr)
    for text in (res.stdout, res.stderr):  # nothing printed points outside the package
        assert "SPEC" not in text and "INTERFACE" not in text and "../shared" not in text
    return res


def test_the_wheel_is_what_runs(installed):
    out = _run(installed, "python", "-c", "import dedae, dedae.io.scenes as s; print(dedae.__file__); "
                                          "print(s.SCENES_DIR)").stdout.split()
    bin_dir, _ = installed
    assert all(Path(p).resolve().is_relative_to(bin_dir.parent.resolve()) for p in out)  # not the checkout
    assert not any(Path(p).resolve().is_relative_to(ROOT.resolve()) for p in out)


def test_scenes_run_info_plot_from_an_empty_folder(installed):
    _, work = installed
    lines = _run(installed, "dedae", "scenes").stdout.splitlines()
    assert len(lines) == len(list((ROOT / "configs").glob("*.yaml")))
    assert any(line.split()[0] == "fig09_constant_phi012_vc275" for line in lines)
    _run(installed, "dedae", "run", "fig09_constant_phi012_vc275", *COARSE, "-o", "run.h5", "--quiet")
    assert (work / "run.h5").is_file()
    info = _run(installed, "dedae", "info", "run.h5").stdout
    assert "fig09_constant_phi012_vc275" in info and "status: complete" in info
    pdfs = _run(installed, "dedae", "plot", "run.h5", "--format", "pdf").stdout.split()
    assert pdfs and all(p.endswith(".pdf") and (work / p).read_bytes().startswith(b"%PDF") for p in pdfs)
    V = _run(installed, "python", "-c", "import dedae; ds = dedae.load('run.h5').to_xarray(); "
                                        "print(float(ds['V'].interp(t=0.5)))").stdout
    assert 2.0 < float(V) < 20.0


def test_a_study_whose_base_is_a_scene_name(installed):
    _, work = installed
    (work / "s.yaml").write_text(STUDY)
    _run(installed, "dedae", "sweep", "s.yaml", "--workers", "1", "--quiet")
    table = _run(installed, "python", "-c", "import json, dedae; t = dedae.load_study('study'); "
                                            "print(json.dumps(t.to_xarray()['critical_phi'].values.tolist()))").stdout
    phi = json.loads(table)
    assert len(phi) == 2 and phi[1] > phi[0] > 0.05


def test_info_on_the_study_table(installed):
    _, work = installed
    if not (work / "study" / "study.h5").exists():
        (work / "s.yaml").write_text(STUDY)
        _run(installed, "dedae", "sweep", "s.yaml", "--workers", "1", "--quiet")
    out = _run(installed, "dedae", "info", "study/study.h5").stdout
    assert "study: " in out and "cases: " in out

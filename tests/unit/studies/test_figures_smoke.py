"""configs/ and the paper's figures (dedae.studies.figures, dedae.plots.paper): every scene validates; a coarse run renders a paper figure and the summary."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from dedae.plots import paper
from dedae.studies import figures
from dedae.io.config import load_config

from support import ROOT

CONFIGS = sorted(p for p in (ROOT / "configs").glob("*.yaml") if not p.stem.startswith("study_"))
STUDIES = sorted((ROOT / "configs").glob("study_*.yaml"))
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
COARSE = ("numerics.cells=16", "time.outputs=11", "time.t_end=1.0")


def test_there_is_a_scene_per_paper_figure():
    stems = {p.stem for p in CONFIGS}
    for prefix in ("fig04_", "fig06_", "fig07_", "fig08_", "fig09_", "fig12_", "fig15_"):
        assert any(s.startswith(prefix) for s in stems), prefix
    assert len([s for s in stems if s.startswith("fig04_")]) == 5
    assert len([s for s in stems if s.startswith("fig09_")]) == 4


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_study_loads_and_validates(path):
    from dedae.studies.sweep import load_study

    st = load_study(path)
    assert st.name == path.stem and len(st.runs()) >= 4
    assert all(c.role in ("run", "short_limit", "long_limit") for c in st.cases)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_config_loads_and_validates(path):
    cfg = load_config(path)
    assert cfg.name == path.stem
    assert cfg.get("analysis") in ("transient", "quasistatic", "curve")
    if cfg.get("voltage.program") == "ramp" and cfg.get("analysis") == "transient":
        # a ramp scene reaches the voltage it is meant to show (t_end * K >= phi_end)
        assert cfg.get("time.t_end") * cfg.get("voltage.rate") >= cfg.get("voltage.phi_end") * (1 - 1e-9)


def test_coarse_run_renders_fig9_and_summary(tmp_path):
    cdir = tmp_path / "configs"
    cdir.mkdir()
    for name in ("fig09_constant_phi012_vc275", "fig09_constant_phi011_vc275"):
        shutil.copy(ROOT / "configs" / f"{name}.yaml", cdir)
    out = tmp_path / "out"
    logs = []
    runs = figures.run_all(cdir, out, COARSE, workers=1, log=logs.append)
    assert set(runs) == {"fig09_constant_phi012_vc275", "fig09_constant_phi011_vc275"}
    for d in runs.values():
        assert d["error"] is None and d["result"] is not None
        assert (out / "archives" / f"{d['config'].name}.h5").exists()
        assert d["result"].nodes["x"].shape[1] == 17
    written, _ = paper.draw_all(runs, out, log=logs.append, only=("fig09", "fig10", "fig11"))
    assert [Path(w).name for w in written] == ["fig09_constant_voltage.png", "fig10_pole_stretch_xi.png",
                                               "fig11_stresses_vc275.png"]
    for w in written:
        data = Path(w).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000
    # a builder draws into the caller's axes and returns the caller's figure, lines and all
    from dedae.plots.common import new_figure

    own, axes = new_figure(2, 3)
    assert paper.fig09(runs, ax=axes) is own
    assert all(len(a.lines) > 0 for a in axes[1])  # the Vc = 275 row: the runs given here
    fresh = paper.fig10(runs)
    assert fresh is not own and len(fresh.axes) == 2 and len(fresh.axes[1].lines) > 0
    with pytest.raises(ValueError, match="ax: 3 axes given"):
        paper.fig11(runs, ax=axes[0])
    pdf, _ = paper.draw_all(runs, out, log=logs.append, fmt="pdf", only=("fig11",))
    assert Path(pdf[0]).suffix == ".pdf" and Path(pdf[0]).read_bytes()[:5] == b"%PDF-"
    s = Path(figures.summary(runs, out, {}, 1.0)).read_text()
    assert "fig09_constant_phi012_vc275" in s and "| run |" in s
    # a second pass reuses the archives
    logs.clear()
    runs2 = figures.run_all(cdir, out, COARSE, workers=1, log=logs.append)
    assert all(d["cached"] for d in runs2.values())
    assert "2 up to date, 0 to run" in logs[0]

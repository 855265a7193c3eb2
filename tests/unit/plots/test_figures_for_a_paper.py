"""Figures one can put in a paper: plots compose onto the caller's axes and return their Figure, labels in words,
the critical voltage and the hoop-compression state drawn, log axes where the values are log-spaced, legends of
what is drawn only, and matplotlib's style deciding the fonts."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from dedae import cli
from dedae.io import archive
from dedae.plots import results as plots
from dedae.plots import study as study_plots
from dedae.plots.results import hoop_index

from test_plots import _synthetic

SRC = Path(__file__).resolve().parents[3] / "src" / "dedae"


def _figure(*shape):
    from matplotlib.figure import Figure

    fig = Figure()
    return fig, fig.subplots(*shape) if shape else fig.subplots()


def _texts(fig):
    """Every label, title and legend entry of a figure."""
    out = []
    for ax in fig.axes:
        out += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        leg = ax.get_legend()
        if leg is not None:
            out += [t.get_text() for t in leg.get_texts()]
    return [t for t in out if t]


def _legend(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


def test_plots_draw_on_the_callers_axes_and_return_its_figure():
    r = _synthetic()
    fig, (a, b) = _figure(1, 2)
    assert plots.plot_volume_time(r, ax=a) is fig
    assert plots.plot_shapes(r, ax=b) is fig
    assert a.lines and b.lines and len(fig.axes) == 2
    fig4, axes = _figure(2, 2)
    assert plots.plot_stress_profiles(r, ax=axes) is fig4
    with pytest.raises(ValueError, match="ax"):
        plots.plot_stress_profiles(r, ax=a)  # needs four


def test_labels_are_words_not_keys_or_names():
    r = _synthetic("fig09_constant_phi012_vc275", program="ramp")
    for fig in (plots.plot_volume_time(r), plots.plot_shapes(r), plots.plot_pole_and_xi(r),
                plots.plot_stress_profiles(r), plots.plot_volume_voltage([r])):
        texts = _texts(fig)
        for text in texts:
            assert "fig09" not in text and "_" not in re.sub(r"\$[^$]*\$", "", text), text
        for ax in fig.axes:
            if ax.get_xlabel():
                assert re.search(r"[a-z]{4,}", re.sub(r"\$[^$]*\$", "", ax.get_xlabel())), ax.get_xlabel()


def test_the_critical_voltage_is_starred_on_v_phi():
    r = dataclasses.replace(_synthetic(program="ramp"), critical={"kind": "snap_through", "phi": 0.1234, "V": 3.0})
    fig = plots.plot_volume_voltage([r])
    ax = fig.axes[0]
    stars = [ln for ln in ax.lines if ln.get_marker() == "*"]
    assert len(stars) == 1 and stars[0].get_xdata()[0] == 0.1234 and stars[0].get_ydata()[0] == 3.0
    assert any(t.startswith("critical voltage") and "0.1234" in t for t in _legend(ax))
    none = plots.plot_volume_voltage([_synthetic(program="ramp")])  # no critical voltage: nothing claimed
    assert not any(ln.get_marker() == "*" for ln in none.axes[0].lines)


def test_the_stress_profiles_include_the_hoop_compression_instant():
    r = _synthetic()
    i = hoop_index(r)
    ev = [e for e in r.events if e.kind == "hoop_compression"][0]
    assert r.t[i] == ev.t
    fig = plots.plot_stress_profiles(r)
    sigma2_ax = fig.axes[3]
    hoop = [ln for ln in sigma2_ax.lines if "hoop compression" in str(ln.get_label())]
    assert len(hoop) == 1
    np.testing.assert_array_equal(hoop[0].get_ydata(), r.cells["sigma2"][i])


def test_xi_at_the_pole_is_one_curve_and_the_pair_is_shown_where_it_differs():
    r = _synthetic()
    xi1, xi2 = r.branches["xi1"].copy(), r.branches["xi1"].copy()
    xi2[:, :, 1:] *= 1.1  # equal at the pole (symmetry), different elsewhere
    r = dataclasses.replace(r, branches={"xi1": xi1, "xi2": xi2})
    labels = _legend(plots.plot_pole_and_xi(r).axes[0])
    xi = [t for t in labels if "xi" in t]
    assert [t for t in xi if "pole" in t] == [r"$\xi_1 = \xi_2$ at the pole"]
    assert sum("at $X$" in t for t in xi) == 2
    r2 = dataclasses.replace(r, branches={"xi1": xi1, "xi2": xi1 * 1.1})  # 10 % apart at the pole: both drawn
    assert sum("pole" in t for t in _legend(plots.plot_pole_and_xi(r2).axes[0]) if "xi" in t) == 2


def _rows(rates, volumes, kind="snap_through"):
    return [{"role": "run", "voltage.rate": K, "air.chamber_volume": vc, "critical_phi": 0.1 + 0.01 * K,
             "critical_kind": kind, "critical_sharpness": np.nan, "creep_growth_phi": np.nan,
             "short_limit_phi": np.nan, "long_limit_phi": np.nan} for K in rates for vc in volumes]


@pytest.mark.parametrize("xs, ys, xlog, ylog", [([0.5, 1.0], [275, 525], True, False),
                                                ([0.01, 0.1, 1.0, 10.0], [100, 1000], True, True),
                                                ([0.5, 1.0], [100, 200, 300, 400], True, False)])
def test_critical_map_axes_are_log_where_values_are_log_spaced(xs, ys, xlog, ylog):
    ax = study_plots.plot_critical_map(_rows(xs, ys), "voltage.rate", "air.chamber_volume").axes[0]
    assert (ax.get_xscale() == "log") == xlog and (ax.get_yscale() == "log") == ylog
    lo, hi = ax.get_xlim()
    assert lo > 0 and lo < min(xs) and hi > max(xs)  # no negative rates on the axis
    assert ax.get_xlabel().startswith("ramp rate") and ax.get_ylabel().startswith("chamber volume")


def test_study_legends_list_only_what_is_drawn():
    ax = study_plots.plot_critical_vs_rate(_rows([0.5, 1.0, 2.0], [275, 525]), ["voltage.rate",
                                                                                "air.chamber_volume"]).axes[0]
    labels = _legend(ax)
    assert "snap-through" in labels
    assert not any(t.startswith(("steepest", "gradual", "after a creep", "short-time", "long-time")) for t in labels)
    assert any(t.startswith("$V_c/R^3$ = 275") for t in labels) and not any("chamber_volume" in t for t in labels)


def test_pv_legend_explains_dashes_only_when_some_are_drawn():
    from test_plots import _curve

    c = _curve(0.0)
    all_stable = dataclasses.replace(c, stable=np.ones(len(c.V), bool))
    assert "unstable" not in _legend(plots.plot_pv_curves([(all_stable, "a")]).axes[0])
    assert "unstable" in _legend(plots.plot_pv_curves([(c, "a")]).axes[0])


def test_fonts_follow_the_matplotlib_style():
    import matplotlib

    sizes = []
    for base in (8.0, 16.0):
        with matplotlib.rc_context({"font.size": base}):
            ax = plots.plot_volume_time(_synthetic()).axes[0]
            sizes.append((ax.title.get_fontsize(), ax.get_legend().get_texts()[0].get_fontsize(),
                          ax.xaxis.label.get_fontsize()))
    assert all(b == pytest.approx(2 * a) for a, b in zip(*sizes))
    hard = [f"{p.name}:{i}" for p in (SRC / "plots").glob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if re.search(r"fontsize=\d", line)]
    assert hard == []


@pytest.mark.parametrize("fmt, magic", [("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_cli_plot_formats(tmp_path, capsys, fmt, magic):
    a = tmp_path / "a.h5"
    archive.write(_synthetic(), a, "a: 1\n")
    assert cli.main(["plot", str(a), "-o", str(tmp_path / fmt), "--format", fmt]) == 0
    out = capsys.readouterr().out.split()
    assert out and all(p.endswith("." + fmt) and Path(p).read_bytes().startswith(magic) for p in out)


def test_cli_plot_dpi_sets_the_png_resolution(tmp_path, capsys):
    from matplotlib.image import imread

    a = tmp_path / "a.h5"
    archive.write(_synthetic(), a, "a: 1\n")
    shapes = {}
    for dpi in (50, 100):
        assert cli.main(["plot", str(a), "-o", str(tmp_path / str(dpi)), "--dpi", str(dpi)]) == 0
        first = sorted(capsys.readouterr().out.split())[0]
        shapes[dpi] = imread(first).shape
    assert shapes[100][0] == pytest.approx(2 * shapes[50][0], rel=0.05)
    assert cli.main(["plot", str(a), "--dpi", "0"]) == 2
    assert cli.main(["plot", str(a), "--format", "jpg"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("dedae: error:") for e in err)

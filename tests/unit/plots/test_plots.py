"""Figures from small synthetic Results: every function writes a non-trivial PNG and leaves no figure open."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from dedae.analyses.result import Curve, Event, Result
from dedae.plots import access
from dedae.plots import results as plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _check_png(path, min_bytes=5000):
    p = Path(path)
    assert p.exists(), p
    data = p.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > min_bytes, (p, len(data))
    assert _plt().get_fignums() == []


def _check_figure(fig, path, min_bytes=5000):
    """A plot function returns its Figure and, given a path, wrote it there."""
    from matplotlib.figure import Figure

    assert isinstance(fig, Figure)
    _check_png(path, min_bytes)


def _cap(h, X):
    """Spherical cap of height h over the unit clamp circle, nodes at reference radii X (pole X=0, clamp X=1)."""
    a = (1.0 + h * h) / (2.0 * h)
    thmax = np.arctan2(1.0, a - h)
    th = X * thmax
    x = a * np.sin(th)
    z = a * np.cos(th) - (a - h)
    return x, z, a * thmax


def _synthetic(name="synth", analysis="transient", n_out=24, n_nodes=21, jump=True, branches=True,
               program="constant", single=False):
    X = np.linspace(0.0, 1.0, n_nodes)
    Xm = 0.5 * (X[1:] + X[:-1])
    if single:
        n_out = 1
    t = np.linspace(0.0, 6.0, n_out)
    h = 0.6 + 0.05 * t
    events = []
    if jump and n_out > 4:
        k = n_out // 2
        t = np.insert(t, k, t[k - 1])  # stored state after the jump, at the same instant as the one before
        h = np.insert(h, k, h[k - 1] + 0.5)
        h[k + 1:] += 0.5
    n = len(t)
    phi = 0.12 * np.ones(n) if program == "constant" else np.linspace(0.0, 0.2, n)
    xs, zs, l1 = [], [], []
    for hh in h:
        x, z, s = _cap(hh, X)
        xs.append(x)
        zs.append(z)
        l1.append(np.full(len(Xm), s))
    xs, zs, l1 = np.array(xs), np.array(zs), np.array(l1)
    xm = 0.5 * (xs[:, 1:] + xs[:, :-1])
    l2 = np.where(Xm > 0, xm / Xm, l1)
    sigma1 = l1 ** 2 - 1.0 / (l1 * l2) ** 2
    sigma2 = l2 ** 2 - 1.0 / (l1 * l2) ** 2 - 0.3 * np.linspace(0, 1, n)[:, None] * Xm[None, :] ** 2 * 4
    V = np.pi * h * (3.0 + h * h) / 6.0
    scalars = {
        "V": V,
        "p": 4.0 * h / (1 + h * h),
        "phi": phi,
        "pole_stretch": l1[:, 0],
        "potential": -V,
        "stability": np.linspace(1.0, -0.1, n),
    }
    br = {}
    if branches:
        relax = 1.0 - np.exp(-t)[:, None]
        xi1 = 1.0 + (l1 - 1.0) * relax
        xi2 = 1.0 + (l2 - 1.0) * relax
        br = {"xi1": xi1[:, None, :], "xi2": xi2[:, None, :]}
    if jump and n_out > 4:
        k = n_out // 2
        events.append(Event("snap_through", float(t[k]), float(phi[k]),
                            {"V_before": float(V[k - 1]), "V_after": float(V[k]),
                             "p_before": 1.0, "p_after": 0.9, "index_before": k - 1, "index_after": k}))
        events.append(Event("hoop_compression", float(t[k + 3]), float(phi[k + 3]), {"X": 0.9}))
    return Result(name=name, analysis=analysis, status="complete", X=X, t=t, scalars=scalars,
                  nodes={"x": xs, "z": zs},
                  cells={"l1": l1, "l2": l2, "sigma1": sigma1, "sigma2": sigma2, "field": 0.1 * l1 ** 2},
                  branches=br, events=tuple(events),
                  info={"program": program, "phi": 0.12, "Vc": 275.0})


def _curve(phi=0.1, m=120):
    lam = np.linspace(1.01, 4.0, m)
    V = 2.0 * np.pi / 3.0 * (lam ** 3 - 1.0)
    p = 4.0 * (1 / lam - 1 / lam ** 7) - 3.0 * phi ** 2 * lam
    dp = np.gradient(p, V)
    stable = dp > 0
    slack = np.zeros(m, bool)
    slack[-5:] = True
    return Curve(V=V, p=p, phi=np.full(m, phi), pole_stretch=lam, morse_index=(~stable).astype(int),
                 convex=np.ones(m, bool), stable=stable, slack=slack)


@pytest.fixture(autouse=True)
def _no_open_figures():
    plt = _plt()
    plt.close("all")
    yield
    assert plt.get_fignums() == []


def test_volume_time_with_jump_and_hoop(tmp_path):
    _check_figure(plots.plot_volume_time(_synthetic(), tmp_path / "vt.png"), tmp_path / "vt.png")


def test_jump_indices_inferred_without_stored_indices(tmp_path):
    r = _synthetic()
    ev = r.events[0]
    d = {k: v for k, v in ev.data.items() if not k.startswith("index_")}
    r2 = Result(**{**r.__dict__, "events": (Event(ev.kind, ev.t, ev.phi, d),) + r.events[1:]})
    assert access.jump_indices(r2, r2.events[0]) == access.jump_indices(r, ev)
    _check_figure(plots.plot_volume_time(r2, tmp_path / "vt2.png"), tmp_path / "vt2.png")


def test_shapes_default_and_given_times(tmp_path):
    r = _synthetic()
    _check_figure(plots.plot_shapes(r, tmp_path / "shapes.png"), tmp_path / "shapes.png")
    _check_figure(plots.plot_shapes(r, tmp_path / "shapes_t.png", times=[0.0, 3.0, 6.0]), tmp_path / "shapes_t.png")


def test_pole_and_xi(tmp_path):
    _check_figure(plots.plot_pole_and_xi(_synthetic(), tmp_path / "pole.png"), tmp_path / "pole.png")
    _check_figure(plots.plot_pole_and_xi(_synthetic(branches=False), tmp_path / "pole_nb.png"), tmp_path / "pole_nb.png")


def test_stress_profiles(tmp_path):
    r = _synthetic()
    _check_figure(plots.plot_stress_profiles(r, tmp_path / "st.png"), tmp_path / "st.png")
    _check_figure(plots.plot_stress_profiles(r, tmp_path / "st_i.png", indices=[0, 5, -1]), tmp_path / "st_i.png")
    _check_figure(plots.plot_stress_profiles(_synthetic(jump=False), tmp_path / "st_nj.png"), tmp_path / "st_nj.png")


def test_volume_voltage(tmp_path):
    rs = [_synthetic("fast", program="ramp"), _synthetic("slow", program="ramp", jump=False)]
    _check_figure(plots.plot_volume_voltage(rs, tmp_path / "vphi.png", labels=["K = 1", "K = 0.5"]), tmp_path / "vphi.png")


def test_pv_curves_with_gas_lines(tmp_path):
    curves = [(_curve(0.0), r"$\Phi$ = 0"), (_curve(0.12), r"$\Phi$ = 0.12")]
    extra = {"V": _curve(0.14).V, "p": _curve(0.14).p, "stable": _curve(0.14).stable, "label": "dict curve"}
    gas = [{"Vc": 525.0, "C": 1.9 * 600, "p_atm": 0.0}, {"Vc": 275.0, "C": 2.9 * 300, "p_atm": 1.0}]
    _check_figure(plots.plot_pv_curves(curves + [(extra, extra["label"])], tmp_path / "pv.png", gas_lines=gas), tmp_path / "pv.png")
    _check_figure(plots.plot_pv_curves([], tmp_path / "pv_empty.png"), tmp_path / "pv_empty.png", min_bytes=1000)


def test_equilibrium_shapes(tmp_path):
    X = np.linspace(0, 1, 31)
    shapes = []
    for k, h in enumerate([0.4, 0.7, 0.9, 1.1, 1.4, 1.8, 2.2]):
        x, z, _ = _cap(h, X)
        if k in (1, 3, 4):  # a bulge at the centre
            z = z + 0.3 * np.exp(-(x / 0.3) ** 2)
        shapes.append({"x": x, "z": z, "label": "ABCDEFG"[k], "convex": k not in (1, 3, 4)})
    _check_figure(plots.plot_equilibrium_shapes(shapes, tmp_path / "eq.png"), tmp_path / "eq.png")


def test_plot_result_transient(tmp_path):
    r = _synthetic("run a/b")
    out = plots.plot_result(r, tmp_path / "figs")
    kinds = sorted(Path(p).name for p in out)
    assert kinds == sorted(f"run_a_b_{k}.png" for k in ("volume_time", "shapes", "pole_and_xi", "stress_profiles"))
    for p in out:
        _check_png(p)


def test_plot_result_ramp_adds_volume_voltage(tmp_path):
    out = plots.plot_result(_synthetic("ramp", program="ramp", branches=False), tmp_path)
    names = {Path(p).name for p in out}
    assert "ramp_volume_voltage.png" in names and "ramp_pole_and_xi.png" not in names
    for p in out:
        _check_png(p)


def test_plot_result_quasistatic(tmp_path):
    r = _synthetic("qs", analysis="quasistatic", program="ramp", branches=False)
    out = plots.plot_result(r, tmp_path)
    assert {Path(p).name for p in out} == {"qs_volume_voltage.png", "qs_shapes.png"}
    for p in out:
        _check_png(p)


def test_plot_result_curve(tmp_path):
    base = _synthetic("pv", analysis="curve", jump=False, branches=False)
    c2 = _curve(0.12)
    info = {"gas_lines": [{"Vc": 525.0, "C": 1.9 * 600, "p_atm": 0.0}],
            "curves": [dict(V=c2.V, p=c2.p, stable=c2.stable, slack=c2.slack, label=r"$\Phi$ = 0.12")]}
    r = Result(**{**base.__dict__, "curve": _curve(0.0), "info": info})
    out = plots.plot_result(r, tmp_path)
    assert [Path(p).name for p in out] == ["pv_pv_curves.png"]
    _check_png(out[0])
    # no curve at all: falls back to the scalar series, still a picture
    r0 = Result(**{**base.__dict__, "curve": None, "info": {}})
    _check_png(plots.plot_result(r0, tmp_path / "none")[0])


@pytest.mark.parametrize("case", ["no_events", "single_time", "short"])
def test_robust_edge_cases(tmp_path, case):
    if case == "no_events":
        r = _synthetic(jump=False)
    elif case == "single_time":
        r = _synthetic(single=True, jump=False)
    else:
        r = _synthetic(n_out=3, jump=False, branches=False)
    out = plots.plot_result(r, tmp_path / case)
    assert len(out) >= 3
    for p in out:
        _check_png(p, min_bytes=3000)
    _check_figure(plots.plot_volume_voltage([r], tmp_path / case / "vphi.png", labels=["x"]), tmp_path / case / "vphi.png", min_bytes=3000)


def test_empty_result(tmp_path):
    r = _synthetic(jump=False)
    e = Result(name="empty", analysis="transient", status="failed: at start", X=r.X, t=np.zeros(0),
               scalars={k: np.zeros(0) for k in r.scalars}, nodes={}, cells={}, branches={})
    for p in plots.plot_result(e, tmp_path):
        _check_png(p, min_bytes=1000)


def test_plot_archive_uses_archive_load(tmp_path, monkeypatch):
    r = _synthetic("arch")
    from dedae.io import archive

    monkeypatch.setattr(archive, "load", lambda path: r)
    h5 = tmp_path / "run.h5"
    h5.write_bytes(b"")
    out = plots.plot_archive(h5)
    assert out and all(Path(p).parent == tmp_path / "run_plots" for p in out)
    for p in out:
        _check_png(p)


def test_import_does_not_pull_pyplot():
    import subprocess

    code = "import sys, dedae.plots.results, dedae.plots.study; print('matplotlib.pyplot' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "False"

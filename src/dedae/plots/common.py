"""Figure plumbing shared by every plot: Agg figures not registered with pyplot, saving, colours, labels.

Labels say the quantity in words and its scale (every quantity is dimensionless: the scale is its unit, e.g.
volume in units of R^3, time in units of the viscous time t_v). No font is set here: sizes are relative
("small"), so a matplotlib style or rcParams decide.
"""

from __future__ import annotations

from pathlib import Path

#: resolution of raster figures (png) unless asked otherwise (``dedae plot --dpi``)
DPI = 150
#: the file formats ``dedae plot --format`` writes
FORMATS = ("png", "pdf", "svg")

LABEL_V = r"volume $V/R^3$"
LABEL_P = r"pressure $pR/\mu H$"
LABEL_PHI = r"voltage $\Phi/(H\sqrt{\mu/\varepsilon})$"
LABEL_T = r"time $t/t_v$"
LABEL_X = r"radial position $x/R$"
LABEL_Z = r"height $z/R$"
LABEL_XREF = r"material coordinate $X$ (0 pole, 1 clamp)"
LABEL_CELL = {
    "l1": r"meridional stretch $\lambda_1$",
    "l2": r"hoop stretch $\lambda_2$",
    "sigma1": r"meridional stress $\sigma_1/\mu$",
    "sigma2": r"hoop stress $\sigma_2/\mu$",
}
SYM_T = r"$t/t_v$"
SYM_PHI = r"$\Phi$"


def new_figure(nrows: int = 1, ncols: int = 1, figsize=(6.0, 4.5), **kw):
    """A figure with an Agg canvas, not registered with pyplot (so it cannot leak an open figure)."""
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def on_axes(ax, nrows: int = 1, ncols: int = 1, figsize=(6.0, 4.5), **kw):
    """(figure, 2-D array of axes, owned): the caller's axes (``ax``: one Axes, or nrows x ncols of them),
    or a new figure's (``owned`` True: the plot may lay it out)."""
    import numpy as np

    if ax is None:
        fig, axes = new_figure(nrows, ncols, figsize=figsize, **kw)
        return fig, axes, True
    axes = np.asarray(ax, dtype=object).reshape(-1)
    if axes.size != nrows * ncols:
        raise ValueError(f"ax: {axes.size} axes given; allowed: {nrows * ncols} (a {nrows} x {ncols} grid)")
    return axes[0].figure, axes.reshape(nrows, ncols), False


def finish(fig, owned: bool, path=None, dpi=None):
    """Lay out a figure the plot made itself, write it to ``path`` if given; returns the figure."""
    if owned:
        try:
            fig.tight_layout()
        except Exception:  # tight_layout can fail on degenerate axes; the figure is still worth having
            pass
    if path is not None:
        save(fig, path, dpi=dpi, layout=False)
    return fig


def save(fig, path, dpi=None, layout: bool = True) -> str:
    """Write ``fig`` to ``path``; the format is the path's suffix (png, pdf, svg), ``dpi`` that of rasters."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    if layout:
        try:
            fig.tight_layout()
        except Exception:  # tight_layout can fail on degenerate axes; the figure is still worth writing
            pass
    fig.savefig(path, dpi=dpi or DPI)
    return str(path)


def release(fig) -> None:
    try:
        fig.clear()
    except Exception:
        pass


def legend(ax, **kw):
    """A legend of what is drawn, none when nothing drawn carries a label (matplotlib would warn)."""
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc=kw.pop("loc", "best"), fontsize=kw.pop("fontsize", "small"), **kw)


def palette(n: int) -> list:
    """n distinguishable colours: tab10 up to ten, viridis beyond."""
    from matplotlib import colormaps

    if n <= 10:
        cmap = colormaps["tab10"]
        return [cmap(i) for i in range(max(n, 1))]
    cmap = colormaps["viridis"]
    return [cmap(i / max(n - 1, 1)) for i in range(n)]

"""Figure plumbing shared by every plot: Agg figures not registered with pyplot, saving, colours, labels."""

from __future__ import annotations

from pathlib import Path

DPI = 130

LABEL_V = r"$V/R^3$"
LABEL_P = r"$pR/\mu H$"
LABEL_PHI = r"$\Phi/H\sqrt{\mu/\varepsilon}$"
LABEL_T = r"$t/t_v$"
LABEL_X = r"$x/R$"
LABEL_Z = r"$z/R$"
LABEL_XREF = r"$X/R$"
LABEL_CELL = {
    "l1": r"$\lambda_1$",
    "l2": r"$\lambda_2$",
    "sigma1": r"$\sigma_1/\mu$",
    "sigma2": r"$\sigma_2/\mu$",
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


def save(fig, path) -> str:
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fig.tight_layout()
    except Exception:  # tight_layout can fail on degenerate axes; the figure is still worth writing
        pass
    fig.savefig(path, dpi=DPI)
    return str(path)


def release(fig) -> None:
    try:
        fig.clear()
    except Exception:
        pass


def palette(n: int) -> list:
    """n distinguishable colours: tab10 up to ten, viridis beyond."""
    from matplotlib import colormaps

    if n <= 10:
        cmap = colormaps["tab10"]
        return [cmap(i) for i in range(max(n, 1))]
    cmap = colormaps["viridis"]
    return [cmap(i / max(n - 1, 1)) for i in range(n)]

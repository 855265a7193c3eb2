"""Compose dedae's plots into a figure of your own and save it as a vector PDF.

    python examples/02_plot_for_a_paper.py [OUTDIR] [--coarse]

Every plot function draws on the axes it is given (``ax=``) and returns the Figure; fonts follow your matplotlib
style. Reads the archive of example 01 when it is there, else runs the scene first.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import dedae  # noqa: E402
from dedae.plots.results import plot_pole_and_xi, plot_shapes, plot_volume_time  # noqa: E402

COARSE = ["numerics.cells=12", "time.t_end=1", "time.outputs=21"]


def main(outdir: Path, coarse: bool) -> Path:
    archive = outdir / "fig09.h5"
    if archive.exists():
        result = dedae.load(archive)
    else:
        result = dedae.run("fig09_constant_phi012_vc275", COARSE if coarse else [], archive=archive)
    with plt.style.context("seaborn-v0_8-paper"):
        fig, (a, b, c) = plt.subplots(1, 3, figsize=(12, 3.6))
        plot_volume_time(result, ax=a)
        plot_shapes(result, ax=b)
        plot_pole_and_xi(result, ax=c)
        for ax, tag in zip((a, b, c), "abc"):
            ax.set_title(f"({tag})", loc="left")
        fig.tight_layout()
        path = outdir / "fig09_panels.pdf"
        fig.savefig(path)
        plt.close(fig)
    print(path)
    return path


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0] if args else "outputs/examples")
    out.mkdir(parents=True, exist_ok=True)
    main(out, "--coarse" in sys.argv)

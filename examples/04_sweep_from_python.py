"""A parameter study from Python: the critical voltage of a voltage ramp against its rate K, with the
quasi-static limits, then the table as pandas and xarray.

    python examples/04_sweep_from_python.py [OUTDIR] [--coarse]

The base is a shipped scene by name; the study runs on a local dask cluster (one archive per case, a table
``study.h5``), and a rerun computes only what is missing.
"""

import sys
from pathlib import Path

import dedae
from dedae.plots.study import plot_critical_vs_rate
from dedae.studies import sweep


def main(outdir: Path, coarse: bool):
    study = sweep.load_study({
        "name": "ramp_rates",
        "base": "fig15_ramp_K1_vc275",
        "set": {"numerics.cells": 12 if coarse else 40, "time.outputs": 11, "events.critical": "stop"},
        "vary": {"voltage.rate": [0.5, 2.0] if coarse else {"log": [0.1, 10, 7]}},
        "limits": not coarse,
        "folder": str(outdir / "ramp_rates"),
    })
    sweep.execute(study, workers=1 if coarse else None)
    table = dedae.load_study(study.folder)
    print(table)
    try:
        print(table.to_pandas(role="run")[["voltage.rate", "critical_kind", "critical_phi"]])
        ds = table.to_xarray()
        print(ds["critical_phi"])
    except ImportError:  # pandas and xarray come with: pip install 'dedae[xarray]'
        pass
    fig = plot_critical_vs_rate(list(table.rows), list(table.varied), outdir / "critical_vs_rate.svg")
    print(outdir / "critical_vs_rate.svg")
    return table, fig


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0] if args else "outputs/examples")
    out.mkdir(parents=True, exist_ok=True)
    main(out, "--coarse" in sys.argv)

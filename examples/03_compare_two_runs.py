"""Compare two runs: the same voltage over a small and a large chamber (paper fig. 9a against 9d).

    python examples/03_compare_two_runs.py [OUTDIR] [--coarse]

A smaller chamber holds less air: its pressure falls faster as the balloon grows, which steadies the membrane,
so it snaps through later. The runs are compared on a common time grid with xarray's interpolation (the
optional ``xarray`` extra).
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import dedae  # noqa: E402

COARSE = ["numerics.cells=12", "time.t_end=1", "time.outputs=21"]


def main(outdir: Path, coarse: bool) -> dict:
    extra = COARSE if coarse else []
    runs = {vc: dedae.run("fig09_constant_phi012_vc275", [f"air.chamber_volume={vc}", *extra])
            for vc in (275, 525)}
    snaps = {}
    fig, ax = plt.subplots()
    t = None
    for vc, res in runs.items():
        ds = res.to_xarray()
        t = np.linspace(0.0, float(ds["t"].max()), 200) if t is None else t
        ax.plot(t, ds["V"].interp(t=t), label=f"chamber $V_c/R^3$ = {vc}")
        first = [e.t for e in res.events if e.kind == "snap_through" and e.t > 0]
        snaps[vc] = first[0] if first else None
        print(f"Vc = {vc}: {res.status}, first snap-through at t = {snaps[vc]}")
    ax.set_xlabel("time $t/t_v$")
    ax.set_ylabel("volume $V/R^3$")
    ax.legend()
    fig.savefig(outdir / "compare_vc.png", dpi=150)
    plt.close(fig)
    return snaps


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0] if args else "outputs/examples")
    out.mkdir(parents=True, exist_ok=True)
    main(out, "--coarse" in sys.argv)

"""Run a shipped scene from Python, keep its archive, read it back, look at it with xarray.

    python examples/01_run_a_scene.py [OUTDIR] [--coarse]

The scene is the paper's fig. 9 case (constant voltage phi = 0.12 switched on at t = 0+, chamber Vc = 275);
``--coarse`` runs it on 12 cells up to t = 1 (a few seconds) instead of the scene's own 100 cells to t = 10.
"""

import sys
from pathlib import Path

import dedae

COARSE = ["numerics.cells=12", "time.t_end=1", "time.outputs=21"]


def main(outdir: Path, coarse: bool) -> None:
    result = dedae.run("fig09_constant_phi012_vc275", COARSE if coarse else [], archive=outdir / "fig09.h5")
    print(result)  # name, analysis, status, outputs, cells, events
    for event in result.events:
        print(f"  {event.kind:<17s} t = {event.t:.4g}  phi = {event.phi:.4g}")
    print("voltage", result.config.get("voltage.phi"), "chamber", result.config.get("air.chamber_volume"))

    again = dedae.load(outdir / "fig09.h5")  # the same run, config included: rerunnable
    assert again.config.data == result.config.data

    try:
        ds = result.to_xarray()  # needs the optional extra: pip install 'dedae[xarray]'
    except ImportError:
        return
    print("V at t = 0.5:", float(ds["V"].interp(t=0.5)))
    after = ds.where(ds["jump"] == "after", drop=True)  # the states just after each jump
    print("states after a jump at t =", [round(float(t), 4) for t in after["t"].values])


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0] if args else "outputs/examples")
    out.mkdir(parents=True, exist_ok=True)
    main(out, "--coarse" in sys.argv)

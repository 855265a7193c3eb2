"""Snap-through consistency of the shipped transient scenes (``dedae bench --snaps``): not a test, nothing here
asserts; the tests hold the same facts on a few scenes.

Each shipped scene with ``analysis: transient`` runs at four settings: N cells and N's rtol (the scene's own rtol
unless told), 2N cells at that rtol, and N cells at rtol/10 and rtol/100. The table gives the number of
snap-throughs at each and the first fold time, and two derived facts:

* the snap count at N, 2N and rtol/10 is the same (a snap that appears or vanishes with resolution is an
  artefact of the fold handling, or a fold the coarse setting cannot resolve);
* the first fold time converges with rtol at the solver's order: IDA's global error scales as rtol, so the
  changes |t(rtol) - t(rtol/10)| and |t(rtol/10) - t(rtol/100)| fall by about ten per decade (observed order
  log10 of their ratio, about 1), unless the change is already at round-off of the fold's own root finding.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dedae.analyses.scene import scene_from
from dedae.analyses.transient import run_transient
from dedae.io.config import load_config
from dedae.io.scenes import shipped_scenes

#: the cells of the coarse setting (2N the fine one)
CELLS = 40


@dataclass(frozen=True)
class SnapSetting:
    """One run of one scene: its settings, snap count, first fold time and wall time."""

    cells: int
    rtol: float
    snaps: int
    first_snap_t: float  # NaN when it does not snap
    status: str
    wall_s: float


@dataclass(frozen=True)
class SnapConsistency:
    """The four runs of one scene and what follows from them."""

    scene: str
    coarse: SnapSetting  # N, rtol
    fine: SnapSetting  # 2N, rtol
    tight: SnapSetting  # N, rtol / 10
    tighter: SnapSetting  # N, rtol / 100

    @property
    def counts_agree(self) -> bool:
        return self.coarse.snaps == self.fine.snaps == self.tight.snaps

    @property
    def rtol_order(self) -> float:
        """log10 of |t(r) - t(r/10)| / |t(r/10) - t(r/100)|: about 1 for an error proportional to rtol."""
        a = abs(self.coarse.first_snap_t - self.tight.first_snap_t)
        b = abs(self.tight.first_snap_t - self.tighter.first_snap_t)
        if not (math.isfinite(a) and math.isfinite(b)) or a == 0.0 or b == 0.0:
            return float("nan")
        return math.log10(a / b)


def _run(name: str, cells: int, rtol: float) -> SnapSetting:
    cfg = load_config(name, [("numerics.cells", cells), ("numerics.rtol", rtol), ("numerics.atol", 1e-2 * rtol),
                             ("numerics.extrapolation", "none")])  # the snaps of one grid at N and at 2N
    t0 = time.perf_counter()
    res = run_transient(scene_from(cfg))
    wall = time.perf_counter() - t0
    snaps = [e for e in res.events if e.kind == "snap_through"]
    return SnapSetting(cells=cells, rtol=rtol, snaps=len(snaps), first_snap_t=snaps[0].t if snaps else math.nan,
                       status=res.status, wall_s=wall)


def transient_scenes() -> list[str]:
    """The shipped scenes whose analysis is transient, by name."""
    out = []
    for s in shipped_scenes():
        if s.kind == "scene" and load_config(s.path).get("analysis") == "transient":
            out.append(s.name)
    return out


def consistency(names=None, cells: int = CELLS, rtol: float | None = None, log=print) -> list[SnapConsistency]:
    """The four runs of each scene (default: every shipped transient scene); ``rtol`` None: the scene's own."""
    rows = []
    for name in names or transient_scenes():
        r = float(rtol if rtol is not None else load_config(name).get("numerics.rtol"))
        runs = [_run(name, n, tol) for n, tol in ((cells, r), (2 * cells, r), (cells, r / 10), (cells, r / 100))]
        row = SnapConsistency(name, *runs)
        log(f"snaps {name}: {[s.snaps for s in runs]} snaps, first at t = "
            f"{[round(s.first_snap_t, 7) for s in runs]} ({sum(s.wall_s for s in runs):.1f} s)")
        rows.append(row)
    return rows


def _t(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x:.7f}"


def report(rows: list[SnapConsistency], cells: int = CELLS) -> str:
    lines = ["# Snap-through consistency of the shipped transient scenes", "",
             f"N = {cells} and 2N = {2 * cells} cells at the scene's rtol r; N at r/10 and r/100. Counts: "
             "snap-throughs recorded; t: the first fold time. Order: log10 of |t(r) - t(r/10)| / "
             "|t(r/10) - t(r/100)| (about 1: the error is proportional to rtol).", "",
             "| scene | r | snaps N, 2N, N r/10, N r/100 | t at N, r | t at 2N, r | t at N, r/10 | t at N, r/100 "
             "| rtol order | counts agree | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for x in rows:
        runs = (x.coarse, x.fine, x.tight, x.tighter)
        lines.append(f"| {x.scene} | {x.coarse.rtol:g} | {', '.join(str(s.snaps) for s in runs)} | "
                     + " | ".join(_t(s.first_snap_t) for s in runs)
                     + f" | {'-' if not math.isfinite(x.rtol_order) else f'{x.rtol_order:.2f}'} | "
                     f"{'yes' if x.counts_agree else '**no**'} | {sum(s.wall_s for s in runs):.1f} |")
    agree = sum(x.counts_agree for x in rows)
    orders = [x.rtol_order for x in rows if math.isfinite(x.rtol_order)]
    lines += ["", f"counts agree on {agree} of {len(rows)} scenes"
              + (f"; rtol order of the fold time: median {np.median(orders):.2f}, range "
                 f"{min(orders):.2f} ... {max(orders):.2f} over {len(orders)} snapping scenes" if orders else "")]
    return "\n".join(lines) + "\n"


def run(outdir: str, cells: int = CELLS, log=print) -> str:
    Path(outdir).mkdir(parents=True, exist_ok=True)
    text = report(consistency(cells=cells, log=log), cells)
    (Path(outdir) / "snaps.md").write_text(text)
    return text

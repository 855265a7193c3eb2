"""Benchmark of the sweep machinery (``dedae bench --sweep STUDY``): not a test, nothing here asserts a time.

1. The whole study on a LocalCluster of 1 and of 2 workers, each into a fresh folder: wall times and their ratio.
2. Per-case overhead of the sweep machinery: the 1-worker study's wall time minus the solver time its cases
   report, per case. For scale, a few cases also run alone in this process (config -> archive, as
   ``dedae run`` does), beside the solver time the sweep recorded for them.
3. The scale ladder (:func:`ladder`): studies of 100, 1,000 and 10,000 cheap cases (10 cells, t_end = 0.01) on a
   LocalCluster of 2 workers, each into a fresh folder: the machinery's overhead per case at each size and the
   client's peak memory. The machinery is what a study costs beyond its cases' solver time: the overhead per case
   is (wall - cluster start) / N - (solver time of the cases) / (workers N). Flat overhead across the ladder
   is the claim that the client (table writes, resume, submission) does not grow with the study.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from dedae.studies import sweep


#: the ladder's default sizes (cases) and its cheap case
LADDER = (100, 1000, 10000)
CHEAP_BASE = {"material": {"k": 0.5}, "voltage": {"program": "constant", "phi": 0.0},
              "time": {"t_end": 0.01, "outputs": 4}, "numerics": {"cells": 10}}


@dataclass(frozen=True)
class Rung:
    """One size of the scale ladder: a study of ``cases`` cheap cases run from scratch."""

    cases: int
    workers: int
    wall_s: float  # the whole study, cluster start included
    startup_s: float  # cluster start
    solver_s: float  # the solver time the cases report (sum)
    overhead_per_case_s: float  # (wall - startup) / N - solver / (workers N)
    table_writes: int
    table_s: float
    resume_s: float  # a second invocation finding every case done
    resume_opened: int  # archives that second invocation opened
    peak_rss_mb: float  # the client process's peak resident memory during the study (its scheduler included)
    failed: int


def _rss_mb() -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class _PeakRSS:
    """The peak of this process's resident memory, sampled every ``every_s`` in a thread."""

    def __init__(self, every_s: float = 0.1):
        self.every_s, self.peak, self._stop = every_s, _rss_mb(), threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self._stop.wait(self.every_s):
            self.peak = max(self.peak, _rss_mb())

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, _rss_mb())


def cheap_study(cases: int, folder: str) -> dict:
    """A study of ``cases`` distinct cheap cases (the chamber volume varied), into ``folder``."""
    return {"name": f"ladder_{cases}", "base": CHEAP_BASE, "folder": folder,
            "vary": {"air.chamber_volume": {"lin": [200.0, 2000.0, int(cases)]}}}


def ladder(sizes=LADDER, workers: int = 2, scratch: str | None = None) -> list[Rung]:
    """Run the scale ladder: one fresh study per size, then a second invocation of it (the resume)."""
    own = scratch is None
    scratch = scratch or tempfile.mkdtemp(prefix="dedae-sweep-ladder-")
    rungs = []
    try:
        for n in sizes:
            folder = os.path.join(scratch, f"n{n}")
            shutil.rmtree(folder, ignore_errors=True)
            st = sweep.load_study(cheap_study(n, folder))
            with _PeakRSS() as mem:
                t0 = time.perf_counter()
                out = sweep.execute(st, workers=workers)
                wall = time.perf_counter() - t0
            solver = sum(float(r["wall_s"]) for r in out.rows if r["wall_s"] == r["wall_s"])
            again = sweep.execute(st, workers=workers)
            rungs.append(Rung(cases=len(st.cases), workers=workers, wall_s=wall, startup_s=out.startup_s,
                              solver_s=solver,
                              overhead_per_case_s=(wall - out.startup_s) / len(st.cases) - solver / (workers * len(st.cases)),
                              table_writes=out.table_writes, table_s=out.table_s, resume_s=again.wall_s,
                              resume_opened=again.opened, peak_rss_mb=mem.peak,
                              failed=sum(1 for r in out.rows if not str(r["status"]).startswith("complete"))))
            if own:
                shutil.rmtree(folder, ignore_errors=True)
    finally:
        if own:
            shutil.rmtree(scratch, ignore_errors=True)
    return rungs


def ladder_report(rungs: list[Rung]) -> str:
    lines = ["# Sweep scale ladder", "",
             f"machine: {os.cpu_count()} cores; cheap cases (10 cells, t_end = 0.01) on a LocalCluster of "
             f"{rungs[0].workers if rungs else 2} workers, each size from scratch into a fresh folder.",
             "overhead per case = (wall - cluster start) / N - solver time / (workers N); resume = a second "
             "invocation finding every case done.", "",
             "| cases | wall s | cluster start s | solver s | overhead per case s | table writes | table s "
             "| resume s | archives opened on resume | client peak RSS MB | not complete |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rungs:
        lines.append(f"| {r.cases} | {r.wall_s:.1f} | {r.startup_s:.1f} | {r.solver_s:.1f} | "
                     f"{r.overhead_per_case_s:.4f} | {r.table_writes} | {r.table_s:.2f} | {r.resume_s:.2f} | "
                     f"{r.resume_opened} | {r.peak_rss_mb:.0f} | {r.failed} |")
    if len(rungs) >= 2 and rungs[0].overhead_per_case_s > 0:
        ratio = rungs[-1].overhead_per_case_s / rungs[0].overhead_per_case_s
        lines += ["", f"overhead per case at {rungs[-1].cases} cases / at {rungs[0].cases} cases: {ratio:.2f}"]
    return "\n".join(lines) + "\n"


def run_ladder(outdir: str, sizes=LADDER, workers: int = 2) -> str:
    Path(outdir).mkdir(parents=True, exist_ok=True)
    text = ladder_report(ladder(sizes, workers))
    (Path(outdir) / "sweep_ladder.md").write_text(text)
    return text


def run(study_path: str, outdir: str, workers=(1, 2), alone: int = 4) -> str:
    study = sweep.load_study(study_path)
    Path(outdir).mkdir(parents=True, exist_ok=True)
    scratch = tempfile.mkdtemp(prefix="dedae-sweep-bench-")
    lines = [f"# Sweep benchmark: {study.name} ({len(study.cases)} cases, {len(study.runs())} runs)", "",
             f"machine: {os.cpu_count()} cores; each worker count runs the whole study into a fresh folder.", "",
             "| workers | wall s | cases/min | speed-up vs 1 |", "|---|---|---|---|"]
    walls, n1 = {}, workers[0]
    try:
        for n in workers:
            st = sweep.load_study(study_path, folder=os.path.join(scratch, f"w{n}"))
            t0 = time.perf_counter()
            out = sweep.execute(st, workers=n)
            walls[n] = time.perf_counter() - t0
            if n == n1:
                solver_s = {r["case"]: float(r["wall_s"]) for r in out.rows}
        base = walls[n1]
        for n in workers:
            lines.append(f"| {n} | {walls[n]:.1f} | {60 * len(study.cases) / walls[n]:.1f} | {base / walls[n]:.2f} |")
        # per-case overhead: the same cases alone, in this process
        from dedae.io.config import load_config
        from dedae.studies.job import run_to_archive

        picked = study.cases[:alone]
        lines += ["", "| case | alone s (config -> archive) | solver s in the sweep (1 worker) |", "|---|---|---|"]
        tot_alone = 0.0
        for c in picked:
            path = os.path.join(scratch, f"alone-{c.key}.h5")
            t0 = time.perf_counter()
            run_to_archive(load_config(c.config), path, {})
            dt = time.perf_counter() - t0
            tot_alone += dt
            lines.append(f"| {c.key} | {dt:.2f} | {solver_s.get(c.key, float('nan')):.2f} |")
        sum_solver = sum(solver_s.values())
        per_case = (walls[n1] - sum_solver) / max(1, len(study.cases))
        lines += ["", f"1 worker: study wall {walls[n1]:.1f} s against {sum_solver:.1f} s of solver time in its cases: "
                      f"{per_case:.2f} s per case of sweep machinery (cluster start, scheduling, archive and table "
                      f"writes) over {len(study.cases)} cases.",
                  f"Cases alone: {tot_alone:.1f} s for {len(picked)} cases."]
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    text = "\n".join(lines) + "\n"
    (Path(outdir) / "sweep_bench.md").write_text(text)
    return text

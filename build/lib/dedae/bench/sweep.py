"""Benchmark of the sweep machinery (``dedae bench --sweep STUDY``): not a test, nothing here asserts a time.

1. The whole study on a LocalCluster of 1 and of 2 workers, each into a fresh folder: wall times and their ratio.
2. Per-case overhead of the sweep machinery: the 1-worker study's wall time minus the solver time its cases
   report, per case. For scale, a few cases also run alone in this process (config -> archive, as
   ``dedae run`` does), beside the solver time the sweep recorded for them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from dedae.studies import sweep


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

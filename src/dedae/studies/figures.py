"""``make figures``: run every paper scene in configs/ and draw the paper's figures 4-17 from the results.

    python -m dedae.figures outputs/figures [--configs DIR] [--workers N] [--force] [--set KEY=VALUE ...]

Each ``configs/fig*.yaml`` is run once into ``OUTDIR/archives/<name>.h5``; a run whose archive is newer than its
config (and than this module's run settings) is loaded instead of re-run, so a second ``make figures`` only
redraws.  Runs go to a pool of worker processes (default: the number of CPUs, at most 2).  The figures are the
paper's multi-run pictures (``OUTDIR/fig04_pv_hyperelastic.png`` ... ``fig17_stresses_vc275.png``) and
``OUTDIR/summary.md`` holds the key numbers of every run (snaps, critical voltages, hoop-compression onset, peak
pressures, solver cost), read from the results, not typed in.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from dedae.io.scenes import SCENES_DIR
from dedae.plots import access as A
from dedae.plots.paper import FIG5_P, FIG5_PHI, draw_all, result_of

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


# ============================================================================================ running

def default_config_dir() -> Path:
    here = Path.cwd() / "configs"
    if here.is_dir():
        return here
    return SCENES_DIR  # the shipped scenes (the repository's configs/ is the same folder)


def scene_files(config_dir) -> list[Path]:
    return sorted(Path(config_dir).glob("fig*.yaml"))


def _run_one(cfg_path: str, archive_path: str, overrides: tuple) -> dict:
    """Worker: run one config and write its archive. Returns a small report (no Result: archives carry it)."""
    from dedae.io import archive
    from dedae.io.config import load_config
    from dedae.studies.job import run_config

    t0 = time.perf_counter()
    cfg = load_config(cfg_path, overrides)
    try:
        res = run_config(cfg)
    except Exception as exc:  # a scene that raises is reported, the others still run and draw
        return {"path": cfg_path, "ok": False, "error": f"{type(exc).__name__}: {exc}",
                "wall_s": time.perf_counter() - t0}
    archive.write(res, archive_path, cfg.yaml)
    return {"path": cfg_path, "ok": True, "status": res.status, "wall_s": time.perf_counter() - t0}


def run_all(config_dir, outdir, overrides=(), force=False, workers=None, log=print) -> dict:
    """Run (or reuse) every scene; returns {name: {"result", "config", "wall_s", "cached", "error"}}."""
    from dedae.io import archive
    from dedae.io.config import load_config

    outdir = Path(outdir)
    arch_dir = outdir / "archives"
    arch_dir.mkdir(parents=True, exist_ok=True)
    files = scene_files(config_dir)
    stamp_file = arch_dir / ".overrides.json"
    stamp = json.dumps(list(map(str, overrides)))
    same_overrides = stamp_file.exists() and stamp_file.read_text() == stamp
    todo, out = [], {}
    for f in files:
        cfg = load_config(f, overrides)  # validates every scene before anything runs
        a = arch_dir / f"{cfg.name}.h5"
        out[cfg.name] = {"config": cfg, "archive": a, "cached": False, "error": None, "result": None}
        if not force and same_overrides and a.exists() and a.stat().st_mtime > f.stat().st_mtime:
            out[cfg.name]["cached"] = True
        else:
            todo.append((cfg.name, f, a))
    stamp_file.write_text(stamp)
    n_cached = len(files) - len(todo)
    log(f"[figures] {len(files)} scenes, {n_cached} up to date, {len(todo)} to run")
    if todo:
        workers = workers or min(2, os.cpu_count() or 1)
        # longest first (transient ramps, then relaxations, then continuation) so the pool finishes together
        def cost(r):
            c = out[r[0]]["config"]
            a = c.get("analysis")
            ramp = c.get("voltage.program") != "constant"
            return ({"transient": 0, "quasistatic": 2, "curve": 3}.get(a, 4) + (0 if ramp or a != "transient" else 1),
                    r[0])

        todo.sort(key=cost)
        t0 = time.perf_counter()
        by_path = {str(f): name for name, f, _ in todo}
        if workers > 1 and len(todo) > 1:
            # one BLAS thread per worker (two OpenBLAS pools of two threads on two cores run the ramps ~2x slower);
            # spawned workers import numpy afresh, so they see these variables
            import multiprocessing as mp

            for var in _THREAD_VARS:
                os.environ.setdefault(var, "1")
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
                futs = [pool.submit(_run_one, str(f), str(a), tuple(overrides)) for _, f, a in todo]
                for k, fut in enumerate(as_completed(futs)):
                    rep = fut.result()
                    _report(rep, by_path, out, k + 1, len(todo), t0, log)
        else:
            for k, (_, f, a) in enumerate(todo):
                rep = _run_one(str(f), str(a), tuple(overrides))
                _report(rep, by_path, out, k + 1, len(todo), t0, log)
    walls_file = arch_dir / ".wall_s.json"
    try:
        walls = json.loads(walls_file.read_text()) if walls_file.exists() else {}
    except ValueError:
        walls = {}
    for name, d in out.items():
        if "wall_s" in d:
            walls[name] = d["wall_s"]
        if d["error"] is None and d["archive"].exists():
            d["result"] = archive.load(str(d["archive"]))
            d["wall_s"] = float(walls.get(name, d["result"].solver.wall_s))
    walls_file.write_text(json.dumps(walls))
    return out


def _report(rep, by_path, out, k, n, t0, log):
    name = by_path[rep["path"]]
    out[name]["wall_s"] = float(rep["wall_s"])
    if not rep["ok"]:
        out[name]["error"] = rep["error"]
        log(f"[figures] {k}/{n} {name}: ERROR {rep['error']} ({rep['wall_s']:.1f} s)  [{time.perf_counter() - t0:.0f} s]")
    else:
        log(f"[figures] {k}/{n} {name}: {rep['status']} ({rep['wall_s']:.1f} s)  [{time.perf_counter() - t0:.0f} s]")


# ============================================================================================ helpers

def _peaks(V, p):
    V, p = np.asarray(V, float), np.asarray(p, float)
    i = np.flatnonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:])) + 1
    return [(float(V[j]), float(p[j])) for j in i]


def _valleys(V, p):
    V, p = np.asarray(V, float), np.asarray(p, float)
    i = np.flatnonzero((p[1:-1] < p[:-2]) & (p[1:-1] <= p[2:])) + 1
    return [(float(V[j]), float(p[j])) for j in i]


def _g(v, d=4):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return str(v)
    return f"{v:.{d}g}" if math.isfinite(v) else str(v)


def summary(runs, out, notes, total_s) -> str:
    L = ["# dedae: paper figures, key numbers", "",
         f"Generated by `python -m dedae.figures` ({time.strftime('%Y-%m-%d %H:%M:%S')}); every number below is "
         "read from the run archives in `archives/`.", "",
         "| run | analysis | status | wall s (config to archive) | key numbers |", "|---|---|---|---|---|"]
    for name in sorted(runs):
        d = runs[name]
        r = d.get("result")
        if r is None:
            L.append(f"| {name} | {d['config'].get('analysis')} | ERROR: {d.get('error')} | | |")
            continue
        bits = []
        if r.analysis == "curve":
            c = r.curve
            folds = [e.data for e in r.events if e.kind == "fold"]
            if folds:
                # the solved-for pressure folds (events), in order along the curve from its low end
                pk = [(f["V"], f["p"]) for f in folds if f.get("extremum") == "maximum"]
                vl = [(f["V"], f["p"]) for f in folds if f.get("extremum") == "minimum"]
                bits.append(f"{len(pk)} pressure maxima (V, p): " + ", ".join(f"({_g(a, 5)}, {_g(b, 7)})"
                                                                              for a, b in pk))
                if vl:
                    bits.append(f"{len(vl)} minima: " + ", ".join(f"({_g(a, 5)}, {_g(b, 7)})" for a, b in vl))
            elif c is not None and len(c.V):
                pk = _peaks(c.V, c.p)  # an archive without fold events: the nearest samples, said so
                bits.append("p peaks (V, p) read from the samples: " + ", ".join(f"({_g(a)}, {_g(b)})"
                                                                                for a, b in pk[:4]))
                vl = _valleys(c.V, c.p)
                if vl:
                    bits.append("valleys: " + ", ".join(f"({_g(a)}, {_g(b)})" for a, b in vl[:4]))
            if c is not None and len(c.V):
                bits.append(f"V in [{_g(np.min(c.V))}, {_g(np.max(c.V))}], {len(c.V)} points")
            if (r.info or {}).get("V0") is not None:
                bits.append(f"V0(p0) = {_g(r.info['V0'])}")
        else:
            f = r.final()
            V = A.scalar(r, "V")
            p = A.scalar(r, "p")
            bits.append(f"V0 = {_g(V[0])}, final t = {_g(f['t'])}, V = {_g(f['V'])}, p = {_g(f['p'])}, "
                        f"phi = {_g(f['phi'])}, max p = {_g(np.max(p))}, pole stretch = {_g(f['pole_stretch'])}")
            for ev in r.events:
                dd = ev.data or {}
                if ev.kind == "snap_through":
                    bits.append(f"**snap** t = {_g(ev.t, 5)}, phi = {_g(ev.phi)}, V {_g(dd.get('V_before'))} -> "
                                f"{_g(dd.get('V_after'))}, p {_g(dd.get('p_before'))} -> {_g(dd.get('p_after'))}")
                elif ev.kind in ("hoop_compression", "slack", "gent_lock", "breakdown", "runaway"):
                    extra = f", X = {_g(dd['X'])}" if "X" in dd else ""
                    bits.append(f"{ev.kind} t = {_g(ev.t)}, phi = {_g(ev.phi)}{extra}")
            if r.critical:
                c = r.critical
                bits.append(f"**critical ({c['kind']})** phi = {_g(c['phi'])}, t = {_g(c['t'])}, V = {_g(c['V'])}")
            st = r.solver
            bits.append(f"steps {st.steps}, res {st.residual_evals}, jac {st.jacobian_evals}")
        cells = d["config"].get("numerics.cells")
        L.append(f"| {name} | {r.analysis} (N={cells}) | {r.status} | {_g(d.get('wall_s', float('nan')), 3)} | "
                 + "; ".join(bits) + " |")
    L.append("")
    # cross-run comparisons the paper states
    L.append("## Critical voltages of the ramps (paper: lower for a slower ramp, lower for a larger chamber)")
    L.append("")
    L.append("| case | Vc = 525 | Vc = 275 |")
    L.append("|---|---|---|")
    for tag, lab in (("ramp_K1", "K = 1"), ("ramp_K05", "K = 0.5"), ("quasistatic", "hyperelastic quasi-static")):
        row = [lab]
        for fig, vc in (("fig12", 525), ("fig15", 275)):
            r = result_of(runs, f"{fig}_{tag}_vc{vc}")
            c = (r.critical or {}) if r is not None else {}
            cell = f"{_g(c.get('phi'))} ({c.get('kind', 'none')})" if c else "none"
            snaps = [e for e in (r.events if r is not None else ()) if e.kind == "snap_through" and e.after_start]
            cell += (f"; first snap at phi = {_g(snaps[0].phi)}, V {_g(snaps[0].data.get('V_before'))} -> "
                     f"{_g(snaps[0].data.get('V_after'))}" if snaps else "; no snap-through")
            row.append(cell)
        L.append("| " + " | ".join(row) + " |")
    L.append("")
    if notes.get("fig05") is not None:
        rows = notes["fig05"]
        L.append(f"## Fig. 5: equilibria at phi = {FIG5_PHI}, p = {FIG5_P} (paper: seven, A C F G convex, B D E not)")
        L.append("")
        L.append(f"{len(rows)} found; " + ", ".join(
            f"{chr(ord('A') + k)}: V = {_g(r['V'])}, {'convex' if r['convex'] else 'non-convex'}, "
            f"index {r['morse_index']}" for k, r in enumerate(rows)))
        L.append("")
    for n in notes.get("curve_notes", []):
        L.append(f"* note: {n}")
    L.append("")
    L.append(f"Total wall time of this `make figures`: {total_s:.0f} s.")
    text = "\n".join(L) + "\n"
    p = Path(out) / "summary.md"
    p.write_text(text)
    return str(p)


# ============================================================================================ main

def main(outdir="outputs/figures", config_dir=None, overrides=(), force=False, workers=None, only=None,
         log=print, fmt: str = "png", dpi=None) -> dict:
    """Run every scene (or reuse its archive) and write all figures (as ``fmt``: png, pdf or svg; ``dpi`` for
    png) and summary.md into ``outdir``."""
    t0 = time.perf_counter()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    import warnings

    warnings.filterwarnings("ignore", message=".*tight_layout.*")
    if force and (outdir / "archives" / "fig05_equilibria.json").exists():
        (outdir / "archives" / "fig05_equilibria.json").unlink()
    runs = run_all(config_dir or default_config_dir(), outdir, overrides, force=force, workers=workers, log=log)
    if only is not None:
        runs = {k: v for k, v in runs.items() if k in only}
    written, notes = draw_all(runs, outdir, log=log, fmt=fmt, dpi=dpi)
    total = time.perf_counter() - t0
    s = summary(runs, outdir, notes, total)
    log(f"[figures] {len(written)} figures and {Path(s).name} in {outdir}; total wall time {total:.1f} s")
    return {"figures": written, "summary": s, "wall_s": total, "runs": runs}


def _cli(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dedae.studies.figures", description=__doc__.splitlines()[0])
    ap.add_argument("outdir", nargs="?", default="outputs/figures")
    ap.add_argument("--configs", default=None,
                    help="folder of fig*.yaml scenes (default: ./configs if there, else the shipped scenes)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--force", action="store_true", help="re-run every scene even if its archive is up to date")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override for every scene, e.g. numerics.cells=60")
    ap.add_argument("--format", dest="fmt", choices=("png", "pdf", "svg"), default="png",
                    help="file format of the figures (default png)")
    ap.add_argument("--dpi", type=int, default=None, help="resolution of png figures (default: the plots' 130)")
    a = ap.parse_args(argv)
    if a.dpi is not None and a.dpi <= 0:
        print(f"dedae: error: --dpi: {a.dpi}; allowed: a positive integer", file=sys.stderr)
        return 2
    from dedae.io.config import ConfigError

    try:
        main(a.outdir, a.configs, tuple(a.overrides), force=a.force, workers=a.workers,
             log=lambda s: print(s, flush=True), fmt=a.fmt, dpi=a.dpi)
    except ConfigError as e:
        print(f"dedae: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(_cli())

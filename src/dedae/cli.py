"""The ``dedae`` command line: run | info | equilibria | plot | sweep | bench (docs/cli.md).

Every command takes ``-v`` (more on stderr, through the ``dedae`` loggers) and ``-q`` (errors only).

Exit codes: 0 finished (complete, or stopped by a configured event), 1 the solver failed (archive still written),
2 invalid input (one ``dedae: error: ...`` line on stderr, nothing written), 130 interrupted (SIGINT/SIGTERM;
the archive holds what was computed, status ``interrupted``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
import tempfile
from typing import Sequence

from dedae.io.config import ConfigError, load_config
from dedae.studies.progress import Progress, isatty

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130

log = logging.getLogger("dedae")


class UsageError(Exception):
    """A bad command line (argparse's complaints, bad option values)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 through main(); never argparse's usage dump
        sub = self.prog.split()[-1] if " " in self.prog else ""
        text = " ".join(str(message).split())
        raise UsageError(f"{sub}: {text}" if sub else text)


def _error(msg: str) -> int:
    print("dedae: error: " + " ".join(str(msg).split()), file=sys.stderr)
    return EXIT_INPUT


class _StderrHandler(logging.Handler):
    """Writes to whatever ``sys.stderr`` is at the time (the tests swap it), one ``dedae: <level>: ...`` line."""

    def emit(self, record):
        try:
            sys.stderr.write(f"dedae: {record.levelname.lower()}: {' '.join(self.format(record).split())}\n")
        except Exception:  # pragma: no cover (a closed stderr)
            pass


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """The ``dedae`` loggers' level from ``-v`` (info; ``-vv`` debug) and ``-q`` (errors only); warnings by
    default. Called once per command; the library itself never configures logging."""
    if quiet:
        level = logging.ERROR
    else:
        level = {0: logging.WARNING, 1: logging.INFO}.get(verbose, logging.DEBUG)
    for h in list(log.handlers):
        if isinstance(h, _StderrHandler):
            log.removeHandler(h)
    log.addHandler(_StderrHandler())
    log.setLevel(level)
    log.propagate = False


def exit_code(status: str) -> int:
    if status.startswith("failed"):
        return EXIT_FAILED
    if status.startswith("interrupted"):
        return EXIT_INTERRUPTED
    return EXIT_OK


# ----------------------------------------------------------------------------------------- helpers

def check_output_dir(folder: str, what: str) -> None:
    """Make sure ``folder`` exists (creating it) and a file can be created in it; else ConfigError."""
    folder = folder or "."
    allowed = "a folder that exists or can be created, and is writable"
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ConfigError(what, f"'{folder}' is not a folder", allowed)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise ConfigError(what, f"cannot create folder '{folder}' ({e.strerror or e})", allowed) from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".dedae-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigError(what, f"cannot write in folder '{folder}' ({e.strerror or e})", allowed) from None


def _check_archive_target(path: str, what: str, protect=()) -> None:
    """The archive may be a new file or replace a dedae archive; any other file (the config itself, a user's
    notes) is refused before anything runs, and left byte for byte as it was."""
    from dedae.io.archive import check_replaceable

    if os.path.isdir(path):
        raise ConfigError(what, f"'{path}' is a folder", "a path to an .h5 file")
    check_replaceable(path, what, protect)
    check_output_dir(os.path.dirname(path), what)


class _StopFlag:
    """SIGINT/SIGTERM set a flag the solver polls; a second signal stops at once."""

    def __init__(self):
        self.stop = False
        self.signum = None
        self._old = {}

    def _handler(self, signum, frame):
        if self.stop:  # second signal: give up waiting for a clean stop
            self.restore()
            raise KeyboardInterrupt
        self.stop, self.signum = True, signum
        try:
            sys.stderr.write("\ndedae: stopping (signal %d); writing what was computed\n" % signum)
        except Exception:  # pragma: no cover
            pass

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except (ValueError, OSError):  # not the main thread
                pass
        return self

    def restore(self):
        for sig, old in self._old.items():
            try:
                signal.signal(sig, old)
            except (ValueError, OSError):  # pragma: no cover
                pass
        self._old = {}

    def __call__(self) -> bool:
        return self.stop


# ----------------------------------------------------------------------------------------- commands

def cmd_run(args) -> int:
    cfg = load_config(args.config, list(args.set or []))
    if args.output:
        cfg = load_config(cfg, [("output.archive", args.output)])
    path = cfg.get("output.archive")
    _check_archive_target(path, "output.archive" if not args.output else "-o", protect=(cfg.source,))

    job = _lazy("dedae.studies.job", "the solvers")  # lazily: heavy, and the CLI must import without them

    prov = {"command": " ".join(["dedae", *args._argv]),
            "config_file": cfg.source, "overrides": [str(o) for o in (args.set or [])], "cwd": os.getcwd()}
    stop = _StopFlag().install()
    # progress on a terminal; with -v also into a log or batch output (a line per tenth of the run)
    tty = isatty(sys.stderr)
    progress = Progress(enabled=not args.quiet and (tty or args.verbose > 0), tty=tty)
    try:
        result = job.run_to_archive(cfg, path, prov, progress=progress, should_stop=stop, warn=log.warning)
    except job.FinalWriteError as e:  # disk full, folder removed or made read-only during the run: no traceback
        kept = " (the file already there, e.g. a checkpoint, is left as it was)" if os.path.exists(path) else ""
        print(f"dedae: error: {path}: archive not written ({e.strerror or e}){kept}; the run ended "
              f"{e.result.status}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        progress.close()
        stop.restore()
    if not args.quiet:
        n = len(result.events)
        print(f"{path}: {result.status} ({n} event{'s' if n != 1 else ''})")
    return exit_code(str(result.status))


class _Unavailable(Exception):
    pass


def _lazy(module: str, what: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        if getattr(e, "name", None) == module:
            raise _Unavailable(f"{what} are not available in this installation ({module} is missing)") from None
        raise


def _fmt(v, spec=".6g") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


STUDY_COLUMNS = ("status", "critical_kind", "critical_phi", "snap_t", "hoop_t", "short_limit_phi",
                 "long_limit_phi")


def _study_info(args) -> int:
    """``dedae info STUDY/study.h5``: the study's table, one line per case."""
    from dedae.studies.table import load_study_table

    table = load_study_table(args.archive)
    d = table.summary()
    if args.json:
        print(json.dumps(d, allow_nan=False))
        return EXIT_OK
    counts = ", ".join(f"{n} {k}" for k, n in sorted(d["status"].items()))
    wall = f", {_fmt(float(d['wall_s']), '.3g')} s" if isinstance(d["wall_s"], (int, float)) else ""
    lines = [f"{args.archive}",
             f"  study: {d['name']}   cases: {d['cases']} ({counts})",
             f"  varied: {', '.join(d['varied']) or '-'}",
             f"  updated: {d['updated']} by dedae {d['dedae_version']}{wall}"]
    cols = ("role", *table.varied, *(c for c in STUDY_COLUMNS if table.rows and c in table.rows[0]))

    def cell(v):
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else format(v, ".5g")
        return str(v).split(" (", 1)[0][:40] or "-"

    rows = [[cell(r.get(c)) for c in cols] for r in table.rows]
    w = [max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(cols)]
    lines.append("  " + "  ".join(c.ljust(w[i]) for i, c in enumerate(cols)))
    lines += ["  " + "  ".join(x.ljust(w[i]) for i, x in enumerate(r)) for r in rows]
    print("\n".join(line.rstrip() for line in lines))
    return EXIT_OK


def cmd_info(args) -> int:
    from dedae.io import archive
    from dedae.studies.table import is_study_table

    if is_study_table(args.archive):
        return _study_info(args)
    d = archive.info(args.archive)
    if args.json:
        print(json.dumps(d, allow_nan=False))
        return EXIT_OK
    f, s = d["final"], d["solver"]
    lines = [f"{args.archive}",
             f"  name: {d['name']}   analysis: {d['analysis']}",
             f"  status: {d['status']}",
             "  final: " + ", ".join(f"{k} = {_fmt(f[k])}" for k in ("t", "V", "p", "phi", "pole_stretch")),
             f"  outputs: {len(d['samples']['t'])}"]
    if d["curve"] is not None:
        folds = [e for e in d["events"] if e["kind"] == "fold"]
        lines.append(f"  curve: {len(d['curve']['V'])} points"
                     + (f", {len(folds)} pressure folds (listed with the events)" if folds else ""))
    lines.append(f"  events: {len(d['events'])}")
    for e in d["events"]:
        rest = ", ".join(f"{k} = {_fmt(v)}" for k, v in e.items() if k not in ("kind", "t", "phi"))
        lines.append(f"    {e['kind']:<17s} t = {_fmt(e['t'])}, phi = {_fmt(e['phi'])}" + (f", {rest}" if rest else ""))
    c = d["critical"]
    if c:
        lines.append("  critical: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in c.items()))
    x = d.get("extrapolation")
    if x:
        cells = x.get("cells")
        est = x.get("error_estimate") or {}
        lines.append(f"  extrapolation: {x['method']}" + (f" from {cells[0]} and {cells[1]} cells" if cells else "")
                     + (f", estimated error of the {cells[1]}-cell run in V {_fmt(est['V'], '.2g')}"
                        if cells and est.get("V") is not None else "")
                     + (f"; {x['note']}" if x.get("note") else ""))
    lines.append(f"  solver: {s['steps']} steps, {s['residual_evals']} residual evals, "
                 f"{s['jacobian_evals']} jacobian evals, {_fmt(s['wall_s'], '.3g')} s"
                 + (f" ({s['linear_solver']})" if s.get("linear_solver") else ""))
    p = d["provenance"]
    commit = f" (git {p['git_commit'][:12]}{'-dirty' if p['git_commit'].endswith('-dirty') else ''})" \
        if p.get("git_commit") else ""
    lines.append(f"  created: {p['created']} by dedae {p['dedae_version']}{commit} on {p.get('platform', '')}")
    print("\n".join(lines))
    return EXIT_OK


def _check_num(opt, v, lo=None, hi=None, lo_open=False, allowed=""):
    if not math.isfinite(v) or (lo is not None and (v < lo or (lo_open and v == lo))) or (hi is not None and v > hi):
        raise ConfigError(opt, f"{v!r} is out of range" if math.isfinite(v) else f"{v} is not a finite number",
                          allowed)


def cmd_equilibria(args) -> int:
    from dedae.io.config import DEFAULTS, MAX_CELLS, PHI_ALLOWED, PHI_MAX

    k = DEFAULTS["material"]["k"] if args.k is None else args.k
    jlim = DEFAULTS["material"]["jlim"] if args.jlim is None else args.jlim
    cells = DEFAULTS["numerics"]["cells"] if args.cells is None else args.cells
    _check_num("--phi", args.phi, 0, PHI_MAX, allowed=PHI_ALLOWED)
    _check_num("--p", args.p, 0, lo_open=True, allowed="a number > 0")
    _check_num("--k", k, 0, 1, allowed="a number in [0, 1]")
    _check_num("--jlim", jlim, 3, lo_open=True, allowed="a number > 3")
    _check_num("--cells", cells, 4, MAX_CELLS, allowed=f"an integer in [4, {MAX_CELLS}]")

    analyses = _lazy("dedae.analyses.equilibria", "the solvers")
    answer = analyses.search(phi=args.phi, p=args.p, k=k, jlim=jlim, limit=args.limit, cells=cells)
    eqs = sorted(answer.states, key=lambda e: e["V"])
    if args.json:
        from dedae.io.archive import json_safe
        # an incomplete answer says so in its last row rather than passing for a complete list
        rows = eqs + ([{"undecided": answer.undecided}] if answer.undecided else [])
        print(json.dumps(json_safe(rows), allow_nan=False))
        return EXIT_OK
    cols = ("V", "p", "phi", "pole_stretch", "convex", "morse_index", "stable")
    print(f"{len(eqs)} equilibri{'um' if len(eqs) == 1 else 'a'} at p = {args.p:g}, phi = {args.phi:g} "
          f"({args.limit}-time limit, k = {k:g}, Jlim = {jlim:g}, {cells} cells)")
    if eqs:
        rows = [[_fmt(e.get(c)) for c in cols] for e in eqs]
        w = [max(len(c), *(len(r[i]) for r in rows)) for i, c in enumerate(cols)]
        print("  ".join(c.rjust(w[i]) for i, c in enumerate(cols)))
        for r in rows:
            print("  ".join(x.rjust(w[i]) for i, x in enumerate(r)))
    if answer.undecided:
        print(f"undecided: {answer.undecided}")
    return EXIT_OK


def cmd_plot(args) -> int:
    from dedae.io import archive
    from dedae.studies.table import is_study_table, load_study_table

    study = load_study_table(args.archive) if is_study_table(args.archive) else None
    if study is None:
        archive.info(args.archive)  # damaged or missing archive: exit 2 before anything is written
    outdir = args.output
    if not outdir:
        stem = os.path.splitext(os.path.basename(args.archive))[0]
        outdir = os.path.join(os.path.dirname(args.archive), f"{stem}_plots")
    if args.dpi is not None and not 10 <= args.dpi <= 2400:
        raise ConfigError("--dpi", f"{args.dpi} is out of range", "an integer in [10, 2400]")
    check_output_dir(outdir, "-o")

    if study is not None:  # a study's table: its critical-voltage figures
        paths = _lazy("dedae.plots.study", "plotting").plot_study(study.rows, study.varied, outdir,
                                                                            file_format=args.format, dpi=args.dpi)
        if not paths:
            log.warning(f"{args.archive}: no case has a critical voltage yet; no study figure drawn")
    else:
        paths = _lazy("dedae.plots.results", "plotting").plot_archive(args.archive, outdir, file_format=args.format,
                                                                                    dpi=args.dpi)
    for p in paths:
        print(p)
    return EXIT_OK


def cmd_scenes(args) -> int:
    from dedae.io.scenes import shipped_scenes

    scenes = shipped_scenes()
    width = max((len(s.name) for s in scenes), default=0)
    for s in scenes:  # studies are run with dedae sweep, scenes with dedae run: the kind says which
        print(f"{s.name:<{width}s}  {s.kind:<5s}  {s.description}")
    return EXIT_OK


def _interrupt_on_term(signum, frame):
    raise KeyboardInterrupt


def cmd_sweep(args) -> int:
    from dedae.studies import sweep

    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", f"{args.workers} is not a worker count", "an integer >= 1")
    if args.retries < 0:
        raise ConfigError("--retries", f"{args.retries} is not a retry count", "an integer >= 0")
    if not args.connect_timeout > 0:
        raise ConfigError("--connect-timeout", f"{args.connect_timeout:g} is not a time", "seconds > 0")
    if args.scheduler is not None:
        args.scheduler = sweep.check_scheduler_address(args.scheduler)
    study = sweep.load_study(args.study, list(args.set or []), folder=args.output)
    if args.list:  # computes and creates nothing
        for c in study.cases:
            state = sweep.case_status(c.archive) or "pending"
            params = ", ".join(f"{k}={v}" for k, v in c.params.items())
            print(f"{c.key}  {c.role:<11s}  {state:<40.40s}  {params}")
        return EXIT_OK
    check_output_dir(os.path.join(study.folder, "cases"), "folder" if not args.output else "-o")
    show = not args.quiet

    reporter = Progress(enabled=show, after_s=0.0)

    def progress(done, total, failed, running, elapsed):
        rate = f", {done / elapsed:.3g} cases/s" if done and elapsed > 0 else ""
        reporter.update(done, total, f"sweep {study.name}: {done}/{total} cases done, {failed} failed, "
                                     f"{running} running{rate}")

    def announce(text):
        if show:
            print(text, file=sys.stderr, flush=True)

    old = signal.signal(signal.SIGTERM, _interrupt_on_term)  # SIGTERM like Ctrl-C: finished cases are kept
    try:
        out = sweep.execute(study, workers=args.workers, scheduler=args.scheduler, retry_failed=args.retry_failed,
                            force=args.force, retries=args.retries, connect_timeout=args.connect_timeout,
                            progress=progress, announce=announce,
                            provenance={"command": " ".join(["dedae", *args._argv]), "cwd": os.getcwd()})
    except sweep.SchedulerUnreachable as e:  # before anything was submitted or written
        print(f"dedae: error: --scheduler: {e}; nothing ran", file=sys.stderr)
        return EXIT_FAILED
    except OSError as e:  # the study table could not be written (disk full, folder gone): case archives stay
        print(f"dedae: error: {study.folder}: study table not written ({e.strerror or e}); finished case "
              f"archives are kept in {os.path.join(study.folder, 'cases')}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        signal.signal(signal.SIGTERM, old)
        reporter.close()
    plots = []
    if not args.no_plots and not out.interrupted:
        study_plots = _lazy("dedae.plots.study", "plotting")
        plots = study_plots.plot_study(out.rows, study.varied, study.folder)
    failed = [r for r in out.rows if str(r["status"]).startswith(("failed", "error"))]
    if show:
        print(f"{os.path.join(study.folder, 'study.h5')}: {len(out.rows)} cases, {len(out.computed)} computed now, "
              f"{len(out.skipped)} already complete, {len(failed)} failed"
              + (f", {len(out.retried)} resubmitted after a lost worker" if out.retried else "")
              + (" (interrupted)" if out.interrupted else "") + f", {out.wall_s:.1f} s")
        for pth in plots:
            print(pth)
    if out.interrupted:
        return EXIT_INTERRUPTED
    return EXIT_FAILED if failed else EXIT_OK


def cmd_bench(args) -> int:
    check_output_dir(args.output, "-o")
    if args.snaps is not None:
        from dedae.bench import snaps

        if args.snaps < 4:
            raise ConfigError("--snaps", f"{args.snaps} cells", "an integer >= 4 (the coarse grid; 2N the fine one)")
        print(snaps.run(args.output, cells=args.snaps, log=lambda s: print(s, file=sys.stderr, flush=True)))
        return EXIT_OK
    if args.sweep is not None or args.ladder is not None:
        from dedae.bench import sweep as sweep_bench
        from dedae.studies import sweep

        sizes = _ladder_sizes(args.ladder) if args.ladder is not None else None
        if args.sweep:
            sweep.load_study(args.sweep)  # a bad study: exit 2 before anything runs
            print(sweep_bench.run(args.sweep, args.output))
        if sizes is not None or not args.sweep:  # `--sweep` alone: the scale ladder
            print(sweep_bench.run_ladder(args.output, sizes or sweep_bench.LADDER))
        return EXIT_OK
    from dedae.bench import work_precision

    print(work_precision.main(args.output, quick=args.quick))
    return EXIT_OK


def _ladder_sizes(text: str) -> tuple[int, ...]:
    allowed = "comma-separated case counts >= 2, such as 100,1000,10000"
    try:
        sizes = tuple(int(x) for x in str(text).split(","))
    except ValueError:
        raise ConfigError("--ladder", f"'{text}' is not a list of integers", allowed) from None
    if not sizes or min(sizes) < 2:
        raise ConfigError("--ladder", f"'{text}' has a size below 2", allowed)
    return sizes


# ----------------------------------------------------------------------------------------- parser

def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None


def build_parser() -> argparse.ArgumentParser:
    from dedae.version import __version__

    p = _Parser(prog="dedae", description="Viscoelastic dielectric-elastomer balloon: runs, archives, equilibria.")
    p.add_argument("--version", action="version", version=f"dedae {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    common = argparse.ArgumentParser(add_help=False)  # every command: how much it tells on stderr
    common.add_argument("-v", "--verbose", action="count", default=0,
                        help="say more on stderr: what runs and how it ends (-vv: solver details); with -v a "
                             "run's progress is shown also when stderr is not a terminal")
    common.add_argument("-q", "--quiet", action="store_true",
                        help="errors only on stderr (no progress, no warnings); run and sweep print no summary")

    def command(name, **kw):
        return sub.add_parser(name, parents=[common], **kw)

    r = command("run", help="run a YAML scene and write its HDF5 archive")
    r.add_argument("config", metavar="CONFIG", help="scene file (YAML) or the name of a shipped scene (dedae scenes)")
    r.add_argument("-o", "--output", metavar="ARCHIVE",
                   help="archive path (default: output.archive); an existing dedae archive there is replaced, any "
                        "other existing file (e.g. the config itself) is refused")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override a config key; VALUE is YAML (repeatable)")
    r.set_defaults(func=cmd_run)

    sc = command("scenes", help="the shipped scenes and studies, one line each: name, kind, description "
                 "(dedae run NAME, dedae sweep NAME)")
    sc.set_defaults(func=cmd_scenes)

    i = command("info", help="summarise an archive, or a study's study.h5")
    i.add_argument("archive", metavar="ARCHIVE", help="a run's archive (.h5) or a study's study.h5")
    i.add_argument("--json", action="store_true", help="one JSON object instead of the text summary")
    i.set_defaults(func=cmd_info)

    e = command("equilibria", help="all equilibria at a pressure and voltage (pressure control)")
    e.add_argument("--phi", type=_float, required=True, help="voltage phi = Phi / (H sqrt(mu/eps))")
    e.add_argument("--p", type=_float, required=True, help="gauge pressure p R / (mu H), held")
    e.add_argument("--k", type=_float, default=None, help="equilibrium-spring share (default: material.k)")
    e.add_argument("--jlim", type=_float, default=None, help="Gent limit (default: material.jlim)")
    e.add_argument("--limit", choices=("short", "long"), default="short",
                   help="short: xi = 1 (instant response); long: xi = l (relaxed)")
    e.add_argument("--cells", type=_int, default=None,
                   help="cells in X, graded with the p-V curves' g = 3 (default: numerics.cells)")
    e.add_argument("--json", action="store_true", help="a JSON list sorted by V instead of the table")
    e.set_defaults(func=cmd_equilibria)

    pl = command("plot", help="the figures that fit an archive's analysis, or a study's study.h5")
    pl.add_argument("archive", metavar="ARCHIVE", help="a run's archive (.h5) or a study's study.h5")
    pl.add_argument("-o", "--output", metavar="DIR", help="output folder (default: <archive stem>_plots)")
    pl.add_argument("--format", choices=("png", "pdf", "svg"), default="png",
                    help="file format of the figures (default: png; pdf and svg are vector graphics)")
    pl.add_argument("--dpi", type=_int, default=None, help="resolution of png figures (default: 150)")
    pl.set_defaults(func=cmd_plot)

    sw = command("sweep", help="a parameter study on dask.distributed: one archive per case, a table")
    sw.add_argument("study", metavar="STUDY", help="study file (YAML): base scene, keys to vary; or a shipped "
                    "study's name (dedae scenes)")
    sw.add_argument("--workers", type=_int, default=None, help="LocalCluster worker processes (default: cores)")
    sw.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="run on an existing dask cluster (e.g. tcp://host:8786) instead of a LocalCluster")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                    help="override a key of the base scene in every case; VALUE is YAML (repeatable)")
    sw.add_argument("-o", "--output", metavar="DIR", default=None, help="study folder (default: the study's folder)")
    sw.add_argument("--retry-failed", action="store_true", help="also rerun cases whose archive says failed")
    sw.add_argument("--retries", type=_int, default=1, metavar="N",
                    help="times a case whose worker was lost is submitted again before it is an error row "
                         "(default 1; a case that raises is never retried)")
    sw.add_argument("--connect-timeout", type=_float, default=10.0, metavar="S",
                    help="seconds to wait for the --scheduler to answer (default 10)")
    sw.add_argument("--force", action="store_true", help="recompute every case, complete or not")
    sw.add_argument("--list", action="store_true", help="list the cases and their state; compute nothing")
    sw.add_argument("--no-plots", action="store_true", help="no figures")
    sw.set_defaults(func=cmd_sweep)

    b = command("bench", help="work-precision study of scene S1 (speed against error)")
    b.add_argument("--quick", action="store_true", help="a coarse ladder (about a minute)")
    b.add_argument("-o", "--output", metavar="DIR", default="outputs/bench",
                   help="folder for summary.md, the CSV tables and plots (default: outputs/bench)")
    b.add_argument("--sweep", metavar="STUDY", nargs="?", const="", default=None,
                   help="instead: a study on 1 and 2 workers (ratio) and the sweep's per-case overhead; without "
                        "STUDY the scale ladder (cheap studies of --ladder sizes on 2 workers)")
    b.add_argument("--ladder", metavar="SIZES", default=None,
                   help="the scale ladder's study sizes (default 100,1000,10000); with --sweep STUDY: run it too")
    b.add_argument("--snaps", metavar="N", type=_int, nargs="?", const=40, default=None,
                   help="instead: every shipped transient scene at N cells (default 40) and 2N, at its rtol, rtol/10 "
                        "and rtol/100: snap counts and the fold time's convergence (snaps.md)")
    b.set_defaults(func=cmd_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from dedae.io.archive import ArchiveError

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        args._argv = argv
        configure_logging(args.verbose, args.quiet)
        return int(args.func(args))
    except SystemExit as e:  # --help, --version
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_INPUT)
    except (UsageError, ConfigError, ArchiveError) as e:
        return _error(str(e))
    except KeyboardInterrupt:  # a second Ctrl-C: the last checkpoint (if any) is the archive
        print("dedae: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Unavailable as e:
        print(f"dedae: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # `dedae info x.h5 | head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:  # pragma: no cover
            pass
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

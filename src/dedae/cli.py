"""The ``dedae`` command line: run | info | equilibria | plot | sweep | bench (docs/cli.md).

Exit codes: 0 finished (complete, or stopped by a configured event), 1 the solver failed (archive still written),
2 invalid input (one ``dedae: error: ...`` line on stderr, nothing written), 130 interrupted (SIGINT/SIGTERM;
the archive holds what was computed, status ``interrupted``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
from typing import Sequence

from dedae.io.config import ConfigError, load_config
from dedae.studies.progress import Progress, isatty

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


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


def _check_archive_target(path: str, what: str) -> None:
    if os.path.isdir(path):
        raise ConfigError(what, f"'{path}' is a folder", "a path to an .h5 file")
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
    _check_archive_target(path, "output.archive" if not args.output else "-o")

    job = _lazy("dedae.studies.job", "the solvers")  # lazily: heavy, and the CLI must import without them

    prov = {"command": " ".join(["dedae", *args._argv]),
            "config_file": cfg.source, "overrides": [str(o) for o in (args.set or [])], "cwd": os.getcwd()}
    stop = _StopFlag().install()
    progress = Progress(enabled=not args.quiet and isatty(sys.stderr), tty=True)  # runs show progress on a terminal only
    try:
        result = job.run_to_archive(cfg, path, prov, progress=progress, should_stop=stop,
                                    warn=lambda text: print(f"dedae: warning: {text}", file=sys.stderr))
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


def cmd_info(args) -> int:
    from dedae.io import archive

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
        lines.append(f"  curve: {len(d['curve']['V'])} points")
    lines.append(f"  events: {len(d['events'])}")
    for e in d["events"]:
        rest = ", ".join(f"{k} = {_fmt(v)}" for k, v in e.items() if k not in ("kind", "t", "phi"))
        lines.append(f"    {e['kind']:<17s} t = {_fmt(e['t'])}, phi = {_fmt(e['phi'])}" + (f", {rest}" if rest else ""))
    c = d["critical"]
    if c:
        lines.append("  critical: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in c.items()))
    lines.append(f"  solver: {s['steps']} steps, {s['residual_evals']} residual evals, "
                 f"{s['jacobian_evals']} jacobian evals, {_fmt(s['wall_s'], '.3g')} s"
                 + (f" ({s['linear_solver']})" if s.get("linear_solver") else ""))
    p = d["provenance"]
    lines.append(f"  created: {p['created']} by dedae {p['dedae_version']} on {p.get('platform', '')}")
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
    eqs = analyses.equilibria(phi=args.phi, p=args.p, k=k, jlim=jlim, limit=args.limit, cells=cells)
    eqs = sorted(eqs, key=lambda e: e["V"])
    if args.json:
        from dedae.io.archive import json_safe
        print(json.dumps(json_safe(eqs), allow_nan=False))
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
    return EXIT_OK


def cmd_plot(args) -> int:
    from dedae.io import archive

    archive.info(args.archive)  # damaged or missing archive: exit 2 before anything is written
    outdir = args.output
    if not outdir:
        stem = os.path.splitext(os.path.basename(args.archive))[0]
        outdir = os.path.join(os.path.dirname(args.archive), f"{stem}_plots")
    check_output_dir(outdir, "-o")

    plots = _lazy("dedae.plots.results", "plotting")
    for p in plots.plot_archive(args.archive, outdir):
        print(p)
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

    r = sub.add_parser("run", help="run a YAML scene and write its HDF5 archive")
    r.add_argument("config", metavar="CONFIG", help="scene file (YAML)")
    r.add_argument("-o", "--output", metavar="ARCHIVE", help="archive path (default: output.archive)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override a config key; VALUE is YAML (repeatable)")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress, no summary")
    r.set_defaults(func=cmd_run)

    i = sub.add_parser("info", help="summarise an archive")
    i.add_argument("archive", metavar="ARCHIVE")
    i.add_argument("--json", action="store_true", help="one JSON object (docs/cli.md)")
    i.set_defaults(func=cmd_info)

    e = sub.add_parser("equilibria", help="all equilibria at a pressure and voltage (pressure control)")
    e.add_argument("--phi", type=_float, required=True)
    e.add_argument("--p", type=_float, required=True)
    e.add_argument("--k", type=_float, default=None)
    e.add_argument("--jlim", type=_float, default=None)
    e.add_argument("--limit", choices=("short", "long"), default="short")
    e.add_argument("--cells", type=_int, default=None)
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_equilibria)

    pl = sub.add_parser("plot", help="the figures that fit an archive's analysis")
    pl.add_argument("archive", metavar="ARCHIVE")
    pl.add_argument("-o", "--output", metavar="DIR", help="output folder (default: <archive stem>_plots)")
    pl.set_defaults(func=cmd_plot)

    sw = sub.add_parser("sweep", help="a parameter study on dask.distributed: one archive per case, a table")
    sw.add_argument("study", metavar="STUDY", help="study file (YAML): base scene, keys to vary")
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
    sw.add_argument("--quiet", "-q", action="store_true", help="no progress, no summary")
    sw.set_defaults(func=cmd_sweep)

    b = sub.add_parser("bench", help="work-precision study of scene S1 (speed against error)")
    b.add_argument("--quick", action="store_true", help="a coarse ladder (about a minute)")
    b.add_argument("-o", "--output", metavar="DIR", default="outputs/bench")
    b.add_argument("--sweep", metavar="STUDY", nargs="?", const="", default=None,
                   help="instead: a study on 1 and 2 workers (ratio) and the sweep's per-case overhead; without "
                        "STUDY the scale ladder (cheap studies of --ladder sizes on 2 workers)")
    b.add_argument("--ladder", metavar="SIZES", default=None,
                   help="the scale ladder's study sizes (default 100,1000,10000); with --sweep STUDY: run it too")
    b.set_defaults(func=cmd_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from dedae.io.archive import ArchiveError

    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
        args._argv = argv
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

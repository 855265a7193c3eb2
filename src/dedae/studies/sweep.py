"""Parameter studies on dask.distributed: a base scene, the keys to vary, one archive per case.

A study file (YAML)::

    name: ramp_rate_wide              # default: the file stem
    base: fig12_ramp_K05_vc525.yaml   # a scene file (relative to the study file) or an inline mapping
    set: {numerics.cells: 40}         # dotted overrides applied to every case
    vary:                             # the cartesian product of these axes
      voltage.rate: {log: [0.01, 10, 13]}   # or {lin: [a, b, n]}, or a plain list
      air.chamber_volume: [275, 525, 1000]
    zip:                              # optional: groups of equally long lists, varied together as one axis
      - {air.p0: [1.5, 1.9], curve.p_max: [2.0, 2.5]}
    limits: true                      # add the short- and long-time quasi-static critical voltages per case
    folder: outputs/studies/ramp_rate_wide   # default: outputs/studies/<name>

Each case is an ordinary run of the resolved config; its archive is ``<folder>/cases/<hash>.h5``, the hash being
that of the resolved config (name and output excluded), so a rerun finds the cases already computed and an edit of
the study computes only the new ones. A ramp case with ``voltage.phi_end`` ends there: its ``time.t_end`` is set to
``phi_end / rate`` (unless ``time.t_end`` is itself varied). ``<folder>/study.h5`` (atomic) and ``study.csv`` hold
the table of cases, rewritten as cases finish; Ctrl-C leaves every finished case intact.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import itertools
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from dedae.io.config import Config, ConfigError, dump_yaml, load_config, read_file
from dedae.io.scenes import resolve_file

log = logging.getLogger(__name__)

STUDY_KEYS = ("name", "base", "set", "vary", "zip", "limits", "folder")
FINAL_PREFIXES = ("complete", "stopped", "failed")

#: The study table's columns: (name, kind, description). Kinds: s string, f float, i integer.
COLUMNS = (
    ("case", "s", "hash of the case's resolved config (its archive is cases/<case>.h5)"),
    ("role", "s", "run: a case of the study; short_limit / long_limit: quasi-static limit of a ramp case"),
    ("status", "s", "the run's status (complete, stopped: <why>, failed: <why>, interrupted, error: <exception>)"),
    ("critical_kind", "s", "snap_through or steepest_growth (ramps; empty when none was found)"),
    ("critical_phi", "f", "critical voltage phi"),
    ("critical_t", "f", "time of the critical voltage"),
    ("critical_V", "f", "volume at the critical voltage"),
    ("critical_sharpness", "f", "steepest growth: its dV/dphi over the mean dV/dphi since the start "
                                "(near 1: a gradual rise, not an instability)"),
    ("creep_growth_phi", "f", "voltage of an accelerating creep (V past a pressure hump at little voltage) that "
                              "came before the critical voltage; empty when none"),
    ("snap_t", "f", "time of the first snap-through"),
    ("snap_phi", "f", "voltage of the first snap-through"),
    ("snap_V_before", "f", "volume before the first snap-through"),
    ("snap_V_after", "f", "volume after the first snap-through"),
    ("snap_dV", "f", "volume jump of the first snap-through"),
    ("hoop_t", "f", "time of the first hoop compression (wrinkling onset)"),
    ("hoop_phi", "f", "voltage of the first hoop compression"),
    ("hoop_X", "f", "material position X of the first hoop compression"),
    ("short_limit_phi", "f", "short-time (xi = 1) quasi-static critical voltage of this case's scene"),
    ("long_limit_phi", "f", "long-time (xi = l) quasi-static critical voltage of this case's scene"),
    ("final_V", "f", "volume at the end of the run"),
    ("wall_s", "f", "wall time of the run, s"),
    ("steps", "i", "IDA steps"),
    ("skipped", "i", "1: found complete on disk, not recomputed in this invocation"),
)


# =========================================================================================== the study
@dataclass(frozen=True)
class Case:
    """One run of a study: its resolved config, the varied values that made it, and its archive."""

    key: str  # hash of the resolved config
    role: str  # "run", "short_limit", "long_limit"
    params: dict  # dotted key -> value (the varied keys only)
    config: dict  # resolved config data (dedae.config.Config.data)
    archive: str
    limits: tuple = ()  # (short_limit key, long_limit key) of a run case


@dataclass(frozen=True)
class Study:
    name: str
    folder: str
    axes: tuple  # ((key, ...), [(value, ...), ...]) per axis, in order
    cases: tuple  # Case: runs first, then limit cases
    yaml: str  # the study as given (plus command-line overrides), for the study archive
    source: str | None = None

    @property
    def varied(self) -> list[str]:
        return [k for keys, _ in self.axes for k in keys]

    def runs(self) -> list[Case]:
        return [c for c in self.cases if c.role == "run"]


def _values(key: str, spec) -> list:
    where = f"vary.{key}"
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(where, "an empty list", "a non-empty list of values, {log: [lo, hi, n]} or {lin: [lo, hi, n]}")
        return list(spec)
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("log", "lin"):
        kind, arg = next(iter(spec.items()))
        ok = (isinstance(arg, list) and len(arg) == 3 and all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                                              for a in arg))
        if ok:
            lo, hi, n = float(arg[0]), float(arg[1]), arg[2]
            ok = (isinstance(n, int) or float(n).is_integer()) and int(n) >= 1 and math.isfinite(lo) and math.isfinite(hi)
            ok = ok and (kind == "lin" or (lo > 0 and hi > 0))
        if not ok:
            raise ConfigError(where, f"{kind}: {arg!r} is not a valid range",
                              f"{kind}: [lo, hi, n] with finite lo, hi{' > 0' if kind == 'log' else ''} and an integer n >= 1")
        n = int(n)
        vals = np.geomspace(lo, hi, n) if kind == "log" else np.linspace(lo, hi, n)
        return [float(f"{v:.12g}") for v in vals]  # stable hashes: no 1e-17 noise in a value
    raise ConfigError(where, f"a {type(spec).__name__} is not a list of values",
                      "a non-empty list of values, {log: [lo, hi, n]} or {lin: [lo, hi, n]}")


def _axes(raw: dict) -> list:
    axes = []
    vary = raw.get("vary") or {}
    if not isinstance(vary, dict):
        raise ConfigError("vary", f"a {type(vary).__name__} is not a mapping", "a mapping of dotted config keys to values")
    for key, spec in vary.items():
        axes.append(((str(key),), [(v,) for v in _values(str(key), spec)]))
    groups = raw.get("zip") or []
    if isinstance(groups, dict):
        groups = [groups]
    if not isinstance(groups, list):
        raise ConfigError("zip", f"a {type(groups).__name__} is not a list", "a list of mappings of equally long lists")
    for i, g in enumerate(groups):
        if not isinstance(g, dict) or not g:
            raise ConfigError(f"zip[{i}]", "not a mapping of lists", "a mapping of dotted config keys to equally long lists")
        cols = {str(k): _values(str(k), v) for k, v in g.items()}
        lens = {len(v) for v in cols.values()}
        if len(lens) != 1:
            raise ConfigError(f"zip[{i}]", f"lists of lengths {sorted(lens)}", "lists of one common length")
        axes.append((tuple(cols), list(zip(*cols.values()))))
    seen = set()
    for keys, _ in axes:
        for k in keys:
            if k in seen:
                raise ConfigError(f"vary.{k}", "varied twice", "each key in one axis (vary or one zip group)")
            seen.add(k)
    return axes


def case_hash(config_data: dict) -> str:
    """Hash of a resolved config, without the keys that only name the run (name, output)."""
    d = {k: v for k, v in config_data.items() if k not in ("name", "output")}
    text = json.dumps(d, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: the keys _limit_config sets itself: a limit case does not vary with them (its row leaves them empty)
LIMIT_SETS = ("analysis", "curve.limit", "voltage.program", "voltage.rate", "voltage.phi_end", "time.t_end",
              "time.outputs", "events.critical")


def _limit_config(run: Config, limit: str) -> dict:
    """The quasi-static path of a ramp case's scene in the short- (xi = 1) or long-time (xi = l) limit."""
    d = copy.deepcopy(run.data)
    v = d["voltage"]
    top = v["phi_end"] if v["phi_end"] is not None else v["rate"] * d["time"]["t_end"]
    d["analysis"] = "quasistatic"
    d["curve"]["limit"] = limit
    d["voltage"].update(program="ramp", rate=1.0, phi_end=float(top))
    d["time"]["t_end"] = float(top)
    if not isinstance(d["time"]["outputs"], (int, float)):  # explicit times belong to the ramp's clock
        d["time"]["outputs"] = 101
    d["events"]["critical"] = "record"
    return load_config(d).data  # validated here, not on a worker


def load_study(path_or_mapping, overrides: Iterable = (), folder: str | None = None) -> Study:
    """Read and validate a study; every case's config is validated here, before anything is computed.

    ``overrides`` ("key=value" strings or (key, value) pairs) apply to the base scene of every case."""
    if isinstance(path_or_mapping, (str, os.PathLike)):
        p = resolve_file(path_or_mapping)  # a path, else a shipped study of that name
        raw = read_file(p, "study", "a YAML mapping with base and vary")
        stem, root, source = p.stem, p.parent, str(p)
    else:
        raw, stem, root, source = copy.deepcopy(dict(path_or_mapping)), "study", Path("."), None
    if not isinstance(raw, dict):
        raise ConfigError("study", f"top level is a {type(raw).__name__}, not a mapping", "a YAML mapping with base and vary")
    for k in raw:
        if k not in STUDY_KEYS:
            raise ConfigError(str(k), "unknown study key", ", ".join(STUDY_KEYS))
    name = raw.get("name") or stem
    if not isinstance(name, str) or not name.strip() or "/" in name or "\x00" in name:
        raise ConfigError("name", f"{name!r} is not a usable study name", "a non-empty string without '/'")
    base = raw.get("base")
    if base is None:
        base = {}
    if isinstance(base, str):
        bp = Path(base)
        if not bp.is_absolute() and (root / bp).exists():  # relative to the study file first
            bp = root / bp
        base = bp
    elif not isinstance(base, dict):
        raise ConfigError("base", f"a {type(base).__name__}", "a scene file path or an inline scene mapping")
    sets = raw.get("set") or {}
    if not isinstance(sets, dict):
        raise ConfigError("set", f"a {type(sets).__name__} is not a mapping", "a mapping of dotted config keys to values")
    limits = raw.get("limits", False)
    if not isinstance(limits, bool):
        raise ConfigError("limits", f"{limits!r}", "true or false")
    base_cfg = load_config(base, [*sets.items(), *overrides])
    axes = _axes(raw)
    folder = folder or raw.get("folder") or os.path.join("outputs", "studies", name)
    if not isinstance(folder, str):
        raise ConfigError("folder", f"{folder!r}", "a folder path")
    if base_cfg.get("voltage.program") != "ramp" and limits:
        raise ConfigError("limits", "true, but the base scene's voltage.program is not 'ramp'",
                          "limits only for ramp studies (false otherwise)")

    runs, extra = [], {}
    varied = {k for keys, _ in axes for k in keys}
    for combo in itertools.product(*[vals for _, vals in axes]) if axes else [()]:
        params = {}
        for (keys, _), vals in zip(axes, combo):
            params.update(dict(zip(keys, vals)))
        try:
            cfg = load_config(base_cfg, list(params.items()))
            if (cfg.get("voltage.program") == "ramp" and cfg.get("voltage.phi_end") is not None
                    and "time.t_end" not in varied):  # a ramp case ends where its voltage does
                t_end = float(cfg.get("voltage.phi_end")) / float(cfg.get("voltage.rate"))
                if t_end != cfg.get("time.t_end"):
                    cfg = load_config(cfg, [("time.t_end", t_end)])
        except ConfigError as e:
            where = ", ".join(f"{k}={v}" for k, v in params.items())
            raise ConfigError(e.key, f"{e.problem} (in the case {where})", e.allowed) from None
        key = case_hash(cfg.data)
        lim = ()
        if limits:
            keys = []
            for role in ("short", "long"):
                if role == "long" and float(cfg.get("material.k")) <= 0.0:
                    keys.append("")  # a fluid (k = 0) has no long-time equilibrium
                    continue
                d = _limit_config(cfg, role)
                lk = case_hash(d)
                keys.append(lk)
                extra.setdefault(lk, (f"{role}_limit", params, d))
            lim = tuple(keys)
        runs.append((key, params, cfg, lim))
    cases, seen = [], set()
    for key, params, cfg, lim in runs:
        if key in seen:
            continue
        seen.add(key)
        cases.append(_case(key, "run", params, cfg.data, folder, name, lim))
    for lk, (role, params, d) in extra.items():
        if lk in seen:
            continue
        seen.add(lk)
        cases.append(_case(lk, role, {k: v for k, v in params.items() if k not in LIMIT_SETS}, d, folder, name))
    shown = dict(raw)
    if overrides:
        shown["overrides"] = [o if isinstance(o, str) else f"{o[0]}={o[1]}" for o in overrides]
    return Study(name=name, folder=folder, axes=tuple(axes), cases=tuple(cases), yaml=dump_yaml(shown), source=source)


def _case(key, role, params, data, folder, study_name, limits=()) -> Case:
    d = copy.deepcopy(data)
    d["name"] = f"{study_name}-{key[:8]}"
    d["output"]["archive"] = os.path.join(folder, "cases", f"{key}.h5")
    return Case(key=key, role=role, params=dict(params), config=d, archive=d["output"]["archive"], limits=tuple(limits))


# =========================================================================================== one case
def case_status(path: str) -> str | None:
    """The status of a case archive on disk, or None when it is missing or unreadable."""
    from dedae.io import archive

    if not os.path.exists(path):
        return None
    try:
        return archive.info(path)["status"]
    except Exception:
        return None


def is_done(path: str, retry_failed: bool = False) -> bool:
    """A case is done when its archive holds a final status (complete, stopped, or failed unless retried)."""
    status = case_status(path)
    return status is not None and _is_final(status, retry_failed)


def _is_final(status: str, retry_failed: bool) -> bool:
    return status.startswith(("complete", "stopped") if retry_failed else FINAL_PREFIXES)


def run_case(config_data: dict, path: str, provenance: dict) -> dict:
    """Run one case on a worker: write its archive and return its row (an exception becomes an error row)."""
    from dedae.studies.job import run_to_archive

    t0 = time.perf_counter()
    try:
        cfg = load_config(config_data)
        run_to_archive(cfg, path, provenance)
        return row_of(path)
    except Exception as e:  # a failing case is a row of the table, not the end of the study
        text = " ".join(f"{type(e).__name__}: {e}".split())[:300]
        return {"status": f"error: {text}", "wall_s": time.perf_counter() - t0}


def _finished_row(path: str) -> dict | None:
    """row_of an archive on disk, or None when it is missing or unreadable (then the case runs again)."""
    if not os.path.exists(path):
        return None
    try:
        return row_of(path)
    except Exception:
        return None


def row_of(path: str) -> dict:
    """The table entries of a finished case, read back from its archive."""
    from dedae.io import archive

    d = archive.info(path)
    row: dict[str, Any] = {"status": d["status"], "wall_s": d["solver"]["wall_s"], "steps": d["solver"]["steps"],
                           "final_V": d["final"]["V"]}
    c = d.get("critical")
    if c:
        row.update(critical_kind=c.get("kind", ""), critical_phi=c.get("phi"), critical_t=c.get("t"),
                   critical_V=c.get("V"), creep_growth_phi=c.get("after_creep_growth_phi"),
                   critical_sharpness=c.get("sharpness"))
    # a quasi-static path (limit rows) has no time: its t is null, its snaps are those past the inflation
    snaps = [e for e in d["events"] if e["kind"] == "snap_through"
             and (e["t"] > 0 if e["t"] is not None else (e.get("stage") != "inflation" and e["phi"] > 0))]
    if snaps:
        e = snaps[0]
        row.update(snap_t=e["t"], snap_phi=e["phi"], snap_V_before=e.get("V_before"), snap_V_after=e.get("V_after"))
        if e.get("V_before") is not None and e.get("V_after") is not None:
            row["snap_dV"] = e["V_after"] - e["V_before"]
    hoops = [e for e in d["events"] if e["kind"] == "hoop_compression"]
    if hoops:
        e = hoops[0]
        row.update(hoop_t=e["t"], hoop_phi=e["phi"], hoop_X=e.get("X"))
    return row


# =========================================================================================== the table
def table(study: Study, rows: dict) -> list[dict]:
    """One dict per case (runs first), with the varied keys as columns and each run's two limits filled in."""
    out = []
    # a key a case does not vary with (a limit's voltage.rate) is empty: NaN in a numeric column
    empty = {k: math.nan if all(isinstance(c.params[k], (int, float)) for c in study.cases if k in c.params) else ""
             for k in study.varied}
    for c in study.cases:
        r = {name: ("" if kind == "s" else (0 if kind == "i" else math.nan)) for name, kind, _ in COLUMNS}
        r.update(case=c.key, role=c.role, status="pending")
        r.update({k: v for k, v in rows.get(c.key, {}).items() if v is not None})
        for k in study.varied:
            r[k] = c.params.get(k, empty[k])
        out.append(r)
    by_key = {r["case"]: r for r in out}
    for c, r in zip(study.cases, out):
        if c.limits:
            for lk, col in zip(c.limits, ("short_limit_phi", "long_limit_phi")):
                if lk and lk in by_key:
                    r[col] = by_key[lk]["critical_phi"]
    return out


def _columns(study: Study) -> list[str]:
    return [COLUMNS[0][0], *study.varied, *(name for name, _, _ in COLUMNS[1:])]


def write_table(study: Study, rows: list[dict], meta: dict) -> None:
    """study.csv and study.h5 (both atomic: written beside, then renamed)."""
    import h5py

    from dedae.io.archive import dedae_version, write_bytes_atomic, write_h5_atomic

    os.makedirs(study.folder, exist_ok=True)
    cols = _columns(study)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if (isinstance(r[c], float) and math.isnan(r[c])) else (f"{r[c]:.10g}" if isinstance(r[c], float) else r[c])
                    for c in cols])
    write_bytes_atomic(os.path.join(study.folder, "study.csv"), buf.getvalue().encode("utf-8"))
    desc = {name: d for name, _, d in COLUMNS}

    def fill(f):
        f.attrs["study_yaml"] = study.yaml
        f.attrs["name"] = study.name
        f.attrs["dedae_version"] = dedae_version()
        f.attrs["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        for k, v in meta.items():
            f.attrs[k] = v if isinstance(v, (int, float, str)) else json.dumps(v)
        g = f.create_group("cases")
        g.attrs["columns"] = json.dumps(cols)
        for c in cols:
            vals = [r[c] for r in rows]
            if all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in vals):
                ds = g.create_dataset(c, data=np.asarray(vals, dtype=float))
            else:
                ds = g.create_dataset(c, data=np.asarray([str(v) for v in vals], dtype=h5py.string_dtype()))
            ds.attrs["description"] = desc.get(c, f"varied config key {c}")

    write_h5_atomic(os.path.join(study.folder, "study.h5"), fill)


def read_table(path: str) -> list[dict]:
    """The case table of a study.h5, one dict per case."""
    import h5py

    with h5py.File(path, "r") as f:
        g = f["cases"]
        cols = json.loads(g.attrs["columns"])
        data = {c: g[c].asstr()[...].tolist() if g[c].dtype.kind == "O" else g[c][...].tolist() for c in cols}
    n = len(next(iter(data.values()))) if data else 0
    return [{c: data[c][i] for c in cols} for i in range(n)]


# =========================================================================================== execution
@dataclass
class Outcome:
    """What one invocation of a study did."""

    rows: list
    computed: list = field(default_factory=list)  # case keys computed in this invocation
    skipped: list = field(default_factory=list)  # found complete on disk
    errors: list = field(default_factory=list)  # case keys whose run raised or lost its worker
    interrupted: bool = False
    wall_s: float = 0.0


def execute(study: Study, client=None, workers: int | None = None, scheduler: str | None = None,
            retry_failed: bool = False, progress=None, provenance: dict | None = None,
            force: bool = False) -> Outcome:
    """Run every case not complete on disk on a dask.distributed cluster and keep the table up to date.

    ``client``: an existing distributed.Client; else one is made on ``scheduler`` (an address) or on a
    LocalCluster of ``workers`` single-threaded worker processes (default: the number of cores).
    ``force`` recomputes every case (the hash covers the config, not the code: use it after an upgrade).
    ``progress(done, total, failed, running, elapsed)`` is called as cases finish. KeyboardInterrupt cancels
    the cases still running and returns with ``interrupted`` set, the finished ones written."""
    from distributed import Client, LocalCluster, as_completed

    t0 = time.perf_counter()
    os.makedirs(os.path.join(study.folder, "cases"), exist_ok=True)
    rows: dict[str, dict] = {}
    todo, skipped = [], []
    for c in study.cases:
        row = None if force else _finished_row(c.archive)
        if row is not None and _is_final(row["status"], retry_failed):
            rows[c.key] = {**row, "skipped": 1}
            skipped.append(c.key)
        else:
            todo.append(c)
    out = Outcome(rows=[], skipped=skipped)
    meta = {"cases": len(study.cases), "runs": len(study.runs())}

    stale = False  # a row arrived that the written table lacks

    def flush():
        nonlocal stale
        out.rows = table(study, rows)
        write_table(study, out.rows, {**meta, "wall_s": time.perf_counter() - t0})
        stale = False

    flush()
    log.info(f"study {study.name}: {len(study.cases)} cases, {len(skipped)} already complete, {len(todo)} to run")
    if not todo:
        out.wall_s = time.perf_counter() - t0
        return out
    own_cluster = own_client = None
    if client is None:
        if scheduler:
            client = own_client = Client(scheduler)
        else:
            n = int(workers or os.cpu_count() or 1)
            # silence_logs CRITICAL: case errors are rows of the table; shutdown chatter after Ctrl-C is noise
            own_cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=50)
            client = own_client = Client(own_cluster)
    prov = dict(provenance or {}, study=study.name, study_file=study.source)
    futures = {}
    try:
        # the quasi-static limits first: they are the slowest cases, and a long case last idles the others
        for c in sorted(todo, key=lambda c: c.role == "run"):
            # cases are pure functions of their config; dask must not dedupe or cache them by argument
            fut = client.submit(run_case, c.config, os.path.abspath(c.archive), {**prov, "case": c.key},
                                key=f"dedae-case-{c.key}-{time.time_ns()}", pure=False, retries=0)
            futures[fut] = c
        done = 0
        if progress:
            progress(done, len(todo), 0, min(len(todo), _nworkers(client)), time.perf_counter() - t0)
        for fut in as_completed(list(futures)):
            c = futures[fut]
            try:
                row = fut.result()
            except Exception as e:  # the worker died (KilledWorker) or the task was lost
                row = {"status": f"error: {type(e).__name__}: {' '.join(str(e).split())[:200]}"}
            if str(row.get("status", "")).startswith("error"):
                out.errors.append(c.key)
            rows[c.key] = row
            log.info(f"case {c.key} ({c.role}): {row.get('status', '?')}")
            stale = True
            out.computed.append(c.key)
            done += 1
            flush()
            if progress:
                progress(done, len(todo), len(out.errors), min(len(todo) - done, _nworkers(client)),
                         time.perf_counter() - t0)
    except KeyboardInterrupt:
        out.interrupted = True
        for fut in futures:
            fut.cancel()
    finally:
        try:
            if stale:
                flush()
        finally:
            if own_client is not None:  # a client and cluster we made; a given client is the caller's
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()
    out.wall_s = time.perf_counter() - t0
    return out


def _nworkers(client) -> int:
    try:
        return max(1, len(client.scheduler_info()["workers"]))
    except Exception:
        return 1

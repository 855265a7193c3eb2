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
the table of cases, rewritten as cases finish (at most every few seconds, so that its cost per case does not grow
with the study) and once at the end; Ctrl-C leaves every finished case intact. The table is also the study's index:
a rerun trusts a finished row whose archive is unchanged on disk (same size and modification time) and opens only
the archives the table does not vouch for.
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
    """Hash of a resolved config and the dedae version, without the keys that only name the run (name, output).

    The version is part of it: an upgraded dedae computes a study's cases afresh instead of taking the archives
    of an older one as its own."""
    from dedae import version

    d = {k: v for k, v in config_data.items() if k not in ("name", "output")}
    text = json.dumps({"config": d, "dedae_version": version.__version__}, sort_keys=True, separators=(",", ":"),
                      default=str)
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


#: the fields of a case's row that come from its archive (row_of); the others are the study's (case, role, the
#: varied keys, the limits, skipped)
ARCHIVE_FIELDS = tuple(name for name, _, _ in COLUMNS
                       if name not in ("case", "role", "short_limit_phi", "long_limit_phi", "skipped"))
_KINDS = {name: kind for name, kind, _ in COLUMNS}


def fingerprint(path: str) -> tuple[int, int] | None:
    """(size, modification time in ns) of a case archive, or None when it is missing. Archives are replaced
    whole (written beside, then renamed), so a changed archive has a changed fingerprint."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (int(st.st_size), int(st.st_mtime_ns))


def write_table(study: Study, rows: list[dict], meta: dict, index: dict | None = None) -> None:
    """study.csv and study.h5 (both atomic: written beside, then renamed).

    ``index`` (case key -> :func:`fingerprint` of its archive when its row was made) goes to study.h5's ``index``
    group: a rerun trusts those rows without opening their archives (:func:`read_index`)."""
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
        if index:
            keys = [k for k in index if index[k] is not None]
            ix = f.create_group("index")
            ix.attrs["description"] = ("the archive of each finished row as it was when the row was made: "
                                       "a rerun trusts the row while size and mtime_ns match")
            ix.create_dataset("case", data=np.asarray(keys, dtype=h5py.string_dtype()))
            ix.create_dataset("size", data=np.asarray([index[k][0] for k in keys], dtype=np.int64))
            ix.create_dataset("mtime_ns", data=np.asarray([index[k][1] for k in keys], dtype=np.int64))

    write_h5_atomic(os.path.join(study.folder, "study.h5"), fill)


def read_index(folder: str) -> dict[str, tuple[dict, tuple[int, int]]]:
    """The rows of a study's table that its index vouches for: case key -> (archive fields of the row, the
    archive's fingerprint when the row was made). Empty when there is no readable table or no index."""
    import h5py

    path = os.path.join(folder, "study.h5")
    try:
        with h5py.File(path, "r") as f:
            if "index" not in f:
                return {}
            ix = f["index"]
            keys = ix["case"].asstr()[...].tolist()
            sizes, mtimes = ix["size"][...].tolist(), ix["mtime_ns"][...].tolist()
            g = f["cases"]
            cases = g["case"].asstr()[...].tolist()
            cols = {c: (g[c].asstr()[...].tolist() if g[c].dtype.kind == "O" else g[c][...].tolist())
                    for c in ARCHIVE_FIELDS if c in g}
    except Exception:  # no table yet, or one a kill left unreadable: every archive is then opened
        return {}
    at = {k: i for i, k in enumerate(cases)}
    out = {}
    for k, size, mtime in zip(keys, sizes, mtimes):
        i = at.get(k)
        if i is None:
            continue
        row = {}
        for c, vals in cols.items():
            v = vals[i]
            row[c] = int(v) if _KINDS[c] == "i" and isinstance(v, float) and math.isfinite(v) else v
        out[k] = (row, (int(size), int(mtime)))
    return out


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
#: default number of times a case whose worker was lost is submitted again before it is recorded as an error
RETRIES = 1
#: default seconds to wait for a scheduler given by address
CONNECT_TIMEOUT_S = 10.0
#: the table is rewritten at most this often, and so that its writes take at most TABLE_SHARE of the wall time
TABLE_MIN_INTERVAL_S = 1.0
TABLE_SHARE = 0.05
#: cases in flight per worker (bounded submission: client and scheduler hold only these)
IN_FLIGHT_PER_WORKER = 4
MIN_IN_FLIGHT = 16


class SchedulerUnreachable(Exception):
    """No dask scheduler answered at ``address`` within ``timeout_s``; nothing was computed or written."""

    def __init__(self, address: str, timeout_s: float, reason: str = ""):
        self.address, self.timeout_s, self.reason = address, timeout_s, reason
        super().__init__(f"no dask scheduler answered at {address} within {timeout_s:g} s"
                         + (f" ({reason})" if reason else ""))


def check_scheduler_address(address: str) -> str:
    """``address`` if it is a usable dask scheduler address (``tcp://host:port``, ``tls://``, ``ws://``,
    ``inproc://``, or ``host:port`` for tcp); else ConfigError naming ``--scheduler``."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port
    from distributed.comm.registry import backends

    allowed = "a dask scheduler address such as tcp://host:8786 (schemes: " + ", ".join(sorted(backends)) + ")"
    text = str(address).strip()
    try:
        scheme, loc = parse_address(text)
    except Exception:
        raise ConfigError("--scheduler", f"'{address}' is not an address", allowed) from None
    if scheme not in backends:
        raise ConfigError("--scheduler", f"'{address}': unknown scheme '{scheme}'", allowed)
    if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
        try:
            host, port = parse_host_port(loc)
        except Exception:
            raise ConfigError("--scheduler", f"'{address}' has no port number", allowed) from None
        if not host or not isinstance(port, int) or not 0 < port < 65536:
            raise ConfigError("--scheduler", f"'{address}': no host, or a port outside 1..65535", allowed)
    elif not loc:
        raise ConfigError("--scheduler", f"'{address}' names no scheduler", allowed)
    return text


@dataclass
class Outcome:
    """What one invocation of a study did."""

    rows: list
    computed: list = field(default_factory=list)  # case keys computed in this invocation
    skipped: list = field(default_factory=list)  # found complete on disk
    errors: list = field(default_factory=list)  # case keys whose run raised or lost its worker (retries spent)
    retried: list = field(default_factory=list)  # case keys submitted again after a lost worker (once per retry)
    interrupted: bool = False
    wall_s: float = 0.0
    resume_s: float = 0.0  # finding the cases already done (the table as index, the rest from their archives)
    opened: int = 0  # archives opened on the client to decide whether their case is done
    startup_s: float = 0.0  # connecting to (or starting) the cluster
    table_writes: int = 0
    table_s: float = 0.0  # time spent writing the table
    dashboard: str | None = None


def find_done(study: Study, retry_failed: bool = False) -> tuple[dict, list, int]:
    """The cases already done: (case key -> row, the cases still to run, archives opened).

    The table's index (:func:`read_index`) is the first source: a final row whose archive has the fingerprint it
    had when the row was made is taken as it is (one ``stat`` per case, no archive opened). Only the archives the
    index does not vouch for (finished after the last table write, or changed since) are opened."""
    index = read_index(study.folder)
    rows, todo, opened = {}, [], 0
    for c in study.cases:
        fp = fingerprint(c.archive)
        if fp is None:  # no archive: nothing to open
            todo.append(c)
            continue
        hit = index.get(c.key)
        if hit is not None and hit[1] == fp:
            row = hit[0]
        else:
            opened += 1
            row = _finished_row(c.archive)
            if row is not None:
                row["_fingerprint"] = fp
        if row is not None and _is_final(str(row["status"]), retry_failed):
            rows[c.key] = {**row, "skipped": 1, "_fingerprint": fp}
        else:
            todo.append(c)
    return rows, todo, opened


class _Table:
    """The study table on disk, rewritten when due: at most every TABLE_MIN_INTERVAL_S and no more often than
    keeps its writes under TABLE_SHARE of the elapsed time (so the cost per finished case does not grow with the
    study), and always at the end. Every write is atomic and complete: a kill leaves the last one."""

    def __init__(self, study: Study, rows: dict, meta: dict, t0: float):
        self.study, self.rows, self.meta, self.t0 = study, rows, meta, t0
        self.last = -math.inf
        self.cost = 0.0
        self.writes = 0
        self.spent = 0.0
        self.stale = False
        self.out_rows: list = []

    def write(self) -> None:
        a = time.perf_counter()
        index = {k: r.get("_fingerprint") for k, r in self.rows.items()}
        rows = {k: {f: v for f, v in r.items() if f != "_fingerprint"} for k, r in self.rows.items()}
        self.out_rows = table(self.study, rows)
        write_table(self.study, self.out_rows, {**self.meta, "wall_s": a - self.t0}, index)
        b = time.perf_counter()
        self.cost, self.last, self.stale = b - a, b, False
        self.writes += 1
        self.spent += self.cost

    def changed(self) -> None:
        self.stale = True
        if time.perf_counter() - self.last >= max(TABLE_MIN_INTERVAL_S, self.cost / TABLE_SHARE):
            self.write()


def _connect(scheduler: str, timeout_s: float):
    from distributed import Client

    address = check_scheduler_address(scheduler)
    try:
        return Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as e:  # refused, unreachable, timed out
        raise SchedulerUnreachable(address, timeout_s, type(e).__name__) from None


def _dashboard(client, timeout_s: float = 2.0) -> str | None:
    """The address of the cluster's dask dashboard, or None when it has none. The scheduler always serves
    HTTP (under the service name "dashboard"); only a dashboard answers at its status page."""
    import urllib.request

    try:
        if "dashboard" not in (client.scheduler_info().get("services") or {}):
            return None
        link = str(client.dashboard_link)
        with urllib.request.urlopen(link, timeout=timeout_s) as r:
            return link if r.status == 200 else None
    except Exception:  # no dashboard (404), or not reachable from here
        return None


def execute(study: Study, client=None, workers: int | None = None, scheduler: str | None = None,
            retry_failed: bool = False, progress=None, provenance: dict | None = None,
            force: bool = False, retries: int = RETRIES, connect_timeout: float = CONNECT_TIMEOUT_S,
            in_flight: int | None = None, announce=None, runner=None) -> Outcome:
    """Run every case not done on disk on a dask.distributed cluster and keep the table up to date.

    ``client``: an existing distributed.Client; else one is made on ``scheduler`` (an address, checked by
    :func:`check_scheduler_address`; no answer within ``connect_timeout`` s is :class:`SchedulerUnreachable`,
    before anything is written) or on a LocalCluster of ``workers`` single-threaded worker processes (default: the
    number of cores). Cases are submitted in a bounded window (``in_flight``, default IN_FLIGHT_PER_WORKER per
    worker, at least MIN_IN_FLIGHT), so client and scheduler hold a few tasks whatever the study's size.
    ``force`` recomputes every case. A case whose worker is lost (killed, preempted) is submitted again up to
    ``retries`` times, then recorded as an error row; a case that raises is an error row at once (run_case turns
    its exception into the row), never retried. On a LocalCluster the scheduler itself does not rerun a lost case
    (its allowed-failures is 0), so ``retries`` is the whole count; a scheduler given by address applies its own
    ``distributed.scheduler.allowed-failures`` first.
    ``progress(done, total, failed, running, elapsed)`` is called as cases finish; ``announce(text)`` is told
    the dashboard's address when the cluster has one. ``runner`` replaces run_case (same arguments and row).
    KeyboardInterrupt cancels the cases still running and returns with ``interrupted`` set, the finished ones
    written."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    t0 = time.perf_counter()
    if retries < 0:
        raise ConfigError("retries", f"{retries}", "an integer >= 0")
    own_cluster = own_client = None
    if client is None and scheduler:  # before anything is written: an unreachable scheduler leaves no trace
        client = own_client = _connect(scheduler, connect_timeout)
    try:
        os.makedirs(os.path.join(study.folder, "cases"), exist_ok=True)
        if force:
            rows, todo, opened = {}, list(study.cases), 0
        else:
            rows, todo, opened = find_done(study, retry_failed)
        out = Outcome(rows=[], skipped=list(rows), opened=opened, resume_s=time.perf_counter() - t0)
        log.info(f"study {study.name}: {len(study.cases)} cases, {len(rows)} already complete, {len(todo)} to run")
        tab = _Table(study, rows, {"cases": len(study.cases), "runs": len(study.runs())}, t0)
        tab.write()
        if not todo:
            out.rows, out.table_writes, out.table_s = tab.out_rows, tab.writes, tab.spent
            out.wall_s = time.perf_counter() - t0
            return out
        t_start = time.perf_counter()
        if client is None:
            n = int(workers or os.cpu_count() or 1)
            # silence_logs CRITICAL: case errors are rows of the table; shutdown chatter after Ctrl-C is noise.
            # allowed-failures 0: a lost worker's case comes back to us at once, and `retries` is the one count;
            # worker-saturation 1: a worker holds only the case it runs, so its death costs no queued neighbour
            # an attempt
            with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                                  "distributed.scheduler.worker-saturation": 1.0}):
                own_cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, worker_dashboard_address=None,
                                           silence_logs=50)
            client = own_client = Client(own_cluster)
        out.startup_s = time.perf_counter() - t_start
        out.dashboard = _dashboard(client)
        if out.dashboard and announce:
            announce(f"dask dashboard: {out.dashboard}")
        _run(study, client, todo, rows, tab, out, progress, provenance, retries, in_flight, runner or run_case,
             as_completed, t0)
    finally:
        if own_client is not None:  # a client and cluster we made; a given client is the caller's
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    out.wall_s = time.perf_counter() - t0
    return out


class _Workers:
    """The cluster's worker count, asked of the scheduler at most every few seconds (a round trip each time)."""

    def __init__(self, client, every_s: float = 5.0):
        self.client, self.every_s, self.at, self.n = client, every_s, -math.inf, 1

    def __call__(self) -> int:
        now = time.perf_counter()
        if now - self.at >= self.every_s:
            try:
                self.n = max(1, len(self.client.scheduler_info()["workers"]))
            except Exception:
                pass
            self.at = now
        return self.n


def _worker_lost(e: BaseException) -> bool:
    """Whether a task's exception says its worker (or the connection to it) was lost, not that the case failed:
    only those are retried (run_case itself turns a case's own exception into an error row)."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    return isinstance(e, (KilledWorker, CancelledError, OSError))


def _run(study, client, todo, rows, tab, out, progress, provenance, retries, in_flight, runner, as_completed, t0):
    """Submit ``todo`` in a bounded window, collect rows as cases finish, resubmit cases of lost workers."""
    prov = dict(provenance or {}, study=study.name, study_file=study.source)
    nworkers = _Workers(client)
    # the quasi-static limits first: they are the slowest cases, and a long case last idles the others
    queue = sorted(todo, key=lambda c: c.role == "run")
    queue.reverse()  # popped from the end
    total = len(todo)
    inflight: dict = {}
    ac = as_completed()

    def submit(c, attempt):
        # cases are pure functions of their config; dask must not dedupe or cache them by argument
        fut = client.submit(runner, c.config, os.path.abspath(c.archive), {**prov, "case": c.key},
                            key=f"dedae-case-{c.key}-{attempt}-{time.time_ns()}", pure=False, retries=0)
        inflight[fut] = (c, attempt)
        ac.add(fut)

    def fill():
        window = in_flight or max(MIN_IN_FLIGHT, IN_FLIGHT_PER_WORKER * nworkers())
        while queue and len(inflight) < window:
            submit(queue.pop(), 0)

    done = 0
    try:
        fill()
        if progress:
            progress(done, total, 0, min(total, nworkers()), time.perf_counter() - t0)
        for fut in ac:
            c, attempt = inflight.pop(fut)
            try:
                row = fut.result()
            except Exception as e:  # the worker died (KilledWorker) or the task was lost, or the runner raised
                if _worker_lost(e) and attempt < retries:
                    out.retried.append(c.key)
                    submit(c, attempt + 1)
                    fut.release()
                    continue
                why = f"worker lost ({attempt + 1} attempt{'s' if attempt else ''})" if _worker_lost(e) else "task"
                row = {"status": f"error: {why}: {type(e).__name__}: {' '.join(str(e).split())[:200]}"}
            fut.release()
            if str(row.get("status", "")).startswith("error"):
                out.errors.append(c.key)
            rows[c.key] = {**row, "_fingerprint": fingerprint(c.archive)}
            log.info(f"case {c.key} ({c.role}): {row.get('status', '?')}")
            out.computed.append(c.key)
            done += 1
            fill()
            tab.changed()
            if progress:
                progress(done, total, len(out.errors), min(total - done, nworkers()), time.perf_counter() - t0)
    except KeyboardInterrupt:
        out.interrupted = True
        for fut in inflight:
            fut.cancel()
    finally:
        try:
            if tab.stale or not out.interrupted:
                tab.write()
        finally:
            out.rows, out.table_writes, out.table_s = tab.out_rows, tab.writes, tab.spent

"""HDF5 result archives: atomic write, full round trip, and the ``dedae info`` summary.

Layout (everything dimensionless; every dataset has ``units`` and ``description`` attributes)::

    /                      attrs: format, format_version, status, name, analysis, config_yaml, dedae_version,
                                  git_commit ("" unless run from a git checkout), created, platform, python,
                                  numpy_version, scipy_version, h5py_version, sksundae_version, solver_steps,
                                  solver_residual_evals, solver_jacobian_evals, solver_wall_s,
                                  solver_linear_solver, solver_extra (JSON), critical (JSON), info (JSON),
                                  provenance_extra (JSON)
    /X        (X)          node coordinates, dimension scale
    /X_mid    (X_mid)      cell midpoints, dimension scale
    /t        (t)          output times, dimension scale (runs in time)
    /phi      (phi)        instead of /t for a quasi-static path: its independent variable, the voltage phi
                           (that analysis has no time; the root attribute ``axis`` names the one present)
    /branch   (branch)     Maxwell branch index, dimension scale (only with dashpot fields)
    /scalars/<name>        (t)                       V, p, phi, pole_stretch, potential, stability  ((phi) on a path)
    /fields/<name>         (t, X) or (t, X_mid)      x, z; l1, l2, sigma1, sigma2, field  (chunked, gzip)
    /fields/<name>         (t, branch, X_mid)        xi1, xi2                             (chunked, gzip)
    /events                attrs: json (the list of Event.as_dict()); table columns over dimension scale
                           /events/event: kind, t, phi
    /curve/<name>          (point)                   V, p, phi, pole_stretch, morse_index, convex, stable, slack
                           (booleans stored as uint8 with attr boolean = 1), dimension scale /curve/point

Reading without dedae: ``h5py.File(path)["fields/x"]`` with its dimension scales, or
``xarray.open_datatree(path, engine="h5netcdf")["fields"]`` (coordinates t, X, X_mid, branch inherited from the root;
``xarray.open_dataset(path, engine="h5netcdf", group="fields")`` gives the same variables without coordinates).

The file is written to a temporary file in the target folder and renamed into place (``os.replace``), so a run
killed at any moment leaves the old archive, none, or the new one; never a partial file under the archive's name.
"""

from __future__ import annotations

import datetime as _dt
import functools
import io
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from dataclasses import asdict
from importlib import metadata
from typing import Any

import numpy as np

from dedae.analyses.result import (AXES, BRANCH_FIELDS, CELL_FIELDS, NODE_FIELDS, SCALAR_META, Curve, Event,
                                   Result, SolverStats, register_archive_writer)
from dedae.io.config import Config, ConfigError, load_config, parse_yaml

__all__ = ["write", "load", "info", "is_archive", "check_replaceable", "ArchiveError", "FORMAT", "FORMAT_VERSION"]

FORMAT = "dedae-archive"
FORMAT_VERSION = 1
UNITS = "dimensionless"
CURVE_META = {
    "V": "balloon volume V/R^3",
    "p": "gauge pressure pR/(mu H)",
    "phi": "voltage Phi/(H sqrt(mu/eps))",
    "pole_stretch": "stretch at the pole",
    "morse_index": "number of negative eigenvalues of the pressure-controlled Hessian K",
    "convex": "meridian profile concave-down everywhere (no bulge)",
    "stable": "Hessian of G (with the gas term under fixed air) positive definite",
    "slack": "some meridional stress sigma1 <= 0 (mesh dependent)",
}
CURVE_BOOL = ("convex", "stable", "slack")
SUMMARY_SCALARS = ("V", "p", "phi", "pole_stretch")


class ArchiveError(OSError):
    """An archive that cannot be read (missing, truncated, corrupt, not HDF5, not dedae's)."""


# ----------------------------------------------------------------------------------------- helpers

def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)


def _dumps(obj) -> str:
    return json.dumps(obj, default=_json_default)


def json_safe(obj):
    """Replace non-finite floats by None (strict JSON) and numpy types by Python ones, recursively."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def dedae_version() -> str:
    try:
        from dedae.version import __version__
        return str(__version__)
    except Exception:  # pragma: no cover
        return _version("dedae")


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The git commit of the dedae source that is running, when it runs from a git checkout (an editable
    install or ``src/`` on the path); ``"<sha>-dirty"`` when tracked files have local changes; ``""`` otherwise
    (an installed wheel, no git). The source file must be tracked by that checkout, so a wheel installed into
    a virtual environment that happens to sit inside some repository reports nothing."""
    here = os.path.dirname(os.path.abspath(__file__))

    def git(*args) -> str:
        return subprocess.run(["git", "-C", here, *args], capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()

    try:
        git("ls-files", "--error-unmatch", os.path.basename(__file__))
        sha = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return ""
    return f"{sha}-dirty" if dirty else sha


def _attr_text(v) -> str:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return str(v)


# ----------------------------------------------------------------------------------------- write

def write(result: Result, path, config=None, provenance_extra: dict | None = None) -> str:
    """Write ``result`` to ``path`` atomically (temporary file in the same folder, then ``os.replace``).

    ``config``: the :class:`~dedae.io.config.Config` of the run or its YAML text (``Config.yaml``); None takes
    ``result.config``. Anything else (a Config's repr, a YAML scalar) is refused with a ValueError, so that the
    archive's ``config_yaml`` can always be rerun. Returns the path written. The folder must exist.
    """
    config_yaml = _config_text(result if config is None else config)
    return write_h5_atomic(path, lambda f: _write_into(f, result, config_yaml, provenance_extra or {}))


def _config_text(config) -> str:
    """The YAML text of a Config, a Result's config, or YAML text that is a mapping ("" when there is none)."""
    if isinstance(config, Result):
        config = config.config
        if config is None:
            return ""
    if isinstance(config, Config):
        return config.yaml
    if not isinstance(config, str):
        raise ValueError(f"config: a {type(config).__name__}; allowed: a dedae Config or its YAML text")
    try:
        data = parse_yaml(config, "config") if config.strip() else {}
    except ConfigError:
        data = None
    if not isinstance(data, dict):
        raise ValueError(f"config: {config[:60]!r} is not the YAML mapping of a config; "
                         "allowed: a dedae Config or its YAML text (Config.yaml)")
    return config


def _save(result: Result, path: str) -> str:
    return write(result, path)


register_archive_writer(_save)  # Result.save (the analyses stage cannot import this one)


def write_h5_atomic(path, fill) -> str:
    """Build an HDF5 file with ``fill(h5py.File)`` in memory and put it at ``path`` atomically."""
    import h5py

    # built in memory, then written with plain file I/O: a full disk is then a clean OSError, not an HDF5
    # library failure half-way through (which leaves HDF5 objects that crash the interpreter at exit)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        fill(f)
    return write_bytes_atomic(path, buf.getvalue())


def write_bytes_atomic(path, data: bytes) -> str:
    """Put ``data`` at ``path``: a temporary file beside it, fsync, ``os.replace``, fsync of the folder."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:  # make the rename durable
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # pragma: no cover (some filesystems refuse fsync on a folder)
        pass
    return path


def _scale(f, name: str, data, description: str, dtype=None):
    ds = f.create_dataset(name, data=np.asarray(data, dtype=dtype or np.float64))
    ds.attrs["units"] = UNITS
    ds.attrs["description"] = description
    ds.make_scale(name.rsplit("/", 1)[-1])
    return ds


def _data(group, name: str, arr: np.ndarray, dims: list, description: str, compress: bool):
    arr = np.asarray(arr)
    kw: dict[str, Any] = {}
    if compress and arr.size > 0 and arr.ndim >= 2:
        row = int(np.prod(arr.shape[1:]))
        kw = dict(chunks=(max(1, min(arr.shape[0], 2 ** 17 // max(row, 1))),) + arr.shape[1:],
                  compression="gzip", compression_opts=4, shuffle=True)
    ds = group.create_dataset(name, data=arr, **kw)
    ds.attrs["units"] = UNITS
    ds.attrs["description"] = description
    for i, scale in enumerate(dims):
        ds.dims[i].attach_scale(scale)
    return ds


def _write_into(f, r: Result, config_yaml: str, extra: dict) -> None:
    import h5py

    s = r.solver if r.solver is not None else SolverStats()
    a = f.attrs
    a["format"] = FORMAT
    a["format_version"] = FORMAT_VERSION
    a["status"] = str(r.status)
    a["name"] = str(r.name)
    a["analysis"] = str(r.analysis)
    a["config_yaml"] = str(config_yaml or "")
    a["dedae_version"] = dedae_version()
    a["git_commit"] = git_commit()  # "" when not run from a checkout
    a["created"] = _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds")
    a["platform"] = platform.platform()
    a["python"] = sys.version.split()[0]
    for mod, dist in (("numpy", "numpy"), ("scipy", "scipy"), ("h5py", "h5py"), ("sksundae", "scikit-sundae")):
        a[f"{mod}_version"] = _version(dist)
    a["solver_steps"] = int(s.steps)
    a["solver_residual_evals"] = int(s.residual_evals)
    a["solver_jacobian_evals"] = int(s.jacobian_evals)
    a["solver_wall_s"] = float(s.wall_s)
    a["solver_linear_solver"] = str(s.linear_solver or "")
    a["solver_extra"] = _dumps(s.extra or {})
    a["critical"] = _dumps(r.critical)
    a["info"] = _dumps(r.info or {})
    a["provenance_extra"] = _dumps(extra)

    X = np.asarray([] if r.X is None else r.X, dtype=np.float64).ravel()
    t = np.asarray([] if r.t is None else r.t, dtype=np.float64).ravel()
    sX = _scale(f, "X", X, "Lagrangian coordinate X of the nodes (0: pole, 1: clamped edge)")
    sXm = _scale(f, "X_mid", 0.5 * (X[1:] + X[:-1]) if X.size else X, "Lagrangian coordinate of the cell midpoints")
    a["axis"] = r.axis
    if r.axis == "phi":  # a quasi-static path: phi is its independent variable and no time exists
        t = np.asarray(r.scalars.get("phi", t), dtype=np.float64).ravel()
    st = _scale(f, r.axis, t, AXES[r.axis])

    g = f.create_group("scalars")
    for name, v in (r.scalars or {}).items():
        _data(g, name, np.asarray(v, dtype=np.float64), [st], SCALAR_META.get(name, name), compress=False)

    g = f.create_group("fields")
    for name, v in (r.nodes or {}).items():
        _data(g, name, np.asarray(v, dtype=np.float64), [st, sX], NODE_FIELDS.get(name, name), compress=True)
    for name, v in (r.cells or {}).items():
        _data(g, name, np.asarray(v, dtype=np.float64), [st, sXm], CELL_FIELDS.get(name, name), compress=True)
    if r.branches:
        nb = int(np.asarray(next(iter(r.branches.values()))).shape[1])
        sb = _scale(f, "branch", np.arange(nb), "index of the Maxwell branch", dtype=np.int64)
        sb.attrs["units"] = "1"
        for name, v in r.branches.items():
            _data(g, name, np.asarray(v, dtype=np.float64), [st, sb, sXm], BRANCH_FIELDS.get(name, name),
                  compress=True)

    g = f.create_group("events")
    evs = [e.as_dict() for e in r.events]
    g.attrs["json"] = _dumps(evs)
    g.attrs["description"] = "events of the run; attribute json holds every event with its kind-specific data"
    se = _scale(g, "event", np.arange(len(evs)), "index of the event", dtype=np.int64)
    se.attrs["units"] = "1"
    kinds = g.create_dataset("kind", data=np.array([e.kind for e in r.events], dtype=object),
                             dtype=h5py.string_dtype())
    kinds.attrs["description"] = "event kind"
    kinds.dims[0].attach_scale(se)
    _data(g, "t", np.array([e.t for e in r.events], dtype=np.float64), [se], "time of the event", compress=False)
    _data(g, "phi", np.array([e.phi for e in r.events], dtype=np.float64), [se], "voltage at the event",
          compress=False)

    if r.curve is not None:
        g = f.create_group("curve")
        g.attrs["description"] = "equilibrium curve, one entry per point"
        cd = asdict(r.curve)
        n = len(np.asarray(cd["V"]))
        sp = _scale(g, "point", np.arange(n), "index of the curve point", dtype=np.int64)
        sp.attrs["units"] = "1"
        for name, v in cd.items():
            v = np.asarray(v)
            if name in CURVE_BOOL:
                ds = _data(g, name, v.astype(np.uint8), [sp], CURVE_META.get(name, name), compress=False)
                ds.attrs["boolean"] = 1
            elif name == "morse_index":
                _data(g, name, v.astype(np.int64), [sp], CURVE_META[name], compress=False)
            else:
                _data(g, name, v.astype(np.float64), [sp], CURVE_META.get(name, name), compress=False)


# ----------------------------------------------------------------------------------------- read

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def is_archive(path) -> bool:
    """True when ``path`` is a file that a run wrote (an HDF5 file whose ``format`` attribute is dedae's run
    archive format): the only kind of existing file a run may replace."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:  # cheap refusal of text files and the like, without HDF5
            if fh.read(len(_HDF5_SIGNATURE)) != _HDF5_SIGNATURE:
                return False
    except OSError:
        return False
    try:
        import h5py

        with h5py.File(path, "r") as f:
            return _attr_text(f.attrs.get("format", "")) == FORMAT
    except Exception:  # truncated or foreign HDF5: not ours to overwrite
        return False


def check_replaceable(path, key: str, protect=()) -> None:
    """Refuse to write a run's archive over a user's file: ``path`` must not exist, or be a dedae run archive
    (which is replaced). ``protect``: paths that must never be the target (the run's own config file).
    Raises :class:`dedae.io.config.ConfigError` naming ``key`` (the option or config key that set the path)."""
    from dedae.io.config import ConfigError

    path = os.fspath(path)
    allowed = "a new file, or an existing dedae archive (which is replaced); move the file away or choose another path"
    if not os.path.lexists(path):
        return
    if os.path.isdir(path):
        raise ConfigError(key, f"'{path}' is a folder", "a path to an .h5 file")
    for other in protect:
        try:
            if other is not None and os.path.samefile(path, os.fspath(other)):
                raise ConfigError(key, f"'{path}' is the run's own config file; it is left as it is", allowed)
        except OSError:
            pass
    if not is_archive(path):
        raise ConfigError(key, f"'{path}' exists and is not a dedae archive; it is left as it is", allowed)



def _open(path):
    import h5py

    path = os.fspath(path)
    if not os.path.exists(path):
        raise ArchiveError(f"{path}: no such archive")
    if os.path.isdir(path):
        raise ArchiveError(f"{path}: is a directory, not an archive")
    try:
        f = h5py.File(path, "r")
    except Exception as e:  # OSError from HDF5 for truncated / non-HDF5 files
        raise ArchiveError(f"{path}: damaged or not a dedae archive ({_reason(e)})") from None
    if _attr_text(f.attrs.get("format", "")) != FORMAT:
        f.close()
        raise ArchiveError(f"{path}: damaged or not a dedae archive (no '{FORMAT}' format attribute)")
    return f


def _reason(e: BaseException) -> str:
    text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return text[:200]


def _guard(path, fn):
    try:
        f = _open(path)
    except ArchiveError:
        raise
    try:
        with f:
            return fn(f)
    except ArchiveError:
        raise
    except Exception as e:
        raise ArchiveError(f"{os.fspath(path)}: damaged or not a dedae archive ({_reason(e)})") from None


def load(path) -> Result:
    """Read an archive back into a :class:`~dedae.result.Result` (full round trip)."""
    return _guard(path, _load)


def _load(f) -> Result:
    a = f.attrs
    X = f["X"][...]
    axis = _axis(f)
    t = f[axis][...]
    scalars = {k: v[...] for k, v in f["scalars"].items()}
    nodes, cells, branches = {}, {}, {}
    for name, ds in f["fields"].items():
        scale = ds.dims[1][0].name.rsplit("/", 1)[-1] if len(ds.dims[1]) else ""
        if ds.ndim == 3:
            branches[name] = ds[...]
        elif scale == "X":
            nodes[name] = ds[...]
        else:
            cells[name] = ds[...]
    events = tuple(_event(d) for d in json.loads(_attr_text(f["events"].attrs["json"])))
    curve = None
    if "curve" in f:
        g = f["curve"]
        kw = {}
        for name in Curve.__dataclass_fields__:
            v = g[name][...]
            kw[name] = v.astype(bool) if name in CURVE_BOOL else v
        curve = Curve(**kw)
    solver = SolverStats(steps=int(a["solver_steps"]), residual_evals=int(a["solver_residual_evals"]),
                         jacobian_evals=int(a["solver_jacobian_evals"]), wall_s=float(a["solver_wall_s"]),
                         linear_solver=_attr_text(a["solver_linear_solver"]),
                         extra=json.loads(_attr_text(a.get("solver_extra", "{}"))))
    return Result(name=_attr_text(a["name"]), analysis=_attr_text(a["analysis"]), status=_attr_text(a["status"]),
                  X=X, t=t, scalars=scalars, nodes=nodes, cells=cells, branches=branches, events=events,
                  curve=curve, critical=json.loads(_attr_text(a.get("critical", "null"))), solver=solver,
                  info=json.loads(_attr_text(a.get("info", "{}"))), axis=axis,
                  config=_config_of(_attr_text(a.get("config_yaml", ""))))


def _axis(f) -> str:
    """The independent variable of an archive: its ``axis`` attribute (archives before it: ``t``)."""
    axis = _attr_text(f.attrs.get("axis", "t"))
    return axis if axis in AXES and axis in f else "t"


def _config_of(text: str):
    """The archive's config, validated again (None when it has none or this version no longer accepts it)."""
    if not text.strip():
        return None
    try:
        return load_config(parse_yaml(text, "config_yaml"))
    except ConfigError:
        return None


def _event(d: dict) -> Event:
    d = dict(d)
    kind, t, phi = d.pop("kind"), d.pop("t"), d.pop("phi")
    return Event(kind=kind, t=float(t), phi=float(phi), data=d)


def info(path) -> dict:
    """The JSON object of ``dedae info ARCHIVE --json`` (docs/cli.md): strict JSON types, NaN as null."""
    return _guard(path, _info)


def _info(f) -> dict:
    a = f.attrs
    axis = _axis(f)
    t = f[axis][...]
    sc = f["scalars"]
    n = len(t)
    timed = axis == "t"  # a quasi-static path has no time: its final and sample times are null
    final = {"t": float(t[-1]) if (n and timed) else float("nan")}
    for k in SUMMARY_SCALARS:
        final[k] = float(sc[k][-1]) if (k in sc and n and sc[k].shape[0] == n) else float("nan")
    samples = {"t": t.tolist() if timed else [None] * n}
    for k in SUMMARY_SCALARS:
        samples[k] = sc[k][...].tolist() if k in sc else []
    curve = None
    if "curve" in f:
        g = f["curve"]
        curve = {}
        for name in Curve.__dataclass_fields__:
            v = g[name][...]
            curve[name] = v.astype(bool).tolist() if name in CURVE_BOOL else v.tolist()
    extra = json.loads(_attr_text(a.get("provenance_extra", "{}")))
    provenance = {
        "dedae_version": _attr_text(a["dedae_version"]),
        "git_commit": _attr_text(a.get("git_commit", "")),
        "created": _attr_text(a["created"]),
        "config_yaml": _attr_text(a["config_yaml"]),
        "platform": _attr_text(a.get("platform", "")),
        "python": _attr_text(a.get("python", "")),
        "packages": {m: _attr_text(a.get(f"{m}_version", "")) for m in ("numpy", "scipy", "h5py", "sksundae")},
    }
    if extra:
        provenance["extra"] = extra
    out = {
        "status": _attr_text(a["status"]),
        "name": _attr_text(a["name"]),
        "analysis": _attr_text(a["analysis"]),
        "axis": axis,
        "final": final,
        "events": json.loads(_attr_text(f["events"].attrs["json"])),
        "critical": json.loads(_attr_text(a.get("critical", "null"))),
        "samples": samples,
        "curve": curve,
        "solver": {"steps": int(a["solver_steps"]), "residual_evals": int(a["solver_residual_evals"]),
                   "jacobian_evals": int(a["solver_jacobian_evals"]), "wall_s": float(a["solver_wall_s"]),
                   "linear_solver": _attr_text(a.get("solver_linear_solver", ""))},
        "provenance": provenance,
    }
    extrapolation = json.loads(_attr_text(a.get("info", "{}"))).get("extrapolation")
    if extrapolation is not None:  # numerics.extrapolation: how the run's numbers were combined
        out["extrapolation"] = extrapolation
    return json_safe(out)

"""YAML scene configuration: defaults, validation, ``--set`` overrides.

Everything is checked here, before any computation. A problem raises :class:`ConfigError` whose text is one line,
``<key>: <what is wrong>; allowed: <what>`` (the CLI prefixes ``dedae: error: ``).

>>> cfg = load_config({"voltage": {"phi": 0.12}}, ["air.chamber_volume=275"])
>>> cfg.get("air.chamber_volume"), cfg.get("voltage.phi"), cfg.name
(275.0, 0.12, 'run')
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import yaml

from dedae.discrete.grid import GRADING, STATIC_GRADING
from dedae.io.scenes import resolve_file

__all__ = ["DEFAULTS", "SCHEMA", "Key", "Config", "ConfigError", "load_config", "parse_yaml", "dump_yaml"]

#: Every config key with its default (docs/config.md lists them all).
DEFAULTS: dict[str, Any] = {
    "name": None,  # file stem (or "run" for a mapping)
    "analysis": "transient",
    "material": {"jlim": 270.0, "k": 0.5, "branches": None},
    "air": {
        "control": "fixed",
        "p0": 1.9,
        "chamber_volume": 525.0,
        "p_atm": 100.0,
        "pressure": None,  # null: p0
        "adiabatic_exponent": 1.0,  # 1 = isothermal
    },
    "voltage": {"program": "constant", "phi": 0.0, "rate": 1.0, "table": None, "phi_end": None},
    "curve": {"limit": "short", "p_max": 2.5, "V_max": 150.0, "points": 400},
    "time": {"t_end": 10.0, "outputs": 200},
    "numerics": {
        "cells": 100,
        "rtol": 1e-6,
        "atol": 1e-8,
        "grid": "graded",
        "grading": None,  # null: by analysis (_resolve_grading)
        "linear_solver": "auto",
        "accuracy": None,
        "extrapolation": "none",
        "max_steps": 200000,
    },
    "events": {
        "snap_through": "jump",
        "hoop_compression": "record",
        "breakdown_field": None,
        "gent_lock": "stop",
        "gent_lock_fraction": 0.98,
        "runaway_V": 1000.0,
        "critical": "record",  # ramps: "stop" ends the run once its critical voltage is known
        "verify_snaps": False,
    },
    "output": {"archive": None, "flush_seconds": 5.0},
}

DEFAULT_NAME = "run"
#: phi^2 is the Maxwell stress in units of mu: past phi ~ 1 no membrane holds (pull-in of a flat sheet is ~0.7),
#: and a switch-on to a huge phi would crawl there in small continuation steps
PHI_MAX = 10.0
PHI_ALLOWED = f"a number in [0, {PHI_MAX:g}] (phi^2 is the Maxwell stress over mu; a flat sheet pulls in near 0.7)"
MAX_CELLS = 20000


class ConfigError(ValueError):
    """Invalid input. ``str(err)`` is ``<key>: <problem>; allowed: <allowed>``."""

    def __init__(self, key: str, problem: str, allowed: str):
        self.key, self.problem, self.allowed = key, problem, allowed
        super().__init__(f"{key}: {problem}; allowed: {allowed}")


# --------------------------------------------------------------------------------------------- YAML

class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-6`` (YAML 1.2 floats) as a number, not a string."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def parse_yaml(text: str, where: str = "config") -> Any:
    """Parse YAML text (safe, 1e-6 is a float); malformed text is a ConfigError naming ``where``."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        pos = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(where, f"malformed YAML{pos} ({what})", "a YAML mapping of config keys") from None


class _Dumper(yaml.SafeDumper):
    """Block style for sections, flow style for short lists of numbers ([t, phi] pairs, output times)."""


def _represent_list(dumper, data):
    scalars = all(not isinstance(v, (dict, list)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=scalars)


_Dumper.add_representer(list, _represent_list)


def dump_yaml(data: Mapping) -> str:
    return yaml.dump(_plain(data), Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=100)


def _plain(obj):
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


# --------------------------------------------------------------------------------------------- Config

@dataclass(frozen=True, eq=False)
class Config:
    """A validated, fully resolved configuration."""

    data: dict
    yaml: str
    name: str
    source: str | None = None
    overrides: tuple = field(default_factory=tuple)
    #: dotted keys the user set (in the file or mapping, or by ``--set``), as opposed to defaults; lets
    #: ``numerics.accuracy`` pick N and rtol without overriding an explicit ``numerics.cells``/``rtol``
    explicit: frozenset = field(default_factory=frozenset)

    def is_explicit(self, key: str) -> bool:
        """True when ``key`` (or a section above it) was given by the user rather than defaulted."""
        return _given_in(self.explicit, key)

    def get(self, key: str, default: Any = KeyError):
        node: Any = self.data
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                if default is KeyError:
                    raise KeyError(key)
                return default
            node = node[part]
        return node

    def __getitem__(self, key: str):
        return self.get(key)

    def to_dict(self) -> dict:
        return copy.deepcopy(self.data)


def load_config(path_or_mapping, overrides: Iterable = ()) -> Config:
    """Load, merge with :data:`DEFAULTS`, apply ``overrides`` and validate.

    ``path_or_mapping``: a YAML file path, the name of a shipped scene (``dedae scenes``), a mapping of
    (possibly partial) config keys, or a :class:`Config`.
    ``overrides``: ``"a.b=value"`` strings (value parsed as YAML) or ``(key, value)`` pairs.
    """
    source = None
    if isinstance(path_or_mapping, Config):
        raw = copy.deepcopy(path_or_mapping.data)
        source, stem = path_or_mapping.source, path_or_mapping.name
        explicit = set(path_or_mapping.explicit)  # its data is resolved: only what its user set counts
    elif isinstance(path_or_mapping, Mapping):
        raw = copy.deepcopy(dict(path_or_mapping))
        stem = DEFAULT_NAME
        explicit = set(_given(raw))
    elif isinstance(path_or_mapping, (str, os.PathLike)):
        p = resolve_file(path_or_mapping)  # a path that exists, else a shipped scene of that name
        source, stem = str(p), p.stem
        raw = read_file(p)
        explicit = set(_given(raw))
    else:
        raise ConfigError("config", f"cannot use a {type(path_or_mapping).__name__} as a config",
                          "a YAML file path or a mapping")

    overrides = tuple(overrides)
    for item in overrides:
        key, value = _parse_override(item)
        _set_path(raw, key, value)
        explicit.add(key)

    data = _resolve(raw, stem)
    _resolve_accuracy(data, explicit)
    _resolve_grading(data)
    return Config(data=data, yaml=dump_yaml(data), name=data["name"], source=source, overrides=overrides,
                  explicit=frozenset(explicit))


def _given_in(explicit, key: str) -> bool:
    """``key`` or a section above it is among the explicitly given paths."""
    parts = key.split(".")
    return any(".".join(parts[: i + 1]) in explicit for i in range(len(parts)))


def _resolve_accuracy(data: dict, explicit: set) -> None:
    """numerics.accuracy picks cells, rtol and atol where the user set none of them (an explicit key wins);
    written into the data, so the resolved config (archive, sweep case) states the numerics that ran."""
    from dedae.io.accuracy import accuracy_settings

    num = data["numerics"]
    acc = num["accuracy"]
    dashpots = float(data["material"]["k"]) < 1.0  # k = 1: hyperelastic, no branch
    picked = accuracy_settings(float(acc), data["analysis"], dashpots) if acc is not None else None
    for key in ("cells", "rtol", "atol", "extrapolation"):
        if not _given_in(explicit, f"numerics.{key}"):
            num[key] = getattr(picked, key) if picked is not None else DEFAULTS["numerics"][key]


def _resolve_grading(data: dict) -> None:
    """numerics.grading null: STATIC_GRADING for p-V curves, GRADING for runs in time (docs/numerics.md, Grid);
    written into the data, so the resolved config states the grid that ran."""
    num = data["numerics"]
    if num["grading"] is None:
        num["grading"] = STATIC_GRADING if data["analysis"] == "curve" else GRADING


def _given(raw, schema=DEFAULTS, prefix="") -> list[str]:
    """Dotted paths of the values present in a raw (user) mapping; a null section sets nothing."""
    out = []
    if not isinstance(raw, Mapping):
        return out
    for k, v in raw.items():
        path = f"{prefix}{k}"
        sub = schema.get(k) if isinstance(schema, dict) and isinstance(k, str) else None
        if isinstance(sub, dict):
            if isinstance(v, Mapping):
                out.extend(_given(v, sub, path + "."))
            elif v is not None:
                out.append(path)  # not a section: _merge reports it
        else:
            out.append(path)
    return out


def read_file(p: Path, kind: str = "config", mapping: str = "a YAML mapping of config keys") -> dict:
    """A YAML file's top-level mapping; every way it can be unusable is one ConfigError naming the file.
    ``kind`` and ``mapping`` word the allowed value (a config file, a study file, ...)."""
    key = str(p)
    allowed = f"a readable YAML {kind} file"
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(key, "no such file or shipped scene",
                          allowed + " or a name listed by 'dedae scenes'") from None
    except IsADirectoryError:
        raise ConfigError(key, "is a directory", allowed) from None
    except UnicodeDecodeError:
        raise ConfigError(key, "not UTF-8 text", allowed) from None
    except OSError as e:
        raise ConfigError(key, f"cannot read ({e.strerror or e})", allowed) from None
    raw = parse_yaml(text, key)
    if raw is None:
        example = " (e.g. 'voltage: {phi: 0.12}')" if kind == "config" else ""
        raise ConfigError(key, f"empty {kind} file", mapping + example)
    if not isinstance(raw, dict):
        raise ConfigError(key, f"top level is a {_tname(raw)}, not a mapping", mapping)
    return raw


def _parse_override(item) -> tuple[str, Any]:
    if isinstance(item, tuple) and len(item) == 2:
        key, value = item
    elif isinstance(item, str):
        key, sep, text = item.partition("=")
        if not sep:
            raise ConfigError("--set", f"'{item}' has no '='", "KEY=VALUE, e.g. voltage.phi=0.12")
        key = key.strip()
        try:
            value = parse_yaml(text, key) if text.strip() else None
        except ConfigError as e:
            raise ConfigError(key or "--set", "--set value: " + e.problem, "a YAML value, e.g. 0.12, [1, 2], null")

    else:
        raise ConfigError("--set", f"cannot use {item!r} as an override", "KEY=VALUE strings")
    if not key or any(not part for part in key.split(".")):
        raise ConfigError("--set", f"'{key}' is not a key", "KEY=VALUE with a dotted key, e.g. voltage.phi=0.12")
    return key, value


def _set_path(raw: dict, key: str, value) -> None:
    parts = key.split(".")
    schema = DEFAULTS
    for i, part in enumerate(parts[:-1]):  # a value is not a section, whatever the file says
        if not isinstance(schema, dict) or part not in schema:
            break
        schema = schema[part]
        if not isinstance(schema, dict):
            sub = ".".join(parts[: i + 1])
            raise ConfigError(key, f"{sub} is a value, not a section", f"keys of sections: {_sections()}")
    node = raw
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        elif not isinstance(nxt, dict):
            sub = ".".join(parts[: i + 1])
            raise ConfigError(key, f"{sub} is a value, not a section", f"keys of sections: {_sections()}")
        node = nxt
    node[parts[-1]] = value


# --------------------------------------------------------------------------------------------- checks

def _tname(v) -> str:
    return {dict: "mapping", list: "list", str: "string", bool: "boolean", type(None): "null",
            int: "number", float: "number"}.get(
        type(v), type(v).__name__)


def _show(v) -> str:
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, float) and math.isfinite(v):
        return repr(v)
    return repr(v) if not isinstance(v, (dict, list)) else _tname(v)


def _key_text(path) -> str:
    """A key as the error line shows it: quoted when it is empty, has blanks or unprintable characters."""
    text = str(path)
    if text and text.isprintable() and not any(c.isspace() or c in ";'\"" for c in text):
        return text
    return repr(text)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(key, v, allowed, lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
    if integer:
        if isinstance(v, float) and math.isfinite(v) and v.is_integer():
            v = int(v)
        if not isinstance(v, int) or isinstance(v, bool):
            raise ConfigError(key, f"{_show(v)} is not an integer" if not isinstance(v, (dict, list))
                              else f"a {_tname(v)} is not an integer", allowed)
    else:
        if not _is_number(v):
            raise ConfigError(key, f"{_show(v)} is not a number" if not isinstance(v, (dict, list))
                              else f"a {_tname(v)} is not a number", allowed)
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(key, f"{v} is not a finite number", allowed)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ConfigError(key, f"{_show(v)} is out of range", allowed)
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ConfigError(key, f"{_show(v)} is out of range", allowed)
    return v


def num(lo=None, hi=None, lo_open=False, hi_open=False, allowed="", nullable=False, integer=False):
    def check(key, v, data=None):
        if v is None and nullable:
            return None
        return _number(key, v, allowed + (" or null" if nullable else ""), lo, hi, lo_open, hi_open, integer)
    check.allowed = allowed + (" or null" if nullable else "")
    return check


def choice(*options):
    allowed = " | ".join(options)

    def check(key, v, data=None):
        if not isinstance(v, str) or v not in options:
            hint = ""
            if isinstance(v, str):
                close = difflib.get_close_matches(v, options, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ConfigError(key, f"{_show(v)} is not an option{hint}", allowed)
        return v
    check.allowed = allowed
    check.options = options
    return check


def flag(key, v, data=None):
    """A yes/no key: YAML's true or false, nothing else (not 0/1, not the string 'true')."""
    if not isinstance(v, bool):
        raise ConfigError(key, f"{_show(v)} is not true or false", flag.allowed)
    return v


flag.allowed = "true | false"


def _name(key, v, data=None):
    allowed = "a non-empty name without '/' (used for the archive file name)"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = str(v)
    if not isinstance(v, str) or not v.strip() or "/" in v or "\\" in v or v in (".", "..") or "\0" in v:
        raise ConfigError(key, f"{_show(v)} is not a usable name", allowed)
    return v


def _archive(key, v, data=None):
    if v is None:
        return None
    if not isinstance(v, str) or not v.strip() or "\0" in v:
        raise ConfigError(key, f"{_show(v)} is not a file path", "a path to an .h5 file, or null for outputs/<name>.h5")
    return v


def _branches(key, v, data=None):
    allowed = "null or a list of {share: (0, 1], jlim: > 3, tau: > 0}"
    if v is None:
        return None
    if not isinstance(v, list):
        raise ConfigError(key, f"a {_tname(v)} is not a list of branches", allowed)
    out = []
    checks = {"share": num(0, 1, lo_open=True, allowed="a number in (0, 1]"),
              "jlim": num(3, lo_open=True, allowed="a number > 3"),
              "tau": num(0, lo_open=True, allowed="a number > 0")}
    for i, b in enumerate(v):
        bkey = f"{key}[{i}]"
        if not isinstance(b, dict):
            raise ConfigError(bkey, f"a {_tname(b)} is not a branch", "a mapping {share, jlim, tau}")
        for k in b:
            if k not in checks:
                close = difflib.get_close_matches(str(k), list(checks), n=1)
                hint = f" (did you mean {bkey}.{close[0]}?)" if close else ""
                raise ConfigError(_key_text(f"{bkey}.{k}"), f"unknown key{hint}", "share, jlim, tau")
        entry = {}
        for k, check in checks.items():
            if k not in b:
                raise ConfigError(f"{bkey}.{k}", "missing", check.allowed)
            entry[k] = check(f"{bkey}.{k}", b[k])
        out.append(entry)
    return out


def _table(key, v, data=None):
    allowed = f"a list of [t, phi] pairs with strictly increasing t >= 0 and 0 <= phi <= {PHI_MAX:g}"
    if v is None:
        return None
    if not isinstance(v, list) or not v:
        raise ConfigError(key, "not a list of pairs" if not isinstance(v, list) else "empty table", allowed)
    out = []
    for i, row in enumerate(v):
        rkey = f"{key}[{i}]"
        if not isinstance(row, list) or len(row) != 2:
            raise ConfigError(rkey, f"{_show(row) if not isinstance(row, list) else 'a list of ' + str(len(row))}"
                              " is not a [t, phi] pair", allowed)
        t = _number(rkey, row[0], allowed, lo=0)
        phi = _number(rkey, row[1], allowed, lo=0, hi=PHI_MAX)
        if out and t <= out[-1][0]:
            raise ConfigError(rkey, f"time {t!r} does not increase (previous {out[-1][0]!r})", allowed)
        out.append([t, phi])
    return out


def _outputs(key, v, data=None):
    allowed = "an integer >= 2 (uniform from 0 to time.t_end) or a list of increasing times in [0, time.t_end]"
    if isinstance(v, list):
        if not v:
            raise ConfigError(key, "empty list", allowed)
        out = []
        for i, t in enumerate(v):
            tk = f"{key}[{i}]"
            t = _number(tk, t, allowed, lo=0)
            if out and t <= out[-1]:
                raise ConfigError(tk, f"time {t!r} does not increase (previous {out[-1]!r})", allowed)
            out.append(t)
        return out
    return _number(key, v, allowed, lo=2, hi=10_000_000, integer=True)


def _pos(allowed="a number > 0", nullable=False):
    return num(0, lo_open=True, allowed=allowed, nullable=nullable)


_name.allowed = "a non-empty name without '/' (used for the archive file name)"
_archive.allowed = "a path to an .h5 file, or null for outputs/<name>.h5"
_branches.allowed = "null or a list of {share: (0, 1], jlim: > 3, tau: > 0}"
_table.allowed = f"null or a list of [t, phi] pairs with strictly increasing t >= 0 and 0 <= phi <= {PHI_MAX:g}"
_outputs.allowed = "an integer >= 2 (uniform from 0 to time.t_end) or a list of increasing times in [0, time.t_end]"


# Units of the dimensionless variables (R: undeformed radius, H: undeformed thickness, mu: shear modulus,
# eps: permittivity, t_v: the paper's viscous time eta / ((1 - k) mu), eq. 2.14).
PRESSURE, VOLUME, VOLTAGE, TIME = "mu H / R", "R^3", "H sqrt(mu/eps)", "t_v"
NONE = "1"


@dataclass(frozen=True)
class Key:
    """One config key of the schema: its check, unit and meaning (the config reference, docs/config.md, is
    generated from these and :data:`DEFAULTS`, so it cannot drift from what the code accepts)."""

    check: Callable
    unit: str
    description: str

    @property
    def allowed(self) -> str:
        return getattr(self.check, "allowed", "")


#: dotted key -> Key (check(key, value) -> normalised value, unit, description); the order is the reference's
SCHEMA: dict[str, Key] = {
    "name": Key(_name, "-", "scene name; names the archive outputs/<name>.h5 (default: the config file's stem, or "
                            "'run' for a mapping)"),
    "analysis": Key(choice("transient", "quasistatic", "curve"), "-",
                    "transient: the viscoelastic balloon in time (the DAE on IDA); quasistatic: a voltage path of "
                    "equilibria without time (hyperelastic or frozen dashpots), with jumps at folds; curve: the "
                    "p-V equilibrium curve at fixed phi, with stability"),
    "material.jlim": Key(num(3, lo_open=True, allowed="a number > 3"), NONE,
                         "Gent limit Jlim of the springs (paper eq. 2.8)"),
    "material.k": Key(num(0, 1, allowed="a number in [0, 1]"), NONE,
                      "share of the equilibrium spring alpha; 1 - k goes to the Maxwell branch (eq. 2.8); "
                      "k = 1 is the hyperelastic membrane"),
    "material.branches": Key(_branches, "share 1, jlim 1, tau t_v",
                             "Maxwell branches {share, jlim, tau} replacing the one branch implied by k; shares "
                             "must sum to 1 - k; tau is the branch's relaxation time"),
    "air.control": Key(choice("fixed", "pressure"), "-",
                       "fixed: a fixed amount of air in balloon and chamber (gas law, eq. 2.19); pressure: the "
                       "pressure is held"),
    "air.p0": Key(_pos(), PRESSURE, "gauge pressure of the instantaneous inflation at t = 0 (phi = 0, xi = 1)"),
    "air.chamber_volume": Key(num(1e-3, allowed="a number >= 1e-3 (in R^3; the bulge itself is of order 1)"),
                              VOLUME, "chamber volume Vc under the membrane (eq. 2.19)"),
    "air.p_atm": Key(num(0, 1e6, lo_open=True,
                         allowed="a number in (0, 1e6] (the atmosphere in units of mu H / R; 100 in the paper)"),
                     PRESSURE, "atmospheric pressure p_atm (eq. 2.19)"),
    "air.pressure": Key(_pos("a number > 0 (null: air.p0)", nullable=True), PRESSURE,
                        "under air.control: pressure, the held gauge pressure (null: air.p0)"),
    "air.adiabatic_exponent": Key(num(1, 5, allowed="a number in [1, 5] (1: isothermal, 1.4: adiabatic air)"),
                                  NONE, "exponent kappa of (p + p_atm)(V + Vc)^kappa = const; 1 is the paper's "
                                        "isothermal gas law (eq. 2.19)"),
    "voltage.program": Key(choice("constant", "ramp", "table"), "-",
                           "constant: voltage.phi applied at t = 0+ and held; ramp: phi = voltage.rate t (up to "
                           "voltage.phi_end); table: piecewise linear through voltage.table"),
    "voltage.phi": Key(num(0, PHI_MAX, allowed=PHI_ALLOWED), VOLTAGE, "the constant voltage phi"),
    "voltage.rate": Key(_pos(), VOLTAGE + " / t_v", "ramp rate K of phi = K t"),
    "voltage.table": Key(_table, "t: t_v, phi: " + VOLTAGE, "[[t, phi], ...] for voltage.program: table"),
    "voltage.phi_end": Key(num(0, PHI_MAX, allowed=PHI_ALLOWED, nullable=True), VOLTAGE,
                           "a ramp stops rising at this voltage (null: it rises until time.t_end)"),
    "curve.limit": Key(choice("short", "long"), "-",
                       "which elastic limit a curve or quasistatic path uses: short (xi = 1, the instant response) "
                       "or long (xi = l, the relaxed response)"),
    "curve.p_max": Key(_pos(), PRESSURE, "a traced curve ends above this pressure"),
    "curve.V_max": Key(_pos(), VOLUME, "a traced curve ends above this volume"),
    "curve.points": Key(num(2, 10_000_000, allowed="an integer >= 2", integer=True), NONE,
                        "states a traced curve stores, equally spaced in arclength (its pressure folds are "
                        "added at their solved-for places)"),
    "time.t_end": Key(_pos(), TIME, "end of a transient run"),
    "time.outputs": Key(_outputs, "count, or times in t_v",
                        "stored output times: a count (uniform from 0 to time.t_end, both included) or a list of "
                        "times; event instants are stored in addition"),
    "numerics.cells": Key(num(4, MAX_CELLS, allowed=f"an integer in [4, {MAX_CELLS}]", integer=True), NONE,
                          "N, the cells in X (second-order finite differences; picked by numerics.accuracy when "
                          "that is set and cells is not)"),
    "numerics.rtol": Key(num(0, 0.1, lo_open=True, hi_open=True, allowed="a number in (0, 0.1)"), NONE,
                         "IDA's relative tolerance"),
    "numerics.atol": Key(_pos(), NONE, "IDA's absolute tolerance (the states are of order 1)"),
    "numerics.grid": Key(choice("graded", "uniform"), "-", "cells in X: graded towards the pole, or uniform"),
    "numerics.grading": Key(num(0, allowed="a number >= 0 (0: uniform)", nullable=True), NONE,
                            "pole refinement g of the graded grid: the edge cell is e^g times the pole cell "
                            f"(null: {STATIC_GRADING:g} for analysis: curve, whose localised pole states need it, "
                            f"{GRADING:g} for runs in time; resolved when the config is loaded)"),
    "numerics.linear_solver": Key(choice("auto", "sparse", "dense", "band"), "-",
                                  "IDA's linear solver: sparse (SuperLU_MT, O(N) memory), dense or band; auto: "
                                  "dense up to 330 states (80 cells of one branch), sparse above"),
    "numerics.accuracy": Key(num(0, 0.1, lo_open=True, hi_open=True, allowed="a number in (0, 0.1)",
                                 nullable=True), NONE,
                             "a requested relative error in V: picks numerics.cells, rtol and atol where those "
                             "are not set explicitly, from the measured error model of runs in time or, for "
                             "analysis: curve, of the curves' grid (null: the keys' own defaults)"),
    "numerics.extrapolation": Key(choice("none", "richardson"), "-",
                                  "richardson: a run in time on numerics.cells and on twice as many cells, its V, "
                                  "p, pole stretch, potential and event instants extrapolated to fourth order in "
                                  "1/N (fields from the finer grid); picked by numerics.accuracy where that is "
                                  "cheaper"),
    "numerics.max_steps": Key(num(1, allowed="an integer > 0", integer=True), NONE,
                              "a transient run taking more IDA steps ends 'failed'"),
    "events.snap_through": Key(choice("jump", "stop"), "-",
                               "at a fold: jump (land on the stable state of lower potential and go on) or stop"),
    "events.hoop_compression": Key(choice("record", "stop"), "-",
                                   "the hoop stress sigma2 turning compressive somewhere (wrinkling onset): "
                                   "record or stop"),
    "events.breakdown_field": Key(_pos("a number > 0", nullable=True), "sqrt(mu/eps)",
                                  "a true field E = phi l1 l2 (phi over the deformed thickness) above this "
                                  "anywhere ends the run (null: none)"),
    "events.gent_lock": Key(choice("stop", "record"), "-",
                            "reaching events.gent_lock_fraction of the Gent limit: stop or record"),
    "events.gent_lock_fraction": Key(num(0, 1, lo_open=True, hi_open=True, allowed="a number in (0, 1)"), NONE,
                                     "the fraction I/Jlim that counts as the Gent lock"),
    "events.runaway_V": Key(_pos(), VOLUME,
                            "a snap or inflation with no stable landing below this volume is a runaway"),
    "events.critical": Key(choice("record", "stop"), "-",
                           "ramps: stop ends the run once its critical voltage is settled (a snap, or a growth "
                           "episode past its peak)"),
    "events.verify_snaps": Key(flag, "-",
                               "verify every snap-through: trace the equilibrium curve at the fold's frozen "
                               "dashpots through the fold and check that the landing is the next stable state on "
                               "it (or, where the curve has none, that the descent to it never raises the "
                               "potential); the verdict is in the event's data (verified, verify_*). Costs a "
                               "continuation per snap"),
    "output.archive": Key(_archive, "-", "the HDF5 archive's path (null: outputs/<name>.h5); an existing dedae "
                                         "archive there is replaced, any other file is refused"),
    "output.flush_seconds": Key(_pos(), "s (wall clock)", "a long run writes its archive at most this often, "
                                                          "status 'interrupted', so a killed run keeps its work"),
}

#: dotted key -> check(key, value) -> normalised value
CHECKS: dict[str, Callable] = {key: k.check for key, k in SCHEMA.items()}


def _all_paths(tree=DEFAULTS, prefix="") -> list[str]:
    out = []
    for k, v in tree.items():
        path = prefix + k
        out.append(path)
        if isinstance(v, dict):
            out.extend(_all_paths(v, path + "."))
    return out


def _sections() -> str:
    return ", ".join(k for k, v in DEFAULTS.items() if isinstance(v, dict))


def _suggest(path: str) -> str:
    known = _all_paths()
    leaf = path.rsplit(".", 1)[-1]
    close = [p for p in known if p != path and p.rsplit(".", 1)[-1] == leaf]  # right leaf, wrong section
    if not close:
        close = difflib.get_close_matches(path, known, n=1, cutoff=0.6)
    if not close:
        leaves = {p.rsplit(".", 1)[-1]: p for p in known if "." in p}
        near = difflib.get_close_matches(leaf, list(leaves), n=1, cutoff=0.75)
        close = [leaves[near[0]]] if near else []
    return f" (did you mean {close[0]}?)" if close else ""


def _resolve(raw: dict, stem: str) -> dict:
    if not isinstance(raw, dict):
        raise ConfigError("config", f"top level is a {_tname(raw)}, not a mapping", "a YAML mapping of config keys")
    data = copy.deepcopy(DEFAULTS)
    _merge(data, raw, DEFAULTS, "")
    out: dict[str, Any] = copy.deepcopy(DEFAULTS)
    for path, check in CHECKS.items():
        value = _get(data, path)
        if path == "name" and value is None:
            value = stem
        _put(out, path, check(path, value, data))
    _consistency(out)
    if out["output"]["archive"] is None:
        out["output"]["archive"] = f"outputs/{out['name']}.h5"
    return out


def _merge(dst: dict, src: dict, schema: dict, prefix: str) -> None:
    for k, v in src.items():
        path = f"{prefix}{k}"
        if not isinstance(k, str) or k not in schema:
            here = ", ".join(prefix + s for s in schema)
            raise ConfigError(_key_text(path), f"unknown key{_suggest(str(path))}", here)
        if isinstance(schema[k], dict):
            if v is None:
                continue
            if not isinstance(v, dict):
                raise ConfigError(path, f"a {_tname(v)} is not a section",
                                  f"a mapping of {', '.join(schema[k])}")
            _merge(dst[k], v, schema[k], path + ".")
        else:
            dst[k] = v


def _get(d, path):
    for part in path.split("."):
        d = d[part]
    return d


def _put(d, path, value):
    parts = path.split(".")
    for part in parts[:-1]:
        d = d[part]
    d[parts[-1]] = value


def _consistency(d: dict) -> None:
    mat, volt, time = d["material"], d["voltage"], d["time"]
    if mat["branches"] is not None:
        total = sum(b["share"] for b in mat["branches"])
        if abs(total + mat["k"] - 1.0) > 1e-9:
            raise ConfigError(
                "material.branches",
                f"shares sum to {total:.12g} but 1 - material.k = {1.0 - mat['k']:.12g}",
                "branch shares summing to 1 - material.k (material.k is the equilibrium share)")
    if d["analysis"] in ("quasistatic", "curve") and d["curve"]["limit"] == "long" and mat["k"] == 0:
        raise ConfigError("material.k", "0 leaves no equilibrium spring: the long-time limit (curve.limit: long) "
                          "is a fluid with no equilibrium", "material.k > 0 for curve.limit long (or curve.limit "
                          "short, or analysis transient)")
    if d["analysis"] == "quasistatic" and any(b["jlim"] != mat["jlim"] for b in mat["branches"] or ()):
        raise ConfigError("material.branches", "a branch with its own jlim keeps dashpot states, which a "
                          "quasistatic path has not", "branches with jlim = material.jlim, or analysis transient")
    if d["numerics"]["extrapolation"] != "none" and d["analysis"] != "transient":
        raise ConfigError("numerics.extrapolation", f"{d['numerics']['extrapolation']!r} applies to runs in time, "
                          f"not to analysis {d['analysis']}", "none, or analysis transient")
    if volt["program"] == "table" and volt["table"] is None:
        raise ConfigError("voltage.table", "missing, but voltage.program is 'table'",
                          f"a list of [t, phi] pairs with strictly increasing t >= 0 and 0 <= phi <= {PHI_MAX:g}")
    outs = time["outputs"]
    if isinstance(outs, list) and outs[-1] > time["t_end"] * (1 + 1e-12):
        raise ConfigError("time.outputs", f"time {outs[-1]!r} is after time.t_end = {time['t_end']!r}",
                          "a list of increasing times in [0, time.t_end]")

"""Bad input, property-based (issue #7): mutated configs never give a traceback.

Every mutation of a valid, tiny config (wrong types, out of range, missing and extra keys, NaN/inf, huge
numbers, unicode, empty files, non-mapping YAML, malformed text, bytes that are not UTF-8) ends in one of:
* a valid Config (its YAML echo loads back to the same data), or a ConfigError whose text is one line
  ``<key>: <problem>; allowed: <what>`` naming the mutated key (or the key it must agree with);
* through ``dedae run``: exit 0, 1 or 2; exit 2 is one ``dedae: error: `` line naming the key, nothing written;
  exit 0/1 leave a readable archive with an honest status.
``python -m pytest tests/test_config_fuzz.py --hypothesis-show-statistics`` prints how many inputs ran.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import io
import math
import os
import re
import sys
import tempfile
import types

import pytest
import yaml
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from dedae.io import archive
from dedae import cli
from dedae.io.config import Config, ConfigError, DEFAULTS, load_config

from _io_synthetic import leaf_keys, make_result

LINE = re.compile(r"^(?P<key>'(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\"|[^\s;'\"]+): (?P<what>[^\n]+); "
                  r"allowed: (?P<allowed>[^\n]+)$")
HONEST = re.compile(r"^(complete|interrupted|stopped: \S.*|failed: \S.*)$")
TINY = {"numerics": {"cells": 10}, "time": {"t_end": 0.05, "outputs": 3}, "voltage": {"phi": 0.05}}


LEAVES = sorted(leaf_keys(DEFAULTS))
SECTIONS = sorted(k for k, v in DEFAULTS.items() if isinstance(v, dict))
# a value may be refused under the key it must agree with (config._consistency)
PARTNERS = {"voltage.program": {"voltage.table"}, "time.t_end": {"time.outputs"},
            "material.k": {"material.branches"}, "curve.limit": {"material.k"},
            "analysis": {"material.k", "material.branches"}}

numbers = st.one_of(
    st.integers(min_value=-10 ** 30, max_value=10 ** 30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -0.0, 1, -1, 2, 3, 4, 1e-300, 5e-324, 1e300, 1.7976931348623157e308, 0.5, 0.98, 0.1]),
)
texts = st.one_of(st.text(max_size=12), st.sampled_from(
    ["", " ", "null", "1e-6", "jump", "stop", "record", "fixed", "pressure", "ramp", "table", "constant",
     "short", "long", "graded", "uniform", "sparse", "dense", "band", "transient", "quasistatic", "curve",
     "ünïcødé", "名前", "a/b", "..", "\0", "\u202e", "😀"]))
scalars = st.one_of(st.none(), st.booleans(), numbers, texts)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(texts, inner, max_size=3)), max_leaves=8)


def _set(d, path, value):
    parts = path.split(".")
    node = d
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def _delete(d, path):
    parts = path.split(".")
    node = d
    for p in parts[:-1]:
        node = node.get(p)
        if not isinstance(node, dict):
            return
    node.pop(parts[-1], None)


@st.composite
def mutations(draw):
    """(mutated raw mapping, the keys an error may name or None for 'any key under the mutated path')."""
    cfg = copy.deepcopy(TINY)
    kind = draw(st.sampled_from(["value", "value", "value", "missing", "extra", "section", "table", "branches"]))
    if kind == "value":
        key = draw(st.sampled_from(LEAVES))
        _set(cfg, key, draw(values))
        return cfg, {key} | PARTNERS.get(key, set())
    if kind == "missing":
        key = draw(st.sampled_from(LEAVES + SECTIONS))
        _delete(cfg, key)
        return cfg, set()  # a missing key takes its default: must be valid
    if kind == "extra":
        where = draw(st.sampled_from([""] + [s + "." for s in SECTIONS]))
        name = draw(st.text(min_size=1, max_size=10).filter(lambda s: "." not in s))
        key = where + name
        if key in LEAVES or key in SECTIONS:
            return cfg, {key} | PARTNERS.get(key, set())
        _set(cfg, key, draw(values))
        return cfg, {key}
    if kind == "section":
        sec = draw(st.sampled_from(SECTIONS))
        cfg[sec] = draw(st.one_of(scalars, st.lists(scalars, max_size=3)))
        return cfg, {sec} if cfg[sec] is not None else set()
    if kind == "table":
        cfg["voltage"] = {"program": "table", "table": draw(st.lists(st.lists(numbers, max_size=3), max_size=4))}
        return cfg, {"voltage.table"}
    shares = draw(st.lists(st.fixed_dictionaries({"share": numbers, "jlim": numbers, "tau": numbers}), max_size=3))
    cfg["material"] = {"k": draw(numbers), "branches": shares}
    return cfg, {"material.branches", "material.k"}


def _as_yaml_reads(key: str) -> str:
    """The key as the config's YAML reader sees it (1e-6 and 0E0 are floats there), part by part for a
    nested key (air.0E0 reaches the config as air.0.0)."""
    from dedae.io.config import ConfigError, parse_yaml

    def one(part):
        try:
            return str(parse_yaml(part))
        except ConfigError:
            return part

    head, dot, last = key.rpartition(".")
    return one(key) if not dot else f"{head}.{one(last)}"


def _named(err_key: str, allowed_keys: set) -> bool:
    if err_key[:1] in "'\"":  # an odd key is shown quoted (repr)
        err_key = ast.literal_eval(err_key)
    if err_key in allowed_keys:  # e.g. a key that is itself '['
        return True
    if err_key in {_as_yaml_reads(k) for k in allowed_keys}:  # a key written 0E0 reaches the config as 0.0
        return True
    base = re.sub(r"\[\d+\].*$", "", err_key)  # voltage.table[2] and material.branches[0].share name their list
    return any(base == k or base.startswith(k + ".") for k in allowed_keys)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations())
def test_load_config_accepts_or_names_the_key(case):
    raw, keys = case
    try:
        cfg = load_config(raw)
    except ConfigError as e:
        text = str(e)
        m = LINE.match(text)
        assert m, text
        assert "\n" not in text and "Traceback" not in text
        assert keys, f"a valid mutation was refused: {text}"
        assert _named(m["key"], keys), (m["key"], keys, text)
        return
    assert isinstance(cfg, Config)
    for key in LEAVES:  # every resolved number is finite
        v = cfg.get(key)
        if isinstance(v, float):
            assert math.isfinite(v), key
    assert load_config(yaml.safe_load(cfg.yaml)).data == cfg.data


# ----------------------------------------------------------------------------------------- files, CLI

@pytest.fixture
def fake_api(fake_solver):
    """The validation and CLI plumbing without the solvers (set once per test, shared by its examples)."""
    return fake_solver


def _run_cli(argv):
    err = io.StringIO()
    out = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _check_exit(code, err, outfile, keys=None):
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err
    if keys is not None and not keys:
        assert code != 2, f"a valid mutation was refused: {err}"
    if code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("dedae: error: "), err
        assert not os.path.exists(outfile)
        if keys:
            m = LINE.match(lines[0][len("dedae: error: "):])
            assert m and _named(m["key"], keys), (keys, err)
    else:
        d = archive.info(outfile)
        assert HONEST.match(d["status"]), d["status"]
        assert (code == 1) == d["status"].startswith("failed")


documents = st.one_of(
    mutations().map(lambda c: (yaml.safe_dump(c[0], allow_unicode=True).encode("utf-8"), c[1])),
    st.sampled_from([b"", b"\n", b"# only a comment\n", b"---\n", b"~\n", b"- 1\n- 2\n", b"42\n", b"just text\n",
                     b"[1, 2\n", b"a: {b: [1\n", b"\t- x\n", b"voltage: 0.1\n", b"\xff\xfe\x00bad", b"\x80\x81",
                     b"numerics: {cells: .nan}\n", b"air: {p0: .inf}\n", b"name: \xe5\x90\x8d\n",
                     b"numerics: {cells: 1e999}\n", b"material: {k: 0.5, k: 0.7}\n"]).map(lambda b: (b, None)),
    st.binary(max_size=40).map(lambda b: (b, None)),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(documents)
@example((b"air:\n  0E0: null\nnumerics:\n  cells: 10\n", {"air.0E0"}))  # a nested key YAML reads as a float
def test_dedae_run_on_any_file_exits_0_1_or_2(fake_api, doc):
    data, keys = doc
    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "scene.yaml")
        with open(f, "wb") as fh:
            fh.write(data)
        out = os.path.join(d, "out.h5")
        code, _, err = _run_cli(["run", f, "-o", out, "--quiet"])
        _check_exit(code, err, out, keys)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(LEAVES), value=values)
@example(key="material.branches", value=[{'"': None}])  # an odd key inside a branch is shown quoted too
def test_dedae_run_set_override_exits_0_or_2(fake_api, key, value):
    text = yaml.safe_dump(value, default_flow_style=True, allow_unicode=True).strip()
    if text.endswith("..."):
        text = text[:-3].strip()
    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "scene.yaml")
        with open(f, "w") as fh:
            yaml.safe_dump(TINY, fh)
        out = os.path.join(d, "out.h5")
        code, _, err = _run_cli(["run", f, "-o", out, "--quiet", "--set", f"{key}={text}"])
        _check_exit(code, err, out, {key, "--set"} | PARTNERS.get(key, set()))


# ----------------------------------------------------------------------------------------- real runs

PHYSICS = {
    "material.k": st.one_of(st.floats(0, 1), st.sampled_from([0.0, 1.0, 1e-12, 1 - 1e-12])),
    "material.jlim": st.one_of(st.floats(3, 1e6, exclude_min=True), st.sampled_from([3.000001, 1e300])),
    "air.p0": st.one_of(st.floats(1e-6, 20), st.sampled_from([1e-300, 1e-12, 1.9087, 1e6])),
    "air.chamber_volume": st.one_of(st.floats(1e-6, 1e9), st.sampled_from([1e-300, 1e300])),
    "air.p_atm": st.one_of(st.floats(1e-3, 1e6), st.sampled_from([1e-300, 1e300])),
    "air.control": st.sampled_from(["fixed", "pressure"]),
    "voltage.phi": st.one_of(st.floats(0, 0.5), st.sampled_from([0.0, 5.0, 1e6])),
    "numerics.grading": st.floats(0, 8),
    "numerics.rtol": st.sampled_from([1e-12, 1e-6, 0.09]),
}


@pytest.mark.hard
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=[Phase.explicit, Phase.reuse, Phase.generate])  # each run costs seconds: no shrinking
@given(st.dictionaries(st.sampled_from(sorted(PHYSICS)), st.just(None), min_size=1, max_size=3).flatmap(
    lambda d: st.fixed_dictionaries({k: PHYSICS[k] for k in d})))
def test_real_tiny_runs_with_extreme_physics_end_honestly(changes):
    """Valid but extreme values through the real solvers (10 cells, t_end = 0.05): exit 0 or 1 with a readable
    archive and an honest status, or exit 2 naming the key; never a traceback."""
    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "scene.yaml")
        with open(f, "w") as fh:
            yaml.safe_dump(TINY, fh)
        out = os.path.join(d, "out.h5")
        argv = ["run", f, "-o", out, "--quiet"]
        for k, v in changes.items():
            argv += ["--set", f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}"]
        import signal

        def too_long(signum, frame):
            raise TimeoutError(f"a 10-cell run took more than {LIMIT_S} s: {changes}")

        old = signal.signal(signal.SIGALRM, too_long)
        signal.alarm(LIMIT_S)
        try:
            code, _, err = _run_cli(argv)
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)
        _check_exit(code, err, out, set(changes))


LIMIT_S = 120  # a run this small that takes longer is a finding (a probe of 40 took at most 20 s each)

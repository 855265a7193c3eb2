"""The house rules of the source tree: stages import only the stages below them, private names stay in their
module, and the functions on the run path fit on one screen."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from support import ROOT, SRC

PACKAGE = SRC / "dedae"
RUN_PATH = ("analyses", "transient")  # the drivers and the IDA segment
SCREEN = 60  # lines


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


def test_stages_import_only_the_stages_below_them():
    """The layer contract of pyproject.toml ([tool.importlinter]), checked by import-linter on the real code:
    model < discrete < static < transient < analyses < io < plots < studies < bench < cli."""
    from importlinter.cli import lint_imports

    assert lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True) == 0


def _dedae_module(name: str | None) -> bool:
    return bool(name) and (name == "dedae" or name.startswith("dedae."))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_crossings(path: Path) -> list[str]:
    """``from dedae.x import _y`` and ``m._y`` on an imported dedae module ``m``: private names used outside
    the module that defines them."""
    tree = ast.parse(path.read_text())
    aliases, found = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and _dedae_module(node.module):
            for a in node.names:
                if _private(a.name):
                    found.append(f"{path.name}:{node.lineno}: from {node.module} import {a.name}")
                aliases.add(a.asname or a.name)  # a submodule imported by name
        elif isinstance(node, ast.Import):
            for a in node.names:
                if _dedae_module(a.name):
                    aliases.add(a.asname or a.name.split(".")[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name)
                and node.value.id in aliases):
            found.append(f"{path.name}:{node.lineno}: {node.value.id}.{node.attr}")
    return found


def test_no_private_name_crosses_a_module():
    found = [f for p in _modules() for f in private_crossings(p)]
    assert found == []


def test_the_private_name_check_can_fail(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from dedae.io.config import _given\nfrom dedae.plots import common\ncommon._x()\n")
    assert len(private_crossings(bad)) == 2


@pytest.mark.parametrize("stage", RUN_PATH)
def test_functions_on_the_run_path_fit_on_one_screen(stage):
    long = []
    for p in sorted((PACKAGE / stage).glob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > SCREEN:
                    long.append(f"{p.name}:{node.name} ({n} lines)")
    assert long == []


def test_every_stage_says_what_it_does_and_may_import():
    for init in sorted(PACKAGE.glob("*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert doc.startswith("Stage ") and "May import:" in doc, init

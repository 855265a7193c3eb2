"""The config reference (docs/config.md) is generated from the schema; the docs the code cites exist; the CLI page
covers every option; the site builds with warnings as errors."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys

import pytest

from dedae.io import config, reference
from support import ROOT

DOCS = ROOT / "docs"


def test_committed_config_reference_is_the_generated_one():
    committed = (DOCS / "config.md").read_text(encoding="utf-8")
    assert committed == reference.config_markdown(), (
        "docs/config.md is stale: run `python -m dedae.io.reference docs/config.md` (make config-reference)")


def _leaves(tree=config.DEFAULTS, prefix=""):
    for k, v in tree.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + k + ".")
        else:
            yield prefix + k


def test_every_key_has_unit_meaning_and_allowed_values_and_its_default_in_the_reference():
    assert list(config.SCHEMA) == list(config.CHECKS) and set(config.SCHEMA) == set(_leaves())
    page = reference.config_markdown()
    for key, k in config.SCHEMA.items():
        assert k.unit and k.description and k.allowed, key
        (row,) = [ln for ln in page.splitlines() if ln.startswith(f"| `{key}` |")]
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        assert len(cells) == 5, row
        node = config.DEFAULTS
        for part in key.split("."):
            node = node[part]
        if node is not None:  # the default shown is the schema's
            shown = cells[1].strip("`")
            expected = str(node).lower() if isinstance(node, bool) else (f"{node:g}" if isinstance(node, float)
                                                                          else str(node))  # YAML's true/false
            assert shown == expected, key


def test_the_allowed_values_shown_are_what_the_checks_enforce():
    # the page's allowed text for a choice lists exactly the options the check accepts
    for key, k in config.SCHEMA.items():
        options = getattr(k.check, "options", None)
        if options:
            assert k.allowed == " | ".join(options)
            for o in options:
                assert k.check(key, o) == o
            with pytest.raises(config.ConfigError, match=re.escape(k.allowed)):
                k.check(key, "no-such-option")


def test_reference_check_mode_detects_a_stale_page(tmp_path):
    page = tmp_path / "config.md"
    assert reference.main([str(page)]) == 0 and reference.main(["--check", str(page)]) == 0
    page.write_text(page.read_text().replace("`270`", "`271`"))
    assert reference.main(["--check", str(page)]) == 1


def test_docs_pages_referenced_from_the_code_exist_and_are_in_the_site():
    cited = set()
    for p in (ROOT / "src").rglob("*.py"):
        cited |= set(re.findall(r"docs/([a-z_]+\.md)", p.read_text(encoding="utf-8")))
    nav = (ROOT / "mkdocs.yml").read_text()
    for page in sorted(cited):
        assert (DOCS / page).exists(), page
        assert f": {page}" in nav, page


def test_cli_page_documents_every_command_and_option():
    from dedae.cli import build_parser

    page = (DOCS / "cli.md").read_text(encoding="utf-8")
    commands = build_parser()._subparsers._group_actions[0].choices
    for name, sub in commands.items():
        assert f"dedae {name}" in page, name
        for action in sub._actions:
            for opt in action.option_strings:
                if opt.startswith("--") and opt != "--help":
                    assert opt in page, f"{name} {opt}"


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None, reason="the docs extra is not installed")
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "index.html").read_text().count("dedae.io.config.load_config") > 0
    # self-contained: no script or style sheet fetched from the network when the pages are read
    remote = [(p.name, m) for p in (tmp_path / "site").rglob("*.html")
              for m in re.findall(r'<(?:script|link)[^>]*(?:src|href)="(https?://[^"]*)"', p.read_text())]
    assert remote == []

"""Publication metadata: one source for the version, the licence, the citation file, the changelog."""

from __future__ import annotations

import re
import sys

import yaml

import dedae
from support import ROOT, SRC

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    tomllib = None


def _pyproject() -> dict:
    import pytest

    if tomllib is None:
        pytest.skip("tomllib needs Python 3.11")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_version_has_one_source():
    project = _pyproject()["project"]
    assert "version" in project["dynamic"] and "version" not in project
    assert _pyproject()["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "dedae.version.__version__"}
    assigned = [p for p in SRC.rglob("*.py") if re.search(r"^__version__\s*=", p.read_text(), re.M)]
    assert [p.relative_to(SRC).as_posix() for p in assigned] == ["dedae/version.py"]
    assert "version" not in yaml.safe_load((ROOT / "CITATION.cff").read_text())  # would be a second source
    from importlib import metadata

    assert metadata.version("dedae") == dedae.__version__


def test_licence_is_bsd3_everywhere():
    project = _pyproject()["project"]
    assert project["license"] == "BSD-3-Clause" and project["license-files"] == ["LICENSE"]
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License") and "Neither the name of the copyright holder" in text
    assert yaml.safe_load((ROOT / "CITATION.cff").read_text())["license"] == "BSD-3-Clause"
    assert project["authors"] and project["keywords"] and project["urls"]
    assert any(c.startswith("Topic :: Scientific/Engineering") for c in project["classifiers"])


def test_citation_names_the_software_and_the_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"].startswith("1.2") and cff["type"] == "software" and cff["authors"]
    (paper,) = [r for r in cff["references"] if r["type"] == "article"]
    assert paper["doi"] == "10.1098/rspa.2019.0316" and paper["year"] == 2019
    assert [a["family-names"] for a in paper["authors"]] == ["Lv", "Liu", "Leng", "Liu", "Cai"]


def test_changelog_has_the_current_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert text.startswith("# Changelog")
    assert f"({dedae.__version__})" in text or f"## {dedae.__version__}" in text
